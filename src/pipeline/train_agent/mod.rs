//! pipeline::train_agent: one learning run of an agent (ICAC, CACLA or random) on the reaching
//! task, for `agent.episodes` episodes, logged to MCAP: one `/episode` record per episode (what
//! `eval` reads), `/step` records, the frames of every k-th episode as `foxglove.RawImage`, and
//! `/greedy_episode` records of the test episodes after training.
//!
//! [`train_agent`] reads top to bottom: [`Setup`] (observation pipeline, environment, agent),
//! [`resume`] (the checkpoint and the finished episodes), the training loop over
//! [`episode::Rollout::train_episode`] with a checkpoint every `agent.checkpoint_every`
//! episodes, the test episodes, and the run record and summary. The random baseline needs no
//! observation: rendering and SFA are skipped for it.

mod episode;
mod resume;

pub use resume::checkpoint_path;

use crate::agent::{build_agent, AgentKind, AnyAgent, Observation};
use crate::config::Config;
use crate::env::ReachEnv;
use crate::log::messages::{EPISODE_SCHEMA, RAW_IMAGE_SCHEMA, STEP_SCHEMA};
use crate::log::{LogWriter, TOPIC_EPISODE, TOPIC_GREEDY_EPISODE, TOPIC_IMAGE, TOPIC_STEP};
use crate::pipeline::observe::{GoalInput, Observer};
use crate::provenance::{AgentRecord, Output, Provenance};
use crate::render::Renderer;
use crate::task::RewardKind;
use anyhow::bail;
use episode::{log_time, Rollout};
use resume::{Checkpointer, Resume, Resumed};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Number of joint-angle action components.
const ACTION_DIM: usize = 3;

/// What to run.
#[derive(Clone, Debug)]
pub struct TrainAgentOptions {
    /// Which agent.
    pub agent: AgentKind,
    /// Which reward.
    pub reward: RewardKind,
    /// The SFA model (needed by ICAC and CACLA with [`Observation::Sfa`]).
    pub sfa_model: Option<PathBuf>,
    /// What the learning agents see besides the goal.
    pub observation: Observation,
    /// Output MCAP log.
    pub out: PathBuf,
    /// Continue from the checkpoint beside `out`.
    pub resume: bool,
    /// The command line, for the record.
    pub command: String,
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct TrainAgentSummary {
    /// Episodes in the log.
    pub episodes: usize,
    /// Environment steps taken in this process.
    pub steps: u64,
    /// Wall seconds of this process.
    pub seconds: f64,
    /// Mean extrinsic return over the last (up to) 200 episodes.
    pub final_mean_return: f64,
    /// Mean steps over the last (up to) 200 episodes.
    pub final_mean_steps: f64,
    /// Whether all episodes were done.
    pub complete: bool,
    /// Log size in bytes.
    pub bytes: u64,
    /// Whether rendering and SFA were skipped (random agent).
    pub skipped_observation: bool,
    /// Test episodes after training (`agent.greedy_episodes`; fewer if interrupted).
    pub greedy_episodes: usize,
    /// Their mean steps (0 when there were none).
    pub greedy_mean_steps: f64,
    /// The fraction of them that reached the goal.
    pub greedy_reach_rate: f64,
}

/// The returns and steps of the training episodes so far (for the progress line and the summary).
#[derive(Default)]
pub(super) struct History {
    returns: Vec<f64>,
    steps: Vec<f64>,
}

impl History {
    fn push(&mut self, extrinsic_return: f64, steps: u64) {
        self.returns.push(extrinsic_return);
        self.steps.push(steps as f64);
    }

    fn len(&self) -> usize {
        self.returns.len()
    }
}

/// Mean of the last (up to) `n` values; 0 for none.
fn mean_tail(v: &[f64], n: usize) -> f64 {
    let t = &v[v.len().saturating_sub(n)..];
    if t.is_empty() {
        0.0
    } else {
        t.iter().sum::<f64>() / t.len() as f64
    }
}

/// What a run is made of before its first step, all checked: what the agent observes, the
/// environment and the fresh agent.
struct Setup<'c> {
    rollout: Rollout<'c>,
    agent: AnyAgent,
    /// [`crate::provenance::file_hash`] of the SFA model, or `joints`/`none` for the control and
    /// the random agent (a checkpoint must match it).
    sfa_hash: String,
    /// Whether the learner observes slow features (render + SFA each step).
    observes_features: bool,
}

