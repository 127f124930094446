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
    fn readout_recovers_linear_target() {
        let x = DMatrix::<f64>::from_fn(100, 2, |i, j| ((i * (j + 3)) % 17) as f64);
        let y = DMatrix::<f64>::from_fn(100, 1, |i, _| 2.0 * x[(i, 0)] - x[(i, 1)] + 1.0);
        let r2 = linear_readout_r2(&x, &y, &x, &y).unwrap();
        assert_abs_diff_eq!(r2[0], 1.0, epsilon = 1e-9);
    }
}
