//! Aggregate agent steps/s of a lock-step group (`train-agent --seeds ...`) of K = 1, 8, 32
//! ICAC runs on the paper's config (64x64 frames, the 3-layer SFA network, batch-1000 critic
//! updates; logs written as in a real run), and beside it the single-run path of before the
//! lock-step engine (per step: physics, one render, one SFA forward, act + learn; nothing
//! logged), in the same bench run.
//!
//! Each run is warmed up first (1,000 ticks: the replay buffer holds a full critic batch), then
//! criterion times ticks; a tick is one step of every run, so steps/s = K x ticks/s (criterion
//! reports elements/s). The SFA weights are random (the cost does not depend on their values);
//! the goal region is 1 mm, so no episode ends early and every tick has K steps.
//!
//! All cores: `cargo bench --bench lockstep`. One core: `taskset -c 0 cargo bench --bench
//! lockstep` (rayon, rapier and lavapipe then see one CPU).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use sfa_icac::agent::{build_agent, Agent, AgentKind, Observation, Transition};
use sfa_icac::config::Config;
use sfa_icac::env::ReachEnv;
use sfa_icac::pipeline::train_agent::{Group, RunSpec, TrainAgentOptions};
use sfa_icac::render::{arm::arm_boxes, Renderer};
use sfa_icac::sfa::{SfaForward, SfaNetwork};
use sfa_icac::task::RewardKind;
use std::sync::atomic::AtomicBool;

const WARM_UP: usize = 1000;

fn config() -> Config {
    let mut cfg = Config::default();
    cfg.task.goal_radius = 1e-3;
    cfg.agent.episodes = 1_000_000;
    cfg.agent.greedy_episodes = 0;
    cfg
}

fn lockstep(c: &mut Criterion) {
    let cfg = config();
    let dir = tempfile::tempdir().expect("temp dir");
    let model = dir.path().join("sfa.model");
    SfaNetwork::with_random_weights(&cfg.sfa, 1)
        .expect("net")
        .save(&model, &serde_json::json!({}))
        .expect("model");
    let mut g = c.benchmark_group(format!(
        "lockstep ({} threads)",
        rayon::current_num_threads()
    ));
    g.sample_size(10);

    // Before the lock-step engine: one run, one frame at a time.
    {
        let net = SfaNetwork::with_random_weights(&cfg.sfa, 1).expect("net");
        let mut fw = SfaForward::new(&net);
        let mut renderer = Renderer::new(&cfg.render).expect("renderer");
        let a = &cfg.agent;
        let mut agent =
            build_agent(AgentKind::Icac, 19, 3, 16, &a.cacla, &a.itm, &a.icac, 1).expect("agent");
        let mut env = ReachEnv::new(&cfg, RewardKind::Sparse, 1).expect("env");
        let mut frame = vec![0u8; 64 * 64];
        let (mut obs, mut next) = (vec![0f32; 19], vec![0f32; 19]);
        let mut action = [0f32; 3];
        let mut goal = env.reset().expect("reset");
        let mut step = || {
            agent.act(&obs, &mut action);
            let s = env.step(&action).expect("step");
            renderer
                .render_one(&arm_boxes(&cfg.arm, env.joints()), &mut frame)
                .expect("render");
            fw.forward(&net, &frame, &mut next[..16]);
            next[16..].copy_from_slice(&goal);
            let t = Transition {
                obs: &obs,
                action: &action,
                reward: s.reward,
                next_obs: &next,
                terminal: s.reached,
            };
            agent.learn(&t).expect("learn");
            std::mem::swap(&mut obs, &mut next);
            if s.reached || s.timed_out {
                goal = env.reset().expect("reset");
            }
        };
        for _ in 0..WARM_UP {
            step();
        }
        g.throughput(Throughput::Elements(1));
        g.bench_function("single-run path (one frame at a time), icac", |b| {
            b.iter(&mut step)
        });
    }

    for k in [1usize, 8, 32] {
        let runs: Vec<RunSpec> = (0..k as u64)
            .map(|seed| {
                let mut cfg = cfg.clone();
                cfg.seed = seed;
                RunSpec {
                    opts: TrainAgentOptions {
                        agent: AgentKind::Icac,
                        reward: RewardKind::Sparse,
                        sfa_model: Some(model.clone()),
                        observation: Observation::Sfa,
                        out: dir.path().join(format!("k{k}_s{seed}.mcap")),
                        resume: false,
                        command: "bench".into(),
                    },
                    cfg,
                }
            })
            .collect();
        let mut group = Group::new(&runs).expect("group");
        let stop = AtomicBool::new(false);
        for _ in 0..WARM_UP {
            group.tick(&stop).expect("tick");
        }
        g.throughput(Throughput::Elements(k as u64));
        let before = group.costs();
        g.bench_function(format!("lock-step group, K = {k} icac runs"), |b| {
            b.iter(|| group.tick(&stop).expect("tick"))
        });
        println!("K = {k}: {}", group.costs().since(&before).per_step());
    }
    g.finish();
}

criterion_group!(benches, lockstep);
criterion_main!(benches);
