//! One agent step (act + learn, including the batch-1000 critic update, and for ICAC the ITM
//! and forward-model update) with a replay buffer pre-filled with 100k transitions.
//!
//! Beside it, the replay sampling alone (1,000 transitions gathered and transposed), from one
//! buffer and from 8 in turn (as in a lock-step group of 8 runs, whose buffers do not fit the
//! caches together).
//!
//! Run: `cargo bench --bench agent_step`. The observation stream imitates the real one: a
//! 3-DoF arm random walk (+-10 degrees per joint per step, joints in +-90 degrees) mapped to 16
//! smooth unit-variance "slow features", followed by a fixed goal xyz (19 floats).

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sfa_icac::agent::replay::MiniBatch;
use sfa_icac::agent::{
    Agent, Cacla, CaclaConfig, Icac, IcacConfig, ItmConfig, ReplayBuffer, Transition,
};

const OBS: usize = 19;
const STATE: usize = 16;
const ACT: usize = 3;

/// Arm joint random walk and its 16 slow features.
struct FakeArm {
    q: [f32; 3],
    freq: [[f32; 3]; STATE],
    phase: [f32; STATE],
}

impl FakeArm {
    fn new(rng: &mut ChaCha8Rng) -> Self {
        let mut freq = [[0.0; 3]; STATE];
        let mut phase = [0.0; STATE];
        for (k, f) in freq.iter_mut().enumerate() {
            // low "harmonics" first, like SFA's slowest-first ordering
            let h = 1.0 + (k / 3) as f32 * 0.5;
            *f = [
                rng.random_range(-1.0..1.0) * h,
                rng.random_range(-1.0..1.0) * h,
                rng.random_range(-1.0..1.0) * h,
            ];
            phase[k] = rng.random_range(0.0..std::f32::consts::TAU);
        }
        FakeArm {
            q: [0.0; 3],
            freq,
            phase,
        }
    }

    fn observe(&self, obs: &mut [f32; OBS]) {
        for ((o, f), p) in obs.iter_mut().zip(&self.freq).zip(&self.phase) {
            let arg = f[0] * self.q[0] + f[1] * self.q[1] + f[2] * self.q[2] + p;
            *o = std::f32::consts::SQRT_2 * arg.cos(); // unit variance
        }
        obs[16..].copy_from_slice(&[0.3, -0.2, 0.5]);
    }

    fn step(&mut self, a: &[f32]) {
        let max = 10f32.to_radians();
        for (q, &ai) in self.q.iter_mut().zip(a) {
            *q = (*q + ai * max).clamp(-std::f32::consts::FRAC_PI_2, std::f32::consts::FRAC_PI_2);
        }
    }
}

fn fill_replay(replay: &mut ReplayBuffer, arm: &mut FakeArm, rng: &mut ChaCha8Rng, n: usize) {
    let mut obs = [0.0f32; OBS];
    let mut next = [0.0f32; OBS];
    for _ in 0..n {
        let a: [f32; ACT] = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ];
        arm.observe(&mut obs);
        arm.step(&a);
        arm.observe(&mut next);
        replay
            .push(&Transition {
                obs: &obs,
                action: &a,
                reward: -rng.random_range(0.0..1.0f32),
                next_obs: &next,
                terminal: false,
            })
            .unwrap();
    }
}

/// One act + learn step.
fn step<A: Agent>(agent: &mut A, arm: &mut FakeArm) {
    let mut obs = [0.0f32; OBS];
    let mut next = [0.0f32; OBS];
    let mut a = [0.0f32; ACT];
    arm.observe(&mut obs);
    agent.act(&obs, &mut a);
    arm.step(&a);
    arm.observe(&mut next);
    agent
        .learn(&Transition {
            obs: &obs,
            action: &a,
            reward: -0.5,
            next_obs: &next,
            terminal: false,
        })
        .unwrap();
}

fn bench(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut arm = FakeArm::new(&mut rng);

    // The sampling alone: 8 buffers of 100k (~17 MB each), one minibatch of 1,000 from each.
    let mut buffers: Vec<ReplayBuffer> = (0..8)
        .map(|_| {
            let mut r = ReplayBuffer::new(OBS, ACT, 1_000_000).unwrap();
            fill_replay(&mut r, &mut arm, &mut rng, 100_000);
            r
        })
        .collect();
    let mut mb = MiniBatch::with_capacity(OBS, ACT, 1000);
    c.bench_function("replay sample (100k, batch 1000)", |b| {
        b.iter(|| buffers[0].sample(1000, &mut rng, &mut mb))
    });
    c.bench_function(
        "replay sample, 8 buffers in turn (100k each, batch 1000)",
        |b| {
            b.iter(|| {
                for r in buffers.iter_mut() {
                    r.sample(1000, &mut rng, &mut mb);
                }
            })
        },
    );
    drop(buffers);

    let mut cacla = Cacla::new(OBS, ACT, &CaclaConfig::default(), 1).unwrap();
    fill_replay(cacla.replay_mut(), &mut arm, &mut rng, 100_000);
    c.bench_function("cacla act+learn (replay 100k, batch 1000)", |b| {
        b.iter(|| step(&mut cacla, &mut arm))
    });

    // the same with the CACLA rule also applied to the replayed minibatch (off by default)
    let replay_cfg = CaclaConfig {
        actor_replay: true,
        ..CaclaConfig::default()
    };
    let mut cacla_ar = Cacla::new(OBS, ACT, &replay_cfg, 1).unwrap();
    fill_replay(cacla_ar.replay_mut(), &mut arm, &mut rng, 100_000);
    c.bench_function(
        "cacla act+learn, actor_replay (replay 100k, batch 1000)",
        |b| b.iter(|| step(&mut cacla_ar, &mut arm)),
    );

    let mut icac = Icac::new(
        OBS,
        ACT,
        STATE,
        &CaclaConfig::default(),
        &ItmConfig::default(),
        &IcacConfig::default(),
        2,
    )
    .unwrap();
    fill_replay(icac.cacla_mut().replay_mut(), &mut arm, &mut rng, 100_000);
    // grow the ITM to a realistic size: 10k random-action steps (~100 nodes with the defaults)
    let mut obs = [0.0f32; OBS];
    let mut next = [0.0f32; OBS];
    for _ in 0..10_000 {
        let a: [f32; ACT] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        arm.observe(&mut obs);
        arm.step(&a);
        arm.observe(&mut next);
        icac.learn(&Transition {
            obs: &obs,
            action: &a,
            reward: -0.5,
            next_obs: &next,
            terminal: false,
        })
        .unwrap();
    }
    eprintln!(
        "icac: {} ITM nodes after 10k warm-up steps",
        icac.itm().len()
    );
    c.bench_function("icac act+learn (replay 100k, batch 1000)", |b| {
        b.iter(|| step(&mut icac, &mut arm))
    });
    eprintln!("icac: {} ITM nodes at the end", icac.itm().len());
}

criterion_group!(benches, bench);
criterion_main!(benches);
