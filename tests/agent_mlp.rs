//! MLP tests: analytic gradients against central finite differences (single sample and
//! minibatch), batch/single consistency, and SGD reducing the loss.

#![allow(clippy::needless_range_loop)] // finite differences perturb params[k] by index

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sfa_icac::agent::{BatchWorkspace, Mlp, Workspace};

fn loss_single(net: &Mlp, x: &[f32], t: &[f32], ws: &mut Workspace) -> f64 {
    let y = net.forward(x, ws);
    y.iter()
        .zip(t)
        .map(|(a, b)| 0.5 * ((a - b) as f64).powi(2))
        .sum()
}

fn loss_batch(net: &Mlp, x: &[f32], t: &[f32], batch: usize, ws: &mut BatchWorkspace) -> f64 {
    let y = net.forward_batch(x, batch, ws);
    y.iter()
        .zip(t)
        .map(|(a, b)| 0.5 * ((a - b) as f64).powi(2))
        .sum::<f64>()
        / batch as f64
}

fn assert_close(analytic: f32, numeric: f64, what: &str) {
    let (a, n) = (analytic as f64, numeric);
    assert!(
        (a - n).abs() <= 2e-3 + 2e-2 * n.abs(),
        "{what}: analytic {a} vs numeric {n}"
    );
}

/// A returned (f32) loss against the one computed here in f64.
fn assert_loss(got: f32, want: f64, what: &str) {
    assert!(
        (f64::from(got) - want).abs() <= 1e-6 * want.max(1e-3),
        "{what}: returned {got}, computed {want}"
    );
}

fn random_vec(rng: &mut ChaCha8Rng, n: usize, scale: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

#[test]
fn single_sample_gradients_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for sizes in [vec![5, 7, 3], vec![4, 6, 5, 2], vec![19, 20, 1]] {
        let mut net = Mlp::new(&sizes, &mut rng).unwrap();
        // non-zero biases so that their gradients are exercised too
        for p in net.params_mut().iter_mut() {
            *p += rng.random_range(-0.1..0.1);
        }
        let x = random_vec(&mut rng, sizes[0], 1.0);
        let t = random_vec(&mut rng, *sizes.last().unwrap(), 1.0);
        let mut ws = Workspace::new();
        let y = net.forward(&x, &mut ws).to_vec();
        let d_out: Vec<f32> = y.iter().zip(&t).map(|(a, b)| a - b).collect();
        net.backward(&x, &d_out, &mut ws);
        let grad = ws.grad().to_vec();
        let d_input = ws.input_grad().to_vec();
        assert_eq!(grad.len(), net.params().len());
        let h = 3e-3f32;
        for k in 0..grad.len() {
            let p0 = net.params()[k];
            net.params_mut()[k] = p0 + h;
            let lp = loss_single(&net, &x, &t, &mut ws);
            net.params_mut()[k] = p0 - h;
            let lm = loss_single(&net, &x, &t, &mut ws);
            net.params_mut()[k] = p0;
            assert_close(
                grad[k],
                (lp - lm) / (2.0 * h as f64),
                &format!("{sizes:?} param {k}"),
            );
        }
        let mut xp = x.clone();
        for i in 0..x.len() {
            xp[i] = x[i] + h;
            let lp = loss_single(&net, &xp, &t, &mut ws);
            xp[i] = x[i] - h;
            let lm = loss_single(&net, &xp, &t, &mut ws);
            xp[i] = x[i];
            assert_close(
                d_input[i],
                (lp - lm) / (2.0 * h as f64),
                &format!("{sizes:?} input {i}"),
            );
        }
    }
}

#[test]
fn minibatch_gradients_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for (sizes, batch) in [
        (vec![5, 7, 3], 13usize),
        (vec![3, 8, 6, 2], 9),
        (vec![19, 20, 1], 17),
    ] {
        let mut net = Mlp::new(&sizes, &mut rng).unwrap();
        for p in net.params_mut().iter_mut() {
            *p += rng.random_range(-0.1..0.1);
        }
        let (n_in, n_out) = (sizes[0], *sizes.last().unwrap());
        let x = random_vec(&mut rng, n_in * batch, 1.0); // feature-major
        let t = random_vec(&mut rng, n_out * batch, 1.0);
        let mut ws = BatchWorkspace::new(&net, 32);
        let y = net.forward_batch(&x, batch, &mut ws).to_vec();
        let d_out: Vec<f32> = y
            .iter()
            .zip(&t)
            .map(|(a, b)| (a - b) / batch as f32)
            .collect();
        net.backward_batch(&x, &d_out, &mut ws);
        let grad = ws.grad().to_vec();
        let h = 3e-3f32;
        for k in 0..grad.len() {
            let p0 = net.params()[k];
            net.params_mut()[k] = p0 + h;
            let lp = loss_batch(&net, &x, &t, batch, &mut ws);
            net.params_mut()[k] = p0 - h;
            let lm = loss_batch(&net, &x, &t, batch, &mut ws);
            net.params_mut()[k] = p0;
            assert_close(
                grad[k],
                (lp - lm) / (2.0 * h as f64),
                &format!("{sizes:?} param {k}"),
            );
        }
    }
}

