//! sfa::gemm: the forward pass's products `y = W x + b`, with the bits of nalgebra's `gemm` but
//! without its copies.
//!
//! For more than 5 rows, inner dimensions and columns, nalgebra's `gemm` hands `W x` to
//! matrixmultiply, which copies ("packs") both operands into its own layout at every call: in
//! the lock-step loop that was a third of the SFA's time, most of it for the inputs `x`, which
//! are new at every call. On x86-64 with AVX-512, matrixmultiply's kernel
//! (`kernel_target_avx512`, 0.3.11) gives each element of `W x` one chain of fused
//! multiply-adds per block of 256 of the inner dimension, in order and starting from +0, stores
//! the first block's sum and adds each further block's sum to it. Which elements share a tile,
//! and how the operands were copied, change no element's arithmetic. [`linear`] computes the
//! same chains, reading `W` (column-major, so each inner index is one load of a column's rows)
//! and `x` where they lie, then adds `b` as nalgebra's caller did (`y + b`). Every feature
//! therefore has the bits it had before (NaN payloads aside, which a run treats as a failure
//! anyway): `tests::the_products_have_the_bits_of_nalgebras_gemm`.
//!
//! Elsewhere it declines (`false`) and the caller keeps nalgebra: without AVX-512 (matrixmultiply
//! then uses its AVX2 or SSE kernels, whose epilogues differ), when matrixmultiply was built to
//! test another kernel (its `MMTEST_FEATURE`), and for 5 or fewer rows, inner dimensions or
//! columns, which nalgebra computes column by column with `gemv` (no FMA).

use nalgebra::{DMatrix, DVector};

/// nalgebra's `gemm` calls matrixmultiply only when every dimension exceeds this
/// (`SMALL_DIM` in nalgebra 0.35's `blas_uninit.rs`), and otherwise computes column by column
/// (`gemv`, no FMA, other rounding). The one statement of that rule: the moments
/// (`linear::syrk_upper_add`) and the memo's padding (`network::GEMM_KERNEL_ABOVE`) follow it.
pub(crate) const NALGEBRA_SMALL_DIM: usize = 5;

