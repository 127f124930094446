//! pipeline::observe: what a learner sees (paper Sec. 4). The arm's joints are rendered (the goal
//! never is), the frame goes through the SFA network to its slow features, and the goal's
//! coordinates are appended, standardised per axis unless `agent.standardize_goal = false` (ours,
//! see [`crate::config::AgentRunConfig::standardize_goal`]). The `--observation joints` control
//! puts the scaled joint angles where the features go; the random agent sees only the goal.

use crate::config::Config;
use crate::render::{arm::arm_boxes, Renderer};
use crate::sfa::{SfaForward, SfaNetwork};
use anyhow::{bail, Context};
use std::path::Path;

/// Oracle state of [`crate::agent::Observation::Joints`].
pub(crate) fn joint_state(joints: [f32; 3], out: &mut [f32]) {
    let scale = 3f32.sqrt() / std::f32::consts::FRAC_PI_2;
    for (o, q) in out.iter_mut().zip(joints) {
        *o = q * scale;
    }
}

/// Turns frames into observations: render the joints, SFA features, append the goal.
pub(crate) struct Observer {
    renderer: Renderer,
    net: SfaNetwork,
    forward: SfaForward,
    /// The last rendered frame (what a logged episode writes).
    pub(crate) frame: Vec<u8>,
    features: Vec<f32>,
}

impl Observer {
    /// Loads the SFA model `model` and checks it against the config: `state_dim` features, and
    /// the rendered frame's size as its input.
    pub(crate) fn load(cfg: &Config, model: &Path, state_dim: usize) -> anyhow::Result<Self> {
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
        let renderer = Renderer::new(&cfg.render)?;
        eprintln!("{}", renderer.adapter_summary());
        let forward = SfaForward::new(&net);
        let frame = vec![0u8; renderer.frame_len()];
        Ok(Observer {
            renderer,
            forward,
            frame,
            features: vec![0.0; state_dim],
            net,
        })
    }

    fn observe(
        &mut self,
        cfg: &Config,
        joints: [f32; 3],
        goal: [f32; 3],
        obs: &mut [f32],
    ) -> anyhow::Result<()> {
        self.renderer
            .render_one(&arm_boxes(&cfg.arm, joints), &mut self.frame)?;
        self.forward
            .forward(&self.net, &self.frame, &mut self.features);
        let d = self.features.len();
        obs[..d].copy_from_slice(&self.features);
        obs[d..d + 3].copy_from_slice(&goal);
        Ok(())
    }
}

/// Fills `obs` for the arm at `joints` with goal `goal`: the slow features of the rendered
/// frame (with an observer), the scaled joint angles (`oracle`, [`crate::agent::Observation::Joints`]), or
/// nothing but the goal (the random agent, which ignores its observation).
pub(crate) fn observe(
    observer: Option<&mut Observer>,
    cfg: &Config,
    oracle: bool,
    joints: [f32; 3],
    goal: [f32; 3],
    obs: &mut [f32],
) -> anyhow::Result<()> {
    if let Some(o) = observer {
        return o.observe(cfg, joints, goal, obs);
    }
    let state_dim = obs.len() - 3;
    if oracle {
        joint_state(joints, &mut obs[..state_dim]);
    }
    obs[state_dim..].copy_from_slice(&goal);
    Ok(())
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
