//! pipeline::observe: what a learner sees (paper Sec. 4). The arm's joints are rendered (the goal
//! never is), the frame goes through the SFA network to its slow features, and the goal's
//! coordinates are appended, standardised per axis unless `agent.standardize_goal = false` (ours,
//! see [`crate::config::AgentRunConfig::standardize_goal`]). The `--observation joints` control
//! puts the scaled joint angles where the features go; the random agent sees only the goal.
//! A lock-step group ([`crate::pipeline::train_agent`]) observes all its runs at once through
//! one [`SharedObserver`].

use crate::config::Config;
use crate::render::{arm::arm_boxes, BoxInstance, Renderer};
use crate::sfa::{SfaForward, SfaMemo, SfaNetwork};
use anyhow::{bail, Context};
use std::path::Path;
use std::time::{Duration, Instant};

/// Oracle state of [`crate::agent::Observation::Joints`].
pub(crate) fn joint_state(joints: [f32; 3], out: &mut [f32]) {
    let scale = 3f32.sqrt() / std::f32::consts::FRAC_PI_2;
    for (o, q) in out.iter_mut().zip(joints) {
        *o = q * scale;
    }
}

/// What one run needs observed in a tick of a lock-step group: the arm to render, and whether
/// its slow features are wanted too (else the frame is only logged).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Need {
    /// The arm's boxes at its measured joints ([`arm_boxes`]).
    pub(crate) boxes: [BoxInstance; 4],
    /// Run the frame through the SFA network.
    pub(crate) features: bool,
}

impl Need {
    pub(crate) fn new(cfg: &Config, joints: [f32; 3], features: bool) -> Self {
        Need {
            boxes: arm_boxes(&cfg.arm, joints),
            features,
        }
    }
}

/// The observation pipeline a lock-step group shares: one batched render of every arm that
/// needs a frame this tick, then the SFA network on the frames whose features are wanted.
///
/// Grouping never changes a result: the batched render is byte-identical to one frame at a time
/// ([`Renderer::render_batch`]), and the SFA network runs frame by frame (one evaluator per
/// thread, each call the arithmetic of a batch of one), so each run's features are the same
/// bits whatever else is in its group. (A batch of frames per GEMM would be cheaper only for
/// unshared layers; nalgebra switches kernels with the matrix width, so its rows would depend
/// on the group.) Each run's frames go through its own [`SfaMemo`]: the node positions its
/// previous frame already fed the same input are recalled, not computed (same bits).
pub(crate) struct SharedObserver {
    renderer: Option<Renderer>,
    sfa: Option<(SfaNetwork, Vec<SfaForward>)>,
    frame_len: usize,
    /// This tick's frames: those whose features are wanted first, then those only logged.
    frames: Vec<u8>,
    /// The features of the first frames, `state_dim` floats each.
    features: Vec<f32>,
    state_dim: usize,
    /// Per run of the tick: its frame's index in `frames` (features too when it is below the
    /// number of feature frames).
    slot: Vec<Option<usize>>,
    n_features: usize,
    scratch: Vec<[BoxInstance; 4]>,
    /// Per run, the memo of its frames' SFA positions ([`SfaMemo`]: the same features,
    /// most of each frame recalled from the run's previous ones).
    memos: Vec<SfaMemo>,
    /// The memos of this tick's feature frames' runs, taken out for the tick.
    tick_memos: Vec<SfaMemo>,
}

impl SharedObserver {
    /// A pipeline for `cfg.render` frames; with the SFA model `model` (checked against the
    /// config: `state_dim` features, the rendered frame's size as its input) when some run
    /// observes slow features. `renderer` is built by the caller (one per group).
    pub(crate) fn new(
        cfg: &Config,
        renderer: Option<Renderer>,
        model: Option<&Path>,
        state_dim: usize,
    ) -> anyhow::Result<Self> {
        let sfa = match model {
            None => None,
            Some(model) => {
                let (net, _record) = SfaNetwork::load(model)
                    .with_context(|| format!("loading the SFA model {}", model.display()))?;
                if net.output_dim() != state_dim {
                    bail!(
                        "SFA model {} gives {} features but the agent expects {} (the config's last [[sfa.layers]] out_dim)",
                        model.display(),
                        net.output_dim(),
                        state_dim
                    );
                }
                net.check_input(cfg.render.width as usize, cfg.render.height as usize)
                    .with_context(|| {
                        format!(
                            "SFA model {} does not match the rendered frames",
                            model.display()
                        )
                    })?;
                let forwards = (0..rayon::current_num_threads())
                    .map(|_| SfaForward::new(&net))
                    .collect();
                Some((net, forwards))
            }
        };
        if sfa.is_some() && renderer.is_none() {
            bail!("slow features need a renderer");
        }
        Ok(SharedObserver {
            renderer,
            sfa,
            frame_len: cfg.render.frame_len(),
            frames: Vec::new(),
            features: Vec::new(),
            state_dim,
            slot: Vec::new(),
            n_features: 0,
            scratch: Vec::new(),
            memos: Vec::new(),
            tick_memos: Vec::new(),
        })
    }

