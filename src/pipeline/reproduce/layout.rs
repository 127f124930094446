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
    /// The folder of the frames and the SFA model: `out` itself, or (a sweep's cell) the folder
    /// of the earlier cell whose frames and model these are.
    pub shared: PathBuf,
}

impl Layout {
    /// The layout under `out`.
    pub fn new(out: &Path) -> Self {
        Self {
            out: out.to_path_buf(),
            shared: out.to_path_buf(),
        }
    }
    /// The layout under `out`, reading the frames and the SFA model from `shared`.
    pub fn with_shared(out: &Path, shared: &Path) -> Self {
        Self {
            out: out.to_path_buf(),
            shared: shared.to_path_buf(),
        }
    }
    /// The effective config the agent runs read: `OUT/config.toml`.
    pub fn config(&self) -> PathBuf {
        self.out.join("config.toml")
    }
    /// Training frames: `OUT/frames.mcap`.
    pub fn frames(&self) -> PathBuf {
        self.shared.join("frames.mcap")
    }
    /// Held-out frames: `OUT/frames_heldout.mcap`.
    pub fn heldout(&self) -> PathBuf {
        self.shared.join("frames_heldout.mcap")
    }
    /// The SFA model: `OUT/sfa.model` (its report is `OUT/sfa_report.json`).
    pub fn model(&self) -> PathBuf {
        self.shared.join("sfa.model")
    }
    /// The folder of agent logs (what `eval` reads): `OUT/agents`.
    pub fn agents(&self) -> PathBuf {
        self.out.join("agents")
    }
    /// One agent log: `OUT/agents/AGENT_REWARD_sSEED.mcap`.
    pub fn agent_log(&self, run: &AgentRun) -> PathBuf {
        self.agents().join(format!("{}.mcap", run.name()))
    }
    /// The console output of one group's child process: `OUT/agents/NAME.log` with the
    /// group's [`RunGroup::name`] (`AGENT_REWARD_sSEED.log` for a group of one run).
    pub fn group_console(&self, group: &RunGroup) -> PathBuf {
        self.agents().join(format!("{}.log", group.name()))
    }
    /// The report folder: `OUT/report`.
    pub fn report(&self) -> PathBuf {
        self.out.join("report")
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

/// Agent runs that go in one `train-agent` process, in lock-step: every agent x reward x seed
/// listed (in that order).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunGroup {
    /// Its agents.
    pub agents: Vec<AgentKind>,
    /// Its rewards.
    pub rewards: Vec<RewardKind>,
    /// Its seeds.
    pub seeds: Vec<u64>,
}

impl RunGroup {
    /// Its runs, agents outermost, then rewards, then seeds.
    pub fn runs(&self) -> Vec<AgentRun> {
        let mut v = Vec::new();
        for &agent in &self.agents {
            for &reward in &self.rewards {
                for &seed in &self.seeds {
                    v.push(AgentRun {
                        agent,
                        reward,
                        seed,
                    });
                }
            }
        }
        v
    }

