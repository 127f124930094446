//! Small fully connected networks: tanh hidden layers, linear outputs, plain SGD on
//! `0.5 * |y - target|^2` (or on a caller-given output gradient).
//!
//! All parameters live in one flat `Vec<f32>` (`[W0, b0, W1, b1, ...]`, each `W` row-major
//! `[out x in]`), which makes SGD, NaN checks, copying and checkpointing simple loops.
//! Forward/backward never allocate once their workspace is sized: single samples use a
//! [`Workspace`], minibatches a [`BatchWorkspace`]. Minibatches are *feature-major*
//! (`x[i * batch + b]` is feature `i` of sample `b`), so that the inner loops run over the
//! batch, contiguously, and auto-vectorise.
//!
//! `tanh` is a rational approximation ([`tanh_approx`], max abs error ~1e-7 against
//! `f32::tanh`) because libm's `tanhf` dominated the batch-1000 critic update.

use multiversion::multiversion;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::checkpoint::f32_blob;
use super::AgentError;

/// A multilayer perceptron with tanh hidden units and linear outputs.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Mlp {
    /// Layer widths, input first, output last (at least two entries).
    sizes: Vec<usize>,
    /// `[W0, b0, W1, b1, ...]`, `Wl` row-major `[sizes[l+1] x sizes[l]]`.
    #[serde(with = "f32_blob")]
    params: Vec<f32>,
}

/// Buffers for one-sample forward/backward passes of a given [`Mlp`] shape.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    /// Output of each layer (post-activation; the last is linear).
    acts: Vec<Vec<f32>>,
    /// Gradient w.r.t. the pre-activation of each layer.
    deltas: Vec<Vec<f32>>,
    /// Gradient w.r.t. the parameters (same layout as [`Mlp::params`]).
    grad: Vec<f32>,
    /// Gradient w.r.t. the input.
    d_input: Vec<f32>,
}

/// Buffers for minibatch forward/backward passes (feature-major, up to `capacity` samples).
#[derive(Clone, Debug, Default)]
pub struct BatchWorkspace {
    capacity: usize,
    batch: usize,
    acts: Vec<Vec<f32>>,
    deltas: Vec<Vec<f32>>,
    grad: Vec<f32>,
}

/// Rational approximation of `tanh` (the Padé-type form used by Eigen's `fast_tanh_float`),
/// accurate to about 1e-7 absolute in f32; written branch-free so that slice loops vectorise.
#[inline(always)]
pub fn tanh_approx(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347e-4;
    const B6: f32 = 1.198_258_4e-6;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let mut p = A13;
    p = p * x2 + A11;
    p = p * x2 + A9;
    p = p * x2 + A7;
    p = p * x2 + A5;
    p = p * x2 + A3;
    p = p * x2 + A1;
    let p = p * x;
    let mut q = B6;
    q = q * x2 + B4;
    q = q * x2 + B2;
    q = q * x2 + B0;
    p / q
}

/// `tanh` in place over a slice.
#[inline(always)]
fn tanh_slice(v: &mut [f32]) {
    for x in v.iter_mut() {
        *x = tanh_approx(*x);
    }
}

