//! train_agent: one learning run of an agent (ICAC, CACLA or random) on the reaching task, for
//! `agent.episodes` episodes, logged to MCAP: one `/episode` record per episode (what `eval`
//! reads), `/step` records, and the frames of every k-th episode as `foxglove.RawImage`.
//!
//! Per step: the arm's joints are rendered (the goal never is), the frame goes through the SFA
//! network to 16 slow features, and the observation is [features, goal xyz] (paper Sec. 4), the
//! goal standardised per axis unless `agent.standardize_goal = false` (ours, see
//! [`crate::config::AgentRunConfig::standardize_goal`]). The random baseline needs no
//! observation: rendering and SFA are skipped for it.
//!
//! Checkpoints are taken between episodes (agent, random streams, episode count), each after
//! the log's messages so far were made durable ([`LogWriter::durable_point`]). `--resume`
//! copies the finished episodes into a new log and continues, ending where an uninterrupted
//! run would: from the log closed by Ctrl-C, SIGTERM or SIGHUP, or, after a hard stop (SIGKILL,
//! a second Ctrl-C, a full disk), from the durable part of the unfinished file the checkpoint
//! names.

use crate::agent::Observation;
use crate::agent::{
    build_agent, load_checkpoint, save_checkpoint, Agent, AgentError, AgentKind, AnyAgent,
    Transition,
};
use crate::config::Config;
use crate::env::{EnvState, ReachEnv};
use crate::log::messages::{EPISODE_SCHEMA, RAW_IMAGE_SCHEMA, STEP_SCHEMA};
use crate::log::{EpisodeRecord, LogFile, LogWriter, StepRecord, TOPIC_IMAGE};
use crate::provenance::{AgentRecord, Output, Provenance};
use crate::render::{arm::arm_boxes, Renderer};
use crate::sfa::{SfaForward, SfaNetwork};
use crate::task::RewardKind;
use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::log::{TOPIC_EPISODE, TOPIC_GREEDY_EPISODE, TOPIC_STEP};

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

/// Oracle state of [`Observation::Joints`].
fn joint_state(joints: [f32; 3], out: &mut [f32]) {
    let scale = 3f32.sqrt() / std::f32::consts::FRAC_PI_2;
    for (o, q) in out.iter_mut().zip(joints) {
        *o = q * scale;
    }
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

/// The checkpoint file for a log at `out`.
pub fn checkpoint_path(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    out.with_file_name(format!("{name}.ckpt"))
}

/// Everything needed to continue a run between episodes. Written with the agent borrowed
/// (`A = &AnyAgent`), read back owned (`A = AnyAgent`): the same serialised form.
#[derive(Serialize, Deserialize)]
struct Checkpoint<A> {
    agent_kind: AgentKind,
    reward: RewardKind,
    seed: u64,
    config_hash: String,
    sfa_hash: String,
    /// Episodes finished.
    episodes_done: u64,
    /// Wall time of the run so far (so `wall_time` continues).
    wall_time: f64,
    env: EnvState,
    agent: A,
    /// Where the log's messages up to `episodes_done` are durable: the temporary file of the
    /// log being written and its synced length (see [`LogWriter::durable_point`]). A run killed
    /// outright (SIGKILL, a second Ctrl-C, a full disk) resumes from there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    log: Option<DurableLog>,
}

/// A prefix of an unfinished log that is on disk.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct DurableLog {
    temp: PathBuf,
    len: u64,
}

/// Where a resumed run finds its finished episodes.
enum OldLog {
    /// The log closed under its name by a clean stop.
    Closed(PathBuf),
    /// The durable prefix of the unfinished file of a run killed outright.
    Durable(DurableLog),
}

/// Turns frames into observations: render the joints, SFA features, append the goal.
struct Observer {
    renderer: Renderer,
    net: SfaNetwork,
    forward: SfaForward,
    frame: Vec<u8>,
    features: Vec<f32>,
}

