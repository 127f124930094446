//! eval::load: finds the `train-agent` MCAP logs under a directory, reads their metadata and
//! `/episode` records, and decides which runs are used and which are left out (and why).

use super::EvalError;
use crate::log::{EpisodeRecord, LogFile};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::log::TOPIC_EPISODE;

/// The agents compared in Table 1, in the paper's column order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Agent {
    /// Uniform random policy.
    Random,
    /// CACLA (Van Hasselt & Wiering 2007).
    Cacla,
    /// Intrinsically motivated CACLA (the paper's method).
    Icac,
}

impl Agent {
    /// All agents, in the paper's order.
    pub const ALL: [Agent; 3] = [Agent::Random, Agent::Cacla, Agent::Icac];

    /// The metadata value (`random`, `cacla`, `icac`).
    pub fn key(self) -> &'static str {
        match self {
            Agent::Random => "random",
            Agent::Cacla => "cacla",
            Agent::Icac => "icac",
        }
    }

    /// The name used in the paper (`Random`, `CACLA`, `ICAC`).
    pub fn label(self) -> &'static str {
        match self {
            Agent::Random => "Random",
            Agent::Cacla => "CACLA",
            Agent::Icac => "ICAC",
        }
    }

    /// Parses a metadata value.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.key() == s)
    }
}

impl fmt::Display for Agent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.label())
    }
}

/// The two reward settings of the paper (Sec. 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Reward {
    /// 10 on reaching the goal, otherwise minus the tip-to-goal distance.
    Dense,
    /// 10 on reaching the goal, otherwise 0.
    Sparse,
}

impl Reward {
    /// Both settings, in the paper's row order.
    pub const ALL: [Reward; 2] = [Reward::Dense, Reward::Sparse];

    /// The metadata value (`dense`, `sparse`).
    pub fn key(self) -> &'static str {
        match self {
            Reward::Dense => "dense",
            Reward::Sparse => "sparse",
        }
    }

    /// The paper's row name (`reward-dense world`, `reward-sparse world`).
    pub fn label(self) -> &'static str {
        match self {
            Reward::Dense => "reward-dense world",
            Reward::Sparse => "reward-sparse world",
        }
    }

    /// Parses a metadata value.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.key() == s)
    }
}

impl fmt::Display for Reward {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

/// One complete run: its identity from the metadata and its episodes in order.
#[derive(Clone, Debug, Serialize)]
pub struct Run {
    /// The file it was read from.
    pub path: PathBuf,
    /// Agent (metadata `agent`).
    pub agent: Agent,
    /// Reward setting (metadata `reward`).
    pub reward: Reward,
    /// Master seed (metadata `seed`).
    pub seed: u64,
    /// Metadata `config_hash` (empty if absent).
    pub config_hash: String,
    /// Metadata `git_revision` (empty if absent).
    pub git_revision: String,
    /// The episodes, sorted by index, indices exactly `0..n`.
    #[serde(skip)]
    pub episodes: Vec<EpisodeRecord>,
}

impl Run {
    /// Number of episodes.
    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    /// Whether the run has no episodes (never true for a loaded run).
    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// Extrinsic return of every episode.
    pub fn returns(&self) -> Vec<f64> {
        self.episodes.iter().map(|e| e.extrinsic_return).collect()
    }

