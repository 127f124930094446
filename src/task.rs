//! task: random-target reaching (paper Sec. 4). Owns goal sampling, the dense and sparse rewards,
//! and when an episode ends. Goals are tip positions of uniformly random joint configurations,
//! so every goal is reachable.

use crate::sim::{tip_position, ArmGeometry, JOINT_LIMIT};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which reward the task pays (paper Sec. 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Hash, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum RewardKind {
    /// +10 on reaching, else `-dense_scale * distance`.
    Dense,
    /// +10 on reaching, else 0.
    Sparse,
}

impl RewardKind {
    /// Both settings, in the order of the paper's Table 1 rows.
    pub const ALL: [RewardKind; 2] = [RewardKind::Dense, RewardKind::Sparse];

    /// The lowercase name (`dense`, `sparse`).
    pub fn as_str(self) -> &'static str {
        match self {
            RewardKind::Dense => "dense",
            RewardKind::Sparse => "sparse",
        }
    }

    /// The paper's row name (`reward-dense world`, `reward-sparse world`).
    pub fn label(self) -> &'static str {
        match self {
            RewardKind::Dense => "reward-dense world",
            RewardKind::Sparse => "reward-sparse world",
        }
    }
}

impl fmt::Display for RewardKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for RewardKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "dense" => Ok(RewardKind::Dense),
            "sparse" => Ok(RewardKind::Sparse),
            _ => Err(format!(
                "unknown reward `{s}`: expected `dense` or `sparse`"
            )),
        }
    }
}

/// Where the arm is at the start of an episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StartPose {
    /// Upright, q = 0.
    Zero,
    /// A uniformly random configuration.
    Random,
    /// Wherever the previous episode ended (the arm is not reset).
    Continue,
}

/// The reaching task.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// Reaching = tip within this many metres of the goal. The paper does not give its goal
    /// region's size; calibrated so that the random baseline matches the paper's Random column
    /// of Table 1 (see docs/RESULTS.md, "Task calibration").
    pub goal_radius: f32,
    /// Dense reward is `-dense_scale * distance` (metres) when not reaching. The paper gives no
    /// scale; calibrated against the Random column of Table 1 like `goal_radius`.
    pub dense_scale: f32,
    /// Reward on reaching the goal region. 10.0 (paper Sec. 4).
    pub reach_reward: f32,
    /// Steps per episode at most. 1000 (paper Sec. 4).
    pub max_steps: usize,
    /// An action component of 1.0 moves a joint by this many degrees. 10 (paper Sec. 4:
    /// actions "clamped to a max of |10.0| degrees per joint").
    pub max_action_deg: f32,
    /// Where each episode starts. The paper does not say; chosen in the calibration.
    pub start: StartPose,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            goal_radius: 0.33,
            dense_scale: 3.0,
            reach_reward: 10.0,
            max_steps: 1000,
            max_action_deg: 10.0,
            start: StartPose::Zero,
        }
    }
}

impl TaskConfig {
    /// Checks every value is in its accepted range.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.goal_radius > 0.0 && self.goal_radius < 1.0) {
            return Err(format!(
                "goal_radius = {}: expected metres in (0, 1)",
                self.goal_radius
            ));
        }
        if !(self.dense_scale > 0.0 && self.dense_scale.is_finite()) {
            return Err(format!(
                "dense_scale = {}: expected a number > 0",
                self.dense_scale
            ));
        }
        if !self.reach_reward.is_finite() {
            return Err(format!(
                "reach_reward = {}: expected a finite number",
                self.reach_reward
            ));
        }
        if !(1..=1_000_000).contains(&self.max_steps) {
            return Err(format!(
                "max_steps = {}: expected an integer in [1, 1000000]",
                self.max_steps
            ));
        }
        if !(self.max_action_deg > 0.0 && self.max_action_deg <= 90.0) {
            return Err(format!(
                "max_action_deg = {}: expected degrees in (0, 90]",
                self.max_action_deg
            ));
        }
        Ok(())
    }

    /// Reward and whether the goal was reached, for a tip at `distance` from the goal.
    pub fn reward(&self, kind: RewardKind, distance: f32) -> (f32, bool) {
        if distance <= self.goal_radius {
            (self.reach_reward, true)
        } else {
            match kind {
                RewardKind::Dense => (-self.dense_scale * distance, false),
                RewardKind::Sparse => (0.0, false),
            }
        }
    }

    /// Joint-angle change in radians for an action in [-1, 1]^3 (values outside are clamped).
    pub fn action_to_delta(&self, action: &[f32]) -> [f32; 3] {
        let s = self.max_action_deg.to_radians();
        [0, 1, 2].map(|k| action[k].clamp(-1.0, 1.0) * s)
    }
}

/// A uniformly random configuration in the joint box.
pub fn random_joints(rng: &mut impl Rng) -> [f32; 3] {
    [0; 3].map(|_| rng.random_range(-JOINT_LIMIT..=JOINT_LIMIT))
}