impl Observer {
    fn observe(
        &mut self,
        cfg: &Config,
        joints: [f32; 3],
        goal: [f32; 3],
        obs: &mut [f32],
    ) -> anyhow::Result<()> {
        self.renderer
            .render_one(&arm_boxes(&cfg.arm, joints), &mut self.frame)?;
        self.forward
            .forward(&self.net, &self.frame, &mut self.features);
        let d = self.features.len();
        obs[..d].copy_from_slice(&self.features);
        obs[d..d + 3].copy_from_slice(&goal);
        Ok(())
    }
}

/// Fills `obs` for the arm at `joints` with goal `goal`: the slow features of the rendered
/// frame (with an observer), the scaled joint angles (`oracle`, [`Observation::Joints`]), or
/// nothing but the goal (the random agent, which ignores its observation).
fn observe(
    observer: Option<&mut Observer>,
    cfg: &Config,
    oracle: bool,
    joints: [f32; 3],
    goal: [f32; 3],
    obs: &mut [f32],
) -> anyhow::Result<()> {
    if let Some(o) = observer {
        return o.observe(cfg, joints, goal, obs);
    }
    let state_dim = obs.len() - 3;
    if oracle {
        joint_state(joints, &mut obs[..state_dim]);
    }
    obs[state_dim..].copy_from_slice(&goal);
    Ok(())
}

/// How the goal enters the observation: metres, or standardised per axis
/// ([`crate::config::AgentRunConfig::standardize_goal`]).
struct GoalInput {
    mean: [f32; 3],
    std: [f32; 3],
}

/// Per-axis mean and (population) standard deviation of `n` goals of the task's distribution
/// drawn from `rng`.
fn goal_moments(cfg: &Config, rng: &mut impl rand::Rng, n: usize) -> ([f64; 3], [f64; 3]) {
    let (mut s1, mut s2) = ([0f64; 3], [0f64; 3]);
    for _ in 0..n {
        let g = crate::task::sample_goal(&cfg.arm, rng);
        for k in 0..3 {
            s1[k] += f64::from(g[k]);
            s2[k] += f64::from(g[k]) * f64::from(g[k]);
        }
    }
    let mean = s1.map(|s| s / n as f64);
    let std = std::array::from_fn(|k| (s2[k] / n as f64 - mean[k] * mean[k]).max(0.0).sqrt());
    (mean, std)
}

impl GoalInput {
    /// With `agent.standardize_goal`: the moments of 20,000 goals drawn with a fixed stream
    /// (the same for every seed, so runs differ only by their seed). Otherwise the identity.
    fn new(cfg: &Config) -> Self {
        if !cfg.agent.standardize_goal {
            return GoalInput {
                mean: [0.0; 3],
                std: [1.0; 3],
            };
        }
        let (mean, std) = goal_moments(cfg, &mut crate::seed::rng(0, "goal-statistics"), 20_000);
        GoalInput {
            mean: mean.map(|m| m as f32),
            std: std.map(|s| s.max(1e-6) as f32),
        }
    }

    fn apply(&self, g: [f32; 3]) -> [f32; 3] {
        std::array::from_fn(|k| (g[k] - self.mean[k]) / self.std[k])
    }
}

fn mean_tail(v: &[f64], n: usize) -> f64 {
    let t = &v[v.len().saturating_sub(n)..];
    if t.is_empty() {
        0.0
    } else {
        t.iter().sum::<f64>() / t.len() as f64
    }
}

/// How one episode went (what its `/episode` record holds, less the wall time).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Episode {
    steps: u64,
    extrinsic_return: f64,
    intrinsic_sum: f64,
    itm_nodes: u64,
    reached: bool,
    final_distance: f32,
}

impl Episode {
    fn record(&self, episode: u64, wall_time: f64) -> EpisodeRecord {
        EpisodeRecord {
            episode,
            extrinsic_return: self.extrinsic_return,
            steps: self.steps,
            reached: self.reached,
            mean_intrinsic: self.intrinsic_sum / self.steps.max(1) as f64,
            itm_nodes: self.itm_nodes,
            final_distance: f64::from(self.final_distance),
            wall_time,
        }
    }
}