#[test]
fn batch_matches_single_samples() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let net = Mlp::new(&[6, 9, 4], &mut rng).unwrap();
    let batch = 11;
    let x = random_vec(&mut rng, 6 * batch, 2.0);
    let mut bws = BatchWorkspace::new(&net, batch);
    let yb = net.forward_batch(&x, batch, &mut bws).to_vec();
    let d_b: Vec<f32> = (0..4 * batch).map(|k| (k % 5) as f32 * 0.1 - 0.2).collect();
    net.backward_batch(&x, &d_b, &mut bws);
    let mut sum = vec![0.0f32; net.params().len()];
    let mut ws = Workspace::new();
    for b in 0..batch {
        let xs: Vec<f32> = (0..6).map(|i| x[i * batch + b]).collect();
        let y = net.forward(&xs, &mut ws).to_vec();
        for o in 0..4 {
            approx::assert_abs_diff_eq!(y[o], yb[o * batch + b], epsilon = 1e-5);
        }
        let d: Vec<f32> = (0..4).map(|o| d_b[o * batch + b]).collect();
        net.backward(&xs, &d, &mut ws);
        for (s, g) in sum.iter_mut().zip(ws.grad()) {
            *s += g;
        }
    }
    for (a, b) in sum.iter().zip(bws.grad()) {
        approx::assert_abs_diff_eq!(a, b, epsilon = 1e-4);
    }
}

#[test]
fn sgd_fits_a_smooth_function() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut net = Mlp::new(&[2, 20, 1], &mut rng).unwrap();
    let mut ws = Workspace::new();
    let f = |x: &[f32]| (x[0] * 2.0).sin() * 0.5 + x[1] * 0.3;
    let eval = |net: &Mlp, ws: &mut Workspace| -> f32 {
        let mut l = 0.0;
        for i in 0..50 {
            let x = [i as f32 / 25.0 - 1.0, 0.5 - i as f32 / 50.0];
            l += (net.forward(&x, ws)[0] - f(&x)).powi(2);
        }
        l / 50.0
    };
    let before = eval(&net, &mut ws);
    for _ in 0..20_000 {
        let x = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        net.train_towards(&x, &[f(&x)], 0.05, &mut ws);
    }
    let after = eval(&net, &mut ws);
    assert!(
        after < 0.1 * before && after < 0.01,
        "mse before {before}, after {after}"
    );
}

#[test]
fn weighted_step_equals_a_plain_step_on_the_weighted_samples() {
    // Weights 0/1 (actor replay's mask): the step must equal train_batch_towards on the
    // samples of weight 1 alone, so weight-0 samples leave no trace.
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let net = Mlp::new(&[5, 7, 3], &mut rng).unwrap();
    let batch = 10;
    let x = random_vec(&mut rng, 5 * batch, 1.0);
    let t = random_vec(&mut rng, 3 * batch, 1.0);
    let w: Vec<f32> = (0..batch)
        .map(|b| if b % 3 == 1 { 0.0 } else { 1.0 })
        .collect();
    let keep: Vec<usize> = (0..batch).filter(|&b| w[b] > 0.0).collect();
    let sub = |m: &[f32], rows: usize| -> Vec<f32> {
        (0..rows)
            .flat_map(|r| keep.iter().map(move |&b| m[r * batch + b]))
            .collect()
    };
    let (xs, ts) = (sub(&x, 5), sub(&t, 3));
    let mut a = net.clone();
    let mut ws = BatchWorkspace::new(&a, batch);
    let la = a.train_batch_towards_weighted(&x, &t, &w, 0.1, &mut ws);
    let mut b = net.clone();
    let lb = b.train_batch_towards(&xs, &ts, keep.len(), 0.1, &mut ws);
    assert!((la - lb).abs() < 1e-6, "loss {la} vs {lb}");
    for (pa, pb) in a.params().iter().zip(b.params()) {
        assert!((pa - pb).abs() < 1e-6, "{pa} vs {pb}");
    }
    assert_ne!(a.params(), net.params(), "the step moved nothing");
    // all weights zero: no step
    let mut c = net.clone();
    let zero = vec![0.0; batch];
    assert_eq!(
        c.train_batch_towards_weighted(&x, &t, &zero, 0.1, &mut ws),
        0.0
    );
    assert_eq!(c.params(), net.params());
}