impl<'c> Setup<'c> {
    fn new(cfg: &'c Config, opts: &TrainAgentOptions) -> anyhow::Result<Self> {
        let learner = opts.agent != AgentKind::Random;
        let oracle = learner && opts.observation == Observation::Joints;
        let observes_features = learner && opts.observation == Observation::Sfa;
        let state_dim = if oracle { 3 } else { cfg.sfa.output_dim() };
        let obs_dim = state_dim + 3;
        // The log and its checkpoint must not overwrite the model they are made from.
        if let Some(model) = &opts.sfa_model {
            for o in [opts.out.clone(), checkpoint_path(&opts.out)] {
                crate::provenance::ensure_not_input(&o, &[("--sfa", model)])?;
            }
        }
        let (observer, sfa_hash) = if observes_features {
            let Some(model) = &opts.sfa_model else {
                bail!(
                    "--agent {} needs slow features: pass --sfa runs/sfa.model (made by train-sfa)",
                    opts.agent
                );
            };
            let observer = Observer::load(cfg, model, state_dim)?;
            (Some(observer), crate::provenance::file_hash(model)?)
        } else if oracle {
            eprintln!("observation = joints: the agent sees the true joint angles; no frames are rendered and no SFA features computed");
            (None, "joints".to_string())
        } else {
            eprintln!("random agent: no frames are rendered and no SFA features computed (it ignores observations)");
            (None, "none".to_string())
        };
        // Frames for Foxglove are rendered without an observer too, on the logged episodes only.
        let log_renderer = match &observer {
            None if cfg.agent.log_frames_every <= cfg.agent.episodes => {
                Renderer::new(&cfg.render).ok()
            }
            _ => None,
        };
        let env = ReachEnv::new(cfg, opts.reward, crate::seed::derive(cfg.seed, "env"))?;
        let agent = build_agent(
            opts.agent,
            obs_dim,
            ACTION_DIM,
            state_dim,
            &cfg.agent.cacla,
            &cfg.agent.itm,
            &cfg.agent.icac,
            crate::seed::derive(cfg.seed, "agent"),
        )?;
        let rollout = Rollout {
            cfg,
            env,
            observer,
            oracle,
            goal_input: GoalInput::new(cfg),
            log_renderer,
            obs: vec![0.0; obs_dim],
            next_obs: vec![0.0; obs_dim],
            action: [0.0; ACTION_DIM],
            frame: vec![0u8; (cfg.render.width * cfg.render.height) as usize],
        };
        Ok(Setup {
            rollout,
            agent,
            sfa_hash,
            observes_features,
        })
    }
}

/// Opens the run's log under a temporary name, with its four channels.
fn create_log(cfg: &Config, opts: &TrainAgentOptions) -> anyhow::Result<LogWriter> {
    let mut writer = LogWriter::create(&opts.out, Provenance::new(cfg, &opts.command))?;
    writer.add_channel(TOPIC_EPISODE, "sfa_icac.Episode", EPISODE_SCHEMA)?;
    writer.add_channel(TOPIC_GREEDY_EPISODE, "sfa_icac.Episode", EPISODE_SCHEMA)?;
    writer.add_channel(TOPIC_STEP, "sfa_icac.Step", STEP_SCHEMA)?;
    writer.add_channel(TOPIC_IMAGE, "foxglove.RawImage", RAW_IMAGE_SCHEMA)?;
    Ok(writer)
}

/// How the training loop ended.
enum Stop {
    /// Every episode was done.
    Done,
    /// Interrupted (Ctrl-C, SIGTERM, SIGHUP) between episodes.
    Interrupted,
    /// A network turned non-finite; where.
    Failed(String),
}