/// What a run steps through besides the agent and the log: the environment, the observation
/// pipeline and the step buffers.
struct Rollout<'c> {
    cfg: &'c Config,
    env: ReachEnv,
    /// Render + SFA (learners on slow features); `None` for the joint-state control and the
    /// random agent.
    observer: Option<Observer>,
    /// [`Observation::Joints`]: the scaled joint angles instead of slow features.
    oracle: bool,
    goal_input: GoalInput,
    /// Renders the logged frames when there is no observer (the random agent).
    log_renderer: Option<Renderer>,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    action: [f32; ACTION_DIM],
    frame: Vec<u8>,
}

impl Rollout<'_> {
    /// Starts an episode: a new goal and start pose, and the first observation in `obs`.
    fn reset(&mut self) -> anyhow::Result<[f32; 3]> {
        let goal = self.goal_input.apply(self.env.reset()?);
        observe(
            self.observer.as_mut(),
            self.cfg,
            self.oracle,
            self.env.joints(),
            goal,
            &mut self.obs,
        )?;
        Ok(goal)
    }

    /// One training episode of `agent`: act, step, observe, learn, until the goal is reached
    /// (terminal) or `task.max_steps` pass (a time-out, not terminal). `/step` records and the
    /// frames of every `agent.log_frames_every`-th episode go to `writer`. `Ok(Err(where))`
    /// when a network turned non-finite (the steps before it are logged).
    fn train_episode(
        &mut self,
        agent: &mut dyn Agent,
        writer: &mut LogWriter,
        episode: u64,
    ) -> anyhow::Result<Result<Episode, String>> {
        let cfg = self.cfg;
        let goal = self.reset()?;
        let log_frames = episode % cfg.agent.log_frames_every as u64 == 0;
        let mut ep = Episode::default();
        loop {
            agent.act(&self.obs, &mut self.action);
            let s = self.env.step(&self.action)?;
            observe(
                self.observer.as_mut(),
                cfg,
                self.oracle,
                self.env.joints(),
                goal,
                &mut self.next_obs,
            )?;
            let info = match agent.learn(&Transition {
                obs: &self.obs,
                action: &self.action,
                reward: s.reward,
                next_obs: &self.next_obs,
                // Only reaching the goal ends the return; a time-out bootstraps (see Transition).
                terminal: s.reached,
            }) {
                Ok(i) => i,
                Err(e @ AgentError::NonFinite { .. }) => {
                    return Ok(Err(format!(
                        "episode {episode}, step {}: {e}",
                        self.env.steps()
                    )));
                }
                Err(e) => return Err(e.into()),
            };
            ep.steps += 1;
            ep.extrinsic_return += f64::from(s.reward);
            ep.intrinsic_sum += f64::from(info.intrinsic);
            ep.itm_nodes = info.itm_nodes as u64;
            ep.final_distance = s.distance;
            ep.reached = s.reached;
            // Log time: a global step clock, 1 ms per step, so Foxglove plays episodes in order.
            let t = log_time(episode, ep.steps);
            if cfg.agent.log_steps {
                writer.write_json(
                    TOPIC_STEP,
                    t,
                    &StepRecord {
                        episode,
                        step: ep.steps - 1,
                        joints: self.env.joints(),
                        action: self.action,
                        reward: s.reward,
                        intrinsic: info.intrinsic,
                        td_error: info.td_error,
                    },
                )?;
            }
            if log_frames {
                let px: &[u8] = match (self.observer.as_ref(), self.log_renderer.as_mut()) {
                    (Some(o), _) => &o.frame,
                    (None, Some(r)) => {
                        r.render_one(&arm_boxes(&cfg.arm, self.env.joints()), &mut self.frame)?;
                        &self.frame
                    }
                    (None, None) => &[],
                };
                if !px.is_empty() {
                    writer.write_image(TOPIC_IMAGE, t, cfg.render.width, cfg.render.height, px)?;
                }
            }
            std::mem::swap(&mut self.obs, &mut self.next_obs);
            if s.reached || s.timed_out {
                return Ok(Ok(ep));
            }
        }
    }

    /// One test episode ([`crate::config::AgentRunConfig::greedy_episodes`]): the actor's mean
    /// action, no noise, no learning, a new goal.
    fn test_episode(&mut self, agent: &mut dyn Agent) -> anyhow::Result<Episode> {
        let goal = self.reset()?;
        let mut ep = Episode::default();
        loop {
            agent.act_greedy(&self.obs, &mut self.action);
            let s = self.env.step(&self.action)?;
            observe(
                self.observer.as_mut(),
                self.cfg,
                self.oracle,
                self.env.joints(),
                goal,
                &mut self.obs,
            )?;
            ep.steps += 1;
            ep.extrinsic_return += f64::from(s.reward);
            ep.reached = s.reached;
            ep.final_distance = s.distance;
            if s.reached || s.timed_out {
                return Ok(ep);
            }
        }
    }
}

