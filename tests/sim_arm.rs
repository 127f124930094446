//! The rapier arm against its analytic model: forward kinematics, settling, the joint box.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sfa_icac::sim::{tip_position, Arm, ArmGeometry, SimConfig, JOINT_LIMIT};
use sfa_icac::task::random_joints;

fn arm() -> Arm {
    Arm::new(&ArmGeometry::default(), &SimConfig::default()).unwrap()
}

#[test]
fn analytic_fk_matches_rapier_tip_on_1000_configurations() {
    let geom = ArmGeometry::default();
    let mut arm = arm();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst = 0.0f32;
    for _ in 0..1000 {
        arm.reset_to(random_joints(&mut rng)).unwrap();
        // Compare at the measured angles: this checks the model, not the motor.
        let fk = tip_position(&geom, arm.joints());
        let tip = arm.tip();
        let err = (0..3).map(|k| (fk[k] - tip[k]).powi(2)).sum::<f32>().sqrt();
        worst = worst.max(err);
    }
    assert!(worst < 1e-4, "worst FK error {worst} m");
}

#[test]
fn ten_degree_moves_settle_within_a_tenth_of_a_degree_and_stay() {
    let mut arm = arm();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let tol = 0.1f32.to_radians();
    for _ in 0..200 {
        // Start well inside the box so the +-10 degree move is never clamped.
        let start = random_joints(&mut rng).map(|v| v * 0.8);
        arm.reset_to(start).unwrap();
        let delta = [0; 3].map(|_| if rng.random::<bool>() { 10f32 } else { -10.0 }.to_radians());
        let out = arm.step(delta).unwrap();
        assert!(out.settled, "not settled after {} substeps", out.substeps);
        let target = arm.target();
        for k in 0..3 {
            assert!((target[k] - start[k] - delta[k]).abs() < 1e-5);
        }
        // Keep holding the target: the arm must not drift away after the step ends.
        for _ in 0..10 {
            arm.move_to(target).unwrap();
            let q = arm.joints();
            for k in 0..3 {
                assert!(
                    (q[k] - target[k]).abs() <= tol,
                    "joint {k}: {} vs {}",
                    q[k],
                    target[k]
                );
            }
        }
    }
}

#[test]
fn joints_never_leave_the_box_when_pushed_at_the_limit() {
    let mut arm = arm();
    let push = 10f32.to_radians();
    let mut worst = 0.0f32;
    for dir in [1.0f32, -1.0, 1.0] {
        for _ in 0..40 {
            arm.step([dir * push, dir * push, -dir * push]).unwrap();
            let t = arm.target();
            assert!(
                t.iter().all(|v| v.abs() <= JOINT_LIMIT),
                "target left the box: {t:?}"
            );
            for v in arm.joints() {
                worst = worst.max(v.abs());
            }
        }
    }
    // The measured angle may sit within the settle tolerance of a target at the limit, never
    // further out (rapier alone lets a stiff motor push a joint to ~103 degrees).
    assert!(
        worst <= JOINT_LIMIT + 1e-3,
        "a joint reached {} degrees",
        worst.to_degrees()
    );
    assert!(
        worst >= JOINT_LIMIT - 0.1f32.to_radians(),
        "the limit was never reached: {worst}"
    );
}

#[test]
fn simulation_is_deterministic() {
    let run = || {
        let mut a = arm();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..100 {
            let d = [0; 3].map(|_| rng.random_range(-0.17f32..0.17));
            a.step(d).unwrap();
        }
        (a.joints(), a.tip())
    };
    assert_eq!(run(), run());
}

#[test]
fn random_walk_steps_settle_in_few_substeps() {
    // The paper-size walk takes 50,000 such steps: settling must be quick and reliable.
    let mut arm = arm();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut total, mut worst, n) = (0usize, 0usize, 2000);
    for _ in 0..n {
        let d = [0; 3].map(|_| rng.random_range(-10f32..=10.0).to_radians());
        let out = arm.step(d).unwrap();
        assert!(out.settled);
        total += out.substeps;
        worst = worst.max(out.substeps);
    }
    let mean = total as f64 / n as f64;
    eprintln!("substeps per 10-degree step: mean {mean:.2}, worst {worst}");
    assert!(mean < 8.0, "mean substeps {mean}");
}