    /// Steps of every episode.
    pub fn steps(&self) -> Vec<f64> {
        self.episodes.iter().map(|e| e.steps as f64).collect()
    }
}

/// A file that was found but not used, and why.
#[derive(Clone, Debug, Serialize, PartialEq, Eq)]
pub struct LeftOut {
    /// The file.
    pub path: PathBuf,
    /// Why it was not used.
    pub reason: String,
}

/// The outcome of reading a directory of logs.
#[derive(Clone, Debug, Default)]
pub struct Loaded {
    /// Usable runs, sorted by (reward, agent, seed).
    pub runs: Vec<Run>,
    /// Files left out, sorted by path.
    pub left_out: Vec<LeftOut>,
}

/// Every `*.mcap` file under `dir`, recursively, sorted; hidden files and directories (names
/// starting with `.`, such as the writer's `.x.mcap.partial`) are skipped.
pub fn find_logs(dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d).map_err(|source| EvalError::ReadDir {
            path: d.clone(),
            source,
        })?;
        for entry in entries {
            let entry = entry.map_err(|source| EvalError::ReadDir {
                path: d.clone(),
                source,
            })?;
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if name.starts_with('.') {
                continue;
            }
            let path = entry.path();
            let ft = entry.file_type().map_err(|source| EvalError::ReadDir {
                path: path.clone(),
                source,
            })?;
            if ft.is_dir() {
                stack.push(path);
            } else if name.ends_with(".mcap") {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Reads one log; `Err(reason)` says why it cannot be used.
pub fn read_run(path: &Path) -> Result<Run, String> {
    let file = LogFile::open(path).map_err(|e| format!("unreadable: {e}"))?;
    let meta = file
        .metadata()
        .map_err(|e| format!("no usable metadata: {e}"))?;
    let get = |k: &str| meta.get(k).map(String::as_str);
    match get("kind") {
        Some("agent") => {}
        other => {
            return Err(format!(
                "metadata kind is {other:?}: expected \"agent\" (a train-agent log)"
            ))
        }
    }
    let agent = get("agent").and_then(Agent::parse).ok_or_else(|| {
        format!(
            "metadata agent is {:?}: expected random|cacla|icac",
            get("agent")
        )
    })?;
    let reward = get("reward").and_then(Reward::parse).ok_or_else(|| {
        format!(
            "metadata reward is {:?}: expected dense|sparse",
            get("reward")
        )
    })?;
    let joints = crate::train_agent::Observation::Joints.metadata();
    if get("observation") == Some(joints) {
        return Err(format!(
            "metadata observation is {joints:?}: a control run on the true joint angles, not a Table 1 run"
        ));
    }
    let seed: u64 = get("seed")
        .and_then(|s| s.trim().parse().ok())
        .ok_or_else(|| format!("metadata seed is {:?}: expected an integer", get("seed")))?;
    let expected: usize = get("episodes")
        .and_then(|s| s.trim().parse().ok())
        .ok_or_else(|| {
            format!(
                "metadata episodes is {:?}: expected an integer",
                get("episodes")
            )
        })?;
    if get("complete") != Some("true") {
        return Err(format!(
            "incomplete run (metadata complete = {:?}): the run was interrupted",
            get("complete")
        ));
    }
    let mut episodes = Vec::with_capacity(expected);
    file.for_each_message(|topic, _, data| {
        if topic == TOPIC_EPISODE {
            let rec: EpisodeRecord =
                serde_json::from_slice(data).map_err(|e| crate::log::LogError::Content {
                    path: path.to_path_buf(),
                    message: format!("an {TOPIC_EPISODE} message is not an EpisodeRecord: {e}"),
                })?;
            episodes.push(rec);
        }
        Ok(())
    })
    .map_err(|e| format!("unreadable: {e}"))?;
    if episodes.len() < expected {
        return Err(format!(
            "only {} {TOPIC_EPISODE} messages but metadata says {expected} episodes",
            episodes.len()
        ));
    }
    if episodes.len() > expected {
        return Err(format!(
            "{} {TOPIC_EPISODE} messages but metadata says {expected} episodes",
            episodes.len()
        ));
    }
    if episodes.is_empty() {
        return Err("no episodes".into());
    }
    episodes.sort_by_key(|e| e.episode);
    if let Some((i, e)) = episodes
        .iter()
        .enumerate()
        .find(|(i, e)| e.episode != *i as u64)
    {
        return Err(format!(
            "episode indices are not 0..{expected}: position {i} holds episode {}",
            e.episode
        ));
    }
    if let Some(e) = episodes
        .iter()
        .find(|e| !e.extrinsic_return.is_finite() || !e.mean_intrinsic.is_finite())
    {
        return Err(format!("episode {} has a non-finite return", e.episode));
    }
    Ok(Run {
        path: path.to_path_buf(),
        agent,
        reward,
        seed,
        config_hash: get("config_hash").unwrap_or_default().to_string(),
        git_revision: get("git_revision").unwrap_or_default().to_string(),
        episodes,
    })
}

/// Reads every log under `dir` ([`find_logs`]). A second file with the same (agent, reward,
/// seed) as an earlier one (in path order) is left out, so no seed is counted twice.
pub fn load_runs(dir: &Path) -> Result<Loaded, EvalError> {
    let mut loaded = Loaded::default();
    let mut seen: BTreeMap<(Reward, Agent, u64), PathBuf> = BTreeMap::new();
    for path in find_logs(dir)? {
        match read_run(&path) {
            Ok(run) => {
                let key = (run.reward, run.agent, run.seed);
                if let Some(first) = seen.get(&key) {
                    loaded.left_out.push(LeftOut {
                        reason: format!(
                            "duplicate of {} ({} {} seed {}), which is used instead",
                            first.display(),
                            run.agent.key(),
                            run.reward.key(),
                            run.seed
                        ),
                        path,
                    });
                } else {
                    seen.insert(key, path);
                    loaded.runs.push(run);
                }
            }
            Err(reason) => loaded.left_out.push(LeftOut { path, reason }),
        }
    }
    loaded.runs.sort_by_key(|r| (r.reward, r.agent, r.seed));
    Ok(loaded)
}
