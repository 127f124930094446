//! pipeline::train_agent::episode: one episode of a run. A training episode acts, steps, observes
//! and learns until the goal is reached or `task.max_steps` pass, logging `/step` records and the
//! frames of every `agent.log_frames_every`-th episode; a test episode acts greedily and learns
//! nothing. Log times encode the episode ([`log_time`]), which is how a resumed run keeps what
//! finished episodes wrote.

use super::ACTION_DIM;
use crate::agent::{Agent, AgentError, Transition};
use crate::config::Config;
use crate::env::ReachEnv;
use crate::log::{EpisodeRecord, LogWriter, StepRecord, TOPIC_IMAGE, TOPIC_STEP};
use crate::pipeline::observe::{observe, GoalInput, Observer};
use crate::render::{arm::arm_boxes, Renderer};

/// How one episode went (what its `/episode` record holds, less the wall time).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Episode {
    pub(super) steps: u64,
    pub(super) extrinsic_return: f64,
    pub(super) intrinsic_sum: f64,
    pub(super) itm_nodes: u64,
    pub(super) reached: bool,
    pub(super) final_distance: f32,
}

impl Episode {
    pub(super) fn record(&self, episode: u64, wall_time: f64) -> EpisodeRecord {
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
pub(super) struct Rollout<'c> {
    pub(super) cfg: &'c Config,
    pub(super) env: ReachEnv,
    /// Render + SFA (learners on slow features); `None` for the joint-state control and the
    /// random agent.
    pub(super) observer: Option<Observer>,
    /// [`crate::agent::Observation::Joints`]: the scaled joint angles instead of slow features.
    pub(super) oracle: bool,
    pub(super) goal_input: GoalInput,
    /// Renders the logged frames when there is no observer (the random agent).
    pub(super) log_renderer: Option<Renderer>,
    pub(super) obs: Vec<f32>,
    pub(super) next_obs: Vec<f32>,
    pub(super) action: [f32; ACTION_DIM],
    pub(super) frame: Vec<u8>,
}

impl Rollout<'_> {
    /// Starts an episode: a new goal and start pose, and the first observation in `obs`.
    fn reset(&mut self) -> anyhow::Result<[f32; 3]> {
        let goal = self.goal_input.apply(self.env.reset()?);
        self.observe(goal, false)?;
        Ok(goal)
    }

    /// Observes the arm as it is now with `goal`, into `next_obs` (`next`) or `obs`.
    fn observe(&mut self, goal: [f32; 3], next: bool) -> anyhow::Result<()> {
        let out = if next {
            &mut self.next_obs
        } else {
            &mut self.obs
        };
        observe(
            self.observer.as_mut(),
            self.cfg,
            self.oracle,
            self.env.joints(),
            goal,
            out,
        )
    }

    /// One training episode of `agent`: act, step, observe, learn, until the goal is reached
    /// (terminal) or `task.max_steps` pass (a time-out, not terminal). `/step` records and the
    /// frames of every `agent.log_frames_every`-th episode go to `writer`. `Ok(Err(where))`
    /// when a network turned non-finite (the steps before it are logged).
    pub(super) fn train_episode(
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
            self.observe(goal, true)?;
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
    pub(super) fn test_episode(&mut self, agent: &mut dyn Agent) -> anyhow::Result<Episode> {
        let goal = self.reset()?;
        let mut ep = Episode::default();
        loop {
            agent.act_greedy(&self.obs, &mut self.action);
            let s = self.env.step(&self.action)?;
            self.observe(goal, false)?;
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

/// Log time of step `step` of `episode`: episodes are 1,000 s apart, steps 1 ms apart.
pub(super) fn log_time(episode: u64, step: u64) -> u64 {
    episode * 1_000_000_000_000 + step * 1_000_000
}

/// The episode a log time belongs to (inverse of [`log_time`]).
pub(super) fn frame_episode(t: u64) -> u64 {
    t / 1_000_000_000_000
}
