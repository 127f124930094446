//! Forward-pass benchmarks of the paper's 64x64 network (weights random: the cost does not
//! depend on their values): one frame at a time on one thread, and batched (`forward_batch`,
//! all rayon threads), for `share_weights` = true (default) and false; and one node stage's
//! product `W x + b` at the paper's sizes, through `sfa::gemm::linear` and through nalgebra's
//! `gemm` (matrixmultiply, which packs both operands at every call), which give the same bits.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::{DMatrix, DVector};
use sfa_icac::sfa::synth::stick_figure;
use sfa_icac::sfa::{SfaConfig, SfaForward, SfaNetwork};

fn bench(c: &mut Criterion) {
    let data = stick_figure(64, 64, &[256], 1);
    for shared in [true, false] {
        let mut cfg = SfaConfig::default();
        for l in &mut cfg.layers {
            l.share_weights = shared;
        }
        let net = SfaNetwork::with_random_weights(&cfg, 1).expect("net");
        let tag = if shared { "shared" } else { "unshared" };
        let mut g = c.benchmark_group(format!("sfa_forward_{tag}"));
        g.sample_size(20);
        g.throughput(Throughput::Elements(1));
        let mut fw = SfaForward::new(&net);
        let mut out = vec![0.0f32; 16];
        let mut i = 0;
        g.bench_function("single_frame", |b| {
            b.iter(|| {
                let f = &data.pixels[(i % 256) * 4096..(i % 256 + 1) * 4096];
                fw.forward(&net, f, &mut out);
                i += 1;
            })
        });
        g.throughput(Throughput::Elements(256));
        let mut outs = vec![0.0f32; 256 * 16];
        g.bench_function("batch_256", |b| {
            b.iter(|| net.forward_batch(&data.pixels, &mut outs).expect("batch"))
        });
        g.finish();
    }
}

/// `W x + b` for layer 1's stages (32 x 64 and 32 x 560, 225 positions, and the 50 that a
/// memo leaves to compute on a typical frame) and layer 2's first (32 x 1152, 16 positions).
fn linear(c: &mut Criterion) {
    let mut g = c.benchmark_group("sfa_linear");
    g.sample_size(20);
    for (m, k, n) in [(32, 64, 225), (32, 560, 225), (32, 560, 50), (32, 1152, 16)] {
        let w = DMatrix::from_fn(m, k, |i, j| ((i * 7 + j * 3) % 11) as f32 * 0.01 - 0.05);
        let b = DVector::from_fn(m, |i, _| i as f32 * 0.001);
        let x = DMatrix::from_fn(k, n, |i, j| ((i + 5 * j) % 13) as f32 * 0.1 - 0.6);
        let mut y = DMatrix::zeros(m, n);
        // Multiply-adds per call.
        g.throughput(Throughput::Elements((m * k * n) as u64));
        let shape = format!("{m}x{k} by {n}");
        // Without AVX-512 the product is left to nalgebra (the module's comment): nothing of
        // ours to time.
        if sfa_icac::sfa::gemm::linear(&w, &b, &x, n, &mut y) {
            g.bench_function(format!("{shape}, sfa::gemm::linear"), |bch| {
                bch.iter(|| sfa_icac::sfa::gemm::linear(&w, &b, &x, n, &mut y))
            });
        } else {
            eprintln!("{shape}: this CPU has no AVX-512, sfa::gemm::linear declines");
        }
        g.bench_function(format!("{shape}, nalgebra gemm"), |bch| {
            bch.iter(|| {
                y.gemm(1.0, &w, &x, 0.0);
                for mut col in y.column_iter_mut() {
                    col += &b;
                }
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench, linear);
criterion_main!(benches);
