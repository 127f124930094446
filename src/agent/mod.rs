//! Reinforcement-learning agents of the reproduction (paper Sec. 3 and 4).
//!
//! * [`RandomAgent`]: uniformly random actions, the paper's "random" baseline.
//! * [`Cacla`]: Continuous Actor-Critic Learning Automaton (van Hasselt & Wiering 2007) with an
//!   experience-replay critic, the paper's "CACLA" baseline.
//! * [`Icac`]: CACLA trained on external + intrinsic reward, the intrinsic reward coming from an
//!   Instantaneous Topological Map (Jockusch & Ritter 1999) of the SFA state whose nodes own
//!   forward models (learning progress + perception error), the paper's method.
//!
//! Building blocks: [`mlp`] (small tanh MLPs with allocation-free forward/backward),
//! [`replay`] (flat ring buffer), [`itm`] (the topological map) and [`checkpoint`] (compact,
//! checksummed checkpoints that resume bit-identically).
//!
//! # Observation layout
//! Every learning agent sees an observation vector of `obs_dim` floats. The integrator passes the
//! 16 SFA features followed by the goal's xyz (19 floats; the goal standardised per axis by
//! default, see [`crate::config::AgentRunConfig::standardize_goal`]). The actor and critic read
//! the whole observation (paper Sec. 4: "The input to the actor and critic is the 16-dimensional
//! SFA-output and the goal's Cartesian coordinates"); ICAC's map and predictors read only the *state*, the
//! first `state_dim` (16) entries (paper Sec. 3: the ITM partitions the SFA output space).
//!
//! # Actions
//! Actions live in `[-1, 1]^action_dim`; the environment scales them to +-10 degrees per joint.

pub mod cacla;
pub mod checkpoint;
pub mod icac;
pub mod itm;
pub mod mlp;
pub mod random;
pub mod replay;

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

pub use cacla::{Cacla, CaclaConfig};
pub use checkpoint::{load_checkpoint, save_checkpoint};
pub use icac::{Icac, IcacConfig, LearningProgress};
pub use itm::{Itm, ItmConfig, ItmStep, NodeId};
pub use mlp::{BatchWorkspace, Mlp, Workspace};
pub use random::RandomAgent;
pub use replay::{MiniBatch, ReplayBuffer};

/// One environment transition as the agents see it.
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a> {
    /// Observation before the action (`obs_dim` floats).
    pub obs: &'a [f32],
    /// Action that was executed (`action_dim` floats in `[-1, 1]`).
    pub action: &'a [f32],
    /// External (environment) reward.
    pub reward: f32,
    /// Observation after the action (`obs_dim` floats).
    pub next_obs: &'a [f32],
    /// The goal was reached: the TD target does not bootstrap. A time-out is *not* terminal.
    pub terminal: bool,
}

/// What one learning step reports (for logging).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct StepInfo {
    /// TD error `r + gamma V(s') - V(s)` of the online transition, critic before its update
    /// (with ICAC's separate intrinsic critic: `delta_ext + beta delta_int`, what the actor rule
    /// tests).
    pub td_error: f32,
    /// Intrinsic reward added to the external one (0 for CACLA and random).
    pub intrinsic: f32,
    /// Whether the actor was moved towards the taken action (`td_error > 0`).
    pub actor_updated: bool,
    /// Number of ITM nodes after the step (0 for CACLA and random).
    pub itm_nodes: usize,
    /// Prediction error (Euclidean) of the forward model that predicted this transition
    /// (0 for CACLA and random).
    pub prediction_error: f32,
}