/// Dot product with 8 independent accumulators (lets the compiler vectorise without
/// reassociating a single sum; the result is deterministic).
#[inline(always)]
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    let mut acc = [0.0f32; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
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

/// Four dot products of `a` with each of `b`, side by side; each is bit for bit [`dot`]'s (the
/// same 8 accumulators, the same tail and the same final sum), only the chains overlap. (Four
/// named accumulators: an array of them was kept on the stack, not in registers.)
#[inline(always)]
fn dots(a: &[f32], b: [&[f32]; 4]) -> [f32; 4] {
    let n = a.len();
    assert!(b.iter().all(|r| r.len() == n), "dot product widths");
    let full = n - n % 8;
    let (mut s0, mut s1, mut s2, mut s3) = ([0.0f32; 8], [0.0f32; 8], [0.0f32; 8], [0.0f32; 8]);
    for c in (0..full).step_by(8) {
        let x: &[f32; 8] = a[c..c + 8].try_into().expect("8 floats");
        let y0: &[f32; 8] = b[0][c..c + 8].try_into().expect("8 floats");
        let y1: &[f32; 8] = b[1][c..c + 8].try_into().expect("8 floats");
        let y2: &[f32; 8] = b[2][c..c + 8].try_into().expect("8 floats");
        let y3: &[f32; 8] = b[3][c..c + 8].try_into().expect("8 floats");
        for k in 0..8 {
            s0[k] += x[k] * y0[k];
            s1[k] += x[k] * y1[k];
            s2[k] += x[k] * y2[k];
            s3[k] += x[k] * y3[k];
        }
    }
    let acc = [s0, s1, s2, s3];
    std::array::from_fn(|m| {
        let mut tail = 0.0;
        for (x, y) in a[full..].iter().zip(&b[m][full..]) {
            tail += x * y;
        }
        let s = &acc[m];
        ((s[0] + s[4]) + (s[1] + s[5])) + ((s[2] + s[6]) + (s[3] + s[7])) + tail
    })
}

/// The sums of `M` consecutive rows of `len` floats, each in row order from -0.0 (bit for bit
/// `iter().sum()`), side by side so that the `M` chains of additions overlap.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // one sample of every row per step: the chains interleave
fn sums<const M: usize>(rows: &[f32], len: usize) -> [f32; M] {
    assert_eq!(rows.len(), M * len, "rows of the sums");
    let r: [&[f32]; M] = std::array::from_fn(|m| &rows[m * len..(m + 1) * len]);
    let mut acc = [-0.0f32; M];
    for b in 0..len {
        for m in 0..M {
            acc[m] += r[m][b];
        }
    }
    acc
}

/// `y += a * x`.
#[inline(always)]
fn axpy(a: f32, x: &[f32], y: &mut [f32]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// `p -= lr * g`.
#[inline(always)]
fn sgd_slice(p: &mut [f32], g: &[f32], lr: f32) {
    for (pi, gi) in p.iter_mut().zip(g) {
        *pi -= lr * gi;
    }
}

/// Squared Euclidean distance.
#[inline]
pub(crate) fn dist2(a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    let mut acc = [0.0f32; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            let d = x[k] - y[k];
            acc[k] += d * d;
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += (x - y) * (x - y);
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

impl Mlp {
    /// A network with layer widths `sizes` (input, hidden..., output), Xavier/Glorot-uniform
    /// weights `U(-a, a)`, `a = sqrt(6 / (fan_in + fan_out))` (Glorot & Bengio 2010), zero biases.
    pub fn new<R: Rng + ?Sized>(sizes: &[usize], rng: &mut R) -> Result<Self, AgentError> {
        if sizes.len() < 2 || sizes.contains(&0) {
            return Err(AgentError::InvalidConfig(format!(
                "MLP layer sizes = {sizes:?}: expected at least two layers, all > 0"
            )));
        }
        let n: usize = sizes.windows(2).map(|w| w[1] * w[0] + w[1]).sum();
        let mut params = Vec::with_capacity(n);
        for w in sizes.windows(2) {
            let (fan_in, fan_out) = (w[0], w[1]);
            let a = (6.0 / (fan_in + fan_out) as f32).sqrt();
            for _ in 0..fan_in * fan_out {
                params.push(rng.random_range(-a..a));
            }
            params.extend(std::iter::repeat_n(0.0, fan_out));
        }
        Ok(Mlp {
            sizes: sizes.to_vec(),
            params,
        })
    }

    /// Layer widths (input first).
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        *self.sizes.last().expect("at least two layers")
    }

    /// All parameters, `[W0, b0, W1, b1, ...]`, `Wl` row-major `[out x in]`.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// Mutable parameters (same layout as [`Mlp::params`]).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// Whether every parameter is finite.
    pub fn is_finite(&self) -> bool {
        self.params.iter().all(|p| p.is_finite())
    }

    /// Number of weight layers.
    fn n_layers(&self) -> usize {
        self.sizes.len() - 1
    }

    /// Offset of layer `l`'s weights in `params`; its biases follow the weights.
    fn offset(&self, l: usize) -> usize {
        self.sizes[..=l]
            .windows(2)
            .map(|w| w[1] * w[0] + w[1])
            .sum()
    }

    /// Weights and biases of layer `l`.
    fn layer(&self, l: usize) -> (&[f32], &[f32]) {
        let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
        let o = self.offset(l);
        let (w, rest) = self.params[o..].split_at(n_in * n_out);
        (w, &rest[..n_out])
    }

    /// Sizes `ws` for this network (no-op, no allocation, when already sized).
    fn prepare(&self, ws: &mut Workspace) {
        let n = self.n_layers();
        ws.acts.resize_with(n, Vec::new);
        ws.deltas.resize_with(n, Vec::new);
        for l in 0..n {
            ws.acts[l].resize(self.sizes[l + 1], 0.0);
            ws.deltas[l].resize(self.sizes[l + 1], 0.0);
        }
        ws.grad.resize(self.params.len(), 0.0);
        ws.d_input.resize(self.sizes[0], 0.0);
    }

    /// Forward pass for one sample; returns the output (stored in `ws`).
    ///
    /// # Panics
    /// If `x.len() != self.input_dim()`.
    pub fn forward<'w>(&self, x: &[f32], ws: &'w mut Workspace) -> &'w [f32] {
        assert_eq!(x.len(), self.input_dim(), "MLP input width");
        self.prepare(ws);
        let n = self.n_layers();
        for l in 0..n {
            let (w, b) = self.layer(l);
            let n_in = self.sizes[l];
            let (prev, cur) = ws.acts.split_at_mut(l);
            let input: &[f32] = if l == 0 { x } else { &prev[l - 1] };
            let out = &mut cur[0];
            // z_j = b_j + sum_i W_ji a_i
            for (j, o) in out.iter_mut().enumerate() {
                *o = b[j] + dot(&w[j * n_in..(j + 1) * n_in], input);
            }
            if l + 1 < n {
                tanh_slice(out);
            }
        }
        &ws.acts[n - 1]
    }

    /// Backward pass for the sample last passed to [`Mlp::forward`] with the same `ws` and the
    /// same input `x`: given `d_out = dL/dy`, fills [`Workspace::grad`] with `dL/dparams` and
    /// [`Workspace::input_grad`] with `dL/dx`. Does not change the parameters.
    pub fn backward(&self, x: &[f32], d_out: &[f32], ws: &mut Workspace) {
        assert_eq!(d_out.len(), self.output_dim(), "MLP output gradient width");
        let n = self.n_layers();
        ws.deltas[n - 1].copy_from_slice(d_out); // linear output: dL/dz = dL/dy
        self.backprop(x, ws);
    }

    /// Backpropagates the output-layer delta already stored in `ws.deltas[n - 1]`.
    fn backprop(&self, x: &[f32], ws: &mut Workspace) {
        let n = self.n_layers();
        for l in (0..n).rev() {
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w, _) = self.layer(l);
            let o = self.offset(l);
            let input: &[f32] = if l == 0 { x } else { &ws.acts[l - 1] };
            let (lower, upper) = ws.deltas.split_at_mut(l);
            let delta = &upper[0];
            // dL/dW_ji = delta_j a_i ; dL/db_j = delta_j
            let (gw, gb) = ws.grad[o..o + n_in * n_out + n_out].split_at_mut(n_in * n_out);
            for (j, &dj) in delta.iter().enumerate() {
                for (g, a) in gw[j * n_in..(j + 1) * n_in].iter_mut().zip(input) {
                    *g = dj * a;
                }
                gb[j] = dj;
            }
            // dL/da_i = sum_j W_ji delta_j ; through tanh: * (1 - a_i^2)
            let d_prev: &mut [f32] = if l == 0 {
                &mut ws.d_input
            } else {
                &mut lower[l - 1]
            };
            d_prev.fill(0.0);
            for (j, &dj) in delta.iter().enumerate() {
                axpy(dj, &w[j * n_in..(j + 1) * n_in], d_prev);
            }
            if l > 0 {
                for (d, a) in d_prev.iter_mut().zip(&ws.acts[l - 1]) {
                    *d *= 1.0 - a * a;
                }
            }
        }
    }

    /// Plain SGD: `params -= lr * grad`.
    pub fn sgd(&mut self, grad: &[f32], lr: f32) {
        assert_eq!(grad.len(), self.params.len(), "gradient length");
        sgd_slice(&mut self.params, grad, lr);
    }

    /// One SGD step on `0.5 * |f(x) - target|^2` for one sample; returns the loss before the
    /// step. (CACLA's actor update towards the taken action uses this.)
    pub fn train_towards(&mut self, x: &[f32], target: &[f32], lr: f32, ws: &mut Workspace) -> f32 {
        assert_eq!(target.len(), self.output_dim(), "MLP target width");
        self.forward(x, ws);
        let n = self.n_layers();
        let mut loss = 0.0;
        // dL/dy = y - target for L = 0.5 |y - target|^2
        for ((d, y), t) in ws.deltas[n - 1].iter_mut().zip(&ws.acts[n - 1]).zip(target) {
            let e = y - t;
            loss += 0.5 * e * e;
            *d = e;
        }
        self.backprop(x, ws);
        sgd_slice(&mut self.params, &ws.grad, lr);
        loss
    }

    /// Sizes `ws` for `batch` samples (allocation only when the capacity grows).
    fn prepare_batch(&self, ws: &mut BatchWorkspace, batch: usize) {
        let n = self.n_layers();
        ws.capacity = ws.capacity.max(batch);
        ws.batch = batch;
        ws.acts.resize_with(n, Vec::new);
        ws.deltas.resize_with(n, Vec::new);
        for l in 0..n {
            ws.acts[l].resize(self.sizes[l + 1] * batch, 0.0);
            ws.deltas[l].resize(self.sizes[l + 1] * batch, 0.0);
        }
        ws.grad.resize(self.params.len(), 0.0);
    }

    /// Forward pass for a feature-major minibatch `x` (`[input_dim x batch]`); returns the
    /// feature-major output `[output_dim x batch]` (stored in `ws`).
    pub fn forward_batch<'w>(
        &self,
        x: &[f32],
        batch: usize,
        ws: &'w mut BatchWorkspace,
    ) -> &'w [f32] {
        assert_eq!(x.len(), self.input_dim() * batch, "MLP batch input size");
        self.prepare_batch(ws, batch);
        let n = self.n_layers();
        for l in 0..n {
            let (w, b) = self.layer(l);
            let (prev, cur) = ws.acts.split_at_mut(l);
            let input: &[f32] = if l == 0 { x } else { &prev[l - 1] };
            layer_forward_batch(w, b, input, &mut cur[0], self.sizes[l], batch, l + 1 < n);
        }
        &ws.acts[n - 1]
    }

    /// Backward pass for the minibatch last passed to [`Mlp::forward_batch`] (same `x`, same
    /// `ws`): given feature-major `d_out = dL/dY`, fills [`BatchWorkspace::grad`] with
    /// `dL/dparams` summed over the batch.
    pub fn backward_batch(&self, x: &[f32], d_out: &[f32], ws: &mut BatchWorkspace) {
        let n = self.n_layers();
        assert_eq!(
            d_out.len(),
            self.output_dim() * ws.batch,
            "MLP batch gradient size"
        );
        ws.deltas[n - 1].copy_from_slice(d_out);
        self.backprop_batch(x, ws);
    }

    /// Backpropagates the output-layer deltas already stored in `ws.deltas[n - 1]`.
    fn backprop_batch(&self, x: &[f32], ws: &mut BatchWorkspace) {
        let batch = ws.batch;
        let n = self.n_layers();
        for l in (0..n).rev() {
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w, _) = self.layer(l);
            let o = self.offset(l);
            let input: &[f32] = if l == 0 { x } else { &ws.acts[l - 1] };
            let (gw, gb) = ws.grad[o..o + n_in * n_out + n_out].split_at_mut(n_in * n_out);
            let (lower, upper) = ws.deltas.split_at_mut(l);
            let below = match l {
                0 => None,
                _ => Some((&mut lower[l - 1][..], &ws.acts[l - 1][..])),
            };
            layer_backprop_batch(w, input, &upper[0], gw, gb, below, n_in, batch);
        }
    }

    /// One minibatch SGD step on the batch mean of `0.5 * |f(x_b) - target_b|^2`; `x` and
    /// `targets` are feature-major. Returns the mean loss before the step.
    pub fn train_batch_towards(
        &mut self,
        x: &[f32],
        targets: &[f32],
        batch: usize,
        lr: f32,
        ws: &mut BatchWorkspace,
    ) -> f32 {
        self.step_towards(x, targets, batch, None, lr, ws)
    }

    /// One minibatch SGD step on `sum_b w_b 0.5 |f(x_b) - target_b|^2 / sum_b w_b`: as
    /// [`Mlp::train_batch_towards`] with a weight `w_b >= 0` per sample (a sample with weight 0
    /// does not move the net). Returns that weighted mean loss before the step; with all
    /// weights 0 it does nothing and returns 0.
    pub fn train_batch_towards_weighted(
        &mut self,
        x: &[f32],
        targets: &[f32],
        weights: &[f32],
        lr: f32,
        ws: &mut BatchWorkspace,
    ) -> f32 {
        let total: f32 = weights.iter().sum();
        if total <= 0.0 {
            return 0.0;
        }
        self.step_towards(x, targets, weights.len(), Some((weights, total)), lr, ws)
    }

    /// The step of both: `weights = None` is weight 1 for every sample (sum = `batch`).
    fn step_towards(
        &mut self,
        x: &[f32],
        targets: &[f32],
        batch: usize,
        weights: Option<(&[f32], f32)>,
        lr: f32,
        ws: &mut BatchWorkspace,
    ) -> f32 {
        assert_eq!(
            targets.len(),
            self.output_dim() * batch,
            "MLP batch target size"
        );
        self.forward_batch(x, batch, ws);
        let n = self.n_layers();
        let inv = 1.0 / weights.map_or(batch as f32, |(_, total)| total);
        let mut loss = 0.0;
        // dL/dY[j, b] = w_b (Y[j, b] - T[j, b]) / sum w, written into the output-layer delta
        // buffer (feature-major rows of `batch`).
        let (acts, deltas) = (&ws.acts[n - 1], &mut ws.deltas[n - 1]);
        for ((drow, yrow), trow) in deltas
            .chunks_exact_mut(batch)
            .zip(acts.chunks_exact(batch))
            .zip(targets.chunks_exact(batch))
        {
            for (b, ((d, y), t)) in drow.iter_mut().zip(yrow).zip(trow).enumerate() {
                let w = weights.map_or(1.0, |(w, _)| w[b]);
                let e = y - t;
                loss += 0.5 * w * e * e;
                *d = w * e * inv;
            }
        }
        self.backprop_batch(x, ws);
        sgd_slice(&mut self.params, &ws.grad, lr);
        loss * inv
    }
}

