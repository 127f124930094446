//! One whole `train-agent` step for ICAC and CACLA: physics, render, SFA forward pass, and the
//! agent's act + learn (ITM, predictor, batch-1000 critic update). The SFA weights are random
//! (speed does not depend on their values), the replay buffer is warmed up with 3,000 steps.
use criterion::{criterion_group, criterion_main, Criterion};
use sfa_icac::agent::{build_agent, Agent, AgentKind, Transition};
use sfa_icac::config::Config;
use sfa_icac::env::ReachEnv;
use sfa_icac::render::{arm::arm_boxes, Renderer};
use sfa_icac::sfa::{SfaForward, SfaNetwork};
use sfa_icac::task::RewardKind;

fn train_step(c: &mut Criterion) {
    let cfg = Config::default();
    let net = SfaNetwork::with_random_weights(&cfg.sfa, 1).unwrap();
    let mut fw = SfaForward::new(&net);
    let mut renderer = Renderer::new(&cfg.render).unwrap();
    for kind in [AgentKind::Icac, AgentKind::Cacla] {
        let a = &cfg.agent;
        let mut agent = build_agent(kind, 19, 3, 16, &a.cacla, &a.itm, &a.icac, 1).unwrap();
        let mut env = ReachEnv::new(&cfg, RewardKind::Sparse, 1).unwrap();
        let mut frame = vec![0u8; 64 * 64];
        let (mut obs, mut next) = (vec![0f32; 19], vec![0f32; 19]);
        let mut action = [0f32; 3];
        let mut goal = env.reset().unwrap();
        let mut step = |agent: &mut sfa_icac::agent::AnyAgent| {
            agent.act(&obs, &mut action);
            let s = env.step(&action).unwrap();
            renderer
                .render_one(&arm_boxes(&cfg.arm, env.joints()), &mut frame)
                .unwrap();
            fw.forward(&net, &frame, &mut next[..16]);
            next[16..].copy_from_slice(&goal);
            let t = Transition {
                obs: &obs,
                action: &action,
                reward: s.reward,
                next_obs: &next,
                terminal: s.reached,
            };
            agent.learn(&t).unwrap();
            std::mem::swap(&mut obs, &mut next);
            if s.reached || s.timed_out {
                goal = env.reset().unwrap();
            }
        };
        for _ in 0..3000 {
            step(&mut agent);
        }
        c.bench_function(&format!("train_step/{kind}"), |b| {
            b.iter(|| step(&mut agent))
        });
    }
}

criterion_group!(benches, train_step);
criterion_main!(benches);
