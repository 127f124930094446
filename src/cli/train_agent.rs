//! `sfa-icac train-agent`: one learning run to an MCAP log.

use super::{interrupted, progress_bar, ConfigArgs};
use crate::agent::AgentKind;
use crate::agent::Observation;
use crate::pipeline::train_agent::{train_agent, TrainAgentOptions};
use crate::task::RewardKind;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `train-agent`.
#[derive(Debug, clap::Args)]
pub struct TrainAgentArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Which learner: icac (the paper's method), cacla or random (the baselines).
    #[arg(long)]
    agent: AgentKind,
    /// Which reward: dense (-scale * distance, +10 on reaching) or sparse (+10 on reaching).
    #[arg(long)]
    reward: RewardKind,
    /// SFA model from train-sfa (icac and cacla need it; random ignores it).
    #[arg(long, default_value = "runs/sfa.model")]
    sfa: PathBuf,
    /// What icac and cacla see besides the goal: sfa (the slow features of the rendered frame,
    /// the paper's system) or joints (the true joint angles: a control that needs no SFA model;
    /// eval leaves such runs out of Table 1).
    #[arg(long, value_enum, default_value_t = Observation::Sfa)]
    observation: Observation,
    /// Episodes; overrides `agent.episodes`.
    #[arg(long)]
    episodes: Option<usize>,
    /// Output MCAP log (default runs/AGENT_REWARD_sSEED.mcap).
    #[arg(long, short)]
    out: Option<PathBuf>,
    /// Continue an interrupted run from its checkpoint (OUT.ckpt).
    #[arg(long)]
    resume: bool,
}

pub fn run(args: TrainAgentArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = args.config.load()?;
    if let Some(n) = args.episodes {
        cfg.agent.episodes = n;
    }
    cfg.validate(&args.config.origin())?;
    let out = args.out.unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/{}_{}_s{}.mcap",
            args.agent, args.reward, cfg.seed
        ))
    });
    let opts = TrainAgentOptions {
        agent: args.agent,
        reward: args.reward,
        sfa_model: (args.agent != AgentKind::Random && args.observation == Observation::Sfa)
            .then_some(args.sfa),
        observation: args.observation,
        out: out.clone(),
        resume: args.resume,
        command: crate::provenance::command_line(),
    };
    let pb = progress_bar(
        cfg.agent.episodes as u64,
        &format!("{}/{}", args.agent, args.reward),
    );
    let s = train_agent(&cfg, &opts, interrupted(), &pb)?;
    pb.finish_and_clear();
    println!(
        "train-agent: {} {} seed {}: {} episodes, {} steps in {:.1} s ({:.0} steps/s{}); last 200 episodes: mean return {:.2}, mean steps {:.1}{} -> {} ({}){}",
        args.agent,
        args.reward,
        cfg.seed,
        s.episodes,
        s.steps,
        s.seconds,
        s.steps as f64 / s.seconds.max(1e-9),
        if s.skipped_observation { ", no rendering" } else { "" },
        s.final_mean_return,
        s.final_mean_steps,
        if s.greedy_episodes > 0 {
            format!(
                "; {} test episodes without noise: mean steps {:.1}, {:.0}% reached",
                s.greedy_episodes,
                s.greedy_mean_steps,
                100.0 * s.greedy_reach_rate
            )
        } else {
            String::new()
        },
        out.display(),
        super::human_bytes(s.bytes),
        if s.complete { String::new() } else { format!(" [interrupted: resume with --resume; checkpoint {}]", crate::pipeline::train_agent::checkpoint_path(&out).display()) }
    );
    Ok(if s.complete {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(130)
    })
}
