//! Joint-angle coverage of a `collect` file: per joint min, max, mean and a 6-bin histogram.
//!
//!     cargo run --release --example frame_stats -- runs/frames.mcap
fn main() -> anyhow::Result<()> {
    for path in std::env::args().skip(1) {
        let log = sfa_icac::log::read_frames(std::path::Path::new(&path))?;
        println!("{path}: {} frames", log.len());
        for k in 0..3 {
            let v: Vec<f32> = log
                .states
                .iter()
                .map(|s| s.joints[k].to_degrees())
                .collect();
            let (lo, hi) = v
                .iter()
                .fold((f32::MAX, f32::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
            let mean = v.iter().sum::<f32>() / v.len() as f32;
            let mut hist = [0usize; 6];
            for x in &v {
                hist[(((x + 90.0) / 30.0) as usize).min(5)] += 1;
            }
            println!(
                "  q{k}: min {lo:7.1} max {hi:7.1} mean {mean:7.1} deg; per 30-degree bin {hist:?}"
            );
        }
    }
    Ok(())
}