/// Errors of the agent module.
#[derive(thiserror::Error, Debug)]
pub enum AgentError {
    /// A configuration value is out of range (message names field, value and accepted range).
    #[error("invalid configuration: {0}")]
    InvalidConfig(String),
    /// A slice handed to an agent has the wrong length.
    #[error("{what} has {got} entries, expected {expected}")]
    Dimension {
        /// Which slice.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// An input (observation, action or reward) is NaN or infinite.
    #[error("non-finite value in {0}")]
    NonFiniteInput(&'static str),
    /// A network produced or holds a non-finite value after an update.
    #[error("network `{network}` produced a non-finite value (diverged)")]
    NonFinite {
        /// `actor`, `critic` or `predictor of node k`.
        network: String,
    },
    /// An unknown agent name was given.
    #[error("unknown agent `{0}`: expected one of random, cacla, icac")]
    UnknownAgent(String),
    /// Reading or writing a checkpoint file failed.
    #[error("checkpoint I/O: {0}")]
    Io(#[from] std::io::Error),
    /// The checkpoint's structured part could not be (de)serialised.
    #[error("checkpoint encoding: {0}")]
    Json(#[from] serde_json::Error),
    /// The checkpoint file is corrupt or not a checkpoint.
    #[error("corrupt checkpoint {path}: {reason}")]
    CorruptCheckpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Checks that `got` has length `expected`.
pub(crate) fn check_len(
    what: &'static str,
    got: &[f32],
    expected: usize,
) -> Result<(), AgentError> {
    if got.len() != expected {
        return Err(AgentError::Dimension {
            what,
            expected,
            got: got.len(),
        });
    }
    Ok(())
}

/// `!v`: for options that are left out of a serialised config while off, so that configs
/// written before the option existed keep their text and hash (older runs stay up to date).
pub(crate) fn is_false(v: &bool) -> bool {
    !*v
}

/// Checks that all values are finite.
pub(crate) fn check_finite(what: &'static str, v: &[f32]) -> Result<(), AgentError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(AgentError::NonFiniteInput(what))
    }
}

/// A learning agent driven by the training loop.
pub trait Agent {
    /// Exploration action in `[-1, 1]^action_dim` for `obs` (the agent owns its RNG).
    fn act(&mut self, obs: &[f32], action: &mut [f32]);
    /// Action without exploration noise (clamped to `[-1, 1]`).
    fn act_greedy(&mut self, obs: &[f32], action: &mut [f32]);
    /// Learns from one transition.
    fn learn(&mut self, t: &Transition) -> Result<StepInfo, AgentError>;
    /// Whether the agent reads observations (false for the random agent: the environment may
    /// skip rendering and SFA).
    fn needs_observation(&self) -> bool;
    /// Short name (`random`, `cacla`, `icac`).
    fn name(&self) -> &'static str;
}

/// What ICAC and CACLA see of the arm (the goal's coordinates are always appended).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Observation {
    /// The slow features of the rendered frame (the paper's system).
    #[default]
    Sfa,
    /// The true joint angles, scaled to unit variance over the joint box (`q / (pi/2) * sqrt 3`):
    /// no rendering, no SFA. A control (ours): what the learner does when the state is perfect,
    /// so a researcher can tell a feature problem from a learning problem. `eval` leaves these
    /// runs out of Table 1 and lists them.
    Joints,
}

/// Which agent to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AgentKind {
    /// Uniformly random actions.
    Random,
    /// CACLA on the external reward.
    Cacla,
    /// CACLA on external + intrinsic (ITM learning progress + perception error) reward.
    Icac,
}

impl AgentKind {
    /// All kinds, in the order of the paper's Table 1.
    pub const ALL: [AgentKind; 3] = [AgentKind::Random, AgentKind::Cacla, AgentKind::Icac];

    /// The lowercase name (`random`, `cacla`, `icac`).
    pub fn as_str(self) -> &'static str {
        match self {
            AgentKind::Random => "random",
            AgentKind::Cacla => "cacla",
            AgentKind::Icac => "icac",
        }
    }

    /// The name used in the paper (`Random`, `CACLA`, `ICAC`).
    pub fn label(self) -> &'static str {
        match self {
            AgentKind::Random => "Random",
            AgentKind::Cacla => "CACLA",
            AgentKind::Icac => "ICAC",
        }
    }
}

impl fmt::Display for AgentKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for AgentKind {
    type Err = AgentError;
    /// Parses `random`, `cacla` or `icac` (case-insensitive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "random" => Ok(AgentKind::Random),
            "cacla" => Ok(AgentKind::Cacla),
            "icac" => Ok(AgentKind::Icac),
            _ => Err(AgentError::UnknownAgent(s.to_string())),
        }
    }
}

/// Any of the three agents, as one serialisable value (what [`build_agent`] returns and what a
/// checkpoint holds).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[allow(clippy::large_enum_variant)]
pub enum AnyAgent {
    /// The random baseline.
    Random(RandomAgent),
    /// The CACLA baseline.
    Cacla(Cacla),
    /// ICAC.
    Icac(Icac),
}

impl AnyAgent {
    /// Which kind this is.
    pub fn kind(&self) -> AgentKind {
        match self {
            AnyAgent::Random(_) => AgentKind::Random,
            AnyAgent::Cacla(_) => AgentKind::Cacla,
            AnyAgent::Icac(_) => AgentKind::Icac,
        }
    }

    fn inner(&mut self) -> &mut dyn Agent {
        match self {
            AnyAgent::Random(a) => a,
            AnyAgent::Cacla(a) => a,
            AnyAgent::Icac(a) => a,
        }
    }
}

impl Agent for AnyAgent {
    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        self.inner().act(obs, action)
    }
    fn act_greedy(&mut self, obs: &[f32], action: &mut [f32]) {
        self.inner().act_greedy(obs, action)
    }
    fn learn(&mut self, t: &Transition) -> Result<StepInfo, AgentError> {
        self.inner().learn(t)
    }
    fn needs_observation(&self) -> bool {
        !matches!(self, AnyAgent::Random(_))
    }
    fn name(&self) -> &'static str {
        self.kind().as_str()
    }
}

/// Builds an agent of `kind`. Configurations are validated first.
///
/// `obs_dim`: length of the observation (16 SFA features + goal xyz = 19); `action_dim`: 3;
/// `state_dim`: how many leading observation entries form the SFA state that ICAC's map and
/// predictors see (16). Unused dimensions/configs are ignored by agents that do not need them
/// (random ignores all but `action_dim`).
#[allow(clippy::too_many_arguments)]
pub fn build_agent(
    kind: AgentKind,
    obs_dim: usize,
    action_dim: usize,
    state_dim: usize,
    cacla: &CaclaConfig,
    itm: &ItmConfig,
    icac: &IcacConfig,
    seed: u64,
) -> Result<AnyAgent, AgentError> {
    Ok(match kind {
        AgentKind::Random => AnyAgent::Random(RandomAgent::new(action_dim, seed)?),
        AgentKind::Cacla => AnyAgent::Cacla(Cacla::new(obs_dim, action_dim, cacla, seed)?),
        AgentKind::Icac => AnyAgent::Icac(Icac::new(
            obs_dim, action_dim, state_dim, cacla, itm, icac, seed,
        )?),
    })
}