/// Samples per register block of the minibatch kernels (one AVX-512 register of f32).
const LANES: usize = 16;

/// Samples per block of the forward kernel: two AVX-512 registers per output, so that a block
/// of 4 outputs has 8 independent chains of additions in flight.
const FORWARD_SAMPLES: usize = 2 * LANES;

/// One layer of [`Mlp::forward_batch`]: `out[j, :] = b_j + sum_i W_ji input[i, :]` over a
/// feature-major batch (`input`: `n_in` rows of `batch`), then tanh when `hidden`.
///
/// Blocks of 4 outputs x 32 samples stay in registers while the inputs stream past, one load of
/// each input row per block, and get their tanh before they are stored. Each output is still
/// `b_j`, then `+ W_j0 a_0`, `+ W_j1 a_1`, ... in that order, whatever the blocking, so the bits
/// are those of the plain loop.
///
/// Compiled three times, for AVX-512, AVX2 and the baseline, and chosen at run time by the
/// CPU (the `multiversion` crate): only the vector width differs. Every sum is written out in
/// the order the code gives, and Rust never fuses a multiply and an add on its own, so each
/// version gives the same bits.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512bw+avx512dq", "x86_64+avx2+fma"))]
fn layer_forward_batch(
    w: &[f32],
    b: &[f32],
    input: &[f32],
    out: &mut [f32],
    n_in: usize,
    batch: usize,
    hidden: bool,
) {
    let n_out = b.len();
    let mut j = 0;
    while j < n_out {
        let jn = if n_out - j >= 4 { 4 } else { 1 };
        let rows = &mut out[j * batch..(j + jn) * batch];
        let wb = &w[j * n_in..(j + jn) * n_in];
        match jn {
            4 => forward_block::<4>(wb, &b[j..j + 4], input, rows, n_in, batch, hidden),
            _ => forward_block::<1>(wb, &b[j..j + 1], input, rows, n_in, batch, hidden),
        }
        j += jn;
    }
}

