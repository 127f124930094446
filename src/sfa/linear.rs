//! Linear SFA (paper Eqs. 1-4): streaming moment accumulation ([`Moments`]) and the
//! generalized symmetric eigenproblem solved by whitening ([`solve_linear_sfa`]), producing a
//! [`LinearSfa`] projection `y = W x + b`.

use crate::sfa::gemm::NALGEBRA_SMALL_DIM;
use nalgebra::{DMatrix, DVector, RealField, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// Streaming first and second moments of a signal and second moment of its time derivative.
///
/// Samples arrive in blocks (one sample per column, f32). Each block is centered on its own
/// mean, its scatter matrix is computed with an f32 GEMM and merged in f64 with Chan et al.'s
/// parallel update, so large means never cancel catastrophically. Only the upper triangles of
/// the f64 matrices are filled until [`Moments::finish`].
#[derive(Clone, Debug)]
pub struct Moments {
    dim: usize,
    n: u64,
    mean: DVector<f64>,
    m2: DMatrix<f64>,
    n_diff: u64,
    sdd: DMatrix<f64>,
}

/// Rows per block of the upper-triangular GEMM (see [`syrk_upper_add`]).
const SYRK_BLOCK: usize = 128;

/// Columns (samples) per slice of [`syrk_upper_add`]: matrixmultiply's depth block for f32 and
/// f64 (its `S_KC` and `D_KC`, both 256). One product over `k` columns sums each output
/// element's blocks of 256 columns in turn, adding each to the output; products over the
/// slices, accumulated, therefore give the same bits as one product, while a slice (`d x 256`,
/// 573 kB at d = 560) stays in the cache for every row block it feeds.
/// `tests::syrk_gives_the_bits_of_one_gemm_per_block_pair` fails if matrixmultiply's block
/// ever changes.
pub(crate) const K_SLICE: usize = 256;

mod sealed {
    /// Only this module's types may be [`super::MomentElem`]s.
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// The two element types [`Moments`] takes (f32 and f64; sealed), each with matrixmultiply's
/// GEMM for it.
pub trait MomentElem: sealed::Sealed + RealField + Copy + Into<f64> {
    /// matrixmultiply's `c <- a b + beta c` for this type (`sgemm` or `dgemm` with alpha = 1),
    /// on strided matrices.
    ///
    /// # Safety
    /// The pointers and strides must address an `m x k` matrix `a`, a `k x n` matrix `b` and
    /// an `m x n` matrix `c` inside live allocations; `c` must not overlap `a` or `b`.
    #[allow(clippy::too_many_arguments)]
    unsafe fn gemm(
        m: usize,
        k: usize,
        n: usize,
        a: *const Self,
        a_strides: (isize, isize),
        b: *const Self,
        b_strides: (isize, isize),
        beta: Self,
        c: *mut Self,
        c_strides: (isize, isize),
    );
}

/// `MomentElem` for `$t` through matrixmultiply's `$gemm` (alpha = 1).
macro_rules! moment_elem {
    ($t:ty, $gemm:path) => {
        impl MomentElem for $t {
            unsafe fn gemm(
                m: usize,
                k: usize,
                n: usize,
                a: *const $t,
                (rsa, csa): (isize, isize),
                b: *const $t,
                (rsb, csb): (isize, isize),
                beta: $t,
                c: *mut $t,
                (rsc, csc): (isize, isize),
            ) {
                // SAFETY: forwarded from the caller's contract.
                unsafe { $gemm(m, k, n, 1.0, a, rsa, csa, b, rsb, csb, beta, c, rsc, csc) }
            }
        }
    };
}

moment_elem!(f32, matrixmultiply::sgemm);
moment_elem!(f64, matrixmultiply::dgemm);

/// `out += a a^T` (upper triangle only, in f64) for the first `ncols` columns of `a`
/// (`d x ncols`, f32 or f64). The rows are split into blocks and only block pairs `i <= j`
/// are multiplied, saving ~40% of the flops of a full GEMM for d = 560.
///
/// Each row block is one product with every block at or right of it (its element's bits do
/// not depend on how the output is cut, only on the depth blocks), `a^T` is read through its
/// strides rather than copied, and the columns go in slices of [`K_SLICE`], each used by every
/// row block while it is in the cache. The result has the bits of one nalgebra `gemm` per
/// block pair over all `ncols` columns, which is what this function computed before; the
/// shapes that nalgebra computes without matrixmultiply (a side under 6) still go that way.
fn syrk_upper_add<T: MomentElem>(a: &DMatrix<T>, ncols: usize, out: &mut DMatrix<f64>) {
    let d = a.nrows();
    if ncols == 0 || d == 0 {
        return;
    }
    let nb = d.div_ceil(SYRK_BLOCK);
    let bs = d.div_ceil(nb);
    let last = d - (nb - 1) * bs;
    if ncols <= NALGEBRA_SMALL_DIM || last <= NALGEBRA_SMALL_DIM {
        return syrk_upper_add_small(a, ncols, out, nb, bs);
    }
    assert!(
        ncols <= a.ncols(),
        "syrk_upper_add: {ncols} columns of {}",
        a.ncols()
    );
    let (rs, cs) = (1isize, d as isize); // column-major `a`
    let ptr = a.as_slice().as_ptr();
    // Row block `bi`: its first row i0, its rows hi and the columns n = d - i0 at or right of it.
    let block = |bi: usize| {
        let i0 = bi * bs;
        (i0, bs.min(d - i0), d - i0)
    };
    // One f32/f64 accumulator per row block: rows i0..i0+hi, columns i0..d (column-major).
    let mut acc: Vec<Vec<T>> = (0..nb)
        .map(|bi| {
            let (_, hi, n) = block(bi);
            vec![T::zero(); hi * n]
        })
        .collect();
    for k0 in (0..ncols).step_by(K_SLICE) {
        let kw = K_SLICE.min(ncols - k0);
        let beta = if k0 == 0 { T::zero() } else { T::one() };
        for (bi, t) in acc.iter_mut().enumerate() {
            let (i0, hi, n) = block(bi);
            debug_assert!(
                i0 + hi <= d && i0 + n == d,
                "row block {bi} leaves the matrix"
            );
            // SAFETY: `a` is `d x a.ncols()` column-major and k0 + kw <= ncols <= a.ncols(), so
            // A = rows i0..i0+hi, columns k0..k0+kw and B = (rows i0..d, same columns)^T lie in
            // it; `t` is its own `hi x n` buffer.
            unsafe {
                T::gemm(
                    hi,
                    kw,
                    n,
                    ptr.add(i0 + k0 * d),
                    (rs, cs),
                    ptr.add(i0 + k0 * d),
                    (cs, rs),
                    beta,
                    t.as_mut_ptr(),
                    (1, hi as isize),
                );
            }
        }
    }
    for (bi, t) in acc.iter().enumerate() {
        let (i0, hi, _) = block(bi);
        let out_cols = out.as_mut_slice().chunks_exact_mut(d).skip(i0);
        for (col, dst) in t.chunks_exact(hi).zip(out_cols) {
            for (o, &v) in dst[i0..i0 + hi].iter_mut().zip(col) {
                *o += v.into();
            }
        }
    }
}

/// [`syrk_upper_add`] for the shapes nalgebra computes without matrixmultiply: one nalgebra
/// `gemm` per block pair.
fn syrk_upper_add_small<T: MomentElem>(
    a: &DMatrix<T>,
    ncols: usize,
    out: &mut DMatrix<f64>,
    nb: usize,
    bs: usize,
) {
    let d = a.nrows();
    let av = a.columns(0, ncols);
    let at: DMatrix<T> = av.transpose(); // ncols x d
    let mut tmp = DMatrix::<T>::zeros(bs, bs);
    for bi in 0..nb {
        let i0 = bi * bs;
        let hi = bs.min(d - i0);
        for bj in bi..nb {
            let j0 = bj * bs;
            let wj = bs.min(d - j0);
            let mut t = tmp.view_mut((0, 0), (hi, wj));
            t.gemm(T::one(), &av.rows(i0, hi), &at.columns(j0, wj), T::zero());
            for c in 0..wj {
                for r in 0..hi {
                    out[(i0 + r, j0 + c)] += t[(r, c)].into();
                }
            }
        }
    }
}

impl Moments {
    /// Empty accumulator for `dim`-dimensional samples.
    pub fn new(dim: usize) -> Self {
        Self {
            dim,
            n: 0,
            mean: DVector::zeros(dim),
            m2: DMatrix::zeros(dim, dim),
            n_diff: 0,
            sdd: DMatrix::zeros(dim, dim),
        }
    }

    /// Dimension of the samples.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of samples accumulated.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// Number of time-derivative pairs accumulated.
    pub fn diff_count(&self) -> u64 {
        self.n_diff
    }

    /// Bytes of heap held by an accumulator of dimension `dim`.
    pub fn bytes_for(dim: usize) -> usize {
        2 * dim * dim * 8 + dim * 8
    }

    /// Adds a block: columns `0..cov_cols` of `x` are samples; for every `t` in `pairs`, the
    /// difference `x[:, t+1] - x[:, t]` is a time-derivative sample (paper Eq. 1). The caller
    /// lists only pairs inside one sequence, so the derivative never crosses a boundary.
    /// f32 blocks use the fast f32 GEMM (the network's choice); f64 blocks give moments exact
    /// to f64 rounding.
    pub fn add_block<T: MomentElem>(&mut self, x: &DMatrix<T>, cov_cols: usize, pairs: &[usize]) {
        let d = self.dim;
        assert_eq!(x.nrows(), d, "Moments::add_block: wrong sample dimension");
        // Column slices rather than nalgebra's indexing and iterators (these loops took 17% of
        // train-sfa's time that way, 9% now); every element is computed as before, in the same
        // order.
        let xs = x.as_slice();
        if d == 0 {
            // nothing to accumulate but the counts (and no columns to slice)
            self.n += cov_cols as u64;
            self.n_diff += pairs.len() as u64;
            return;
        }
        if cov_cols > 0 {
            // block mean (f64) and centered copy (f32)
            let mut bmean = DVector::<f64>::zeros(d);
            for col in xs.chunks_exact(d).take(cov_cols) {
                for (m, &v) in bmean.as_mut_slice().iter_mut().zip(col) {
                    *m += v.into();
                }
            }
            bmean /= cov_cols as f64;
            let mut xc = DMatrix::<T>::zeros(d, cov_cols);
            for (dst, col) in xc
                .as_mut_slice()
                .chunks_exact_mut(d)
                .zip(xs.chunks_exact(d))
            {
                for ((o, &v), &m) in dst.iter_mut().zip(col).zip(bmean.as_slice()) {
                    *o = nalgebra::convert(v.into() - m);
                }
            }
            let mut bm2 = DMatrix::<f64>::zeros(d, d);
            syrk_upper_add(&xc, cov_cols, &mut bm2);
            // Chan et al. merge: M2 = M2a + M2b + delta delta^T na nb / n
            let na = self.n as f64;
            let nb = cov_cols as f64;
            let n = na + nb;
            let delta = &bmean - &self.mean;
            let f = na * nb / n;
            let dl = delta.as_slice();
            let cols = self.m2.as_mut_slice().chunks_exact_mut(d);
            for (c, (m2c, bm2c)) in cols.zip(bm2.as_slice().chunks_exact(d)).enumerate() {
                for r in 0..=c {
                    m2c[r] += bm2c[r] + f * dl[r] * dl[c];
                }
            }
            self.mean += delta * (nb / n);
            self.n += cov_cols as u64;
        }
        if !pairs.is_empty() {
            let mut dx = DMatrix::<T>::zeros(d, pairs.len());
            for (dst, &t) in dx.as_mut_slice().chunks_exact_mut(d).zip(pairs) {
                let (a, b) = (&xs[t * d..(t + 1) * d], &xs[(t + 1) * d..(t + 2) * d]);
                for ((o, &va), &vb) in dst.iter_mut().zip(a).zip(b) {
                    *o = vb - va;
                }
            }
            syrk_upper_add(&dx, pairs.len(), &mut self.sdd);
            self.n_diff += pairs.len() as u64;
        }
    }

    /// Merges another accumulator (same dimension) into this one.
    pub fn merge(&mut self, o: &Moments) {
        assert_eq!(self.dim, o.dim);
        if o.n > 0 {
            let na = self.n as f64;
            let nb = o.n as f64;
            let n = na + nb;
            let delta = &o.mean - &self.mean;
            let f = na * nb / n;
            for c in 0..self.dim {
                for r in 0..=c {
                    self.m2[(r, c)] += o.m2[(r, c)] + f * delta[r] * delta[c];
                }
            }
            self.mean += delta * (nb / n);
            self.n += o.n;
        }
        self.sdd += &o.sdd;
        self.n_diff += o.n_diff;
    }

    /// Mean, covariance `C = <(x - mean)(x - mean)^T>` and derivative moment
    /// `<xdot xdot^T>`, both full symmetric.
    pub fn finish(&self) -> (DVector<f64>, DMatrix<f64>, DMatrix<f64>) {
        let d = self.dim;
        let mut c = self.m2.clone() / (self.n.max(1) as f64);
        let mut s = self.sdd.clone() / (self.n_diff.max(1) as f64);
        for j in 0..d {
            for i in 0..j {
                c[(j, i)] = c[(i, j)];
                s[(j, i)] = s[(i, j)];
            }
        }
        (self.mean.clone(), c, s)
    }
}

/// A trained linear SFA: `y = W x + b` with `W` (`out_dim x in_dim`) and `b = -W mean`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinearSfa {
    /// Projection, one output per row.
    pub w: DMatrix<f32>,
    /// Bias `-W mean` (removes the training mean, Eq. 2).
    pub b: DVector<f32>,
}

impl LinearSfa {
    /// Input dimension.
    pub fn in_dim(&self) -> usize {
        self.w.ncols()
    }
    /// Output dimension.
    pub fn out_dim(&self) -> usize {
        self.w.nrows()
    }
}

/// Diagnostics of one [`solve_linear_sfa`] call.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveInfo {
    /// Covariance eigendirections dropped before whitening (rank deficiency).
    pub dropped: usize,
    /// Eigenvalues of the whitened derivative covariance for the kept outputs, ascending:
    /// the Delta values (Eq. 1) of the outputs on the training data.
    pub delta: Vec<f64>,
    /// Outputs that could not be filled because fewer than `out_dim` directions survived
    /// whitening; those outputs are constant 0.
    pub missing: usize,
}