/// `y[:, 0..n] = w x[:, 0..n] + b`, with the bits nalgebra's `gemm` followed by `+= b` gives,
/// if this CPU and these sizes take the path described in the module's comment; otherwise
/// nothing is written and the answer is `false`.
///
/// # Panics
/// If the shapes do not fit (`x` must have `w.ncols()` rows, `y` `w.nrows()`, `b` `w.nrows()`
/// entries, and both at least `n` columns), as nalgebra's `gemm` would.
pub fn linear(
    w: &DMatrix<f32>,
    b: &DVector<f32>,
    x: &DMatrix<f32>,
    n: usize,
    y: &mut DMatrix<f32>,
) -> bool {
    let (m, k) = w.shape();
    assert!(
        x.nrows() == k && y.nrows() == m && b.len() == m && n <= x.ncols() && n <= y.ncols(),
        "linear: {m}x{k} weights, {} biases, input {}x{}, output {}x{}, {n} columns",
        b.len(),
        x.nrows(),
        x.ncols(),
        y.nrows(),
        y.ncols()
    );
    if m <= NALGEBRA_SMALL_DIM || k <= NALGEBRA_SMALL_DIM || n <= NALGEBRA_SMALL_DIM {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    if matrixmultiply_uses_avx512() {
        // SAFETY: AVX-512F is available (checked above); the shapes were checked against the
        // buffers, which are column-major with column strides k (x), m (w, y).
        unsafe { avx512::linear(m, k, n, w.as_ptr(), b.as_ptr(), x.as_ptr(), y.as_mut_ptr()) };
        return true;
    }
    false
}

/// Whether matrixmultiply picks its AVX-512 kernel for `sgemm`: the CPU has AVX-512F and the
/// build did not restrict matrixmultiply to other kernels (`MMTEST_FEATURE`, read when both
/// crates were compiled). Our `Cargo.toml` enables matrixmultiply's `avx512` feature, and our
/// minimum Rust (1.89) is the one its build script requires for that kernel.
#[cfg(target_arch = "x86_64")]
fn matrixmultiply_uses_avx512() -> bool {
    static USES: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *USES.get_or_init(|| {
        let allowed = match option_env!("MMTEST_FEATURE") {
            None | Some("") => true,
            Some(list) => list.split(',').any(|f| f == "avx512f"),
        };
        allowed && std::is_x86_feature_detected!("avx512f")
    })
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    /// matrixmultiply's depth block for f32 (`S_KC`): each element's sum restarts from +0 at
    /// every multiple of it. The same constant cuts the moments' products (`linear::K_SLICE`).
    const KC: usize = crate::sfa::linear::K_SLICE;
    /// Columns of `x` per tile: 2 x 12 accumulators, 2 weight vectors and a broadcast fit the
    /// 32 vector registers.
    const NR: usize = 12;
    /// Rows of `W` per tile: two vectors of 16.
    const MR: usize = 32;

    /// One tile: up to [`MR`] rows of `W` (a lane mask per vector) against some columns of `x`.
    struct Tile {
        w: *const f32,
        ldw: usize,
        k: usize,
        b: *const f32,
        x: *const f32,
        ldx: usize,
        y: *mut f32,
        ldy: usize,
        masks: [__mmask16; 2],
    }

    /// The lanes of a vector that hold the first `rows` rows.
    fn mask(rows: usize) -> __mmask16 {
        if rows >= 16 {
            0xffff
        } else {
            ((1u32 << rows) - 1) as __mmask16
        }
    }

    /// `y = w x + b` for an `m x k` column-major `w`, a `k x n` column-major `x` and an
    /// `m x n` column-major `y`.
    ///
    /// # Safety
    /// AVX-512F must be available, and the pointers must hold those shapes (`b`: m values).
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn linear(
        m: usize,
        k: usize,
        n: usize,
        w: *const f32,
        b: *const f32,
        x: *const f32,
        y: *mut f32,
    ) {
        for j in (0..n).step_by(NR) {
            let nt = (n - j).min(NR);
            for i in (0..m).step_by(MR) {
                let rows = (m - i).min(MR);
                let t = Tile {
                    w: w.add(i),
                    ldw: m,
                    k,
                    b: b.add(i),
                    x: x.add(j * k),
                    ldx: k,
                    y: y.add(j * m + i),
                    ldy: m,
                    masks: [mask(rows), mask(rows.saturating_sub(16))],
                };
                if rows > 16 {
                    columns::<2>(nt, &t)
                } else {
                    columns::<1>(nt, &t)
                }
            }
        }
    }

    /// Dispatches to the tile kernel for `nt` (1 to [`NR`]) columns.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn columns<const MV: usize>(nt: usize, t: &Tile) {
        match nt {
            1 => tile::<MV, 1>(t),
            2 => tile::<MV, 2>(t),
            3 => tile::<MV, 3>(t),
            4 => tile::<MV, 4>(t),
            5 => tile::<MV, 5>(t),
            6 => tile::<MV, 6>(t),
            7 => tile::<MV, 7>(t),
            8 => tile::<MV, 8>(t),
            9 => tile::<MV, 9>(t),
            10 => tile::<MV, 10>(t),
            11 => tile::<MV, 11>(t),
            12 => tile::<MV, 12>(t),
            _ => unreachable!("a tile has 1 to {NR} columns, not {nt}"),
        }
    }

    /// `MV` vectors of rows against `NT` columns: per depth block of [`KC`], one FMA chain per
    /// element from +0 (matrixmultiply's kernel), stored for the first block and added to
    /// what is stored for the others; after the last, `+ b`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn tile<const MV: usize, const NT: usize>(t: &Tile) {
        let mut k0 = 0;
        while k0 < t.k {
            let k1 = (k0 + KC).min(t.k);
            let mut acc = [[_mm512_setzero_ps(); MV]; NT];
            let mut wp = t.w.add(k0 * t.ldw);
            let mut xp = t.x.add(k0);
            for _ in k0..k1 {
                let mut wv = [_mm512_setzero_ps(); MV];
                for (v, wv) in wv.iter_mut().enumerate() {
                    *wv = _mm512_maskz_loadu_ps(t.masks[v], wp.add(16 * v));
                }
                for (c, acc) in acc.iter_mut().enumerate() {
                    let xv = _mm512_set1_ps(*xp.add(c * t.ldx));
                    for (acc, wv) in acc.iter_mut().zip(&wv) {
                        *acc = _mm512_fmadd_ps(*wv, xv, *acc);
                    }
                }
                wp = wp.add(t.ldw);
                xp = xp.add(1);
            }
            let last = k1 == t.k;
            for (c, acc) in acc.iter().enumerate() {
                for (v, &sum) in acc.iter().enumerate() {
                    let yp = t.y.add(c * t.ldy + 16 * v);
                    let mut s = sum;
                    if k0 > 0 {
                        s = _mm512_add_ps(_mm512_maskz_loadu_ps(t.masks[v], yp), s);
                    }
                    if last {
                        s = _mm512_add_ps(s, _mm512_maskz_loadu_ps(t.masks[v], t.b.add(16 * v)));
                    }
                    _mm512_mask_storeu_ps(yp, t.masks[v], s);
                }
            }
            k0 = k1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// nalgebra's path, as `node::apply_linear` had it.
    fn nalgebra_linear(w: &DMatrix<f32>, b: &DVector<f32>, x: &DMatrix<f32>, n: usize) -> Vec<u32> {
        let mut y = DMatrix::from_element(w.nrows(), x.ncols(), f32::NAN);
        let mut yv = y.columns_mut(0, n);
        yv.gemm(1.0, w, &x.columns(0, n), 0.0);
        for mut c in yv.column_iter_mut() {
            c += b;
        }
        y.iter().map(|v| v.to_bits()).collect()
    }

    /// Values of mixed sizes and signs, with exact zeros of both signs (whose sums test the
    /// +0 each chain starts from) and products that cancel.
    fn values(rng: &mut ChaCha8Rng, len: usize) -> Vec<f32> {
        (0..len)
            .map(|_| match rng.random_range(0..10) {
                0 => 0.0,
                1 => -0.0,
                2 => rng.random_range(-1e4f32..1e4),
                _ => rng.random_range(-1.0f32..1.0),
            })
            .collect()
    }

    #[test]
    fn the_products_have_the_bits_of_nalgebras_gemm() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // Rows around the two vectors of a tile, depths around the blocks of 256 (the paper's
        // 64, 512, 560 and 1152 among them), columns around the tiles of 12; the extra
        // output column must keep its NaN.
        let mut checked = 0;
        for &m in &[6, 15, 16, 17, 32, 33, 48, 50] {
            for &k in &[6, 64, 255, 256, 257, 512, 560, 1152] {
                for &n in &[6, 7, 12, 13, 24, 25, 50] {
                    let w = DMatrix::from_vec(m, k, values(&mut rng, m * k));
                    let b = DVector::from_vec(values(&mut rng, m));
                    let x = DMatrix::from_vec(k, n + 1, values(&mut rng, k * (n + 1)));
                    let want = nalgebra_linear(&w, &b, &x, n);
                    let mut y = DMatrix::from_element(m, n + 1, f32::NAN);
                    if linear(&w, &b, &x, n, &mut y) {
                        let got: Vec<u32> = y.iter().map(|v| v.to_bits()).collect();
                        assert!(
                            got == want,
                            "m {m}, k {k}, n {n}: other bits than nalgebra's"
                        );
                        checked += 1;
                    }
                }
            }
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f") {
            assert_eq!(checked, 8 * 8 * 7, "every shape takes the AVX-512 path");
        }
        eprintln!("{checked} shapes computed by the AVX-512 path");
    }

    #[test]
    fn five_or_fewer_rows_depths_or_columns_are_left_to_nalgebra() {
        let w = DMatrix::from_element(8, 8, 1.0f32);
        let b = DVector::from_element(8, 0.5f32);
        let x = DMatrix::from_element(8, 8, 2.0f32);
        let mut y = DMatrix::from_element(8, 8, -1.0f32);
        assert!(!linear(&w, &b, &x, 5, &mut y), "5 columns go to gemv");
        assert!(y.iter().all(|&v| v == -1.0), "declining writes nothing");
        let w5 = DMatrix::from_element(5, 8, 1.0f32);
        let mut y5 = DMatrix::from_element(5, 8, -1.0f32);
        assert!(!linear(&w5, &DVector::zeros(5), &x, 8, &mut y5), "5 rows");
        let w5k = DMatrix::from_element(8, 5, 1.0f32);
        let x5 = DMatrix::from_element(5, 8, 2.0f32);
        assert!(!linear(&w5k, &b, &x5, 8, &mut y), "depth 5");
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f") {
            assert!(
                linear(&w, &b, &x, 6, &mut y),
                "6 of everything is computed here"
            );
            // 8 products of 1 x 2, plus 0.5.
            assert!(y.columns(0, 6).iter().all(|&v| v == 16.5));
            assert!(y.columns(6, 2).iter().all(|&v| v == -1.0));
        }
    }

    #[test]
    fn each_mismatched_shape_is_refused() {
        // (input rows, input columns, output rows, output columns, biases, columns asked):
        // each case breaks one condition and keeps the others.
        let cases = [
            (7, 8, 8, 8, 8, 8),
            (8, 8, 7, 8, 8, 8),
            (8, 8, 8, 8, 7, 8),
            (8, 7, 8, 8, 8, 8),
            (8, 8, 8, 7, 8, 8),
        ];
        let w = DMatrix::from_element(8, 8, 1.0f32);
        for (xr, xc, yr, yc, nb, n) in cases {
            let x = DMatrix::from_element(xr, xc, 2.0f32);
            let b = DVector::zeros(nb);
            let mut y = DMatrix::zeros(yr, yc);
            let refused = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                linear(&w, &b, &x, n, &mut y)
            }));
            let message = refused.expect_err("a mismatched shape must panic");
            let text = message
                .downcast_ref::<String>()
                .expect("a formatted message");
            assert!(text.starts_with("linear: 8x8 weights"), "{text}");
        }
    }
}
