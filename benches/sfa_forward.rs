//! Forward-pass benchmarks of the paper's 64x64 network (weights random: the cost does not
//! depend on their values): one frame at a time on one thread, and batched (`forward_batch`,
//! all rayon threads), for `share_weights` = true (default) and false.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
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

criterion_group!(benches, bench);
criterion_main!(benches);