/// Whitening / noise parameters for [`solve_linear_sfa`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveParams {
    /// Relative eigenvalue threshold (see `SfaConfig::whitening_threshold`).
    pub rel_threshold: f64,
    /// Absolute eigenvalue floor (see `SfaConfig::min_variance`).
    pub min_variance: f64,
    /// Variance of white noise whose expected effect is added to the moments
    /// (`C += v I`, `<xdot xdot^T> += 2 v I`); 0 for none.
    pub noise_var: f64,
}

/// Eigen-decomposition with eigenpairs sorted by eigenvalue (nalgebra's are unsorted).
fn sorted_eigen(m: DMatrix<f64>, ascending: bool) -> (Vec<f64>, DMatrix<f64>) {
    let n = m.nrows();
    let e = SymmetricEigen::new(m);
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|&a, &b| {
        let o = e.eigenvalues[a].total_cmp(&e.eigenvalues[b]);
        if ascending {
            o
        } else {
            o.reverse()
        }
    });
    let vals = idx.iter().map(|&i| e.eigenvalues[i]).collect();
    let mut vecs = DMatrix::zeros(n, n);
    for (k, &i) in idx.iter().enumerate() {
        vecs.set_column(k, &e.eigenvectors.column(i));
    }
    (vals, vecs)
}

