//! Metrics for slow features: [`delta`] (paper Eq. 1, on unit-variance signals), a
//! least-squares [`linear_readout_r2`] (how well features linearly encode a target) and its
//! usual targets, [`joint_sin_cos`].

use nalgebra::{DMatrix, DVector};

use crate::sfa::SfaError;

/// Delta value (Eq. 1: `<ydot^2>`) of every column of `signal` (rows are time steps), after
/// normalizing the column to zero mean and unit variance over all rows. The time difference
/// `y(t+1) - y(t)` is only taken inside each sequence of `sequence_lengths` (which must sum to
/// the number of rows). A constant column gets Delta 0.
pub fn delta(signal: &DMatrix<f64>, sequence_lengths: &[usize]) -> Vec<f64> {
    let (n, d) = signal.shape();
    assert_eq!(
        sequence_lengths.iter().sum::<usize>(),
        n,
        "sequence_lengths must sum to the number of rows"
    );
    let mut out = Vec::with_capacity(d);
    for j in 0..d {
        let col = signal.column(j);
        let mean = col.mean();
        let var = col.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n.max(1) as f64;
        let sd = var.sqrt();
        let (mut acc, mut cnt, mut start) = (0.0, 0usize, 0usize);
        for &len in sequence_lengths {
            for t in start..(start + len).saturating_sub(1) {
                let dy = col[t + 1] - col[t];
                acc += dy * dy; // Eq. (1): squared time derivative
                cnt += 1;
            }
            start += len;
        }
        out.push(if sd > 0.0 && cnt > 0 {
            acc / cnt as f64 / var
        } else {
            0.0
        });
    }
    out
}

/// [`delta`] for a row-major f32 buffer of `dim` values per time step.
pub fn delta_f32(signal: &[f32], dim: usize, sequence_lengths: &[usize]) -> Vec<f64> {
    let n = signal.len() / dim.max(1);
    let m = DMatrix::<f64>::from_fn(n, dim, |i, j| signal[i * dim + j] as f64);
    delta(&m, sequence_lengths)
}

/// The readout targets of `train-sfa`: one row per joint vector, columns sin q0, cos q0,
/// sin q1, cos q1, sin q2, cos q2.
pub fn joint_sin_cos(joints: &[[f32; 3]]) -> DMatrix<f64> {
    DMatrix::from_fn(joints.len(), 6, |i, j| {
        let q = f64::from(joints[i][j / 2]);
        if j % 2 == 0 {
            q.sin()
        } else {
            q.cos()
        }
    })
}

