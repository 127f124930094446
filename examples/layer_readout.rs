//! Where the joint information is lost: R^2 of a least-squares linear readout of each joint
//! angle's sin and cos from the outputs of every layer of a trained SFA network (fitted on the
//! training frames, scored on the held-out frames), plus the raw pixels' readout for scale.
//!
//!     cargo run --release --example layer_readout -- runs/sfa.model runs/frames.mcap runs/frames_heldout.mcap
//!
//! Layers with more than MAX_DIMS outputs (layer 1: 15x15x32 = 7,200) are skipped: a
//! least-squares fit of that many values on 10,000 frames would overfit.
use nalgebra::DMatrix;
use sfa_icac::log::{read_frames, FrameLog};
use sfa_icac::sfa::{metrics, SfaForward, SfaNetwork};
use std::path::Path;

const MAX_DIMS: usize = 1200;

/// The readout targets of every `every`-th frame.
fn targets(log: &FrameLog, every: usize) -> DMatrix<f64> {
    let joints: Vec<[f32; 3]> = log.states.iter().step_by(every).map(|s| s.joints).collect();
    metrics::joint_sin_cos(&joints)
}

/// Per frame, the outputs of every layer with at most MAX_DIMS of them (others: no columns).
fn layer_outputs(net: &SfaNetwork, log: &FrameLog, every: usize) -> Vec<DMatrix<f64>> {
    let layers = net.geometry().len();
    let fl = log.width * log.height;
    let idx: Vec<usize> = (0..log.len()).step_by(every).collect();
    let mut fwd = SfaForward::new(net);
    let mut out = vec![0.0f32; net.output_dim()];
    let mut rows: Vec<Vec<Vec<f64>>> = vec![Vec::new(); layers];
    for &i in &idx {
        fwd.forward(net, &log.pixels[i * fl..(i + 1) * fl], &mut out);
        for (l, r) in rows.iter_mut().enumerate() {
            let y = fwd.layer_output(l);
            let keep = if y.len() <= MAX_DIMS { y.len() } else { 0 };
            r.push(y[..keep].iter().map(|v| f64::from(*v)).collect());
        }
    }
    rows.into_iter()
        .map(|r| {
            let d = r[0].len();
            DMatrix::from_fn(r.len(), d, |i, j| r[i][j])
        })
        .collect()
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(args.len() == 3, "usage: layer_readout MODEL FRAMES HELDOUT");
    let (net, _) = SfaNetwork::load(Path::new(&args[0]))?;
    let train = read_frames(Path::new(&args[1]))?;
    let held = read_frames(Path::new(&args[2]))?;
    // Every 5th training frame: 10,000 rows for up to 1,200 columns.
    let (te, he) = (5, 1);
    let xt = layer_outputs(&net, &train, te);
    let xh = layer_outputs(&net, &held, he);
    let yt = targets(&train, te);
    let yh = targets(&held, he);
    println!("R^2 on held-out frames: sin q0, cos q0, sin q1, cos q1, sin q2, cos q2");
    for l in 0..xt.len() {
        if xt[l].ncols() == 0 {
            println!("layer {}: more than {MAX_DIMS} values, skipped", l + 1);
            continue;
        }
        let r2 = metrics::linear_readout_r2(&xt[l], &yt, &xh[l], &yh)?;
        let s: Vec<String> = r2.iter().map(|v| format!("{v:5.2}")).collect();
        println!(
            "layer {} ({:4} values): {}",
            l + 1,
            xt[l].ncols(),
            s.join("  ")
        );
    }
    Ok(())
}
