//! The kinematic oracle (`sim::oracle`) against hand cases and brute force: every answer comes
//! with a configuration that really reaches the goal in that many steps, and a grid search of
//! the configurations one step fewer allows never finds one that reaches it.

use rand::{Rng, SeedableRng};
use sfa_icac::sim::oracle::oracle_steps;
use sfa_icac::sim::{distance, tip_position, ArmGeometry, JOINT_LIMIT};

const STEP: f32 = 10.0 * std::f32::consts::PI / 180.0;

/// Whether some point of a grid of `per_side` points a joint over the box of `n` steps from
/// `start` puts the tip within `radius` of `goal`.
fn grid_reaches(
    geom: &ArmGeometry,
    start: [f32; 3],
    goal: [f32; 3],
    radius: f32,
    n: u32,
    per_side: usize,
) -> bool {
    let m = n as f32 * STEP;
    let axis = |k: usize| -> Vec<f32> {
        let (lo, hi) = (
            (start[k] - m).max(-JOINT_LIMIT),
            (start[k] + m).min(JOINT_LIMIT),
        );
        (0..per_side)
            .map(|i| lo + (hi - lo) * i as f32 / (per_side - 1).max(1) as f32)
            .collect()
    };
    let (a, b, c) = (axis(0), axis(1), axis(2));
    a.iter().any(|&x| {
        b.iter().any(|&y| {
            c.iter()
                .any(|&z| distance(tip_position(geom, [x, y, z]), goal) <= radius)
        })
    })
}

#[test]
fn hand_cases() {
    let g = ArmGeometry::default();
    let zero = [0.0; 3];
    // The goal at the start: one step (the goal is checked after a step).
    assert_eq!(
        oracle_steps(&g, zero, tip_position(&g, zero), 0.01, STEP, 100)
            .unwrap()
            .0,
        1
    );
    // The shoulder 25 degrees over, arm straight: only q = (*, 25, 0) is that far out, so it
    // takes ceil(25 / 10) = 3 steps.
    let q = [0.0, 25f32.to_radians(), 0.0];
    let (n, w) = oracle_steps(&g, zero, tip_position(&g, q), 1e-3, STEP, 100).unwrap();
    assert_eq!(n, 3);
    assert!(distance(tip_position(&g, w), tip_position(&g, q)) <= 1e-3);
    // Not within 2 steps.
    assert_eq!(
        oracle_steps(&g, zero, tip_position(&g, q), 1e-3, STEP, 2),
        None
    );
    // A point no configuration reaches (beyond the reach), and bad numbers: none, no panic.
    assert_eq!(
        oracle_steps(&g, zero, [5.0, 0.0, 0.4], 0.1, STEP, 1000),
        None
    );
    assert_eq!(
        oracle_steps(&g, [f32::NAN; 3], [0.0; 3], 0.1, STEP, 10),
        None
    );
    assert_eq!(
        oracle_steps(&g, zero, [0.0; 3], f32::INFINITY, STEP, 10),
        None
    );
    // A joint box edge: from the limit, the yaw cannot go further.
    let edge = [JOINT_LIMIT, 0.5, 0.3];
    assert_eq!(
        oracle_steps(&g, edge, tip_position(&g, edge), 0.01, STEP, 5)
            .unwrap()
            .0,
        1
    );
}

#[test]
fn every_answer_is_reachable_in_that_many_steps_and_not_in_one_fewer() {
    let g = ArmGeometry::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2018);
    let (mut agree, mut cases) = (0, 0);
    for case in 0..60 {
        let mut draw = || [0; 3].map(|_| rng.random_range(-JOINT_LIMIT..=JOINT_LIMIT));
        let start = if case % 3 == 0 { [0.0; 3] } else { draw() };
        let goal = tip_position(&g, draw());
        let radius = [0.33, 0.1, 0.03][case % 3];
        let (n, w) = oracle_steps(&g, start, goal, radius, STEP, 1000).expect("a goal is a tip");
        // Sound: the witness is in the box of n steps and reaches the goal.
        for k in 0..3 {
            assert!(w[k].abs() <= JOINT_LIMIT + 1e-6, "case {case}: {w:?}");
            assert!(
                (w[k] - start[k]).abs() <= n as f32 * STEP + 1e-5,
                "case {case}: {w:?} from {start:?} in {n}"
            );
        }
        assert!(
            distance(tip_position(&g, w), goal) <= radius + 1e-6,
            "case {case}"
        );
        // Minimal: no point of a grid over the box of n - 1 steps reaches it.
        if n > 1 {
            assert!(
                !grid_reaches(&g, start, goal, radius, n - 1, 41),
                "case {case}: reachable in {}",
                n - 1
            );
        }
        // Tight: a grid over the box of n steps mostly finds a point too.
        cases += 1;
        agree += usize::from(grid_reaches(&g, start, goal, radius, n, 41));
    }
    eprintln!("the grid found a point in the oracle's box in {agree} of {cases} cases");
    assert!(
        agree * 10 >= cases * 8,
        "the grid found the oracle's n in only {agree} of {cases}"
    );
}

#[test]
fn a_goal_on_the_radius_around_the_start_is_found_in_one_step() {
    // A paper run's seed 22, episode 463 (start zero, goal_radius 0.33): the start's tip is
    // 0.330 m from the goal, so the boxes around it straddle the sphere of the radius; one move
    // (yaw +10 degrees, the others a little back) reaches 0.3268 m, and the agents did it in
    // one and two steps. A depth-first search spent its whole box budget on the sphere and
    // answered None for every step count.
    let g = ArmGeometry::default();
    let goal = [0.001_037_306, -0.239_330_74, 0.771_847_5];
    let q1 = [0.174_532_92, -0.053_563_51, -0.050_326_634];
    assert!(distance(tip_position(&g, q1), goal) < 0.33);
    let (n, w) = oracle_steps(&g, [0.0; 3], goal, 0.33, STEP, 1000).expect("reachable");
    assert_eq!(n, 1);
    assert!(distance(tip_position(&g, w), goal) <= 0.33);
}
