//! Experience replay: a ring buffer of the most recent `capacity` transitions in flat f32
//! arrays (no allocation per transition once full), with uniform sampling into a preallocated,
//! feature-major [`MiniBatch`] (the layout [`crate::agent::Mlp::forward_batch`] reads).
//!
//! Paper Sec. 4: "We stored the most recent 1M state transitions in an experience replay
//! buffer and performed mini-batch SGD with batch size 1000 for updating the critic".

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::checkpoint::f32_blob;
use super::{check_len, AgentError, Transition};

/// Ring buffer of transitions. Each transition is one contiguous row of
/// `2 * obs_dim + action_dim + 2` floats, `[obs | next_obs | action | reward | terminal]`,
/// so that a random sample touches ~3 adjacent cache lines. Storage grows with the number
/// stored (a 1M-capacity buffer costs nothing up front) and is overwritten oldest-first once
/// `capacity` is reached.
///
/// Optionally ([`ReplayBuffer::enable_intrinsic`], ICAC's separate intrinsic critic) a second
/// reward per transition, the intrinsic one, is kept in a parallel column `intrinsic` (same
/// slots as the rows). The rows keep their layout, and checkpoints written before the column
/// existed load with it off.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ReplayBuffer {
    obs_dim: usize,
    action_dim: usize,
    capacity: usize,
    /// Slot the next transition is written to once full.
    head: usize,
    /// Number of transitions stored (`<= capacity`).
    len: usize,
    /// `len` rows of `row_len()` floats; terminal is 1.0 (goal reached) or 0.0.
    #[serde(with = "f32_blob")]
    data: Vec<f32>,
    /// Whether the intrinsic-reward column is kept.
    #[serde(default)]
    stores_intrinsic: bool,
    /// Intrinsic reward of slot `i` (`len` entries when `stores_intrinsic`, else empty).
    #[serde(default, with = "f32_blob")]
    intrinsic: Vec<f32>,
    /// Sampled slot indices (scratch).
    #[serde(skip)]
    idx: Vec<u32>,
    /// The sampled rows, copied side by side before they are transposed (scratch).
    #[serde(skip)]
    rows: Vec<f32>,
}

/// A sampled minibatch, feature-major: `obs[i * len + b]` is feature `i` of sample `b`.
#[derive(Clone, Debug, Default)]
pub struct MiniBatch {
    /// Number of samples in the batch.
    pub len: usize,
    /// `[obs_dim x len]`.
    pub obs: Vec<f32>,
    /// `[action_dim x len]`.
    pub actions: Vec<f32>,
    /// `[len]`.
    pub rewards: Vec<f32>,
    /// `[obs_dim x len]`.
    pub next_obs: Vec<f32>,
    /// `[len]`, 1.0 = terminal.
    pub terminals: Vec<f32>,
    /// `[len]` intrinsic rewards when the buffer stores them ([`ReplayBuffer::enable_intrinsic`]),
    /// else empty.
    pub intrinsic: Vec<f32>,
}

/// One stored transition, borrowed from the buffer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StoredTransition<'a> {
    /// Observation.
    pub obs: &'a [f32],
    /// Action.
    pub action: &'a [f32],
    /// Reward the learner was trained on.
    pub reward: f32,
    /// Next observation.
    pub next_obs: &'a [f32],
    /// Goal reached.
    pub terminal: bool,
    /// Intrinsic reward (0 when the buffer does not store it).
    pub intrinsic: f32,
}

impl ReplayBuffer {
    /// An empty buffer for transitions of the given widths keeping the last `capacity`.
    pub fn new(obs_dim: usize, action_dim: usize, capacity: usize) -> Result<Self, AgentError> {
        if capacity == 0 || capacity > u32::MAX as usize {
            return Err(AgentError::InvalidConfig(format!(
                "replay_capacity = {capacity}: expected an integer in [1, 2^32 - 1]"
            )));
        }
        Ok(ReplayBuffer {
            obs_dim,
            action_dim,
            capacity,
            head: 0,
            len: 0,
            data: Vec::new(),
            stores_intrinsic: false,
            intrinsic: Vec::new(),
            idx: Vec::new(),
            rows: Vec::new(),
        })
    }