/// Fits `y ~ x b + c` by least squares on the training rows and returns, per target column,
/// `R^2 = 1 - SS_res / SS_tot` on the test rows (SS_tot around the test mean).
pub fn linear_readout_r2(
    train_x: &DMatrix<f64>,
    train_y: &DMatrix<f64>,
    test_x: &DMatrix<f64>,
    test_y: &DMatrix<f64>,
) -> Result<Vec<f64>, SfaError> {
    let (n, d) = train_x.shape();
    if train_y.nrows() != n || test_x.ncols() != d || test_y.nrows() != test_x.nrows() {
        return Err(SfaError::Frames(format!(
            "linear_readout_r2: shapes train_x {:?}, train_y {:?}, test_x {:?}, test_y {:?} \
             do not match (rows of x and y, columns of train_x and test_x must agree)",
            train_x.shape(),
            train_y.shape(),
            test_x.shape(),
            test_y.shape()
        )));
    }
    if train_y.ncols() != test_y.ncols() {
        return Err(SfaError::Frames(format!(
            "linear_readout_r2: train_y has {} columns, test_y {}",
            train_y.ncols(),
            test_y.ncols()
        )));
    }
    let with_bias = |x: &DMatrix<f64>| {
        DMatrix::<f64>::from_fn(x.nrows(), d + 1, |i, j| if j < d { x[(i, j)] } else { 1.0 })
    };
    let a = with_bias(train_x);
    let svd = a.svd(true, true);
    let coef = svd
        .solve(train_y, 1e-12)
        .map_err(|e| SfaError::Frames(format!("linear_readout_r2: {e}")))?;
    let pred = with_bias(test_x) * coef;
    let mut r2 = Vec::with_capacity(test_y.ncols());
    for j in 0..test_y.ncols() {
        let y: DVector<f64> = test_y.column(j).into_owned();
        let m = y.mean();
        let ss_tot: f64 = y.iter().map(|v| (v - m) * (v - m)).sum();
        let ss_res: f64 = y
            .iter()
            .zip(pred.column(j).iter())
            .map(|(a, b)| (a - b) * (a - b))
            .sum();
        r2.push(if ss_tot > 0.0 {
            1.0 - ss_res / ss_tot
        } else {
            0.0
        });
    }
    Ok(r2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn delta_of_sine_and_boundaries() {
        let n = 1000;
        let w = std::f64::consts::TAU / 100.0; // whole periods
        let s = DMatrix::<f64>::from_fn(n, 1, |t, _| (t as f64 * w).sin() * 3.0 + 5.0);
        let d = delta(&s, &[n]);
        // unit-variance sine: <ydot^2> = 2 (1 - cos w) ~= w^2
        approx::assert_relative_eq!(d[0], 2.0 * (1.0 - w.cos()), max_relative = 2e-3);
        // a jump between two constant sequences is not a derivative
        let j = DMatrix::<f64>::from_fn(10, 1, |t, _| if t < 5 { 0.0 } else { 1.0 });
        assert_eq!(delta(&j, &[5, 5])[0], 0.0);
        assert!(delta(&j, &[10])[0] > 0.0);
    }

    #[test]
    fn delta_takes_each_sequence_from_where_it_starts() {
        // Two sequences of 5: the first constant, the second a ramp. The ramp's differences
        // (0.25 each) are the only ones; a sequence read from the wrong rows would give 0.
        let v = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25, 0.5, 0.75, 1.0];
        let s = DMatrix::<f64>::from_column_slice(10, 1, &v);
        let mean = v.iter().sum::<f64>() / 10.0;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 10.0;
        // 4 differences of 0.25 in the ramp, 4 of 0 in the constant part: <ydot^2> = 0.03125.
        let want = (4.0 * 0.0625 / 8.0) / var;
        approx::assert_relative_eq!(delta(&s, &[5, 5])[0], want, max_relative = 1e-12);
    }

    #[test]
    fn a_constant_column_or_one_without_pairs_has_delta_zero() {
        // A constant column has no variance: its Delta is 0, not 0/0.
        let c = DMatrix::<f64>::from_element(6, 1, 2.5);
        assert_eq!(delta(&c, &[6]), vec![0.0]);
        // Sequences of one step have no time difference at all.
        let s = DMatrix::<f64>::from_column_slice(3, 1, &[1.0, -1.0, 3.0]);
        assert_eq!(delta(&s, &[1, 1, 1]), vec![0.0]);
    }

    #[test]
    fn delta_does_not_depend_on_the_signals_offset() {
        // The variance is taken around the mean in a second pass: an offset of 1e8 (where
        // E[v^2] - mean^2 would cancel to noise in f64) changes Delta by rounding only.
        let n = 500;
        let w = std::f64::consts::TAU / 50.0;
        let at = |off: f64| {
            let s = DMatrix::<f64>::from_fn(n, 1, |t, _| (t as f64 * w).sin() + off);
            delta(&s, &[n])[0]
        };
        approx::assert_relative_eq!(at(1e8), at(0.0), max_relative = 1e-5);
    }

    #[test]
    fn delta_f32_reads_each_column_of_its_rows() {
        // Three columns of 4 steps, row-major: a ramp, a constant and an alternation.
        let rows: [[f32; 3]; 4] = [
            [0.0, 7.0, 1.0],
            [1.0, 7.0, -1.0],
            [2.0, 7.0, 1.0],
            [3.0, 7.0, -1.0],
        ];
        let flat: Vec<f32> = rows.iter().flatten().copied().collect();
        let d = delta_f32(&flat, 3, &[4]);
        let m = DMatrix::<f64>::from_fn(4, 3, |i, j| f64::from(rows[i][j]));
        assert_eq!(d, delta(&m, &[4]));
        // ramp: differences 1 over variance 1.25; alternation: differences 2 over variance 1
        approx::assert_relative_eq!(d[0], 1.0 / 1.25, max_relative = 1e-12);
        assert_eq!(d[1], 0.0);
        approx::assert_relative_eq!(d[2], 4.0, max_relative = 1e-12);
    }

    #[test]
    fn joint_targets_are_sine_then_cosine_of_each_joint_in_turn() {
        let q = [[0.1f32, -0.7, 1.3], [0.0, 0.5, -1.5]];
        let t = joint_sin_cos(&q);
        assert_eq!(t.shape(), (2, 6));
        for (i, row) in q.iter().enumerate() {
            for (k, &qk) in row.iter().enumerate() {
                let qk = f64::from(qk);
                assert_eq!(t[(i, 2 * k)], qk.sin(), "row {i}, sin q{k}");
                assert_eq!(t[(i, 2 * k + 1)], qk.cos(), "row {i}, cos q{k}");
            }
        }
    }

    #[test]
    fn readout_r2_is_measured_on_the_test_rows_per_target() {
        // Targets: a linear function of x (R^2 = 1), and one that x cannot explain on the
        // test rows (the fit on the training rows predicts its mean there: R^2 < 0.05).
        let x = DMatrix::<f64>::from_fn(200, 1, |i, _| (i % 20) as f64);
        let y = DMatrix::<f64>::from_fn(200, 2, |i, j| {
            if j == 0 {
                3.0 * x[(i, 0)] - 2.0
            } else {
                ((i * 7919) % 13) as f64 - 6.0
            }
        });
        let (tr, te) = (0..100, 100..200);
        let rows =
            |m: &DMatrix<f64>, r: std::ops::Range<usize>| m.rows(r.start, r.len()).into_owned();
        let r2 = linear_readout_r2(
            &rows(&x, tr.clone()),
            &rows(&y, tr),
            &rows(&x, te.clone()),
            &rows(&y, te),
        )
        .unwrap();
        assert_eq!(r2.len(), 2);
        assert_abs_diff_eq!(r2[0], 1.0, epsilon = 1e-9);
        assert!(r2[1] < 0.05, "{}", r2[1]);
        // A test target without variance gives 0 (not 1 - 0/0).
        let flat = DMatrix::<f64>::from_element(10, 1, 4.0);
        let xs = DMatrix::<f64>::from_fn(10, 1, |i, _| i as f64);
        assert_eq!(
            linear_readout_r2(&xs, &flat, &xs, &flat).unwrap(),
            vec![0.0]
        );
    }

    #[test]
    fn readout_r2_is_one_minus_the_residual_over_the_total_sum_of_squares() {
        // Training rows fit exactly (y = 2x + 1.1 + 1e9); the test rows add known residuals of
        // +-3.3, so the fit predicts 2x + 1.1 + 1e9 there and R^2 follows from the residuals.
        // At an offset of 1e9 the mean is rounded (the values are not integers), so a total
        // sum of squares of another form than sum (v - mean)^2 (E[v^2] - mean^2, or
        // (v + mean)(v - mean), equal in exact arithmetic) is off by ~2 mean sum (v - mean),
        // thousands against the ~50 here.
        let off = 1e9;
        let x = DMatrix::<f64>::from_fn(10, 1, |i, _| i as f64 * 0.37);
        let y = x.map(|v| 2.0 * v + 1.1 + off);
        let e: Vec<f64> = (0..10)
            .map(|i| if i % 2 == 0 { 3.3 } else { -3.3 })
            .collect();
        let ty = DMatrix::<f64>::from_fn(10, 1, |i, _| y[(i, 0)] + e[i]);
        let mean = ty.iter().map(|v| v - off).sum::<f64>() / 10.0 + off;
        let ss_tot: f64 = ty.iter().map(|v| (v - mean).powi(2)).sum();
        let ss_res: f64 = e.iter().map(|r| r * r).sum();
        let r2 = linear_readout_r2(&x, &y, &x, &ty).unwrap();
        approx::assert_relative_eq!(r2[0], 1.0 - ss_res / ss_tot, max_relative = 1e-5);
        assert!((0.02..0.95).contains(&r2[0]), "{}", r2[0]);
    }

    #[test]
    fn readout_shapes_that_do_not_agree_are_an_error_each() {
        let x = DMatrix::<f64>::from_fn(10, 2, |i, j| (i * (j + 1)) as f64);
        let y = DMatrix::<f64>::from_fn(10, 1, |i, _| i as f64);
        let short = |m: &DMatrix<f64>| m.rows(0, 9).into_owned();
        let one_col = x.columns(0, 1).into_owned();
        let two_y = DMatrix::<f64>::from_fn(10, 2, |i, j| (i + j) as f64);
        let cases = [
            ("train_y rows", linear_readout_r2(&x, &short(&y), &x, &y)),
            ("test_x columns", linear_readout_r2(&x, &y, &one_col, &y)),
            ("test_y rows", linear_readout_r2(&x, &y, &x, &short(&y))),
            ("target columns", linear_readout_r2(&x, &y, &x, &two_y)),
        ];
        for (what, r) in cases {
            let e = r.expect_err(what).to_string();
            assert!(e.contains("linear_readout_r2"), "{what}: {e}");
        }
        linear_readout_r2(&x, &y, &x, &y).unwrap();
    }

    #[test]
    fn readout_recovers_linear_target() {
        let x = DMatrix::<f64>::from_fn(100, 2, |i, j| ((i * (j + 3)) % 17) as f64);
        let y = DMatrix::<f64>::from_fn(100, 1, |i, _| 2.0 * x[(i, 0)] - x[(i, 1)] + 1.0);
        let r2 = linear_readout_r2(&x, &y, &x, &y).unwrap();
        assert_abs_diff_eq!(r2[0], 1.0, epsilon = 1e-9);
    }
}
