//! SFA training's inner step: one chunk of samples into the moment accumulators
//! ([`Moments::add_block`]), at the shape that dominates training the paper's network: layer
//! 1's quadratic stage (560 expanded dimensions), one position over a chunk of 1,024 frames
//! (`sfa.chunk_frames`), with the 1,024 derivative pairs. Layer 1 makes 225 positions x 49
//! chunks of these from 50,000 frames. One thread (the training runs 8 of them in parallel).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use sfa_icac::sfa::linear::Moments;

fn bench(c: &mut Criterion) {
    let (d, n) = (560, 1024);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let x = DMatrix::<f32>::from_fn(d, n + 1, |_, _| rng.random_range(-1.0..1.0));
    let pairs: Vec<usize> = (0..n).collect();
    let mut g = c.benchmark_group("sfa_train");
    g.sample_size(20);
    g.throughput(Throughput::Elements(n as u64));
    let mut m = Moments::new(d);
    g.bench_function(
        "moments add_block (560 dims, 1024 samples and pairs)",
        |b| b.iter(|| m.add_block(&x, n, &pairs)),
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