    /// From now on keep an intrinsic reward per transition as well (see
    /// [`ReplayBuffer::push_with_intrinsic`]). Only on an empty buffer, so that every stored
    /// transition has one.
    pub fn enable_intrinsic(&mut self) -> Result<(), AgentError> {
        if !self.is_empty() {
            return Err(AgentError::InvalidConfig(format!(
                "replay: intrinsic rewards enabled with {} transitions already stored",
                self.len
            )));
        }
        self.stores_intrinsic = true;
        Ok(())
    }

    /// Whether an intrinsic reward is kept per transition.
    pub fn stores_intrinsic(&self) -> bool {
        self.stores_intrinsic
    }

    /// Floats per stored transition.
    fn row_len(&self) -> usize {
        2 * self.obs_dim + self.action_dim + 2
    }

    /// Number of transitions stored.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Maximum number kept.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Stores a transition (with `reward` being what the learner is trained on), overwriting
    /// the oldest one when full. A buffer that stores intrinsic rewards records 0 for it.
    pub fn push(&mut self, t: &Transition) -> Result<(), AgentError> {
        self.push_with_intrinsic(t, 0.0)
    }

    /// [`ReplayBuffer::push`], also recording `intrinsic` when the buffer stores it (ignored
    /// otherwise).
    pub fn push_with_intrinsic(
        &mut self,
        t: &Transition,
        intrinsic: f32,
    ) -> Result<(), AgentError> {
        check_len("replay obs", t.obs, self.obs_dim)?;
        check_len("replay next_obs", t.next_obs, self.obs_dim)?;
        check_len("replay action", t.action, self.action_dim)?;
        let term = if t.terminal { 1.0 } else { 0.0 };
        let r = self.row_len();
        if self.len < self.capacity {
            self.data.extend_from_slice(t.obs);
            self.data.extend_from_slice(t.next_obs);
            self.data.extend_from_slice(t.action);
            self.data.push(t.reward);
            self.data.push(term);
            if self.stores_intrinsic {
                self.intrinsic.push(intrinsic);
            }
            self.len += 1;
        } else {
            let (d, a) = (self.obs_dim, self.action_dim);
            let row = &mut self.data[self.head * r..(self.head + 1) * r];
            row[..d].copy_from_slice(t.obs);
            row[d..2 * d].copy_from_slice(t.next_obs);
            row[2 * d..2 * d + a].copy_from_slice(t.action);
            row[2 * d + a] = t.reward;
            row[2 * d + a + 1] = term;
            if self.stores_intrinsic {
                self.intrinsic[self.head] = intrinsic;
            }
            self.head = (self.head + 1) % self.capacity;
        }
        Ok(())
    }

