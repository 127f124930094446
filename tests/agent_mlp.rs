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