/// `J` outputs of [`layer_forward_batch`] (`w`: their `J` weight rows, `out`: their `J` rows).
#[inline(always)]
fn forward_block<const J: usize>(
    w: &[f32],
    b: &[f32],
    input: &[f32],
    out: &mut [f32],
    n_in: usize,
    batch: usize,
    hidden: bool,
) {
    const S: usize = FORWARD_SAMPLES;
    assert_eq!(input.len(), n_in * batch, "forward input rows");
    let full = batch - batch % S;
    for c in (0..full).step_by(S) {
        let mut acc = [[0f32; S]; J];
        for (r, &bj) in acc.iter_mut().zip(b) {
            *r = [bj; S];
        }
        for (i, row) in input.chunks_exact(batch).enumerate() {
            let x: &[f32; S] = row[c..c + S].try_into().expect("S samples");
            for (jj, r) in acc.iter_mut().enumerate() {
                let wji = w[jj * n_in + i];
                for k in 0..S {
                    r[k] += wji * x[k];
                }
            }
        }
        for (jj, r) in acc.iter_mut().enumerate() {
            if hidden {
                tanh_slice(r);
            }
            out[jj * batch + c..jj * batch + c + S].copy_from_slice(r);
        }
    }
    for jj in 0..J {
        let zrow = &mut out[jj * batch + full..(jj + 1) * batch];
        zrow.fill(b[jj]);
        for (i, row) in input.chunks_exact(batch).enumerate() {
            axpy(w[jj * n_in + i], &row[full..], zrow);
        }
        if hidden {
            tanh_slice(zrow);
        }
    }
}