/// A linear SFA solution in f64: `y = w x + b` (`w`: `out_dim x in_dim`).
#[derive(Clone, Debug, PartialEq)]
pub struct LinearSfa64 {
    /// Projection, one output per row.
    pub w: DMatrix<f64>,
    /// Bias `-w mean`.
    pub b: DVector<f64>,
}

impl LinearSfa64 {
    /// Rounds to the f32 form used by the network.
    pub fn to_f32(&self) -> LinearSfa {
        LinearSfa {
            w: self.w.map(|v| v as f32),
            b: self.b.map(|v| v as f32),
        }
    }
}

/// Solves linear SFA from accumulated moments (paper Eqs. 1-4): the outputs `y = W(x - mean)`
/// with zero mean (Eq. 2), unit variance (Eq. 3), decorrelated (Eq. 4), and minimal
/// `Delta = <ydot^2>` (Eq. 1), slowest first.
///
/// Method: eigendecompose `C = U L U^T`, drop directions with eigenvalue at or below
/// `max(rel_threshold * L_max, min_variance)` (and any of eigenvalue 0 or less), whiten with `S = U_k L_k^(-1/2)`, eigendecompose
/// `S^T <xdot xdot^T> S = V D V^T` and take the `out_dim` smallest: `W = (S V)^T`.
/// If fewer than `out_dim` directions survive, the remaining outputs are zero.
pub fn solve_linear_sfa_f64(
    m: &Moments,
    out_dim: usize,
    p: SolveParams,
) -> (LinearSfa64, SolveInfo) {
    let d = m.dim();
    let (mean, mut c, mut s) = m.finish();
    for i in 0..d {
        c[(i, i)] += p.noise_var; // expected noise: C + v I
        s[(i, i)] += 2.0 * p.noise_var; // derivative of white noise: 2 v I
    }
    let (lam, u) = sorted_eigen(c, false);
    let lmax = lam.first().copied().unwrap_or(0.0);
    let thr = (p.rel_threshold * lmax).max(p.min_variance);
    let k = lam.iter().take_while(|&&l| l > thr && l > 0.0).count();
    let dropped = d - k;
    // whitening matrix S = U_k L_k^{-1/2}  (d x k): S^T C S = I (Eqs. 3, 4)
    let mut sw = DMatrix::<f64>::zeros(d, k);
    for j in 0..k {
        let f = 1.0 / lam[j].sqrt();
        for i in 0..d {
            sw[(i, j)] = u[(i, j)] * f;
        }
    }
    let m_out = out_dim.min(k);
    let mut w = DMatrix::<f64>::zeros(out_dim, d);
    let mut delta = Vec::with_capacity(m_out);
    if k > 0 {
        // whitened derivative covariance; its smallest eigenvalues minimise Eq. (1)
        let sd = s * &sw;
        let wd = sw.transpose() * sd;
        let (dl, v) = sorted_eigen(wd, true);
        let proj = &sw * v.columns(0, m_out); // d x m_out
        for j in 0..m_out {
            // sign convention: the largest-magnitude weight of each output is positive
            let col = proj.column(j);
            let imax = col.iamax();
            let sg = if col[imax] < 0.0 { -1.0 } else { 1.0 };
            for i in 0..d {
                w[(j, i)] = sg * col[i];
            }
            delta.push(dl[j]);
        }
    }
    let b = -(&w * &mean); // Eq. (2): zero mean
    (
        LinearSfa64 { w, b },
        SolveInfo {
            dropped,
            delta,
            missing: out_dim - m_out,
        },
    )
}

