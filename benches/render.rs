//! Renderer throughput on an arm-like 4-box scene: one frame per submit, and 64 frames per
//! atlas submit (criterion reports frames/s via element throughput).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use sfa_icac::render::arm::arm_boxes;

fn arm_like_boxes(q: [f32; 3]) -> [sfa_icac::render::BoxInstance; 4] {
    arm_boxes(&sfa_icac::sim::ArmGeometry::default(), q)
}
use sfa_icac::render::{BoxInstance, RenderConfig, Renderer};

fn bench_render(c: &mut Criterion) {
    let cfg = RenderConfig::default();
    let mut r = Renderer::new(&cfg).unwrap_or_else(|e| panic!("{e}"));
    eprintln!("{}", r.adapter_summary());
    let poses: Vec<[BoxInstance; 4]> = (0..64)
        .map(|i| {
            let t = i as f32 * 0.05;
            arm_like_boxes([t.sin(), 0.8 * (1.3 * t).cos(), 1.2 * (0.7 * t).sin()])
        })
        .collect();
    let mut group = c.benchmark_group("render");

    let mut one = vec![0u8; r.frame_len()];
    let mut i = 0;
    group.throughput(Throughput::Elements(1));
    group.bench_function("one_frame", |b| {
        b.iter(|| {
            i = (i + 1) % poses.len();
            r.render_one(&poses[i], &mut one).unwrap();
        })
    });

    let frames: Vec<&[BoxInstance]> = poses.iter().map(|p| &p[..]).collect();
    let mut out = vec![0u8; frames.len() * r.frame_len()];
    group.throughput(Throughput::Elements(frames.len() as u64));
    group.bench_function("batch_64", |b| {
        b.iter(|| r.render_batch(&frames, &mut out).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
