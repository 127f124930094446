//! Quadratic expansion of a node's stage-1 output (paper Sec. 2: "the linear SFA output is
//! quadratically expanded (original data with all quadratic combinations)").

use nalgebra::DMatrix;

/// Dimension of the quadratic expansion of `n` inputs: the `n` inputs plus the `n(n+1)/2`
/// products `x_i x_j`, `i <= j` (560 for `n = 32`).
pub fn expanded_dim(n: usize) -> usize {
    n + n * (n + 1) / 2
}

/// Expands one input vector `x` into `out` (length [`expanded_dim`]`(x.len())`): first `x`
/// itself, then `x_i * x_j` for `i <= j` in row-major order.
#[inline]
pub fn expand_into(x: &[f32], out: &mut [f32]) {
    let n = x.len();
    debug_assert_eq!(out.len(), expanded_dim(n));
    out[..n].copy_from_slice(x);
    let mut k = n;
    for i in 0..n {
        let xi = x[i];
        let row = &x[i..];
        let dst = &mut out[k..k + row.len()];
        for (d, &xj) in dst.iter_mut().zip(row) {
            *d = xi * xj;
        }
        k += row.len();
    }
}

/// Expands the first `ncols` columns of `x` (one sample per column) into the first `ncols`
/// columns of `out` (`expanded_dim(x.nrows())` rows).
pub fn expand_columns(x: &DMatrix<f32>, ncols: usize, out: &mut DMatrix<f32>) {
    let n = x.nrows();
    let e = expanded_dim(n);
    debug_assert_eq!(out.nrows(), e);
    let xs = x.as_slice();
    let os = out.as_mut_slice();
    for j in 0..ncols {
        expand_into(&xs[j * n..(j + 1) * n], &mut os[j * e..(j + 1) * e]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expansion_of_three() {
        let mut out = vec![0.0; expanded_dim(3)];
        assert_eq!(out.len(), 9);
        expand_into(&[1.0, 2.0, 3.0], &mut out);
        assert_eq!(out, vec![1.0, 2.0, 3.0, 1.0, 2.0, 3.0, 4.0, 6.0, 9.0]);
        assert_eq!(expanded_dim(32), 560);
    }
}
