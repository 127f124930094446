//! env: the reaching task as an episodic environment: the rapier arm ([`crate::sim`]), a goal
//! per episode and the reward ([`crate::task`]). Frames are not made here: a caller that needs
//! them renders the arm's joints (see [`crate::render::arm`]); the goal is never drawn.

use crate::config::Config;
use crate::sim::{distance, Arm, SimError};
use crate::task::{random_joints, sample_goal, RewardKind, StartPose, TaskConfig};
use rand_chacha::ChaCha8Rng;

/// What one environment step returned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvStep {
    /// External reward of this step.
    pub reward: f32,
    /// The tip reached the goal region: the episode ends and the transition is terminal.
    pub reached: bool,
    /// The episode hit `max_steps` without reaching: it ends but is not terminal.
    pub timed_out: bool,
    /// Tip-to-goal distance after the step, metres.
    pub distance: f32,
}

/// The random-target reaching environment.
pub struct ReachEnv {
    arm: Arm,
    geom: crate::sim::ArmGeometry,
    task: TaskConfig,
    reward: RewardKind,
    goal: [f32; 3],
    steps: usize,
    goal_rng: ChaCha8Rng,
    start_rng: ChaCha8Rng,
}

impl ReachEnv {
    /// A new environment; random streams `env/goals` and `env/starts` derive from `seed`.
    pub fn new(cfg: &Config, reward: RewardKind, seed: u64) -> Result<Self, SimError> {
        Ok(Self {
            arm: Arm::new(&cfg.arm, &cfg.sim)?,
            geom: cfg.arm.clone(),
            task: cfg.task.clone(),
            reward,
            goal: [0.0; 3],
            steps: 0,
            goal_rng: crate::seed::rng(seed, "env/goals"),
            start_rng: crate::seed::rng(seed, "env/starts"),
        })
    }

    /// Starts an episode: a new uniformly random reachable goal, and the arm placed per
    /// `task.start`. Returns the goal.
    pub fn reset(&mut self) -> Result<[f32; 3], SimError> {
        self.goal = sample_goal(&self.geom, &mut self.goal_rng);
        match self.task.start {
            StartPose::Continue => {}
            StartPose::Zero => {
                self.arm.reset_to([0.0; 3])?;
            }
            StartPose::Random => {
                let q = random_joints(&mut self.start_rng);
                self.arm.reset_to(q)?;
            }
        }
        self.steps = 0;
        Ok(self.goal)
    }

    /// Applies an action in [-1, 1]^3 (scaled to `task.max_action_deg` per joint) and settles.
    pub fn step(&mut self, action: &[f32]) -> Result<EnvStep, SimError> {
        let delta = self.task.action_to_delta(action);
        self.arm.step(delta)?;
        self.steps += 1;
        let d = distance(self.arm.tip(), self.goal);
        let (reward, reached) = self.task.reward(self.reward, d);
        let timed_out = !reached && self.steps >= self.task.max_steps;
        Ok(EnvStep {
            reward,
            reached,
            timed_out,
            distance: d,
        })
    }

    /// The current goal.
    pub fn goal(&self) -> [f32; 3] {
        self.goal
    }

    /// Measured joint angles (what frames are rendered from).
    pub fn joints(&self) -> [f32; 3] {
        self.arm.joints()
    }

    /// Gripper tip position.
    pub fn tip(&self) -> [f32; 3] {
        self.arm.tip()
    }

    /// Steps taken in the current episode.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Distance of the tip to the goal.
    pub fn distance(&self) -> f32 {
        distance(self.arm.tip(), self.goal)
    }
}
