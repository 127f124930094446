//! How much of the joint box a `train-agent` run explored, and whether its intrinsic reward
//! followed new poses. From the `/step` records (joint angles after each step, intrinsic reward):
//! - coverage: distinct 10-degree joint cells (18^3 = 5,832 in the joint box) visited by
//!   episodes 100, 300 and the end;
//! - novelty correlation: Pearson correlation, per step, of the intrinsic reward with how new
//!   the pose was, `1 / sqrt(1 + earlier visits of its cell)`, over the first 50,000 steps and
//!   the rest (ICAC only; 0 for CACLA).
//!
//! Used by docs/EXPERIMENTS.md "When the intrinsic reward helps: exploration noise".
//!
//!     cargo run --release --example exploration -- runs/icac_sparse_s0.mcap ...
use sfa_icac::eval::stats::pearson;
use sfa_icac::log::{LogFile, StepRecord, TOPIC_STEP};

/// Cell width: 10 degrees, the largest action.
const CELL_DEG: f32 = 10.0;
/// Cells per joint over [-pi/2, pi/2].
const CELLS: usize = 18;
/// Where the correlation is split: the early, exploring part of a run and the rest.
const EARLY_STEPS: usize = 50_000;

fn cell(q: &[f32; 3]) -> usize {
    q.iter().fold(0, |acc, &x| {
        let c = ((x + std::f32::consts::FRAC_PI_2) / CELL_DEG.to_radians()).floor() as isize;
        acc * CELLS + c.clamp(0, CELLS as isize - 1) as usize
    })
}

fn main() -> anyhow::Result<()> {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(!paths.is_empty(), "usage: exploration LOG.mcap ...");
    println!(
        "log  cells@ep100  cells@ep300  cells@end  steps  corr(intrinsic, novelty) early / late"
    );
    for path in &paths {
        let file = LogFile::open(std::path::Path::new(path))?;
        let (mut steps, mut unreadable): (Vec<StepRecord>, usize) = (Vec::new(), 0);
        file.for_each_message(|topic, _, data| {
            if topic == TOPIC_STEP {
                match serde_json::from_slice(data) {
                    Ok(s) => steps.push(s),
                    Err(_) => unreadable += 1,
                }
            }
            Ok(())
        })?;
        anyhow::ensure!(
            unreadable == 0,
            "{path}: {unreadable} unreadable /step records"
        );
        anyhow::ensure!(
            !steps.is_empty(),
            "{path}: no /step records (was it run with agent.log_steps = false?)"
        );
        let mut visits = vec![0u32; CELLS * CELLS * CELLS];
        let (mut distinct, mut at) = (0usize, [None, None]);
        let (mut intrinsic, mut novelty) = (Vec::new(), Vec::new());
        for s in &steps {
            for (k, ep) in [100u64, 300].iter().enumerate() {
                if s.episode >= *ep && at[k].is_none() {
                    at[k] = Some(distinct);
                }
            }
            let c = cell(&s.joints);
            novelty.push(1.0 / (1.0 + f64::from(visits[c])).sqrt());
            intrinsic.push(f64::from(s.intrinsic));
            if visits[c] == 0 {
                distinct += 1;
            }
            visits[c] += 1;
        }
        let split = EARLY_STEPS.min(steps.len());
        let show = |v: Option<usize>| v.map_or("-".to_string(), |v| v.to_string());
        // undefined when the intrinsic reward is constant (CACLA, the random agent)
        let corr = |r: Option<f64>| r.map_or("-".to_string(), |r| format!("{r:.3}"));
        println!(
            "{path}  {}  {}  {}  {}  {} / {}",
            show(at[0]),
            show(at[1]),
            distinct,
            steps.len(),
            corr(pearson(&intrinsic[..split], &novelty[..split])),
            corr(pearson(&intrinsic[split..], &novelty[split..])),
        );
    }
    Ok(())
}
