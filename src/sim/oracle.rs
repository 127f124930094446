//! sim::oracle: the kinematic oracle, the fewest steps in which any policy could reach a goal.
//!
//! Each step moves every joint by at most `max_step` radians (the task's action clamp, 10
//! degrees), inside the joint box. So after `n` steps from `start` the arm can be at exactly
//! the configurations of the box `B_n = {q : |q_j - start_j| <= n max_step, |q_j| <= pi/2}`
//! (every point of it in exactly `n` steps: move each joint by `(q_j - start_j) / n` a step).
//! The oracle is the smallest `n >= 1` for which some `q` in `B_n` puts the tip within `radius`
//! of the goal (the goal is checked after each step, as in the environment).
//!
//! Whether `B_n` holds such a `q` is decided by branch and bound on the forward kinematics
//! ([`tip_position`]), with the bound `|tip(q) - tip(c)| <= sum_j L_j |q_j - c_j|`, where `L_j`
//! bounds the tip's speed about joint `j`: the shoulder-to-tip distance (at most the reach) for
//! the yaw and the shoulder, the forearm for the elbow. A box is kept when its centre is within
//! `radius` (a witness), dropped when even its bound cannot get there, and split otherwise; the
//! answer is exact up to [`TOLERANCE`] metres. This ignores the dynamics (the motors settle to
//! within ~0.02 degrees of their targets, see `SimConfig`).

use super::kinematics::{tip_position, ArmGeometry};
use super::JOINT_LIMIT;

/// Boxes are split until the bound and the centre's distance differ by less than this many
/// metres; a goal within it of the radius's edge counts as not reached (1 um).
pub const TOLERANCE: f64 = 1e-6;

/// Most boxes one decision may examine; past it the box is taken as not reaching (a cap
/// that keeps any input from running long; never reached in the tests' 2,000 random cases).
const MAX_BOXES: usize = 200_000;

/// A box of the search, ordered by its bound: the smallest lower bound on the tip's distance to
/// the goal first.
struct Candidate {
    bound: f64,
    center: [f64; 3],
    half: [f64; 3],
}

impl PartialEq for Candidate {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == std::cmp::Ordering::Equal
    }
}
impl Eq for Candidate {}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Candidate {
    /// Reversed, so that `BinaryHeap` (a max-heap) pops the smallest bound.
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.bound.total_cmp(&self.bound)
    }
}

/// Whether some configuration within `half[j]` of `center[j]` (per joint) puts the tip within
/// `radius` of `goal`; with it, the configuration found.
///
/// Best-first: the box with the smallest lower bound is split next. (Depth-first, as before,
/// could spend the whole box budget on the boxes along the sphere of `radius` around the goal,
/// which can be neither kept nor dropped until they are tiny, and answer "no" for a goal that
/// one move reaches: a paper run's seed 22, episode 463.)
fn reaches(
    geom: &ArmGeometry,
    center: [f64; 3],
    half: [f64; 3],
    goal: [f32; 3],
    radius: f64,
    max_boxes: usize,
) -> Option<[f32; 3]> {
    let reach = f64::from(geom.upper_arm_length + geom.forearm_length);
    let speed = [reach, reach, f64::from(geom.forearm_length)];
    // Evaluates a box: its centre if that reaches the goal, else the box to split with its
    // lower bound, unless even the bound cannot get there (or the box is below the tolerance).
    let examine = |c: [f64; 3], h: [f64; 3]| -> Result<Option<Candidate>, [f32; 3]> {
        let q = c.map(|v| v as f32);
        let tip = tip_position(geom, q);
        let d = (0..3)
            .map(|k| (f64::from(tip[k]) - f64::from(goal[k])).powi(2))
            .sum::<f64>()
            .sqrt();
        if d <= radius {
            return Err(q);
        }
        let spread: f64 = (0..3).map(|k| speed[k] * h[k]).sum();
        if d - spread > radius || spread < TOLERANCE {
            return Ok(None);
        }
        Ok(Some(Candidate {
            bound: d - spread,
            center: c,
            half: h,
        }))
    };
    let mut heap = std::collections::BinaryHeap::new();
    let mut seen = 1;
    match examine(center, half) {
        Err(q) => return Some(q),
        Ok(first) => heap.extend(first),
    }
    while let Some(Candidate {
        center: c, half: h, ..
    }) = heap.pop()
    {
        // Split the joint that moves the tip most across the box.
        let k = (0..3)
            .max_by(|&a, &b| (speed[a] * h[a]).total_cmp(&(speed[b] * h[b])))
            .expect("three joints");
        let mut hh = h;
        hh[k] = h[k] / 2.0;
        for s in [-1.0, 1.0] {
            seen += 1;
            if seen > max_boxes {
                return None;
            }
            let mut cc = c;
            cc[k] = c[k] + s * hh[k];
            match examine(cc, hh) {
                Err(q) => return Some(q),
                Ok(next) => heap.extend(next),
            }
        }
    }
    None
}

/// The fewest steps (at least 1, at most `max_steps`) after which some policy has the tip
/// within `radius` of `goal`, starting at `start`, each joint moving at most `max_step`
/// radians a step; `None` if no `n <= max_steps` does (or the inputs are not finite). With it,
/// a configuration that does it in that many steps.
pub fn oracle_steps(
    geom: &ArmGeometry,
    start: [f32; 3],
    goal: [f32; 3],
    radius: f32,
    max_step: f32,
    max_steps: usize,
) -> Option<(u32, [f32; 3])> {
    let finite = start.iter().chain(&goal).all(|v| v.is_finite());
    if !(finite && radius.is_finite() && max_step.is_finite() && max_step >= 0.0) {
        return None;
    }
    let limit = f64::from(JOINT_LIMIT);
    let s = start.map(|v| f64::from(v).clamp(-limit, limit));
    // Every joint crosses its whole range in this many steps; more never help.
    let full = if max_step > 0.0 {
        (2.0 * limit / f64::from(max_step)).ceil() as usize
    } else {
        1
    };
    for n in 1..=max_steps.min(full.max(1)) {
        let m = n as f64 * f64::from(max_step);
        let lo = s.map(|v| (v - m).max(-limit));
        let hi = s.map(|v| (v + m).min(limit));
        let center = [0, 1, 2].map(|k| (lo[k] + hi[k]) / 2.0);
        let half = [0, 1, 2].map(|k| (hi[k] - lo[k]) / 2.0);
        if let Some(q) = reaches(geom, center, half, goal, f64::from(radius), MAX_BOXES) {
            return Some((n as u32, q));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_box_cap_stops_a_search_but_not_one_that_ends_at_the_first_box() {
        let g = ArmGeometry::default();
        let q = [0.3f32, 0.5, -0.4];
        let goal = tip_position(&g, q);
        let c = q.map(f64::from);
        // The first box's centre is the answer: found within a cap of one box.
        assert!(reaches(&g, c, [0.2; 3], goal, 0.01, 1).is_some());
        // The centre is off, so the box must be split: a cap of one box gives up, a larger
        // one finds it.
        let off = [c[0] + 0.15, c[1] - 0.15, c[2] + 0.15];
        assert!(reaches(&g, off, [0.2; 3], goal, 0.01, 1).is_none());
        assert!(reaches(&g, off, [0.2; 3], goal, 0.01, MAX_BOXES).is_some());
    }
}