/// [`solve_linear_sfa_f64`] rounded to f32 weights (the network's form).
pub fn solve_linear_sfa(m: &Moments, out_dim: usize, p: SolveParams) -> (LinearSfa, SolveInfo) {
    let (l, i) = solve_linear_sfa_f64(m, out_dim, p);
    (l.to_f32(), i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn params() -> SolveParams {
        SolveParams {
            rel_threshold: 1e-6,
            min_variance: 1e-12,
            noise_var: 0.0,
        }
    }

    fn apply(l: &LinearSfa, x: &DMatrix<f32>) -> DMatrix<f64> {
        let mut y = l.w.clone() * x;
        for mut c in y.column_iter_mut() {
            c += &l.b;
        }
        y.map(|v| v as f64)
    }

    #[test]
    fn syrk_matches_full_product() {
        // d = 300 splits into three even blocks of 100 rows; d = 301 into blocks of 101, 101
        // and 99, so the last block is cut short. Only the first 50 of 53 columns count.
        for d in [300, 301] {
            let x = DMatrix::<f32>::from_fn(d, 53, |i, j| ((i * 7 + j * 13) % 17) as f32 - 8.0);
            let mut out = DMatrix::<f64>::zeros(d, d);
            syrk_upper_add(&x, 50, &mut out);
            let x50 = x.columns(0, 50);
            let full = (x50 * x50.transpose()).map(|v| v as f64);
            for c in 0..d {
                for r in 0..=c {
                    assert_abs_diff_eq!(out[(r, c)], full[(r, c)], epsilon = 1e-3);
                }
            }
        }
    }

    #[test]
    fn syrk_gives_the_bits_of_one_gemm_per_block_pair() {
        // The reference is what syrk_upper_add computed before it sliced the columns: one
        // nalgebra gemm per block pair over all of them. Shapes: fewer than 6 rows or columns
        // (nalgebra's column-by-column path, which must stay so), one block (6, 64), blocks cut
        // short (130, 301) and the network's 560; column counts around the slice of 256 and
        // past several, with extra columns beyond `ncols` that must not count. Values are not
        // integers, so that any other order of the sums rounds differently.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (d, ncols) in [
            (3, 40),
            (5, 300),
            (64, 5),
            (6, 6),
            (64, 300),
            (130, 257),
            (301, 511),
            (560, 1024),
            (560, 1100),
        ] {
            let x = DMatrix::<f32>::from_fn(d, ncols + 3, |_, _| rng.random_range(-1.5..2.5));
            let nb = d.div_ceil(SYRK_BLOCK);
            let bs = d.div_ceil(nb);
            let mut want = DMatrix::<f64>::from_element(d, d, 0.25);
            syrk_upper_add_small(&x, ncols, &mut want, nb, bs);
            let mut got = DMatrix::<f64>::from_element(d, d, 0.25);
            syrk_upper_add(&x, ncols, &mut got);
            for c in 0..d {
                for r in 0..=c {
                    assert_eq!(
                        got[(r, c)].to_bits(),
                        want[(r, c)].to_bits(),
                        "f32, d {d}, {ncols} columns, ({r}, {c})"
                    );
                }
            }
            let x64 = x.map(|v| f64::from(v) * 1.000_000_1);
            let mut want = DMatrix::<f64>::zeros(d, d);
            syrk_upper_add_small(&x64, ncols, &mut want, nb, bs);
            let mut got = DMatrix::<f64>::zeros(d, d);
            syrk_upper_add(&x64, ncols, &mut got);
            assert_eq!(got, want, "f64, d {d}, {ncols} columns");
        }
    }

    #[test]
    fn an_accumulator_of_no_dimensions_counts_its_samples_and_pairs() {
        let mut m = Moments::new(0);
        m.add_block(&DMatrix::<f32>::zeros(0, 5), 5, &[0, 1, 3]);
        m.add_block(&DMatrix::<f64>::zeros(0, 2), 2, &[0]);
        assert_eq!((m.count(), m.diff_count()), (7, 4));
        let (mean, c, s) = m.finish();
        assert_eq!((mean.len(), c.len(), s.len()), (0, 0, 0));
    }

    #[test]
    fn bytes_for_is_the_heap_that_a_new_accumulator_holds() {
        // The network sizes its groups of accumulators by this figure (max_accumulator_bytes).
        for d in [1, 3, 7, 40] {
            let m = Moments::new(d);
            let held = (m.mean.len() + m.m2.len() + m.sdd.len()) * std::mem::size_of::<f64>();
            assert_eq!(Moments::bytes_for(d), held, "dim {d}");
        }
    }

    #[test]
    fn a_block_of_pairs_alone_adds_derivatives_and_leaves_the_samples_as_they_were() {
        let x = DMatrix::<f64>::from_fn(3, 6, |i, j| (i * 5 + j * j) as f64 * 0.5 - 1.0);
        let mut m = Moments::new(3);
        m.add_block(&x, 6, &[]);
        let (mean0, c0, s0) = m.finish();
        assert_eq!(s0, DMatrix::zeros(3, 3));
        m.add_block(&x, 0, &[1, 3]);
        assert_eq!((m.count(), m.diff_count()), (6, 2));
        let (mean1, c1, s1) = m.finish();
        assert_eq!(mean1, mean0);
        assert_eq!(c1, c0);
        let d1 = x.column(2) - x.column(1);
        let d3 = x.column(4) - x.column(3);
        let want = (&d1 * d1.transpose() + &d3 * d3.transpose()) / 2.0;
        for (a, b) in s1.iter().zip(want.iter()) {
            assert_abs_diff_eq!(*a, *b, epsilon = 1e-12);
        }
    }

    #[test]
    fn merging_accumulators_without_samples_keeps_every_moment_finite() {
        // An empty accumulator, and one of derivative pairs only, merged into an empty one
        // (the 0/0 of Chan's update must not be reached): the result is the pairs' moments.
        let x = DMatrix::<f64>::from_fn(2, 4, |i, j| (i + 3 * j) as f64);
        let mut pairs_only = Moments::new(2);
        pairs_only.add_block(&x, 0, &[0, 2]);
        let mut m = Moments::new(2);
        m.merge(&Moments::new(2));
        m.merge(&pairs_only);
        assert_eq!((m.count(), m.diff_count()), (0, 2));
        let (mean, c, s) = m.finish();
        assert_eq!(mean, DVector::zeros(2));
        assert_eq!(c, DMatrix::zeros(2, 2));
        assert_eq!(s, pairs_only.finish().2);
        // and samples merged in afterwards are the samples' moments
        let mut direct = Moments::new(2);
        direct.add_block(&x, 4, &[]);
        m.merge(&direct);
        assert_eq!(m.finish().0, direct.finish().0);
        assert_eq!(m.finish().1, direct.finish().1);
    }

    #[test]
    fn block_merge_equals_single_block() {
        let x = DMatrix::<f32>::from_fn(5, 200, |i, j| {
            ((j as f32) * 0.1 * (i as f32 + 1.0)).sin() + 3.0
        });
        let mut a = Moments::new(5);
        a.add_block(&x, 200, &(0..199).collect::<Vec<_>>());
        // two blocks sharing column 80: it counts once as a sample, once as a pair end
        let mut c1 = Moments::new(5);
        c1.add_block(
            &x.columns(0, 81).into_owned(),
            80,
            &(0..80).collect::<Vec<_>>(),
        );
        let mut c2 = Moments::new(5);
        c2.add_block(
            &x.columns(80, 120).into_owned(),
            120,
            &(0..119).collect::<Vec<_>>(),
        );
        c1.merge(&c2);
        let (ma, ca, sa) = a.finish();
        let (mc, cc, sc) = c1.finish();
        assert_eq!(c1.count(), 200);
        assert_eq!(c1.diff_count(), 199);
        for i in 0..5 {
            assert_abs_diff_eq!(ma[i], mc[i], epsilon = 1e-9);
            for j in 0..5 {
                assert_abs_diff_eq!(ca[(i, j)], cc[(i, j)], epsilon = 1e-6);
                assert_abs_diff_eq!(sa[(i, j)], sc[(i, j)], epsilon = 1e-6);
            }
        }
    }

    #[test]
    fn outputs_are_white_and_sorted() {
        // mixture of sines of different frequencies
        let n = 4000;
        let src = DMatrix::<f64>::from_fn(4, n, |i, t| {
            let f = [0.003, 0.011, 0.05, 0.2][i];
            (t as f64 * f * std::f64::consts::TAU + i as f64).sin()
        });
        let mix = DMatrix::<f64>::from_row_slice(
            6,
            4,
            &[
                1.0, 0.5, 0.2, 0.1, 0.3, 1.0, 0.1, 0.7, 0.2, 0.2, 1.0, 0.3, 0.9, 0.1, 0.3, 1.0,
                0.5, 0.5, 0.5, 0.5, 0.1, 0.9, 0.4, 0.2,
            ],
        );
        let x = (&mix * &src).map(|v| (v + 2.0) as f32);
        let mut m = Moments::new(6);
        m.add_block(&x, n, &(0..n - 1).collect::<Vec<_>>());
        let (l, info) = solve_linear_sfa(&m, 3, params());
        assert_eq!(info.dropped, 2, "6 signals of rank 4");
        assert_eq!(info.missing, 0);
        assert!(
            info.delta.windows(2).all(|w| w[0] <= w[1]),
            "{:?}",
            info.delta
        );
        let y = apply(&l, &x);
        for i in 0..3 {
            let mean = y.row(i).mean();
            assert_abs_diff_eq!(mean, 0.0, epsilon = 1e-5);
            for j in 0..3 {
                let cov = y.row(i).dot(&y.row(j)) / n as f64;
                assert_abs_diff_eq!(cov, if i == j { 1.0 } else { 0.0 }, epsilon = 1e-4);
            }
        }
        // slowest output recovers the slowest source
        let s0 = src.row(0);
        let corr = y.row(0).dot(&s0) / (n as f64) / (s0.dot(&s0) / n as f64).sqrt();
        assert!(corr.abs() > 0.999, "corr = {corr}");
    }

    /// Moments of 1-D samples alternating -1, +1: mean 0, variance exactly 1.
    fn unit_variance_1d(n: usize) -> Moments {
        let x = DMatrix::<f64>::from_fn(1, n, |_, j| if j % 2 == 0 { -1.0 } else { 1.0 });
        let mut m = Moments::new(1);
        m.add_block(&x, n, &(0..n - 1).collect::<Vec<_>>());
        m
    }

    #[test]
    fn a_direction_whose_variance_equals_the_floor_is_dropped() {
        let m = unit_variance_1d(8);
        assert_eq!(m.finish().1[(0, 0)], 1.0);
        let floor = |min_variance: f64| SolveParams {
            rel_threshold: 0.0,
            min_variance,
            noise_var: 0.0,
        };
        // kept only strictly above the floor
        assert_eq!(solve_linear_sfa_f64(&m, 1, floor(1.0)).1.dropped, 1);
        assert_eq!(solve_linear_sfa_f64(&m, 1, floor(0.999)).1.dropped, 0);
        // A zero-variance direction is never whitened (its 1/sqrt(0) is infinite), even under
        // negative thresholds, which the config rejects but a caller of SolveParams may pass:
        // variances 1 and 0, threshold max(-1 * 1, -1) = -1.
        let x = DMatrix::<f64>::from_fn(2, 6, |i, j| match i {
            0 if j % 2 == 0 => -1.0,
            0 => 1.0,
            _ => 0.5,
        });
        let mut zero = Moments::new(2);
        zero.add_block(&x, 6, &(0..5).collect::<Vec<_>>());
        let negative = SolveParams {
            rel_threshold: -1.0,
            min_variance: -1.0,
            noise_var: 0.0,
        };
        let (l, info) = solve_linear_sfa_f64(&zero, 2, negative);
        assert_eq!((info.dropped, info.missing), (1, 1));
        assert!(l.w.iter().chain(l.b.iter()).all(|v| v.is_finite()));
    }

    #[test]
    fn the_rank_threshold_is_relative_to_the_largest_variance() {
        // Two independent directions with variances 1e4 and 1: at rel_threshold 1e-3 the
        // threshold is 1e-3 * 1e4 = 10, so the small direction goes; at 1e-5 it is 0.1 and
        // both stay.
        let n = 400;
        let x = DMatrix::<f64>::from_fn(2, n, |i, t| {
            let s = if (t / 2) % 2 == 0 { -1.0 } else { 1.0 };
            let c = if t % 2 == 0 { -1.0 } else { 1.0 };
            if i == 0 {
                100.0 * s
            } else {
                c
            }
        });
        let mut m = Moments::new(2);
        m.add_block(&x, n, &(0..n - 1).collect::<Vec<_>>());
        let rel = |rel_threshold: f64| SolveParams {
            rel_threshold,
            min_variance: 0.0,
            noise_var: 0.0,
        };
        assert_eq!(solve_linear_sfa_f64(&m, 2, rel(1e-3)).1.dropped, 1);
        assert_eq!(solve_linear_sfa_f64(&m, 2, rel(1e-5)).1.dropped, 0);
    }

    #[test]
    fn the_largest_weight_of_each_output_is_positive() {
        // An eigenvector's sign is arbitrary; the solver fixes it so that a feature's sign does
        // not depend on the eigen-solver's rounding. 8 mixed sines, all 8 outputs, 3 mixings.
        let n = 3000;
        for seed in 0..3u64 {
            let x = DMatrix::<f64>::from_fn(8, n, |i, t| {
                let f = 0.002 * (i as f64 + 1.0) * (1.0 + 0.3 * seed as f64);
                let phase = (i as u64 * 7 + seed * 3) as f64;
                (t as f64 * f * std::f64::consts::TAU + phase).sin()
                    + 0.3 * ((t * (i + 2)) as f64 * 0.37 + seed as f64).cos()
            });
            let mut m = Moments::new(8);
            m.add_block(&x, n, &(0..n - 1).collect::<Vec<_>>());
            let (l, info) = solve_linear_sfa_f64(&m, 8, params());
            assert_eq!(info.missing, 0);
            for j in 0..8 {
                let row = l.w.row(j);
                let big = row
                    .iter()
                    .copied()
                    .fold(0.0f64, |a, v| if v.abs() > a.abs() { v } else { a });
                assert!(
                    big > 0.0,
                    "seed {seed}, output {j}: largest weight {big} of {row}"
                );
            }
        }
    }

    #[test]
    fn constant_input_is_finite() {
        let x = DMatrix::<f32>::from_element(4, 100, 0.25);
        let mut m = Moments::new(4);
        m.add_block(&x, 100, &(0..99).collect::<Vec<_>>());
        let (l, info) = solve_linear_sfa(&m, 2, params());
        assert_eq!(info.dropped, 4);
        assert_eq!(info.missing, 2);
        assert!(l.w.iter().all(|v| v.is_finite()) && l.b.iter().all(|v| v.is_finite()));
        let y = apply(&l, &x);
        assert!(y.iter().all(|v| *v == 0.0));
    }

    #[test]
    fn expected_noise_regularizes() {
        let x = DMatrix::<f32>::from_element(3, 50, 1.0);
        let mut m = Moments::new(3);
        m.add_block(&x, 50, &(0..49).collect::<Vec<_>>());
        let (_, info) = solve_linear_sfa(
            &m,
            3,
            SolveParams {
                noise_var: 0.01,
                ..params()
            },
        );
        assert_eq!(info.dropped, 0);
        for d in info.delta {
            assert_abs_diff_eq!(d, 2.0, epsilon = 1e-9);
        }
    }
}