    /// Whether frames can be rendered (for the log) at all.
    pub(crate) fn renders(&self) -> bool {
        self.renderer.is_some()
    }

    /// Serves one tick: renders every frame asked for in one batch, then the features of those
    /// that want them. `needs[i]` is run i's request (`None`: nothing to observe this tick).
    /// Gives the time the render took.
    pub(crate) fn serve(&mut self, needs: &[Option<Need>]) -> anyhow::Result<Duration> {
        self.slot.clear();
        self.slot.resize(needs.len(), None);
        self.scratch.clear();
        // Feature frames first, so that the SFA network reads one contiguous block.
        for want_features in [true, false] {
            for (i, n) in needs.iter().enumerate() {
                if let Some(n) = n.filter(|n| n.features == want_features) {
                    self.slot[i] = Some(self.scratch.len());
                    self.scratch.push(n.boxes);
                }
            }
            if want_features {
                self.n_features = self.scratch.len();
            }
        }
        if self.scratch.is_empty() {
            return Ok(Duration::ZERO);
        }
        let t0 = Instant::now();
        let Some(renderer) = self.renderer.as_mut() else {
            bail!("a frame was asked for but no renderer is available");
        };
        let views: Vec<&[BoxInstance]> = self.scratch.iter().map(|b| &b[..]).collect();
        self.frames.resize(views.len() * self.frame_len, 0);
        match &views[..] {
            // One frame: the renderer's one-frame target.
            [one] => renderer.render_one(one, &mut self.frames)?,
            _ => renderer.render_batch(&views, &mut self.frames)?,
        }
        let rendered = t0.elapsed();
        let nf = self.n_features;
        if nf == 0 {
            return Ok(rendered);
        }
        let Some((net, forwards)) = self.sfa.as_mut() else {
            bail!("slow features were asked for but no SFA model is loaded");
        };
        let (fl, d) = (self.frame_len, self.state_dim);
        self.features.resize(nf * d, 0.0);
        let frames = &self.frames[..nf * fl];
        // Each feature frame's run lends its memo for the tick (feature frames are in run
        // order, so the memos line up with them).
        if self.memos.len() < needs.len() {
            self.memos.resize_with(needs.len(), SfaMemo::new);
        }
        let slot = &self.slot;
        let feature_runs =
            move || (0..slot.len()).filter(move |&i| slot[i].is_some_and(|s| s < nf));
        self.tick_memos.clear();
        for i in feature_runs() {
            self.tick_memos.push(std::mem::take(&mut self.memos[i]));
        }
        // Frame by frame, split over the threads (see the type's comment).
        let per = nf.div_ceil(forwards.len());
        let run = |fw: &mut SfaForward, fr: &[u8], out: &mut [f32], memos: &mut [SfaMemo]| {
            for ((f, o), m) in fr.chunks(fl).zip(out.chunks_mut(d)).zip(memos) {
                fw.forward_memo(net, f, o, m);
            }
        };
        if per == nf {
            run(
                &mut forwards[0],
                frames,
                &mut self.features,
                &mut self.tick_memos,
            );
        } else {
            use rayon::prelude::*;
            forwards
                .par_iter_mut()
                .zip(frames.par_chunks(per * fl))
                .zip(self.features.par_chunks_mut(per * d))
                .zip(self.tick_memos.par_chunks_mut(per))
                .for_each(|(((fw, fr), out), memos)| run(fw, fr, out, memos));
        }
        for (i, m) in feature_runs().zip(self.tick_memos.drain(..)) {
            self.memos[i] = m;
        }
        Ok(rendered)
    }