    /// The `k`-th stored transition, oldest first (`k < len`).
    pub fn get(&self, k: usize) -> Option<StoredTransition<'_>> {
        if k >= self.len {
            return None;
        }
        let i = if self.len < self.capacity {
            k
        } else {
            (self.head + k) % self.capacity
        };
        Some(self.slot(i))
    }

    fn slot(&self, i: usize) -> StoredTransition<'_> {
        let (d, a, r) = (self.obs_dim, self.action_dim, self.row_len());
        let row = &self.data[i * r..(i + 1) * r];
        StoredTransition {
            obs: &row[..d],
            next_obs: &row[d..2 * d],
            action: &row[2 * d..2 * d + a],
            reward: row[2 * d + a],
            terminal: row[2 * d + a + 1] != 0.0,
            intrinsic: self.intrinsic.get(i).copied().unwrap_or(0.0),
        }
    }

    /// Fills `mb` with a minibatch: when `len <= batch`, every stored transition once (in
    /// storage order; "if fewer than batch stored, use what is there"), otherwise `batch`
    /// transitions drawn uniformly *with replacement*. `mb` is resized only when it grows.
    pub fn sample<R: Rng + ?Sized>(&mut self, batch: usize, rng: &mut R, mb: &mut MiniBatch) {
        let n = batch.min(self.len);
        mb.len = n;
        mb.obs.resize(self.obs_dim * n, 0.0);
        mb.next_obs.resize(self.obs_dim * n, 0.0);
        mb.actions.resize(self.action_dim * n, 0.0);
        mb.rewards.resize(n, 0.0);
        mb.terminals.resize(n, 0.0);
        mb.intrinsic
            .resize(if self.stores_intrinsic { n } else { 0 }, 0.0);
        // draw all indices first: the gather loop below then has independent loads
        self.idx.clear();
        if self.len <= batch {
            self.idx.extend(0..n as u32);
        } else {
            let len = self.len as u32;
            self.idx.extend((0..n).map(|_| rng.random_range(0..len)));
        }
        let (d, a, r) = (self.obs_dim, self.action_dim, self.row_len());
        // Two passes: first the rows, side by side (independent loads of random rows of a
        // buffer far larger than the caches, which the CPU overlaps), then the transpose from
        // there, in cache. One pass that scatters each row as it arrives stalls on every miss.
        // The row PREFETCH samples ahead is prefetched (each of its cache lines), so that its
        // misses are under way while this row is copied. (A load of it instead, as before,
        // stalled the copy once the misses filled the CPU's queue.)
        const PREFETCH: usize = 16;
        self.rows.clear();
        for (b, &i) in self.idx.iter().enumerate() {
            if let Some(&ahead) = self.idx.get(b + PREFETCH) {
                let row = &self.data[ahead as usize * r..(ahead as usize + 1) * r];
                for line in row.chunks(16).chain(std::iter::once(&row[r - 1..])) {
                    prefetch(line);
                }
            }
            self.rows
                .extend_from_slice(&self.data[i as usize * r..(i as usize + 1) * r]);
        }
        for (b, row) in self.rows.chunks_exact(r).enumerate() {
            // scatter into feature-major rows
            for (f, &v) in row[..d].iter().enumerate() {
                mb.obs[f * n + b] = v;
            }
            for (f, &v) in row[d..2 * d].iter().enumerate() {
                mb.next_obs[f * n + b] = v;
            }
            for (f, &v) in row[2 * d..2 * d + a].iter().enumerate() {
                mb.actions[f * n + b] = v;
            }
            mb.rewards[b] = row[2 * d + a];
            mb.terminals[b] = row[2 * d + a + 1];
        }
        if self.stores_intrinsic {
            for (v, &i) in mb.intrinsic.iter_mut().zip(&self.idx) {
                *v = self.intrinsic[i as usize];
            }
        }
    }
}

impl MiniBatch {
    /// A minibatch preallocated for up to `capacity` samples.
    pub fn with_capacity(obs_dim: usize, action_dim: usize, capacity: usize) -> Self {
        MiniBatch {
            len: 0,
            obs: Vec::with_capacity(obs_dim * capacity),
            actions: Vec::with_capacity(action_dim * capacity),
            rewards: Vec::with_capacity(capacity),
            next_obs: Vec::with_capacity(obs_dim * capacity),
            terminals: Vec::with_capacity(capacity),
            intrinsic: Vec::new(),
        }
    }
}

/// Asks the CPU to bring the cache line holding `v[0]` into the caches, without waiting for
/// it (x86-64's `prefetcht0`; nothing elsewhere). Changes no value.
#[inline(always)]
fn prefetch(v: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: SSE is part of the x86-64 baseline, and a prefetch reads no memory into the
        // program (it cannot fault, even on a bad address); `v` is a live slice anyway.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(v.as_ptr().cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v;
}
