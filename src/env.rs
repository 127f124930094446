//! env: the reaching task as an episodic environment: the rapier arm ([`crate::sim`]), a goal
//! per episode and the reward ([`crate::task`]). Frames are not made here: a caller that needs
//! them renders the arm's joints (see [`crate::render::arm`]); the goal is never drawn.

use crate::config::Config;
use crate::sim::{distance, Arm, SimError};
use crate::task::{random_joints, sample_goal, RewardKind, StartPose, TaskConfig};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The environment's state between episodes (random streams and where the arm was commanded).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EnvState {
    /// Goal stream.
    pub goal_rng: ChaCha8Rng,
    /// Start-pose stream.
    pub start_rng: ChaCha8Rng,
    /// Commanded joints at the end of the last episode (the start under `start = "continue"`).
    pub target: [f32; 3],
}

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
    sim: crate::sim::SimConfig,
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
            sim: cfg.sim.clone(),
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
    ///
    /// The physics is rebuilt at every episode start and driven to the start pose, so an
    /// episode depends only on its start pose and its actions: a run resumed from a checkpoint
    /// taken between episodes continues bit-identically.
    pub fn reset(&mut self) -> Result<[f32; 3], SimError> {
        self.goal = sample_goal(&self.geom, &mut self.goal_rng);
        let start = match self.task.start {
            StartPose::Continue => self.arm.target(),
            StartPose::Zero => [0.0; 3],
            StartPose::Random => random_joints(&mut self.start_rng),
        };
        self.arm = Arm::new(&self.geom, &self.sim)?;
        self.arm.reset_to(start)?;
        self.steps = 0;
        Ok(self.goal)
    }

    /// What a checkpoint between episodes must hold to continue bit-identically.
    pub fn state(&self) -> EnvState {
        EnvState {
            goal_rng: self.goal_rng.clone(),
            start_rng: self.start_rng.clone(),
            target: self.arm.target(),
        }
    }

    /// Restores [`ReachEnv::state`] (between episodes).
    pub fn restore(&mut self, state: &EnvState) -> Result<(), SimError> {
        self.goal_rng = state.goal_rng.clone();
        self.start_rng = state.start_rng.clone();
        self.arm = Arm::new(&self.geom, &self.sim)?;
        self.arm.reset_to(state.target)?;
        Ok(())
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

    /// The fewest steps any policy needs from this episode's start to its goal (the kinematic
    /// oracle, [`crate::sim::oracle`]; `None` if more than `task.max_steps`). Call it right
    /// after [`ReachEnv::reset`], before the first step.
    pub fn oracle_steps(&self) -> Option<u32> {
        crate::sim::oracle::oracle_steps(
            &self.geom,
            self.arm.target(),
            self.goal,
            self.task.goal_radius,
            self.task.max_action_deg.to_radians(),
            self.task.max_steps,
        )
        .map(|(n, _)| n)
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