    /// SFA node positions recalled from the runs' memos and computed, so far.
    pub(crate) fn sfa_counts(&self) -> (u64, u64) {
        self.memos
            .iter()
            .map(SfaMemo::counts)
            .fold((0, 0), |(r, c), (r1, c1)| (r + r1, c + c1))
    }

    /// Run i's frame of the last tick (empty when it asked for none).
    pub(crate) fn frame(&self, i: usize) -> &[u8] {
        match self.slot.get(i).copied().flatten() {
            Some(s) => &self.frames[s * self.frame_len..(s + 1) * self.frame_len],
            None => &[],
        }
    }

    /// Run i's slow features of the last tick (empty when it asked for none).
    pub(crate) fn features(&self, i: usize) -> &[f32] {
        match self.slot.get(i).copied().flatten() {
            Some(s) if s < self.n_features => {
                &self.features[s * self.state_dim..(s + 1) * self.state_dim]
            }
            _ => &[],
        }
    }
}

/// How the goal enters the observation: metres, or standardised per axis
/// ([`crate::config::AgentRunConfig::standardize_goal`]).
pub(crate) struct GoalInput {
    mean: [f32; 3],
    std: [f32; 3],
}

/// Per-axis mean and (population) standard deviation of `n` goals of the task's distribution
/// drawn from `rng`.
pub(crate) fn goal_moments(
    cfg: &Config,
    rng: &mut impl rand::Rng,
    n: usize,
) -> ([f64; 3], [f64; 3]) {
    let (mut s1, mut s2) = ([0f64; 3], [0f64; 3]);
    for _ in 0..n {
        let g = crate::task::sample_goal(&cfg.arm, rng);
        for k in 0..3 {
            s1[k] += f64::from(g[k]);
            s2[k] += f64::from(g[k]) * f64::from(g[k]);
        }
    }
    let mean = s1.map(|s| s / n as f64);
    let std = std::array::from_fn(|k| (s2[k] / n as f64 - mean[k] * mean[k]).max(0.0).sqrt());
    (mean, std)
}

impl GoalInput {
    /// With `agent.standardize_goal`: the moments of 20,000 goals drawn with a fixed stream
    /// (the same for every seed, so runs differ only by their seed). Otherwise the identity.
    pub(crate) fn new(cfg: &Config) -> Self {
        if !cfg.agent.standardize_goal {
            return GoalInput {
                mean: [0.0; 3],
                std: [1.0; 3],
            };
        }
        let (mean, std) = goal_moments(cfg, &mut crate::seed::rng(0, "goal-statistics"), 20_000);
        GoalInput {
            mean: mean.map(|m| m as f32),
            std: std.map(|s| s.max(1e-6) as f32),
        }
    }

    pub(crate) fn apply(&self, g: [f32; 3]) -> [f32; 3] {
        std::array::from_fn(|k| (g[k] - self.mean[k]) / self.std[k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goal_input_is_standardised_by_default_and_metres_when_asked() {
        let mut cfg = Config::default();
        cfg.agent.standardize_goal = false;
        let g = [0.1, -0.2, 0.7];
        assert_eq!(GoalInput::new(&cfg).apply(g), g);

        let cfg = Config::default();
        let gi = GoalInput::new(&cfg);
        // Goals from another stream than the statistics': per axis mean ~0, std ~1.
        let mut rng = crate::seed::rng(7, "test-goals");
        let z: Vec<[f32; 3]> = (0..5000)
            .map(|_| gi.apply(crate::task::sample_goal(&cfg.arm, &mut rng)))
            .collect();
        for k in 0..3 {
            let v: Vec<f64> = z.iter().map(|g| f64::from(g[k])).collect();
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let sd = (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt();
            assert!(m.abs() < 0.05, "axis {k}: mean {m}");
            assert!((sd - 1.0).abs() < 0.05, "axis {k}: std {sd}");
        }
        // Metres are not unit-scale (that is why the option exists): the z axis is offset.
        assert!(
            gi.mean[2] > 0.3 && gi.std.iter().all(|&s| s < 0.5),
            "{:?} {:?}",
            gi.mean,
            gi.std
        );
    }
}