    /// `AGENTS_REWARDS_sSEEDS`, lists joined by `+` and the seeds as `--seeds` writes them
    /// (`icac+cacla_sparse_s0-4`); a group of one run has the run's name.
    pub fn name(&self) -> String {
        let join = |v: Vec<String>| v.join("+");
        format!(
            "{}_{}_s{}",
            join(self.agents.iter().map(|a| a.to_string()).collect()),
            join(self.rewards.iter().map(|r| r.to_string()).collect()),
            crate::seed::format_seed_list(&self.seeds)
        )
    }
}

/// Groups `runs` into processes of at most `per_process` runs (at least 1), each group every
/// combination of its agents, rewards and seeds (what one `train-agent` command line says).
/// The random agent's runs go in groups of their own: they share no rendering or SFA work,
/// and with ~200 steps an episode against the learners' ~30-50 they would keep a mixed group
/// going long after its learners are done. Runs of the same seeds are grouped across agents
/// and then rewards; a group too large is split by reward, then by agent, then into as few
/// chunks of seeds as fit, of sizes that differ by at most one. Every run is in exactly one
/// group.
pub fn group_runs(runs: &[AgentRun], per_process: usize) -> Vec<RunGroup> {
    let (random, learners): (Vec<AgentRun>, Vec<AgentRun>) =
        runs.iter().partition(|r| r.agent == AgentKind::Random);
    let mut groups = group_products(&learners, per_process);
    groups.extend(group_products(&random, per_process));
    groups
}

/// [`group_runs`] for runs of one kind.
fn group_products(runs: &[AgentRun], per_process: usize) -> Vec<RunGroup> {
    let k = per_process.max(1);
    // Each (agent, reward) cell and its seeds, in the order of first appearance.
    let mut cells: Vec<((AgentKind, RewardKind), Vec<u64>)> = Vec::new();
    for r in runs {
        match cells.iter_mut().find(|(c, _)| *c == (r.agent, r.reward)) {
            Some((_, seeds)) => seeds.push(r.seed),
            None => cells.push(((r.agent, r.reward), vec![r.seed])),
        }
    }
    // Cells with the same seeds and reward: one set of agents; then the same seeds and
    // agents: one set of rewards.
    let mut by_reward: Vec<(Vec<u64>, RewardKind, Vec<AgentKind>)> = Vec::new();
    for ((agent, reward), seeds) in cells {
        match by_reward
            .iter_mut()
            .find(|(s, r, _)| *s == seeds && *r == reward)
        {
            Some((_, _, agents)) => agents.push(agent),
            None => by_reward.push((seeds, reward, vec![agent])),
        }
    }
    let mut products: Vec<RunGroup> = Vec::new();
    for (seeds, reward, agents) in by_reward {
        match products
            .iter_mut()
            .find(|g| g.seeds == seeds && g.agents == agents)
        {
            Some(g) => g.rewards.push(reward),
            None => products.push(RunGroup {
                agents,
                rewards: vec![reward],
                seeds,
            }),
        }
    }
    // Split each product that does not fit: rewards apart (each reward's runs whole, the most
    // even split for the usual two), then agents apart, then seeds in even chunks.
    let mut groups = Vec::new();
    for g in products {
        let rewards: Vec<Vec<RewardKind>> = if g.agents.len() * g.rewards.len() * g.seeds.len() > k
        {
            g.rewards.iter().map(|&r| vec![r]).collect()
        } else {
            vec![g.rewards.clone()]
        };
        for rewards in rewards {
            for agents in g.agents.chunks(k / rewards.len()).map(<[_]>::to_vec) {
                let per_seed = agents.len() * rewards.len();
                let chunks = g.seeds.len().div_ceil((k / per_seed).max(1));
                let (base, extra) = (g.seeds.len() / chunks, g.seeds.len() % chunks);
                let mut at = 0;
                for c in 0..chunks {
                    let n = base + usize::from(c < extra);
                    groups.push(RunGroup {
                        agents: agents.clone(),
                        rewards: rewards.clone(),
                        seeds: g.seeds[at..at + n].to_vec(),
                    });
                    at += n;
                }
            }
        }
    }
    groups
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(runs: &[AgentRun], k: usize) -> Vec<RunGroup> {
        let groups = group_runs(runs, k);
        let mut seen: Vec<AgentRun> = groups.iter().flat_map(RunGroup::runs).collect();
        assert!(
            groups.iter().all(|g| g.runs().len() <= k.max(1)),
            "{groups:?}"
        );
        assert!(groups.iter().all(|g| !g.runs().is_empty()), "{groups:?}");
        let key = |r: &AgentRun| (r.agent, r.reward, r.seed);
        seen.sort_by_key(key);
        let mut want = runs.to_vec();
        want.sort_by_key(key);
        assert_eq!(seen, want, "every run exactly once");
        groups
    }

    #[test]
    fn runs_group_into_even_cross_products_of_at_most_k() {
        let paper = agent_runs(&Config::default());
        assert_eq!(paper.len(), 60);
        // 40 learner runs in two groups of 20, one per reward; the 20 random runs in one.
        let g = check(&paper, 32);
        assert_eq!(g.len(), 3, "{g:?}");
        assert!(g[..2].iter().all(|g| g.runs().len() == 20));
        assert_eq!(g[0].seeds, (0..10).collect::<Vec<u64>>());
        assert_eq!(g[0].name(), "cacla+icac_dense_s0-9");
        assert_eq!(g[1].name(), "cacla+icac_sparse_s0-9");
        assert_eq!(g[2].name(), "random_dense+sparse_s0-9");
        assert_eq!(check(&paper, 60).len(), 2);
        assert_eq!(check(&paper, 1000).len(), 2);
        // One run a process: the groups are the runs, learners first.
        let one = check(&paper, 1);
        assert_eq!(one.len(), 60);
        assert_eq!(one[0].runs(), [paper[20]]);
        assert_eq!(one[0].name(), paper[20].name());
        // Fewer than one seed's runs per process: rewards, then agents, apart.
        let g = check(&paper, 4);
        assert!(g
            .iter()
            .all(|g| g.rewards.len() == 1 && g.runs().len() <= 4));
        let g = check(&paper, 2);
        assert!(g.iter().all(|g| g.runs().len() == 2), "{g:?}");
        assert_eq!(g.len(), 30);
        // 11 seeds in processes of 16: each reward's learners in 6 and 5 seeds, each reward's
        // random runs whole.
        let mut cfg = Config::default();
        cfg.reproduce.seeds = 11;
        let g = check(&agent_runs(&cfg), 16);
        let sizes: Vec<usize> = g.iter().map(|g| g.seeds.len()).collect();
        assert_eq!(sizes, [6, 5, 6, 5, 11, 11]);
        // The random agent never shares a group with a learner.
        for k in [1, 3, 7, 32, 1000] {
            for g in check(&paper, k) {
                let random = g.agents.contains(&AgentKind::Random);
                assert!(!random || g.agents == [AgentKind::Random], "{g:?}");
            }
        }
    }

    #[test]
    fn a_partial_set_of_runs_groups_only_what_is_there() {
        // What is left after some runs were up to date: icac seeds 0-9 sparse, cacla 3 and 7.
        let mut runs: Vec<AgentRun> = (0..10)
            .map(|seed| AgentRun {
                agent: AgentKind::Icac,
                reward: RewardKind::Sparse,
                seed,
            })
            .collect();
        for seed in [3, 7] {
            runs.push(AgentRun {
                agent: AgentKind::Cacla,
                reward: RewardKind::Dense,
                seed,
            });
        }
        let g = check(&runs, 32);
        assert_eq!(g.len(), 2, "{g:?}");
        assert_eq!(g[1].name(), "cacla_dense_s3,7");
        check(&runs, 3);
        check(&runs, 1);
        assert!(group_runs(&[], 8).is_empty());
    }
}
