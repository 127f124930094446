//! pipeline::train_agent::episode: what one episode of a run adds up to (its `/episode`
//! record), and the log clock. Log times encode the episode ([`log_time`]), which is how a
//! resumed run keeps what finished episodes wrote.

use crate::log::EpisodeRecord;

/// How one episode went (what its `/episode` record holds, less the wall time).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Episode {
    pub(super) steps: u64,
    pub(super) extrinsic_return: f64,
    pub(super) intrinsic_sum: f64,
    pub(super) itm_nodes: u64,
    pub(super) reached: bool,
    pub(super) final_distance: f32,
    pub(super) oracle_steps: Option<u32>,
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
            oracle_steps: self.oracle_steps.map(u64::from),
            wall_time,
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
