//! One agent step of the arm: a random move of up to 10 degrees per joint, settled by rapier.
use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use sfa_icac::sim::{Arm, ArmGeometry, SimConfig};

fn arm_step(c: &mut Criterion) {
    let mut arm = Arm::new(&ArmGeometry::default(), &SimConfig::default()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    c.bench_function("sim/arm_step_10deg", |b| {
        b.iter(|| {
            let d = [0; 3].map(|_| rng.random_range(-10f32..=10.0).to_radians());
            arm.step(d).unwrap()
        })
    });
    c.bench_function("sim/arm_step_1deg", |b| {
        b.iter(|| {
            let d = [0; 3].map(|_| rng.random_range(-1f32..=1.0).to_radians());
            arm.step(d).unwrap()
        })
    });
}

criterion_group!(benches, arm_step);
criterion_main!(benches);