/// The minibatch passes, written as the plain loops they replace: each output `b_j + W_j0 a_0 +
/// W_j1 a_1 + ...` in that order, each weight gradient the 8-accumulator dot product, each bias
/// gradient a sum in sample order, each lower delta `sum_j` in `j` order times `1 - a^2`.
fn plain_passes(net: &Mlp, x: &[f32], d_out: &[f32], batch: usize) -> (Vec<f32>, Vec<f32>) {
    fn dot8(a: &[f32], b: &[f32]) -> f32 {
        let mut acc = [0.0f32; 8];
        let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
        let (ra, rb) = (ca.remainder(), cb.remainder());
        for (x, y) in ca.zip(cb) {
            for k in 0..8 {
                acc[k] += x[k] * y[k];
            }
        }
        let mut tail = 0.0;
        for (x, y) in ra.iter().zip(rb) {
            tail += x * y;
        }
        ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
    }
    let sizes = net.sizes().to_vec();
    let n = sizes.len() - 1;
    let mut offsets = vec![0];
    for l in 0..n {
        offsets.push(offsets[l] + sizes[l] * sizes[l + 1] + sizes[l + 1]);
    }
    let p = net.params();
    let layer = |l: usize| {
        let (o, wn) = (offsets[l], sizes[l] * sizes[l + 1]);
        (&p[o..o + wn], &p[o + wn..o + wn + sizes[l + 1]])
    };
    let mut acts: Vec<Vec<f32>> = Vec::new();
    for l in 0..n {
        let (w, b) = layer(l);
        let input = if l == 0 { x } else { &acts[l - 1][..] };
        let (ni, no) = (sizes[l], sizes[l + 1]);
        let mut out = vec![0.0f32; no * batch];
        for j in 0..no {
            for s in 0..batch {
                let mut z = b[j];
                for i in 0..ni {
                    z += w[j * ni + i] * input[i * batch + s];
                }
                out[j * batch + s] = if l + 1 < n {
                    sfa_icac::agent::mlp::tanh_approx(z)
                } else {
                    z
                };
            }
        }
        acts.push(out);
    }
    let mut grad = vec![0.0f32; p.len()];
    let mut delta = d_out.to_vec();
    for l in (0..n).rev() {
        let (w, _) = layer(l);
        let (ni, no) = (sizes[l], sizes[l + 1]);
        let input = if l == 0 { x } else { &acts[l - 1][..] };
        let o = offsets[l];
        for j in 0..no {
            let drow = &delta[j * batch..(j + 1) * batch];
            for i in 0..ni {
                grad[o + j * ni + i] = dot8(drow, &input[i * batch..(i + 1) * batch]);
            }
            grad[o + ni * no + j] = drow.iter().sum();
        }
        if l > 0 {
            let a = &acts[l - 1];
            let mut below = vec![0.0f32; ni * batch];
            for i in 0..ni {
                for s in 0..batch {
                    let mut z = 0.0f32;
                    for j in 0..no {
                        z += w[j * ni + i] * delta[j * batch + s];
                    }
                    let ai = a[i * batch + s];
                    below[i * batch + s] = z * (1.0 - ai * ai);
                }
            }
            delta = below;
        }
    }
    (acts.pop().unwrap(), grad)
}

