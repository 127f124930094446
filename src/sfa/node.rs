//! One SFA node (paper Sec. 2, inset of Fig. 1): linear SFA to `reduce_dim` -> quadratic
//! expansion -> (white noise, training only) -> linear SFA to `out_dim` -> optional clipping.
//! Evaluation works on blocks of samples (one per column) with caller-owned buffers.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::sfa::expand::expand_columns;
use crate::sfa::linear::LinearSfa;

/// A trained node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SfaNode {
    /// Stage 1: linear SFA from the node input to `reduce_dim`.
    pub stage1: LinearSfa,
    /// Stage 2: linear SFA from the quadratic expansion to `out_dim`.
    pub stage2: LinearSfa,
}

/// Computes `y[:, 0..n] = l.w * x[:, 0..n] + l.b` without allocating (beyond the GEMM backend's
/// packing buffer).
/// [`crate::sfa::gemm::linear`] computes it where it can, with the same bits.
pub fn apply_linear(l: &LinearSfa, x: &DMatrix<f32>, n: usize, y: &mut DMatrix<f32>) {
    if crate::sfa::gemm::linear(&l.w, &l.b, x, n, y) {
        return;
    }
    let mut yv = y.columns_mut(0, n);
    yv.gemm(1.0, &l.w, &x.columns(0, n), 0.0);
    for mut c in yv.column_iter_mut() {
        c += &l.b;
    }
}

/// Clips every value of the first `n` columns of `y` to `[-c, c]`.
pub fn clip_columns(y: &mut DMatrix<f32>, n: usize, c: f32) {
    let r = y.nrows();
    for v in &mut y.as_mut_slice()[..r * n] {
        *v = v.clamp(-c, c);
    }
}

impl SfaNode {
    /// Input dimension.
    pub fn in_dim(&self) -> usize {
        self.stage1.in_dim()
    }
    /// Output dimension.
    pub fn out_dim(&self) -> usize {
        self.stage2.out_dim()
    }

    /// Evaluates the node on the first `n` columns of `x` (`in_dim x >= n`), using `y1`
    /// (`reduce_dim x >= n`) and `e` (`expanded x >= n`) as scratch, writing `y` (`out_dim x >= n`).
    pub fn eval(
        &self,
        x: &DMatrix<f32>,
        n: usize,
        y1: &mut DMatrix<f32>,
        e: &mut DMatrix<f32>,
        y: &mut DMatrix<f32>,
        clip: Option<f32>,
    ) {
        apply_linear(&self.stage1, x, n, y1);
        expand_columns(y1, n, e);
        apply_linear(&self.stage2, e, n, y);
        if let Some(c) = clip {
            clip_columns(y, n, c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_bounds_the_first_n_columns_and_leaves_the_rest() {
        // Column-major 2 x 3: columns (3, -4), (0.5, -1), (9, -9).
        let mut y = DMatrix::from_column_slice(2, 3, &[3.0, -4.0, 0.5, -1.0, 9.0, -9.0]);
        clip_columns(&mut y, 2, 1.5);
        assert_eq!(y.as_slice(), &[1.5, -1.5, 0.5, -1.0, 9.0, -9.0]);
    }

    #[test]
    fn a_node_reports_the_input_width_of_stage_1_and_the_output_width_of_stage_2() {
        // 5 inputs -> 3 (stage 1) -> 3 + 6 = 9 expanded -> 2 outputs (stage 2). Every width
        // differs from the others and from 0 and 1, so a node that reported another stage's
        // width, or a constant, would be caught.
        let linear = |out: usize, inp: usize| LinearSfa {
            w: DMatrix::from_fn(out, inp, |i, j| 0.1 * (i + 2 * j) as f32 - 0.3),
            b: nalgebra::DVector::from_fn(out, |i, _| 0.05 * i as f32),
        };
        let node = SfaNode {
            stage1: linear(3, 5),
            stage2: linear(2, 9),
        };
        assert_eq!((node.in_dim(), node.out_dim()), (5, 2));
        assert_eq!((node.stage1.in_dim(), node.stage1.out_dim()), (5, 3));
        // The widths are the ones eval needs: buffers of exactly these sizes work.
        let x = DMatrix::from_fn(node.in_dim(), 4, |i, j| (i as f32 - j as f32) * 0.2);
        let mut y1 = DMatrix::zeros(node.stage1.out_dim(), 4);
        let mut e = DMatrix::zeros(node.stage2.in_dim(), 4);
        let mut y = DMatrix::zeros(node.out_dim(), 4);
        node.eval(&x, 4, &mut y1, &mut e, &mut y, None);
        assert!(y.iter().all(|v| v.is_finite()));
    }
}