/// Runs (or resumes) one learning run. `interrupt` is polled every step; when set, the run stops
/// at the end of the current episode, checkpoints, and closes the log marked incomplete.
pub fn train_agent(
    cfg: &Config,
    opts: &TrainAgentOptions,
    interrupt: &AtomicBool,
    progress: &indicatif::ProgressBar,
) -> anyhow::Result<TrainAgentSummary> {
    let episodes = cfg.agent.episodes;
    let learner = opts.agent != AgentKind::Random;
    let oracle = learner && opts.observation == Observation::Joints;
    let needs_obs = learner && opts.observation == Observation::Sfa;
    let state_dim = if oracle { 3 } else { cfg.sfa.output_dim() };
    let obs_dim = state_dim + 3;
    // The log and its checkpoint must not overwrite the model they are made from.
    if let Some(model) = &opts.sfa_model {
        for o in [opts.out.clone(), checkpoint_path(&opts.out)] {
            crate::provenance::ensure_not_input(&o, &[("--sfa", model)])?;
        }
    }
    // Observation pipeline (not for the random agent).
    let (observer, sfa_hash) = if needs_obs {
        let Some(model) = &opts.sfa_model else {
            bail!(
                "--agent {} needs slow features: pass --sfa runs/sfa.model (made by train-sfa)",
                opts.agent
            );
        };
        let (net, _meta) = SfaNetwork::load(model)
            .with_context(|| format!("loading the SFA model {}", model.display()))?;
        if net.output_dim() != state_dim {
            bail!(
                "SFA model {} gives {} features but the agent expects {} (the config's last [[sfa.layers]] out_dim)",
                model.display(),
                net.output_dim(),
                state_dim
            );
        }
        net.check_input(cfg.render.width as usize, cfg.render.height as usize)
            .with_context(|| {
                format!(
                    "SFA model {} does not match the rendered frames",
                    model.display()
                )
            })?;
        let renderer = Renderer::new(&cfg.render)?;
        eprintln!("{}", renderer.adapter_summary());
        let forward = SfaForward::new(&net);
        let frame = vec![0u8; renderer.frame_len()];
        (
            Some(Observer {
                renderer,
                forward,
                frame,
                features: vec![0.0; state_dim],
                net,
            }),
            crate::provenance::file_hash(model)?,
        )
    } else if oracle {
        eprintln!("observation = joints: the agent sees the true joint angles; no frames are rendered and no SFA features computed");
        (None, "joints".to_string())
    } else {
        eprintln!("random agent: no frames are rendered and no SFA features computed (it ignores observations)");
        (None, "none".to_string())
    };
    // Frames for Foxglove are rendered for the random agent too, on the logged episodes only.
    let log_renderer = match &observer {
        None if cfg.agent.log_frames_every <= episodes => Renderer::new(&cfg.render).ok(),
        _ => None,
    };

    let seed = cfg.seed;
    let mut env = ReachEnv::new(cfg, opts.reward, crate::seed::derive(seed, "env"))?;
    let mut agent = build_agent(
        opts.agent,
        obs_dim,
        ACTION_DIM,
        state_dim,
        &cfg.agent.cacla,
        &cfg.agent.itm,
        &cfg.agent.icac,
        crate::seed::derive(seed, "agent"),
    )?;
    let provenance = Provenance::new(cfg, &opts.command);
    let ckpt_path = checkpoint_path(&opts.out);
    // Resuming: the checkpoint, and where the finished episodes are, checked before anything is
    // written.
    let resume = if opts.resume {
        let ck: Checkpoint<AnyAgent> = load_checkpoint(&ckpt_path)
            .map_err(|e| anyhow::anyhow!("cannot resume from {}: {e}", ckpt_path.display()))?;
        if ck.agent_kind != opts.agent || ck.reward != opts.reward || ck.seed != seed {
            bail!(
                "{} is a checkpoint of --agent {} --reward {} --seed {}, not of this run",
                ckpt_path.display(),
                ck.agent_kind,
                ck.reward,
                ck.seed
            );
        }
        if ck.config_hash != cfg.hash() || ck.sfa_hash != sfa_hash {
            bail!(
                "{} was made with another config or SFA model: cannot resume",
                ckpt_path.display()
            );
        }
        let old = match &ck.log {
            // Killed outright: the unfinished file the checkpoint names.
            Some(d) if d.temp.exists() => OldLog::Durable(d.clone()),
            // Stopped by Ctrl-C, SIGTERM or SIGHUP: the log was closed under its name.
            _ if opts.out.exists() => OldLog::Closed(opts.out.clone()),
            _ => bail!(
                "cannot resume: neither the interrupted log {} nor the unfinished file its \
                 checkpoint names{} is there; rerun without --resume",
                opts.out.display(),
                ck.log
                    .as_ref()
                    .map(|d| format!(" ({})", d.temp.display()))
                    .unwrap_or_default()
            ),
        };
        Some((ck, old))
    } else {
        None
    };
    // What earlier runs killed outright left behind (but the file resumed from).
    let keep = resume.as_ref().and_then(|(_, old)| match old {
        OldLog::Durable(d) => Some(d.temp.clone()),
        OldLog::Closed(_) => None,
    });
    for t in crate::store::leftover_temps(&opts.out)
        .into_iter()
        .chain(crate::store::leftover_temps(&ckpt_path))
    {
        if keep.as_ref() != Some(&t) {
            let _ = std::fs::remove_file(t);
        }
    }
    let mut writer = LogWriter::create(&opts.out, provenance)?;
    writer.add_channel(TOPIC_EPISODE, "sfa_icac.Episode", EPISODE_SCHEMA)?;
    writer.add_channel(TOPIC_GREEDY_EPISODE, "sfa_icac.Episode", EPISODE_SCHEMA)?;
    writer.add_channel(TOPIC_STEP, "sfa_icac.Step", STEP_SCHEMA)?;
    writer.add_channel(TOPIC_IMAGE, "foxglove.RawImage", RAW_IMAGE_SCHEMA)?;

    let mut returns: Vec<f64> = Vec::with_capacity(episodes);
    let mut steps_hist: Vec<f64> = Vec::with_capacity(episodes);
    let mut start_episode = 0u64;
    let mut wall_offset = 0.0;
    // The unfinished file resumed from: removed once a checkpoint or the finished log no
    // longer needs it.
    let mut stale_temp: Option<PathBuf> = None;
    if let Some((ck, old)) = resume {
        // Copy the finished episodes of the interrupted log into the new one.
        let copy = |topic: &str, t: u64, data: &[u8]| {
            // Log times encode the episode (see `log_time`): keep what finished episodes wrote.
            if frame_episode(t) >= ck.episodes_done {
                return Ok(());
            }
            if topic == TOPIC_EPISODE {
                let r: EpisodeRecord =
                    serde_json::from_slice(data).map_err(|e| crate::log::LogError::Content {
                        path: opts.out.clone(),
                        message: format!("bad episode record: {e}"),
                    })?;
                returns.push(r.extrinsic_return);
                steps_hist.push(r.steps as f64);
            }
            writer.write_raw(topic, t, data)
        };
        let source = match &old {
            OldLog::Closed(path) => {
                LogFile::open(path)
                    .with_context(|| {
                        format!("resuming needs the interrupted log {}", path.display())
                    })?
                    .for_each_message(copy)?;
                path.clone()
            }
            OldLog::Durable(d) => {
                crate::log::read_durable_messages(&d.temp, d.len, copy)?;
                stale_temp = Some(d.temp.clone());
                d.temp.clone()
            }
        };
        if returns.len() as u64 != ck.episodes_done {
            bail!(
                "cannot resume: {} holds {} of the {} episodes its checkpoint {} has done",
                source.display(),
                returns.len(),
                ck.episodes_done,
                ckpt_path.display()
            );
        }
        env.restore(&ck.env)?;
        agent = ck.agent;
        start_episode = ck.episodes_done;
        wall_offset = ck.wall_time;
        eprintln!(
            "resuming {} at episode {} (from {})",
            opts.out.display(),
            start_episode,
            source.display()
        );
    }

    let mut rollout = Rollout {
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
    let checkpoint = |episode, wall, env: &ReachEnv, agent: &AnyAgent, w: &mut LogWriter| {
        save(
            &ckpt_path, opts, cfg, &sfa_hash, episode, wall, env, agent, w,
        )
    };
    let t0 = Instant::now();
    let mut total_steps = 0u64;
    let mut complete = true;
    let mut failure: Option<String> = None;
    progress.set_length(episodes as u64);
    progress.set_position(start_episode);
    let mut episode = start_episode;
    while (episode as usize) < episodes {
        if interrupt.load(Ordering::SeqCst) {
            complete = false;
            break;
        }
        let ep = match rollout.train_episode(&mut agent, &mut writer, episode)? {
            Ok(ep) => ep,
            Err(at) => {
                failure = Some(at);
                complete = false;
                break;
            }
        };
        total_steps += ep.steps;
        returns.push(ep.extrinsic_return);
        steps_hist.push(ep.steps as f64);
        let wall = wall_offset + t0.elapsed().as_secs_f64();
        writer.write_json(
            TOPIC_EPISODE,
            log_time(episode, ep.steps),
            &ep.record(episode, wall),
        )?;
        episode += 1;
        progress.set_position(episode);
        progress.set_message(format!(
            "return(50) {:.2} steps(50) {:.0} {:.0} steps/s",
            mean_tail(&returns, 50),
            mean_tail(&steps_hist, 50),
            total_steps as f64 / t0.elapsed().as_secs_f64().max(1e-9)
        ));
        let done = episode as usize == episodes;
        if !done && episode % cfg.agent.checkpoint_every as u64 == 0 {
            checkpoint(episode, wall, &rollout.env, &agent, &mut writer)?;
            if let Some(t) = stale_temp.take() {
                let _ = std::fs::remove_file(t);
            }
        }
    }
    // Test episodes (AgentRunConfig::greedy_episodes): the actor's mean action, no noise, no
    // learning, new goals; only after a complete run, so a resumed run does them once.
    let mut greedy_steps: Vec<f64> = Vec::new();
    let mut greedy_reached = 0usize;
    if complete {
        for k in 0..cfg.agent.greedy_episodes as u64 {
            if interrupt.load(Ordering::SeqCst) {
                break;
            }
            let ep = rollout.test_episode(&mut agent)?;
            greedy_steps.push(ep.steps as f64);
            greedy_reached += usize::from(ep.reached);
            let wall = wall_offset + t0.elapsed().as_secs_f64();
            writer.write_json(
                TOPIC_GREEDY_EPISODE,
                log_time(episode + k, ep.steps),
                &ep.record(k, wall),
            )?;
        }
    }
    let greedy_mean_steps = mean_tail(&greedy_steps, greedy_steps.len());
    let greedy_reach_rate = greedy_reached as f64 / greedy_steps.len().max(1) as f64;
    let wall = wall_offset + t0.elapsed().as_secs_f64();
    if !complete && failure.is_none() {
        // Interrupted between episodes: checkpoint so that --resume continues from here.
        checkpoint(episode, wall, &rollout.env, &agent, &mut writer)?;
    }
    let record = AgentRecord {
        agent: opts.agent,
        reward: opts.reward,
        observation: learner.then_some(opts.observation),
        episodes_requested: episodes as u64,
        episodes: episode,
        sfa_model: opts.sfa_model.as_ref().map(|p| p.display().to_string()),
        sfa_model_hash: (!sfa_hash.is_empty()).then(|| sfa_hash.clone()),
        greedy_episodes: greedy_steps.len() as u64,
        greedy_mean_steps: (!greedy_steps.is_empty()).then_some(greedy_mean_steps),
        error: failure.clone(),
    };
    let bytes = writer.finish(complete, Output::Agent(record))?;
    if let Some(t) = stale_temp.take() {
        let _ = std::fs::remove_file(t);
    }
    if complete {
        let _ = std::fs::remove_file(&ckpt_path);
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
        final_mean_return: mean_tail(&returns, 200),
        final_mean_steps: mean_tail(&steps_hist, 200),
        complete,
        bytes,
        skipped_observation: !needs_obs,
        greedy_episodes: greedy_steps.len(),
        greedy_mean_steps,
        greedy_reach_rate,
    })
}

