//! pipeline::reproduce::layout: where everything goes under the output folder, and which runs
//! the experiment holds (every (agent, reward, seed) of `[reproduce]`).

use crate::agent::AgentKind;
use crate::config::Config;
use crate::task::RewardKind;
use std::path::{Path, PathBuf};

/// The seed of the held-out walk: the stream "heldout" of the master seed (see [`crate::seed`]),
/// so that it differs from the training walk's and from every agent seed in practice.
pub fn heldout_seed(seed: u64) -> u64 {
    // Keep it within i64 so that the TOML the outputs record can hold it.
    crate::seed::derive(seed, "heldout") >> 1
}

/// The config the held-out walk runs with: `seed` = [`heldout_seed`], `collect.steps` =
/// `collect.heldout_steps`.
pub fn heldout_config(cfg: &Config) -> Config {
    let mut c = cfg.clone();
    c.seed = heldout_seed(cfg.seed);
    c.collect.steps = cfg.collect.heldout_steps;
    c
}

/// Where everything goes under the output folder.
#[derive(Clone, Debug)]
pub struct Layout {
    /// The output folder.
    pub out: PathBuf,
}

impl Layout {
    /// The layout under `out`.
    pub fn new(out: &Path) -> Self {
        Self {
            out: out.to_path_buf(),
        }
    }
    /// The effective config the agent runs read: `OUT/config.toml`.
    pub fn config(&self) -> PathBuf {
        self.out.join("config.toml")
    }
    /// Training frames: `OUT/frames.mcap`.
    pub fn frames(&self) -> PathBuf {
        self.out.join("frames.mcap")
    }
    /// Held-out frames: `OUT/frames_heldout.mcap`.
    pub fn heldout(&self) -> PathBuf {
        self.out.join("frames_heldout.mcap")
    }
    /// The SFA model: `OUT/sfa.model` (its report is `OUT/sfa_report.json`).
    pub fn model(&self) -> PathBuf {
        self.out.join("sfa.model")
    }
    /// The folder of agent logs (what `eval` reads): `OUT/agents`.
    pub fn agents(&self) -> PathBuf {
        self.out.join("agents")
    }
    /// One agent log: `OUT/agents/AGENT_REWARD_sSEED.mcap`.
    pub fn agent_log(&self, run: &AgentRun) -> PathBuf {
        self.agents().join(format!("{}.mcap", run.name()))
    }
    /// The console output of one agent run's child process: `OUT/agents/AGENT_REWARD_sSEED.log`.
    pub fn agent_console(&self, run: &AgentRun) -> PathBuf {
        self.agents().join(format!("{}.log", run.name()))
    }
    /// The report folder: `OUT/report`.
    pub fn report(&self) -> PathBuf {
        self.out.join("report")
    }
    /// What the report was made from (so that an unchanged report is not remade).
    pub fn report_stamp(&self) -> PathBuf {
        self.report().join("reproduce_inputs.txt")
    }
}

/// One learning run of the experiment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AgentRun {
    /// Which agent.
    pub agent: AgentKind,
    /// Which reward.
    pub reward: RewardKind,
    /// Its master seed.
    pub seed: u64,
}

impl AgentRun {
    /// `AGENT_REWARD_sSEED`, the stem of its files.
    pub fn name(&self) -> String {
        format!("{}_{}_s{}", self.agent, self.reward, self.seed)
    }
}

/// Every run of `[reproduce]`, agents outermost, then rewards, then seeds `seed`, `seed + 1`, ...
pub fn agent_runs(cfg: &Config) -> Vec<AgentRun> {
    let mut v = Vec::new();
    for &agent in &cfg.reproduce.agents {
        for &reward in &cfg.reproduce.rewards {
            for i in 0..cfg.reproduce.seeds as u64 {
                v.push(AgentRun {
                    agent,
                    reward,
                    seed: cfg.seed + i,
                });
            }
        }
    }
    v
}
