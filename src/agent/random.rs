//! The uniformly random baseline (paper Sec. 4, "uniform random policy"): actions drawn
//! uniformly from `[-1, 1]^action_dim` (the environment scales them to +-10 degrees per joint).
//! It learns nothing and needs no observation, so the environment may skip rendering and SFA.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{Agent, AgentError, StepInfo, Transition};

/// Uniformly random actions.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RandomAgent {
    action_dim: usize,
    /// `ChaCha8Rng::seed_from_u64(seed)`.
    rng: ChaCha8Rng,
}

impl RandomAgent {
    /// A random agent for `action_dim`-dimensional actions.
    pub fn new(action_dim: usize, seed: u64) -> Result<Self, AgentError> {
        if action_dim == 0 {
            return Err(AgentError::InvalidConfig(
                "action_dim = 0: expected an integer >= 1".into(),
            ));
        }
        Ok(RandomAgent {
            action_dim,
            rng: ChaCha8Rng::seed_from_u64(seed),
        })
    }

    fn sample(&mut self, action: &mut [f32]) {
        assert_eq!(action.len(), self.action_dim, "action width");
        for a in action.iter_mut() {
            *a = self.rng.random_range(-1.0f32..=1.0);
        }
    }
}

impl Agent for RandomAgent {
    /// Uniform in `[-1, 1]^action_dim`; `obs` is ignored (may be empty).
    fn act(&mut self, _obs: &[f32], action: &mut [f32]) {
        self.sample(action)
    }

    /// The random policy has no greedy action: same as [`Agent::act`].
    fn act_greedy(&mut self, _obs: &[f32], action: &mut [f32]) {
        self.sample(action)
    }

    /// Learns nothing; reports an all-zero [`StepInfo`].
    fn learn(&mut self, _t: &Transition) -> Result<StepInfo, AgentError> {
        Ok(StepInfo::default())
    }

    fn needs_observation(&self) -> bool {
        false
    }

    fn name(&self) -> &'static str {
        "random"
    }
}