/// A goal: the tip position of a uniformly random configuration (always reachable).
pub fn sample_goal(geom: &ArmGeometry, rng: &mut impl Rng) -> [f32; 3] {
    tip_position(geom, random_joints(rng))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rewards() {
        let t = TaskConfig {
            goal_radius: 0.05,
            dense_scale: 2.0,
            ..Default::default()
        };
        assert_eq!(t.reward(RewardKind::Dense, 0.04), (10.0, true));
        assert_eq!(t.reward(RewardKind::Dense, 0.5), (-1.0, false));
        assert_eq!(t.reward(RewardKind::Sparse, 0.5), (0.0, false));
        assert_eq!(t.reward(RewardKind::Sparse, 0.05), (10.0, true));
    }

    #[test]
    fn actions_scale_and_clamp() {
        let t = TaskConfig::default();
        let d = t.action_to_delta(&[1.0, -2.0, 0.5]);
        assert!((d[0] - 10f32.to_radians()).abs() < 1e-7);
        assert!((d[1] + 10f32.to_radians()).abs() < 1e-7);
        assert!((d[2] - 5f32.to_radians()).abs() < 1e-7);
    }

    #[test]
    fn validation_accepts_each_edge_of_each_range_and_rejects_the_value_beyond() {
        /// A named change to the default config.
        type Case<'a> = (&'a str, &'a dyn Fn(&mut TaskConfig));
        let with = |f: &dyn Fn(&mut TaskConfig)| {
            let mut t = TaskConfig::default();
            f(&mut t);
            t.validate()
        };
        assert_eq!(TaskConfig::default().validate(), Ok(()));
        let ok: [Case; 8] = [
            ("tiny radius", &|t| t.goal_radius = 1e-6),
            ("radius below 1", &|t| t.goal_radius = 0.999),
            ("tiny scale", &|t| t.dense_scale = 1e-6),
            ("negative reach reward", &|t| t.reach_reward = -5.0),
            ("one step", &|t| t.max_steps = 1),
            ("a million steps", &|t| t.max_steps = 1_000_000),
            ("tiny action", &|t| t.max_action_deg = 1e-6),
            ("90 degrees", &|t| t.max_action_deg = 90.0),
        ];
        for (what, f) in ok {
            assert_eq!(with(f), Ok(()), "{what}");
        }
        let bad: [Case; 14] = [
            ("goal_radius", &|t| t.goal_radius = 0.0),
            ("goal_radius", &|t| t.goal_radius = 1.0),
            ("goal_radius", &|t| t.goal_radius = f32::NAN),
            ("dense_scale", &|t| t.dense_scale = 0.0),
            ("dense_scale", &|t| t.dense_scale = f32::INFINITY),
            ("dense_scale", &|t| t.dense_scale = f32::NAN),
            ("reach_reward", &|t| t.reach_reward = f32::INFINITY),
            ("reach_reward", &|t| t.reach_reward = f32::NAN),
            ("max_steps", &|t| t.max_steps = 0),
            ("max_steps", &|t| t.max_steps = 1_000_001),
            ("max_action_deg", &|t| t.max_action_deg = 0.0),
            ("max_action_deg", &|t| t.max_action_deg = 90.001),
            ("max_action_deg", &|t| t.max_action_deg = f32::NAN),
            ("max_action_deg", &|t| t.max_action_deg = -1.0),
        ];
        for (field, f) in bad {
            let e = with(f).unwrap_err();
            assert!(e.starts_with(&format!("{field} = ")), "{field}: {e}");
        }
    }

    #[test]
    fn the_goal_region_includes_its_edge_and_pays_the_configured_rewards() {
        let t = TaskConfig {
            goal_radius: 0.25,
            dense_scale: 3.0,
            reach_reward: 7.5,
            ..Default::default()
        };
        for kind in RewardKind::ALL {
            assert_eq!(t.reward(kind, 0.0), (7.5, true));
            assert_eq!(
                t.reward(kind, 0.25),
                (7.5, true),
                "{kind}: the edge reaches"
            );
            assert!(!t.reward(kind, 0.250_001).1, "{kind}: beyond the edge");
        }
        assert_eq!(t.reward(RewardKind::Dense, 0.5), (-1.5, false));
        assert_eq!(t.reward(RewardKind::Dense, 2.0), (-6.0, false));
        assert_eq!(t.reward(RewardKind::Sparse, 2.0), (0.0, false));
    }

    #[test]
    fn reward_kinds_name_themselves_in_table_order() {
        assert_eq!(RewardKind::ALL, [RewardKind::Dense, RewardKind::Sparse]);
        let names: Vec<_> = RewardKind::ALL.iter().map(|k| k.to_string()).collect();
        assert_eq!(names, ["dense", "sparse"]);
        for k in RewardKind::ALL {
            assert_eq!(k.as_str().parse::<RewardKind>(), Ok(k));
            assert_eq!(k.label(), format!("reward-{k} world"));
        }
    }

    #[test]
    fn random_joints_fill_the_whole_box_independently() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let draws: Vec<[f32; 3]> = (0..2000).map(|_| random_joints(&mut rng)).collect();
        for k in 0..3 {
            let (lo, hi) = draws.iter().fold((f32::MAX, f32::MIN), |(lo, hi), q| {
                (lo.min(q[k]), hi.max(q[k]))
            });
            assert!(
                lo >= -JOINT_LIMIT && hi <= JOINT_LIMIT,
                "joint {k}: [{lo}, {hi}]"
            );
            assert!(
                lo < -0.99 * JOINT_LIMIT && hi > 0.99 * JOINT_LIMIT,
                "joint {k}: [{lo}, {hi}]"
            );
        }
        assert!(draws.iter().all(|q| q[0] != q[1] && q[1] != q[2]));
    }

    #[test]
    fn a_goal_is_the_tip_of_the_joints_drawn_from_the_same_stream() {
        use rand::SeedableRng;
        let geom = ArmGeometry::default();
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut b = a.clone();
        let goals: Vec<[f32; 3]> = (0..50).map(|_| sample_goal(&geom, &mut a)).collect();
        for g in &goals {
            assert_eq!(*g, tip_position(&geom, random_joints(&mut b)));
        }
        assert!(goals.windows(2).all(|w| w[0] != w[1]));
    }

    #[test]
    fn reward_names_parse() {
        assert_eq!("dense".parse::<RewardKind>().unwrap(), RewardKind::Dense);
        let e = "dens".parse::<RewardKind>().unwrap_err();
        assert!(e.contains("dens") && e.contains("sparse"), "{e}");
    }
}