/// One layer of [`Mlp::backward_batch`]: from this layer's deltas (`delta`, `n_out` rows of
/// `batch`) and its input, the gradients `gw` (`dL/dW_ji = sum_b delta[j, b] input[i, b]`) and
/// `gb`, and for a layer below (`below`: its deltas to fill and its tanh outputs) the deltas
/// `dL/dA[i, :] = sum_j W_ji delta[j, :] * (1 - A^2)`. Compiled per CPU as
/// [`layer_forward_batch`], with the same bits on each; each sum in the same order as the plain
/// loops (`dot`'s, `j` ascending).
#[allow(clippy::too_many_arguments)]
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512bw+avx512dq", "x86_64+avx2+fma"))]
fn layer_backprop_batch(
    w: &[f32],
    input: &[f32],
    delta: &[f32],
    gw: &mut [f32],
    gb: &mut [f32],
    below: Option<(&mut [f32], &[f32])>,
    n_in: usize,
    batch: usize,
) {
    // dL/dW_ji = sum_b delta[j, b] a[i, b] ; dL/db_j = sum_b delta[j, b]
    // Each dot product and each sum has one chain of dependent additions; four dot products
    // (one delta row against four input rows) and eight bias sums go side by side, so that
    // the chains overlap. Each result keeps the bits of `dot` and of `iter().sum()`.
    for (j, drow) in delta.chunks_exact(batch).enumerate() {
        let g = &mut gw[j * n_in..(j + 1) * n_in];
        let mut rows = input.chunks_exact(batch);
        for out in g.chunks_exact_mut(4) {
            let b: [&[f32]; 4] = std::array::from_fn(|_| rows.next().expect("n_in rows"));
            out.copy_from_slice(&dots(drow, b));
        }
        // The last 1-3 rows: the same kernel, its unused slots given the delta row itself.
        let tail = g.chunks_exact_mut(4).into_remainder();
        if !tail.is_empty() {
            let mut b: [&[f32]; 4] = [drow; 4];
            for (slot, arow) in b.iter_mut().zip(rows) {
                *slot = arow;
            }
            let d = dots(drow, b);
            tail.copy_from_slice(&d[..tail.len()]);
        }
    }
    let mut blocks = delta.chunks_exact(8 * batch);
    for (out, block) in gb.chunks_exact_mut(8).zip(blocks.by_ref()) {
        out.copy_from_slice(&sums::<8>(block, batch));
    }
    for (out, drow) in gb
        .chunks_exact_mut(8)
        .into_remainder()
        .iter_mut()
        .zip(blocks.remainder().chunks_exact(batch))
    {
        *out = drow.iter().sum();
    }
    if let Some((d_prev, a_prev)) = below {
        // dL/dA[i, :] = sum_j W_ji delta[j, :] (j ascending), then * (1 - A^2) (tanh
        // derivative); blocks of 16 samples of one row in registers while the deltas stream.
        let n_out = delta.len() / batch;
        let full = batch - batch % LANES;
        for (i, (prow, arow)) in d_prev
            .chunks_exact_mut(batch)
            .zip(a_prev.chunks_exact(batch))
            .enumerate()
        {
            for c in (0..full).step_by(LANES) {
                let mut acc = [0f32; LANES];
                for j in 0..n_out {
                    let wji = w[j * n_in + i];
                    let d: &[f32; LANES] = delta[j * batch + c..j * batch + c + LANES]
                        .try_into()
                        .expect("LANES samples");
                    for k in 0..LANES {
                        acc[k] += wji * d[k];
                    }
                }
                prow[c..c + LANES].copy_from_slice(&acc);
            }
            prow[full..].fill(0.0);
            for (j, drow) in delta.chunks_exact(batch).enumerate() {
                axpy(w[j * n_in + i], &drow[full..], &mut prow[full..]);
            }
            for (d, a) in prow.iter_mut().zip(arow) {
                *d *= 1.0 - a * a;
            }
        }
    }
}

