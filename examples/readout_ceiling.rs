//! How well *any* function of the image can read out each joint angle's sin and cos: the
//! ceiling of `train-sfa`'s readout R^2.
//!
//!     cargo run --release --example readout_ceiling -- runs/frames.mcap runs/frames_heldout.mcap [DEGREE]
//!
//! The arm's images do not determine its joint angles everywhere. The square links and base are
//! symmetric under a half turn, so the pose (q0, q1, q2) and the pose (q0 - pi, -q1, -q2) are the
//! same picture; at the yaw limit q0 = +-pi/2 both lie in the joint box, and e.g.
//! (pi/2, 0.5, 0.3) and (-pi/2, -0.5, -0.3) render byte-identical frames (a test in
//! tests/render_frames.rs checks it). sin q0, sin q1 and sin q2 flip sign across that seam, so no
//! continuous function of the image, slow feature or not, reproduces them there.
//!
//! This example fits, on the training walk, a least-squares readout of the six targets from a
//! rich set of smooth functions of what the image shows: all monomials up to degree DEGREE of
//! the 3-D positions of the upper arm's centre and of the tip and of (cos 4 q0, sin 4 q0) (the
//! base column's visible quarter-turn symmetric shading), and scores it on the held-out walk. As
//! a check, the same fit from the joint angles' own sin and cos gives R^2 = 1.
//!
//! Last, "ideal SFA": linear SFA on those smooth image-determined functions along the training
//! walk, keeping the 16 slowest (what a perfect network with the paper's 16 outputs could find
//! within that function space), and the readout from those 16, as `train-sfa` scores it.
use nalgebra::DMatrix;
use sfa_icac::log::read_frames;
use sfa_icac::sfa::linear::{solve_linear_sfa_f64, Moments, SolveParams};
use sfa_icac::sfa::metrics;
use sfa_icac::sim::{arm_pose, ArmGeometry};
use std::path::Path;

/// Default polynomial degree (the optional third argument overrides it).
const DEGREE: usize = 4;

/// All monomials of `v` of total degree 1..=deg (the readout adds the constant).
fn monomials(v: &[f64], deg: usize, out: &mut Vec<f64>) {
    fn rec(v: &[f64], start: usize, left: usize, acc: f64, out: &mut Vec<f64>) {
        for i in start..v.len() {
            let a = acc * v[i];
            out.push(a);
            if left > 1 {
                rec(v, i, left - 1, a, out);
            }
        }
    }
    rec(v, 0, deg, 1.0, out);
}

fn design(states: &[[f32; 3]], image_determined: bool, degree: usize) -> DMatrix<f64> {
    let geom = ArmGeometry::default();
    let rows: Vec<Vec<f64>> = states
        .iter()
        .map(|q| {
            let v: Vec<f64> = if image_determined {
                let p = arm_pose(&geom, *q);
                let (c, t) = (p.links[1].center, p.tip);
                let q0 = f64::from(q[0]);
                vec![
                    c[0].into(),
                    c[1].into(),
                    c[2].into(),
                    t[0].into(),
                    t[1].into(),
                    t[2].into(),
                    (4.0 * q0).cos(),
                    (4.0 * q0).sin(),
                ]
            } else {
                q.iter()
                    .flat_map(|a| [f64::from(*a).sin(), f64::from(*a).cos()])
                    .collect()
            };
            let mut m = Vec::new();
            monomials(&v, if image_determined { degree } else { 1 }, &mut m);
            m
        })
        .collect();
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// Held-out R^2 of the linear readout of each joint's sin and cos from `x_train`/`x_held`
/// (rows = frames), as the row `train-sfa` reports.
fn readout(
    x_train: &DMatrix<f64>,
    train: &[[f32; 3]],
    x_held: &DMatrix<f64>,
    held: &[[f32; 3]],
) -> anyhow::Result<String> {
    let r2 = metrics::linear_readout_r2(
        x_train,
        &metrics::joint_sin_cos(train),
        x_held,
        &metrics::joint_sin_cos(held),
    )?;
    let s: Vec<String> = r2.iter().map(|v| format!("{v:5.2}")).collect();
    Ok(s.join("  "))
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(
        args.len() == 2 || args.len() == 3,
        "usage: readout_ceiling FRAMES HELDOUT [DEGREE]"
    );
    let degree: usize = match args.get(2) {
        Some(d) => d.parse()?,
        None => DEGREE,
    };
    let joints = |p: &str| -> anyhow::Result<Vec<[f32; 3]>> {
        Ok(read_frames(Path::new(p))?
            .states
            .iter()
            .map(|s| s.joints)
            .collect())
    };
    let full = joints(&args[0])?;
    // Every 4th training frame is plenty for a few hundred coefficients.
    let train: Vec<[f32; 3]> = full.iter().copied().step_by(4).collect();
    let held = joints(&args[1])?;
    println!("R^2 on held-out frames: sin q0, cos q0, sin q1, cos q1, sin q2, cos q2");
    for (name, image) in [("joint sin/cos (check)", false), ("image-determined", true)] {
        let (xt, xh) = (design(&train, image, degree), design(&held, image, degree));
        let r2 = readout(&xt, &train, &xh, &held)?;
        println!("{name:>22} ({:3} terms): {r2}", xt.ncols());
    }
    // Ideal SFA over the image-determined functions of the whole training walk.
    let x = design(&full, true, degree).transpose(); // terms x time
    let mut m = Moments::new(x.nrows());
    let pairs: Vec<usize> = (0..x.ncols() - 1).collect();
    m.add_block(&x, x.ncols(), &pairs);
    let p = SolveParams {
        rel_threshold: 1e-12,
        min_variance: 1e-14,
        noise_var: 0.0,
    };
    let (sfa, info) = solve_linear_sfa_f64(&m, 16, p);
    let apply = |x: &DMatrix<f64>| {
        let mut y = &sfa.w * x;
        for mut c in y.column_iter_mut() {
            c += &sfa.b;
        }
        y.transpose()
    };
    let (yt, yh) = (apply(&x), apply(&design(&held, true, degree).transpose()));
    let r2 = readout(&yt, &full, &yh, &held)?;
    println!("{:>22} ( 16 slowest): {r2}", "ideal SFA");
    let d: Vec<String> = info.delta.iter().map(|v| format!("{v:.5}")).collect();
    println!("ideal SFA Delta (train): {}", d.join(" "));
    Ok(())
}
