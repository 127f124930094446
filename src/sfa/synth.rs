//! Synthetic frame sequences for tests, benchmarks and examples (the real frames come from the
//! arm renderer): a Gaussian blob on a random walk, and a 3-link stick-figure arm doing a
//! random walk in joint space (as the paper's training data, Sec. 4) over a uniform floor.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::sfa::Frames;

/// Generated frames with their latent variables.
#[derive(Clone, Debug)]
pub struct SynthFrames {
    /// Frame width.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// `width * height` u8 pixels per frame, back to back.
    pub pixels: Vec<u8>,
    /// Sequence lengths (sum = frame count).
    pub sequence_lengths: Vec<usize>,
    /// Latent variables per frame, row-major (`latent_dim` per frame).
    pub latents: Vec<f64>,
    /// Number of latent variables per frame.
    pub latent_dim: usize,
}

impl SynthFrames {
    /// Borrow as [`Frames`].
    pub fn frames(&self) -> Frames<'_> {
        Frames {
            width: self.width,
            height: self.height,
            pixels: &self.pixels,
            sequence_lengths: &self.sequence_lengths,
        }
    }
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.sequence_lengths.iter().sum()
    }
    /// True if there are no frames.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A Gaussian blob (sigma `width / 10`) moving on a smooth random walk over a dark background
/// with a uniform bright floor (bottom eighth of the frame). Latents: blob `(x, y)` in pixels.
pub fn moving_blob(
    width: usize,
    height: usize,
    sequence_lengths: &[usize],
    seed: u64,
) -> SynthFrames {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let acc = Normal::new(0.0, 0.15).expect("valid normal");
    let sig = width as f64 / 10.0;
    let floor = height - height / 8;
    let (lo_x, hi_x) = (sig, width as f64 - 1.0 - sig);
    let (lo_y, hi_y) = (sig, floor as f64 - 1.0 - sig);
    let n: usize = sequence_lengths.iter().sum();
    let mut pixels = Vec::with_capacity(n * width * height);
    let mut latents = Vec::with_capacity(2 * n);
    for &len in sequence_lengths {
        let (mut x, mut y) = (rng.random_range(lo_x..hi_x), rng.random_range(lo_y..hi_y));
        let (mut vx, mut vy) = (0.0f64, 0.0f64);
        for _ in 0..len {
            vx = 0.95 * vx + acc.sample(&mut rng);
            vy = 0.95 * vy + acc.sample(&mut rng);
            x += vx;
            y += vy;
            if x < lo_x || x > hi_x {
                vx = -vx;
                x = x.clamp(lo_x, hi_x);
            }
            if y < lo_y || y > hi_y {
                vy = -vy;
                y = y.clamp(lo_y, hi_y);
            }
            for r in 0..height {
                for c in 0..width {
                    let v = if r >= floor {
                        120.0
                    } else {
                        let d2 = (c as f64 - x).powi(2) + (r as f64 - y).powi(2);
                        20.0 + 220.0 * (-d2 / (2.0 * sig * sig)).exp()
                    };
                    pixels.push(v.round().clamp(0.0, 255.0) as u8);
                }
            }
            latents.extend_from_slice(&[x, y]);
        }
    }
    SynthFrames {
        width,
        height,
        pixels,
        sequence_lengths: sequence_lengths.to_vec(),
        latents,
        latent_dim: 2,
    }
}

/// Distance from point `p` to segment `a-b`.
fn seg_dist(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a.0 + t * dx - p.0, a.1 + t * dy - p.1);
    (qx * qx + qy * qy).sqrt()
}

/// A planar 3-link arm (links 0.22, 0.19, 0.15 of the width, 3 px thick, anti-aliased) whose
/// joints do a random walk in `[-pi/2, pi/2]^3` with steps of at most 1 degree per joint (as
/// the paper's random walk, Sec. 4), base at the bottom centre, over a uniform floor.
/// Latents: the 3 joint angles and the tip `(x, y)` in pixels.
pub fn stick_figure(
    width: usize,
    height: usize,
    sequence_lengths: &[usize],
    seed: u64,
) -> SynthFrames {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w = width as f64;
    let links = [0.22 * w, 0.19 * w, 0.15 * w];
    let floor = height - height / 8;
    let base = (w / 2.0, floor as f64 - 1.0);
    let half = std::f64::consts::FRAC_PI_2;
    let step = 1.0f64.to_radians();
    let n: usize = sequence_lengths.iter().sum();
    let mut pixels = Vec::with_capacity(n * width * height);
    let mut latents = Vec::with_capacity(5 * n);
    for &len in sequence_lengths {
        let mut q = [0.0f64; 3];
        for qi in &mut q {
            *qi = rng.random_range(-half..half);
        }
        for _ in 0..len {
            for qi in &mut q {
                *qi = (*qi + rng.random_range(-step..=step)).clamp(-half, half);
            }
            let mut pts = [base; 4];
            let mut ang = -half; // pointing up
            for k in 0..3 {
                ang += q[k];
                pts[k + 1] = (
                    pts[k].0 + links[k] * ang.cos(),
                    pts[k].1 + links[k] * ang.sin(),
                );
            }
            for r in 0..height {
                for c in 0..width {
                    let p = (c as f64, r as f64);
                    let d = (0..3)
                        .map(|k| seg_dist(p, pts[k], pts[k + 1]))
                        .fold(f64::INFINITY, f64::min);
                    let arm = (2.0 - d).clamp(0.0, 1.0); // 3 px thick, 1 px ramp
                    let bg = if r >= floor { 90.0 } else { 30.0 };
                    pixels.push((bg + (230.0 - bg) * arm).round() as u8);
                }
            }
            latents.extend_from_slice(&[q[0], q[1], q[2], pts[3].0, pts[3].1]);
        }
    }
    SynthFrames {
        width,
        height,
        pixels,
        sequence_lengths: sequence_lengths.to_vec(),
        latents,
        latent_dim: 5,
    }
}