impl Workspace {
    /// An empty workspace; it sizes itself on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// `dL/dparams` of the last [`Mlp::backward`].
    pub fn grad(&self) -> &[f32] {
        &self.grad
    }

    /// `dL/dx` of the last [`Mlp::backward`].
    pub fn input_grad(&self) -> &[f32] {
        &self.d_input
    }

    /// Output of the last forward pass.
    pub fn output(&self) -> &[f32] {
        self.acts.last().map(|v| v.as_slice()).unwrap_or(&[])
    }
}

impl BatchWorkspace {
    /// A workspace preallocated for `net` and up to `capacity` samples.
    pub fn new(net: &Mlp, capacity: usize) -> Self {
        let mut ws = Self::default();
        net.prepare_batch(&mut ws, capacity);
        ws
    }

    /// `dL/dparams` (summed over the batch) of the last [`Mlp::backward_batch`].
    pub fn grad(&self) -> &[f32] {
        &self.grad
    }

    /// Feature-major output of the last batch forward pass.
    pub fn output(&self) -> &[f32] {
        self.acts.last().map(|v| v.as_slice()).unwrap_or(&[])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tanh_approx_is_accurate() {
        let mut worst = 0.0f32;
        for k in -20000..=20000 {
            let x = k as f32 * 0.001;
            worst = worst.max((tanh_approx(x) - x.tanh()).abs());
        }
        assert!(worst < 5e-7, "max error {worst}");
        assert_eq!(tanh_approx(100.0), tanh_approx(7.905_311));
        assert!((tanh_approx(100.0) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn dist2_is_the_squared_distance_at_every_width() {
        // Widths below 8 use only the tail loop; 8 and up the 8-wide blocks too.
        for n in 0..=41 {
            let a: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..n).map(|i| (i as f32 * 0.11).cos() - 0.5).collect();
            let naive: f64 = a
                .iter()
                .zip(&b)
                .map(|(x, y)| f64::from(x - y).powi(2))
                .sum();
            let d = f64::from(dist2(&a, &b));
            assert!(
                (d - naive).abs() <= 1e-5 * (1.0 + naive),
                "width {n}: {d} vs {naive}"
            );
        }
    }

    #[test]
    fn sums_have_the_bits_of_iter_sum_even_for_a_row_of_negative_zeros() {
        // `iter().sum()` starts from -0.0, so a row of -0.0 sums to -0.0, not 0.0.
        let mut rows = vec![-0.0f32; 8 * 3];
        rows[3..6].copy_from_slice(&[1.5, -2.25, 0.125]);
        let got = sums::<8>(&rows, 3);
        for (m, g) in got.iter().enumerate() {
            let want: f32 = rows[m * 3..(m + 1) * 3].iter().sum();
            assert_eq!(g.to_bits(), want.to_bits(), "row {m}: {g} vs {want}");
        }
        assert!(got[0].is_sign_negative() && got[0] == 0.0);
    }

    #[test]
    fn dot_matches_naive() {
        let a: Vec<f32> = (0..37).map(|i| i as f32 * 0.1).collect();
        let b: Vec<f32> = (0..37).map(|i| 1.0 - i as f32 * 0.05).collect();
        let naive: f32 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((dot(&a, &b) - naive).abs() < 1e-4);
    }
}