/// Runs (or resumes) one learning run. `interrupt` is polled every episode; when set, the run
/// stops at the end of the current episode, checkpoints, and closes the log marked incomplete.
pub fn train_agent(
    cfg: &Config,
    opts: &TrainAgentOptions,
    interrupt: &AtomicBool,
    progress: &indicatif::ProgressBar,
) -> anyhow::Result<TrainAgentSummary> {
    let episodes = cfg.agent.episodes as u64;
    let Setup {
        mut rollout,
        mut agent,
        sfa_hash,
        observes_features,
    } = Setup::new(cfg, opts)?;
    let resume = match opts.resume {
        true => Some(Resume::load(opts, cfg, &sfa_hash)?),
        false => None,
    };
    resume::remove_leftovers(&opts.out, resume.as_ref());
    let mut writer = create_log(cfg, opts)?;
    let mut history = History::default();
    let (mut episode, wall_offset, mut stale_temp) = match resume {
        Some(r) => {
            let Resumed {
                agent: a,
                episodes_done,
                wall_time,
                stale_temp,
            } = r.continue_into(&mut writer, &mut rollout.env, &mut history, &opts.out)?;
            agent = a;
            (episodes_done, wall_time, stale_temp)
        }
        None => (0, 0.0, None),
    };
    let checkpointer = Checkpointer {
        path: checkpoint_path(&opts.out),
        opts,
        cfg,
        sfa_hash: &sfa_hash,
    };

    // Training.
    let t0 = Instant::now();
    let wall = || wall_offset + t0.elapsed().as_secs_f64();
    let mut total_steps = 0u64;
    progress.set_length(episodes);
    progress.set_position(episode);
    let stop = loop {
        if episode == episodes {
            break Stop::Done;
        }
        if interrupt.load(Ordering::SeqCst) {
            break Stop::Interrupted;
        }
        let ep = match rollout.train_episode(&mut agent, &mut writer, episode)? {
            Ok(ep) => ep,
            Err(at) => break Stop::Failed(at),
        };
        total_steps += ep.steps;
        history.push(ep.extrinsic_return, ep.steps);
        let record = ep.record(episode, wall());
        writer.write_json(TOPIC_EPISODE, log_time(episode, ep.steps), &record)?;
        episode += 1;
        progress.set_position(episode);
        progress.set_message(format!(
            "return(50) {:.2} steps(50) {:.0} {:.0} steps/s",
            mean_tail(&history.returns, 50),
            mean_tail(&history.steps, 50),
            total_steps as f64 / t0.elapsed().as_secs_f64().max(1e-9)
        ));
        if episode < episodes && episode % cfg.agent.checkpoint_every as u64 == 0 {
            checkpointer.save(episode, wall(), &rollout.env, &agent, &mut writer)?;
            if let Some(t) = stale_temp.take() {
                let _ = std::fs::remove_file(t);
            }
        }
    };

    // Test episodes (AgentRunConfig::greedy_episodes): the actor's mean action, no noise, no
    // learning, new goals; only after a complete run, so a resumed run does them once.
    let mut greedy_steps: Vec<f64> = Vec::new();
    let mut greedy_reached = 0usize;
    if matches!(stop, Stop::Done) {
        for k in 0..cfg.agent.greedy_episodes as u64 {
            if interrupt.load(Ordering::SeqCst) {
                break;
            }
            let ep = rollout.test_episode(&mut agent)?;
            greedy_steps.push(ep.steps as f64);
            greedy_reached += usize::from(ep.reached);
            let record = ep.record(k, wall());
            writer.write_json(
                TOPIC_GREEDY_EPISODE,
                log_time(episode + k, ep.steps),
                &record,
            )?;
        }
    }

    // The run record and the summary.
    if matches!(stop, Stop::Interrupted) {
        // Interrupted between episodes: checkpoint so that --resume continues from here.
        checkpointer.save(episode, wall(), &rollout.env, &agent, &mut writer)?;
    }
    let complete = matches!(stop, Stop::Done);
    let failure = match stop {
        Stop::Failed(at) => Some(at),
        _ => None,
    };
    let greedy_mean_steps = mean_tail(&greedy_steps, greedy_steps.len());
    let record = AgentRecord {
        agent: opts.agent,
        reward: opts.reward,
        observation: (opts.agent != AgentKind::Random).then_some(opts.observation),
        episodes_requested: episodes,
        episodes: episode,
        sfa_model: opts.sfa_model.as_ref().map(|p| p.display().to_string()),
        sfa_model_hash: observes_features.then(|| sfa_hash.clone()),
        greedy_episodes: greedy_steps.len() as u64,
        greedy_mean_steps: (!greedy_steps.is_empty()).then_some(greedy_mean_steps),
        error: failure.clone(),
    };
    let bytes = writer.finish(complete, Output::Agent(record))?;
    if let Some(t) = stale_temp.take() {
        let _ = std::fs::remove_file(t);
    }
    if complete {
        let _ = std::fs::remove_file(&checkpointer.path);
    }
    if let Some(f) = failure {
        bail!(
            "stopped: non-finite values in a network at {f}; the log up to there is in {}",
            opts.out.display()
        );
    }
    Ok(TrainAgentSummary {
        episodes: episode as usize,
        steps: total_steps,
        seconds: t0.elapsed().as_secs_f64(),
        final_mean_return: mean_tail(&history.returns, 200),
        final_mean_steps: mean_tail(&history.steps, 200),
        complete,
        bytes,
        skipped_observation: !observes_features,
        greedy_episodes: greedy_steps.len(),
        greedy_mean_steps,
        greedy_reach_rate: greedy_reached as f64 / greedy_steps.len().max(1) as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::episode::Episode;
    use super::*;
    use crate::agent::{Agent, AgentError, Transition};

    /// An agent that acts 0 and records the terminal flag of every transition it learns.
    #[derive(Default)]
    struct Spy {
        terminals: Vec<bool>,
    }

    impl Agent for Spy {
        fn act(&mut self, _obs: &[f32], action: &mut [f32]) {
            action.fill(0.0);
        }
        fn act_greedy(&mut self, obs: &[f32], action: &mut [f32]) {
            self.act(obs, action)
        }
        fn learn(&mut self, t: &Transition) -> Result<crate::agent::StepInfo, AgentError> {
            self.terminals.push(t.terminal);
            Ok(Default::default())
        }
        fn needs_observation(&self) -> bool {
            true
        }
        fn name(&self) -> &'static str {
            "spy"
        }
    }

    /// Three one-step episodes (`task.max_steps = 1`) with goal region `radius`, on the joint
    /// state; returns the spy's terminal flags and the episodes.
    fn one_step_episodes(radius: f32) -> (Vec<bool>, Vec<Episode>) {
        let mut cfg = Config::default();
        cfg.task.max_steps = 1;
        cfg.task.goal_radius = radius;
        let dir = tempfile::tempdir().unwrap();
        let provenance = Provenance::new(&cfg, "test");
        let mut writer = LogWriter::create(&dir.path().join("t.mcap"), provenance).unwrap();
        writer
            .add_channel(TOPIC_STEP, "sfa_icac.Step", STEP_SCHEMA)
            .unwrap();
        writer
            .add_channel(TOPIC_IMAGE, "foxglove.RawImage", RAW_IMAGE_SCHEMA)
            .unwrap();
        cfg.agent.log_frames_every = usize::MAX; // not the random agent: nothing to render
        let mut rollout = Rollout {
            cfg: &cfg,
            env: ReachEnv::new(&cfg, RewardKind::Sparse, 1).unwrap(),
            observer: None,
            oracle: true,
            goal_input: GoalInput::new(&cfg),
            log_renderer: None,
            obs: vec![0.0; 6],
            next_obs: vec![0.0; 6],
            action: [0.0; ACTION_DIM],
            frame: Vec::new(),
        };
        let mut spy = Spy::default();
        let eps = (1..4)
            .map(|k| {
                rollout
                    .train_episode(&mut spy, &mut writer, k)
                    .unwrap()
                    .unwrap()
            })
            .collect();
        (spy.terminals, eps)
    }

    #[test]
    fn a_time_out_reaches_the_learner_as_non_terminal_and_a_reach_as_terminal() {
        // Goal region of 1 mm: no episode reaches it in one step, each times out.
        let (terminals, eps) = one_step_episodes(1e-3);
        assert!(eps.iter().all(|e| e.steps == 1 && !e.reached), "{eps:?}");
        assert_eq!(terminals, [false; 3], "a time-out was stored as terminal");
        // A region larger than the arm's reach: every first step reaches it.
        let (terminals, eps) = one_step_episodes(10.0);
        assert!(eps.iter().all(|e| e.steps == 1 && e.reached), "{eps:?}");
        assert_eq!(terminals, [true; 3]);
    }
}
