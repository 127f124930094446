//! `sfa-icac train-agent`: learning runs to MCAP logs, one run or a lock-step group of several
//! (every combination of `--agent`, `--reward` and `--seeds`).

use super::{interrupted, progress_bar, ConfigArgs};
use crate::agent::AgentKind;
use crate::agent::Observation;
use crate::pipeline::train_agent::{train_agents, RunSpec, TrainAgentOptions, TrainAgentSummary};
use crate::task::RewardKind;
use anyhow::bail;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `train-agent`.
#[derive(Debug, clap::Args)]
pub struct TrainAgentArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Which learner: icac (the paper's method), cacla or random (the baselines); a
    /// comma-separated list runs each of them.
    #[arg(long, value_delimiter = ',', required = true)]
    agent: Vec<AgentKind>,
    /// Which reward: dense (-scale * distance, +10 on reaching) or sparse (+10 on reaching); a
    /// comma-separated list runs each of them.
    #[arg(long, value_delimiter = ',', required = true)]
    reward: Vec<RewardKind>,
    /// Several seeds, run in lock-step in this process: `0-9`, `0,3,7-9` (instead of --seed).
    /// Every agent x reward x seed is one run with its own log; the runs share the rendering
    /// and SFA work of each step, and each log is the same as that run alone would write.
    #[arg(long, conflicts_with = "seed", value_parser = parse_seeds)]
    seeds: Option<Seeds>,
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
    /// Output MCAP log of a single run (default OUT_DIR/AGENT_REWARD_sSEED.mcap).
    #[arg(long, short)]
    out: Option<PathBuf>,
    /// Folder of the logs, AGENT_REWARD_sSEED.mcap each.
    #[arg(long, default_value = "runs")]
    out_dir: PathBuf,
    /// Continue interrupted runs from their checkpoints (OUT.ckpt).
    #[arg(long)]
    resume: bool,
}

/// A parsed `--seeds` list.
#[derive(Clone, Debug)]
struct Seeds(Vec<u64>);

fn parse_seeds(text: &str) -> Result<Seeds, String> {
    crate::seed::parse_seed_list(text, crate::config::MAX_SEED).map(Seeds)
}

pub fn run(args: TrainAgentArgs) -> anyhow::Result<ExitCode> {
    let mut base = args.config.load()?;
    if let Some(n) = args.episodes {
        base.agent.episodes = n;
    }
    base.validate(&args.config.origin())?;
    let seeds = args.seeds.map_or_else(|| vec![base.seed], |s| s.0);
    let mut runs = Vec::new();
    for &agent in &args.agent {
        for &reward in &args.reward {
            for &seed in &seeds {
                let mut cfg = base.clone();
                cfg.seed = seed;
                cfg.validate(&args.config.origin())?;
                let out = args.out_dir.join(format!("{agent}_{reward}_s{seed}.mcap"));
                runs.push(RunSpec {
                    opts: TrainAgentOptions {
                        agent,
                        reward,
                        sfa_model: (agent != AgentKind::Random
                            && args.observation == Observation::Sfa)
                            .then(|| args.sfa.clone()),
                        observation: args.observation,
                        out,
                        resume: args.resume,
                        command: crate::provenance::command_line(),
                    },
                    cfg,
                });
            }
        }
    }
    if let Some(out) = args.out {
        if runs.len() > 1 {
            bail!(
                "--out names the log of one run, but these options make {} runs: use --out-dir",
                runs.len()
            );
        }
        runs[0].opts.out = out;
    }
    let what = match &runs[..] {
        [r] => format!("{}/{}", r.opts.agent, r.opts.reward),
        _ => format!("{} runs", runs.len()),
    };
    let pb = progress_bar(0, &what);
    let t0 = std::time::Instant::now();
    let trained = train_agents(&runs, interrupted(), &pb)?;
    pb.finish_and_clear();
    let (outcomes, costs) = (trained.outcomes, trained.costs);
    let (mut failed, mut interrupted_runs) = (Vec::new(), 0);
    for (r, o) in runs.iter().zip(outcomes) {
        match o {
            Ok(s) => {
                interrupted_runs += usize::from(!s.complete);
                println!("{}", summary_line(r, &s));
            }
            Err(e) => failed.push((r, e)),
        }
    }
    if runs.len() > 1 {
        let secs = t0.elapsed().as_secs_f64();
        let all = costs.steps + costs.test_steps;
        println!(
            "train-agent: {} runs in lock-step, {} training and {} test steps in {secs:.1} s ({:.0} steps/s in all) -> {}",
            runs.len(),
            costs.steps,
            costs.test_steps,
            all as f64 / secs.max(1e-9),
            args.out_dir.display()
        );
    }
    // Where the time went, from the group's own clocks (docs/PERFORMANCE.md's real-loop table).
    println!("train-agent: {}", costs.per_step());
    match &failed[..] {
        [] => {}
        [(_, e)] if runs.len() == 1 => bail!("{}", super::error_report(e)),
        _ => {
            for (r, e) in &failed {
                eprintln!("error: run {}: {}", r.name(), super::error_report(e));
            }
            bail!("{} of the {} runs failed", failed.len(), runs.len());
        }
    }
    Ok(if interrupted_runs == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(130)
    })
}

/// What one run did, on one line.
fn summary_line(r: &RunSpec, s: &TrainAgentSummary) -> String {
    let out = &r.opts.out;
    if s.already_complete {
        return format!(
            "train-agent: {} {} seed {}: already complete ({} episodes), left as it was -> {} ({})",
            r.opts.agent,
            r.opts.reward,
            r.cfg.seed,
            s.episodes,
            out.display(),
            super::human_bytes(s.bytes)
        );
    }
    // A resumed run says where it continued and what this process added, so that its step
    // count and time are not read as the whole run's.
    let this_process = match s.resumed_at {
        Some(e) => format!(
            "resumed at episode {e}: {} episodes and {} steps in this process",
            s.episodes as u64 - e.min(s.episodes as u64),
            s.steps
        ),
        None => format!("{} steps", s.steps),
    };
    format!(
        "train-agent: {} {} seed {}: {} episodes ({this_process}, {:.1} s, {:.0} steps/s{}); last {} episodes: mean return {:.2}, mean steps {:.1}{} -> {} ({}){}",
        r.opts.agent,
        r.opts.reward,
        r.cfg.seed,
        s.episodes,
        s.seconds,
        s.steps as f64 / s.seconds.max(1e-9),
        if s.skipped_observation { ", no rendering" } else { "" },
        s.final_window,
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
        if s.complete { String::new() } else { format!(" [interrupted: resume with --resume; checkpoint {}]", crate::pipeline::train_agent::checkpoint_path(out).display()) }
    )
}