/// Log time of step `step` of `episode`: episodes are 1,000 s apart, steps 1 ms apart.
fn log_time(episode: u64, step: u64) -> u64 {
    episode * 1_000_000_000_000 + step * 1_000_000
}

/// The episode a log time belongs to (inverse of [`log_time`]).
fn frame_episode(t: u64) -> u64 {
    t / 1_000_000_000_000
}

#[allow(clippy::too_many_arguments)]
fn save(
    path: &Path,
    opts: &TrainAgentOptions,
    cfg: &Config,
    sfa_hash: &str,
    episodes_done: u64,
    wall_time: f64,
    env: &ReachEnv,
    agent: &AnyAgent,
    writer: &mut LogWriter,
) -> anyhow::Result<()> {
    // The log's messages so far on disk first: the checkpoint records how far it is durable.
    let (temp, len) = writer.durable_point()?;
    let ck = Checkpoint {
        agent_kind: opts.agent,
        reward: opts.reward,
        seed: cfg.seed,
        config_hash: cfg.hash(),
        sfa_hash: sfa_hash.to_string(),
        episodes_done,
        wall_time,
        env: env.state(),
        agent,
        log: Some(DurableLog { temp, len }),
    };
    save_checkpoint(path, &ck).with_context(|| format!("writing checkpoint {}", path.display()))?;
    // The checkpoint needs the unfinished log to resume after an error (e.g. a full disk).
    writer.keep_if_dropped();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goal_input_is_standardised_by_default_and_metres_when_asked() {
        let mut cfg = Config::default();
        cfg.agent.standardize_goal = false;
        let g = [0.1, -0.2, 0.7];
        assert_eq!(GoalInput::new(&cfg).apply(g), g);

        let cfg = Config::default();
        let gi = GoalInput::new(&cfg);
        // Goals from another stream than the statistics': per axis mean ~0, std ~1.
        let mut rng = crate::seed::rng(7, "test-goals");
        let z: Vec<[f32; 3]> = (0..5000)
            .map(|_| gi.apply(crate::task::sample_goal(&cfg.arm, &mut rng)))
            .collect();
        for k in 0..3 {
            let v: Vec<f64> = z.iter().map(|g| f64::from(g[k])).collect();
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let sd = (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt();
            assert!(m.abs() < 0.05, "axis {k}: mean {m}");
            assert!((sd - 1.0).abs() < 0.05, "axis {k}: std {sd}");
        }
        // Metres are not unit-scale (that is why the option exists): the z axis is offset.
        assert!(
            gi.mean[2] > 0.3 && gi.std.iter().all(|&s| s < 0.5),
            "{:?} {:?}",
            gi.mean,
            gi.std
        );
    }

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