#[test]
fn minibatch_passes_are_bit_for_bit_the_plain_loops() {
    // The paper's critic at its batch, and shapes whose outputs and samples do not fill the
    // kernels' blocks of 4 outputs x 16 samples.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (sizes, batch) in [
        (&[19, 20, 1][..], 1000),
        (&[7, 9, 6, 3][..], 37),
        (&[5, 4, 2][..], 16),
        (&[5, 4, 2][..], 15),
        (&[3, 17, 1][..], 1),
        (&[8, 16, 8][..], 24),
    ] {
        let mut net = Mlp::new(sizes, &mut rng).unwrap();
        // Biases start at 0: random ones, so that where a sum starts matters.
        for p in net.params_mut() {
            *p = rng.random_range(-1.0..1.0);
        }
        let x = random_vec(&mut rng, sizes[0] * batch, 2.0);
        let d = random_vec(&mut rng, sizes[sizes.len() - 1] * batch, 1.0);
        let mut ws = BatchWorkspace::new(&net, batch);
        let y = net.forward_batch(&x, batch, &mut ws).to_vec();
        net.backward_batch(&x, &d, &mut ws);
        let (py, pg) = plain_passes(&net, &x, &d, batch);
        // The first value whose bits differ (none).
        let differ = |a: &[f32], b: &[f32]| {
            assert_eq!(a.len(), b.len());
            a.iter()
                .zip(b)
                .position(|(x, y)| x.to_bits() != y.to_bits())
                .map(|k| (k, a[k], b[k]))
        };
        assert_eq!(differ(&y, &py), None, "{sizes:?} x {batch}: outputs");
        assert_eq!(
            differ(ws.grad(), &pg),
            None,
            "{sizes:?} x {batch}: gradients"
        );
    }
}

#[test]
fn train_towards_returns_the_loss_before_its_step_and_takes_that_step() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut net = Mlp::new(&[4, 6, 3], &mut rng).unwrap();
    let x = random_vec(&mut rng, 4, 1.0);
    let t = random_vec(&mut rng, 3, 1.0);
    let mut ws = Workspace::new();
    let want = loss_single(&net, &x, &t, &mut ws);
    // The same step by hand: backward with dL/dy = y - t, then params -= lr * grad.
    let y = net.forward(&x, &mut ws).to_vec();
    let d: Vec<f32> = y.iter().zip(&t).map(|(a, b)| a - b).collect();
    net.backward(&x, &d, &mut ws);
    let mut by_hand = net.clone();
    by_hand.sgd(ws.grad(), 0.05);
    let got = net.train_towards(&x, &t, 0.05, &mut ws);
    assert_loss(got, want, "0.5 |y - t|^2");
    assert_eq!(net.params(), by_hand.params());
}

#[test]
fn a_batch_step_returns_the_batch_mean_loss_before_the_step() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let net = Mlp::new(&[4, 6, 3], &mut rng).unwrap();
    let batch = 9;
    let x = random_vec(&mut rng, 4 * batch, 1.0);
    let t = random_vec(&mut rng, 3 * batch, 1.0);
    let w: Vec<f32> = (0..batch).map(|b| 0.25 * (b % 4) as f32).collect();
    let mut ws = BatchWorkspace::new(&net, batch);
    let mean = loss_batch(&net, &x, &t, batch, &mut ws);
    let y = ws.output().to_vec();
    // Feature-major: sample b's error of output j is at j * batch + b.
    let sample_loss = |b: usize| -> f64 {
        (0..3)
            .map(|j| 0.5 * f64::from(y[j * batch + b] - t[j * batch + b]).powi(2))
            .sum()
    };
    let total_w: f64 = w.iter().map(|&v| f64::from(v)).sum();
    let weighted = (0..batch)
        .map(|b| sample_loss(b) * f64::from(w[b]))
        .sum::<f64>()
        / total_w;
    let got = net
        .clone()
        .train_batch_towards(&x, &t, batch, 0.05, &mut ws);
    assert_loss(got, mean, "the batch mean");
    let got = net
        .clone()
        .train_batch_towards_weighted(&x, &t, &w, 0.05, &mut ws);
    assert_loss(got, weighted, "the weighted mean");
    assert!((mean - weighted).abs() > 1e-3, "the weights must matter");
}

#[test]
fn a_workspace_holds_the_output_of_its_last_forward_pass() {
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let net = Mlp::new(&[3, 5, 2], &mut rng).unwrap();
    let mut ws = Workspace::new();
    assert!(ws.output().is_empty(), "no pass yet");
    let y = net.forward(&[0.3, -0.7, 0.2], &mut ws).to_vec();
    assert_eq!(ws.output(), &y[..]);
    let z = net.forward(&[-0.1, 0.4, 0.9], &mut ws).to_vec();
    assert_ne!(y, z);
    assert_eq!(ws.output(), &z[..]);
}
