//! The hierarchical network (paper Sec. 2): [`SfaNetwork`] (trained layers of [`SfaNode`]s),
//! its streaming layer-by-layer training ([`train`], [`TrainReport`]) and the allocation-free
//! forward pass ([`SfaForward`], [`SfaNetwork::forward_batch`]), which an [`SfaMemo`] spares
//! the node positions whose input did not change (same bits).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::sfa::config::{LayerGeom, NoiseMode, SfaConfig};
use crate::sfa::expand::expand_columns;
use crate::sfa::linear::{solve_linear_sfa, LinearSfa, Moments, SolveInfo, SolveParams};
use crate::sfa::metrics;
use crate::sfa::node::{apply_linear, SfaNode};
use crate::sfa::{Frames, SfaError};

/// A trained hierarchical SFA network.
#[derive(Clone, Debug, PartialEq)]
pub struct SfaNetwork {
    pub(crate) cfg: SfaConfig,
    pub(crate) geom: Vec<LayerGeom>,
    /// Per layer, the distinct nodes: one if the layer shares weights, else one per position
    /// (row-major over the node grid).
    pub(crate) layers: Vec<Vec<SfaNode>>,
    /// Which weights these are, for [`SfaMemo`] (not part of equality).
    pub(crate) id: NetId,
}

/// A number given to each network when it is built, trained or loaded (a clone keeps it: it
/// has the same weights), so that an [`SfaMemo`] filled by one network is never read for
/// another. Networks compare equal whatever their ids.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NetId(u64);

impl NetId {
    pub(crate) fn fresh() -> Self {
        static NEXT: AtomicU64 = AtomicU64::new(1);
        NetId(NEXT.fetch_add(1, Ordering::Relaxed))
    }
}

impl PartialEq for NetId {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// Borrowed view of the first layers of a network (used while training, when only the lower
/// layers exist).
#[derive(Clone, Copy)]
struct Stack<'a> {
    geom: &'a [LayerGeom],
    layers: &'a [Vec<SfaNode>],
    clip: Option<f32>,
}

/// Copies the receptive field of position `p` from one frame's input grid into `dst`
/// (`in_dim` floats, ordered (row, column, channel) of the field).
#[inline]
fn gather(g: &LayerGeom, grid: &[f32], p: usize, dst: &mut [f32]) {
    let (px, py) = (p % g.nodes_x, p / g.nodes_x);
    let (ox, oy) = (px * g.stride, py * g.stride);
    let row = g.field * g.in_ch;
    for dy in 0..g.field {
        let src = ((oy + dy) * g.in_w + ox) * g.in_ch;
        dst[dy * row..(dy + 1) * row].copy_from_slice(&grid[src..src + row]);
    }
}

/// Buffers of one layer for up to `cap` columns.
#[derive(Clone, Debug)]
struct LayerBuf {
    x: DMatrix<f32>,
    y1: DMatrix<f32>,
    e: DMatrix<f32>,
    y: DMatrix<f32>,
    /// Per column of `x` to compute: (frame, position).
    cols: Vec<(usize, usize)>,
}

impl LayerBuf {
    fn new(g: &LayerGeom, batch: usize) -> Self {
        let cap = batch * if g.share_weights { g.positions() } else { 1 };
        Self {
            x: DMatrix::zeros(g.in_dim, cap),
            y1: DMatrix::zeros(g.reduce_dim, cap),
            e: DMatrix::zeros(g.exp_dim, cap),
            y: DMatrix::zeros(g.out_dim, cap),
            cols: Vec::with_capacity(cap),
        }
    }
}

/// Column `c` of a column-major buffer of `d` rows.
fn column(v: &[f32], c: usize, d: usize) -> &[f32] {
    &v[c * d..(c + 1) * d]
}

fn column_mut(v: &mut [f32], c: usize, d: usize) -> &mut [f32] {
    &mut v[c * d..(c + 1) * d]
}

/// nalgebra's `gemm` computes more than this many columns with matrixmultiply's kernel and
/// fewer column by column (`gemv`). Each computes a column with the same arithmetic whatever
/// the other columns are, so a column's bits depend only on which of the two runs.
const GEMM_KERNEL_ABOVE: usize = crate::sfa::gemm::NALGEBRA_SMALL_DIM;

/// What one stream of frames last fed each node position of each layer, and what the node
/// gave for it: a position whose input is bit for bit the one remembered gets the remembered
/// output instead of being computed again. Most of a frame is the arm's unchanging
/// surroundings (and, from one step to the next, most of the arm too), so most of layer 1's
/// and layer 2's positions are recalled.
///
/// The features are the same bits with a memo as without: a node's output depends only on
/// its input, the columns computed are computed by the same kernel as without the memo (see
/// `GEMM_KERNEL_ABOVE`: a call that would have had more than 5 columns is padded to 6), and a
/// memo filled by one network is cleared before another network reads it
/// (`tests/sfa_network.rs::a_memo_gives_the_bits_of_computing_every_position`).
#[derive(Clone, Debug, Default)]
pub struct SfaMemo {
    net: Option<u64>,
    layers: Vec<LayerMemo>,
    recalled: u64,
    computed: u64,
}

#[derive(Clone, Debug, Default)]
struct LayerMemo {
    in_dim: usize,
    out_dim: usize,
    /// Per position: its last input (`in_dim` floats) and output (`out_dim`).
    input: Vec<f32>,
    output: Vec<f32>,
    valid: Vec<bool>,
}

impl LayerMemo {
    fn new(g: &LayerGeom) -> Self {
        let n = g.positions();
        LayerMemo {
            in_dim: g.in_dim,
            out_dim: g.out_dim,
            input: vec![0.0; n * g.in_dim],
            output: vec![0.0; n * g.out_dim],
            valid: vec![false; n],
        }
    }

    /// The remembered output of position `p` if its remembered input has the bits of `x`.
    fn recall(&self, p: usize, x: &[f32]) -> Option<&[f32]> {
        let seen = bytemuck::cast_slice::<f32, u32>(column(&self.input, p, self.in_dim));
        let same = self.valid[p] && seen == bytemuck::cast_slice::<f32, u32>(x);
        same.then(|| column(&self.output, p, self.out_dim))
    }

    fn store(&mut self, p: usize, x: &[f32], y: &[f32]) {
        column_mut(&mut self.input, p, self.in_dim).copy_from_slice(x);
        column_mut(&mut self.output, p, self.out_dim).copy_from_slice(y);
        self.valid[p] = true;
    }
}

impl SfaMemo {
    /// An empty memo; it is sized for a network when it is first used.
    pub fn new() -> Self {
        Self::default()
    }

    /// Node positions recalled and computed so far, over all layers.
    pub fn counts(&self) -> (u64, u64) {
        (self.recalled, self.computed)
    }

    /// Makes this the memo of `net`: cleared when it was another network's.
    fn bind(&mut self, net: &SfaNetwork) {
        if self.net != Some(net.id.0) {
            self.layers = net.geom.iter().map(LayerMemo::new).collect();
            self.net = Some(net.id.0);
        }
    }
}

/// Runs one layer on `nb` frames: `input` holds `nb` input grids, `output` receives `nb`
/// output grids (node-major, channels contiguous: the next layer's input grid layout). With a
/// memo, positions whose input it remembers are recalled, the others computed and remembered.
/// Returns the number of positions recalled.
#[allow(clippy::too_many_arguments)]
fn layer_forward(
    g: &LayerGeom,
    nodes: &[SfaNode],
    clip: Option<f32>,
    input: &[f32],
    output: &mut [f32],
    nb: usize,
    buf: &mut LayerBuf,
    mut memo: Option<&mut LayerMemo>,
) -> usize {
    let (in_len, npos) = (g.in_len(), g.positions());
    let (din, dout) = (g.in_dim, g.out_dim);
    let np = if g.share_weights { npos } else { 1 };
    let mut recalled = 0;
    for (gi, node) in nodes.iter().enumerate() {
        let p0 = if g.share_weights { 0 } else { gi };
        let xs = buf.x.as_mut_slice();
        buf.cols.clear();
        for f in 0..nb {
            let grid = column(input, f, in_len);
            for p in p0..p0 + np {
                let x = column_mut(xs, buf.cols.len(), din);
                gather(g, grid, p, x);
                if let Some(y) = memo.as_deref().and_then(|m| m.recall(p, x)) {
                    // Output grids are `npos` columns of `dout` per frame.
                    column_mut(output, f * npos + p, dout).copy_from_slice(y);
                    recalled += 1;
                } else {
                    buf.cols.push((f, p));
                }
            }
        }
        let n = buf.cols.len();
        if n == 0 {
            continue;
        }
        // As many columns as the kernel that computing all `nb * np` would have used needs.
        let ncols = n.max((nb * np).min(GEMM_KERNEL_ABOVE + 1));
        for c in n..ncols {
            xs.copy_within(0..din, c * din);
        }
        node.eval(&buf.x, ncols, &mut buf.y1, &mut buf.e, &mut buf.y, clip);
        let (xs, ys) = (buf.x.as_slice(), buf.y.as_slice());
        for (c, &(f, p)) in buf.cols.iter().enumerate() {
            let y = column(ys, c, dout);
            column_mut(output, f * npos + p, dout).copy_from_slice(y);
            if let Some(m) = memo.as_deref_mut() {
                m.store(p, column(xs, c, din), y);
            }
        }
    }
    recalled
}

/// Reusable evaluator with preallocated buffers for up to `batch` frames: the hot path of the
/// agent. Our code allocates nothing per call; the only allocation is the packing buffer that
/// nalgebra's GEMM backend (matrixmultiply) makes inside each GEMM (2 per node group).
/// One `SfaForward` per thread; it may be reused with any network of the same geometry. With
/// [`SfaForward::forward_memo`], positions the stream's memo remembers are not computed.
#[derive(Clone, Debug)]
pub struct SfaForward {
    batch: usize,
    input: Vec<f32>,
    grids: Vec<Vec<f32>>,
    bufs: Vec<LayerBuf>,
    geom: Vec<LayerGeom>,
}

impl SfaForward {
    /// Evaluator for one frame at a time.
    pub fn new(net: &SfaNetwork) -> Self {
        Self::with_batch(net, 1)
    }

    /// Evaluator for up to `batch` frames per call ([`SfaForward::forward_many`]).
    pub fn with_batch(net: &SfaNetwork, batch: usize) -> Self {
        Self::for_geom(&net.geom, batch)
    }

    fn for_geom(geom: &[LayerGeom], batch: usize) -> Self {
        let batch = batch.max(1);
        Self {
            batch,
            input: vec![0.0; geom.first().map_or(0, |g| g.in_len()) * batch],
            grids: geom
                .iter()
                .map(|g| vec![0.0; g.out_len() * batch])
                .collect(),
            bufs: geom.iter().map(|g| LayerBuf::new(g, batch)).collect(),
            geom: geom.to_vec(),
        }
    }

    /// Outputs of layer `l` (grid of `positions x out_dim`, row-major positions) for each frame
    /// of the last call, back to back.
    pub fn layer_output(&self, l: usize) -> &[f32] {
        &self.grids[l]
    }

    /// Maximum frames per [`SfaForward::forward_many`] call.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Runs layers `start..end` of `stack` on `nb` input grids of layer `start`; the result is
    /// in `self.grids[end - 1]`.
    fn run(&mut self, s: Stack<'_>, start: usize, end: usize, input: &[f32], nb: usize) {
        self.run_memo(s, start, end, input, nb, None);
    }

    /// [`SfaForward::run`] with a memo of every layer of `s` (bound to its network).
    fn run_memo(
        &mut self,
        s: Stack<'_>,
        start: usize,
        end: usize,
        input: &[f32],
        nb: usize,
        mut memo: Option<&mut SfaMemo>,
    ) {
        for l in start..end {
            let mut out = std::mem::take(&mut self.grids[l]);
            {
                let src: &[f32] = if l == start {
                    input
                } else {
                    &self.grids[l - 1]
                };
                let layer_memo = memo.as_deref_mut().map(|m| &mut m.layers[l]);
                let recalled = layer_forward(
                    &s.geom[l],
                    &s.layers[l],
                    s.clip,
                    src,
                    &mut out,
                    nb,
                    &mut self.bufs[l],
                    layer_memo,
                );
                if let Some(m) = memo.as_deref_mut() {
                    let all = (nb * s.geom[l].positions()) as u64;
                    m.recalled += recalled as u64;
                    m.computed += all - recalled as u64;
                }
            }
            self.grids[l] = out;
        }
    }

    fn pixels_to_input(&mut self, frames: &[u8]) {
        const S: f32 = 1.0 / 255.0;
        for (d, &p) in self.input.iter_mut().zip(frames) {
            *d = p as f32 * S; // pixels scaled to [0, 1]
        }
    }

    fn check(&self, net: &SfaNetwork) {
        assert!(
            self.geom == net.geom,
            "SfaForward was built for a network of another geometry"
        );
    }

    /// Features of one frame: `frame` has `width * height` u8 luminance pixels (row-major),
    /// `out` receives [`SfaNetwork::output_dim`] floats.
    ///
    /// # Panics
    /// If the slice lengths do not match the network (use [`SfaNetwork::check_input`] once
    /// when the frame source is set up) or `net` has another geometry than this evaluator.
    pub fn forward(&mut self, net: &SfaNetwork, frame: &[u8], out: &mut [f32]) {
        self.forward_many(net, frame, out)
    }

    /// Features of up to [`SfaForward::batch`] frames stored back to back in `frames`;
    /// `out` receives `output_dim` floats per frame.
    ///
    /// # Panics
    /// As [`SfaForward::forward`], or if more than `batch` frames are given.
    pub fn forward_many(&mut self, net: &SfaNetwork, frames: &[u8], out: &mut [f32]) {
        self.forward_many_memo(net, frames, out, None)
    }

    /// [`SfaForward::forward`] through `memo`, the memo of one stream of frames (e.g. one
    /// run's): the same bits, most positions recalled instead of computed ([`SfaMemo`]).
    ///
    /// # Panics
    /// As [`SfaForward::forward`].
    pub fn forward_memo(
        &mut self,
        net: &SfaNetwork,
        frame: &[u8],
        out: &mut [f32],
        memo: &mut SfaMemo,
    ) {
        self.forward_many_memo(net, frame, out, Some(memo))
    }

    fn forward_many_memo(
        &mut self,
        net: &SfaNetwork,
        frames: &[u8],
        out: &mut [f32],
        mut memo: Option<&mut SfaMemo>,
    ) {
        self.check(net);
        let fl = net.cfg.input_width * net.cfg.input_height;
        let od = net.output_dim();
        assert!(
            !frames.is_empty() && frames.len().is_multiple_of(fl),
            "frame buffer of {} bytes is not a whole number of {}x{} frames",
            frames.len(),
            net.cfg.input_width,
            net.cfg.input_height
        );
        let nb = frames.len() / fl;
        assert!(
            nb <= self.batch,
            "{nb} frames exceed the evaluator batch of {}",
            self.batch
        );
        assert_eq!(
            out.len(),
            nb * od,
            "output buffer must hold {od} floats per frame"
        );
        self.pixels_to_input(frames);
        let input = std::mem::take(&mut self.input);
        let s = net.stack();
        let nl = net.layers.len();
        if let Some(m) = memo.as_deref_mut() {
            m.bind(net);
        }
        self.run_memo(s, 0, nl, &input, nb, memo);
        self.input = input;
        out.copy_from_slice(&self.grids[nl - 1][..nb * od]);
    }
}

impl SfaNetwork {
    fn stack(&self) -> Stack<'_> {
        Stack {
            geom: &self.geom,
            layers: &self.layers,
            clip: self.cfg.clip,
        }
    }

    /// A network of `cfg`'s geometry with random (uniform [-0.05, 0.05]) weights, for
    /// benchmarking and testing the plumbing without training. Not a model of anything.
    pub fn with_random_weights(cfg: &SfaConfig, seed: u64) -> Result<SfaNetwork, SfaError> {
        use rand::Rng;
        cfg.validate().map_err(SfaError::Config)?;
        let geom = cfg.geometry();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut lin = |o: usize, i: usize| LinearSfa {
            w: DMatrix::from_fn(o, i, |_, _| rng.random_range(-0.05f32..0.05)),
            b: nalgebra::DVector::from_fn(o, |_, _| rng.random_range(-0.05f32..0.05)),
        };
        let layers = geom
            .iter()
            .map(|g| {
                (0..g.distinct_nodes())
                    .map(|_| SfaNode {
                        stage1: lin(g.reduce_dim, g.in_dim),
                        stage2: lin(g.out_dim, g.exp_dim),
                    })
                    .collect()
            })
            .collect();
        Ok(SfaNetwork {
            cfg: cfg.clone(),
            geom,
            layers,
            id: NetId::fresh(),
        })
    }

    /// Number of features per frame (16 for the paper's network).
    pub fn output_dim(&self) -> usize {
        self.geom.last().map_or(0, LayerGeom::out_len)
    }

    /// `(width, height)` of the input frames.
    pub fn input_size(&self) -> (usize, usize) {
        (self.cfg.input_width, self.cfg.input_height)
    }

    /// The configuration the network was trained with.
    pub fn config(&self) -> &SfaConfig {
        &self.cfg
    }

    /// Derived per-layer geometry.
    pub fn geometry(&self) -> &[LayerGeom] {
        &self.geom
    }

    /// The distinct nodes of layer `l` (one when the layer shares weights).
    pub fn layer_nodes(&self, l: usize) -> &[SfaNode] {
        &self.layers[l]
    }

    /// Checks that frames of `width x height` pixels fit this model.
    pub fn check_input(&self, width: usize, height: usize) -> Result<(), SfaError> {
        let (w, h) = self.input_size();
        if (w, h) != (width, height) {
            return Err(SfaError::InputSize {
                expected_width: w,
                expected_height: h,
                width,
                height,
            });
        }
        Ok(())
    }

    /// Checks that this model has the geometry of `cfg` (input size and every layer's field,
    /// stride, dimensions and weight sharing); the error names the first difference.
    pub fn check_geometry(&self, cfg: &SfaConfig) -> Result<(), SfaError> {
        cfg.validate().map_err(SfaError::Config)?;
        self.check_input(cfg.input_width, cfg.input_height)?;
        let other = cfg.geometry();
        if other.len() != self.geom.len() {
            return Err(SfaError::Geometry(format!(
                "model has {} layers, config has {}",
                self.geom.len(),
                other.len()
            )));
        }
        for (i, (a, b)) in self.geom.iter().zip(&other).enumerate() {
            if a != b {
                return Err(SfaError::Geometry(format!(
                    "layer {i}: model {a:?} vs config {b:?}"
                )));
            }
        }
        Ok(())
    }

    /// Features of many frames (back to back in `frames`), in parallel over the rayon pool;
    /// `out` receives `output_dim` floats per frame. Allocates one evaluator and one
    /// [`SfaMemo`] per worker task.
    pub fn forward_batch(&self, frames: &[u8], out: &mut [f32]) -> Result<(), SfaError> {
        let fl = self.cfg.input_width * self.cfg.input_height;
        let od = self.output_dim();
        if !frames.len().is_multiple_of(fl) {
            return Err(SfaError::Frames(format!(
                "frame buffer of {} bytes is not a whole number of {}x{} = {fl}-byte frames",
                frames.len(),
                self.cfg.input_width,
                self.cfg.input_height
            )));
        }
        let n = frames.len() / fl;
        if out.len() != n * od {
            return Err(SfaError::Frames(format!(
                "output buffer holds {} floats, expected {n} frames x {od} = {}",
                out.len(),
                n * od
            )));
        }
        // Shared layers already form a GEMM per frame, and one frame's buffers stay in L2;
        // unshared nodes need several frames per GEMM.
        let b = if self.geom.iter().all(|g| g.share_weights) {
            1
        } else {
            32
        };
        // Frame by frame, each task through a memo (consecutive frames are mostly alike).
        frames
            .par_chunks(fl * b)
            .zip(out.par_chunks_mut(od * b))
            .for_each_init(
                || (SfaForward::with_batch(self, b), SfaMemo::new()),
                |(fw, memo), (fr, o)| fw.forward_many_memo(self, fr, o, Some(memo)),
            );
        Ok(())
    }
}

/// Summary of the whitening drops of one stage over the distinct nodes of a layer.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DroppedStats {
    /// Fewest directions dropped by a node.
    pub min: usize,
    /// Most directions dropped by a node.
    pub max: usize,
    /// Mean over nodes.
    pub mean: f64,
    /// Per distinct node (row-major positions when weights are not shared).
    pub per_node: Vec<usize>,
}

impl DroppedStats {
    fn from(v: Vec<usize>) -> Self {
        Self {
            min: v.iter().copied().min().unwrap_or(0),
            max: v.iter().copied().max().unwrap_or(0),
            mean: v.iter().sum::<usize>() as f64 / v.len().max(1) as f64,
            per_node: v,
        }
    }
}

/// Training report of one layer.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct LayerReport {
    /// Layer index (0 = bottom).
    pub layer: usize,
    /// Node positions in the layer.
    pub positions: usize,
    /// Distinct trained nodes (1 with shared weights).
    pub distinct_nodes: usize,
    /// Whether the layer shares weights.
    pub share_weights: bool,
    /// Node input dimension.
    pub input_dim: usize,
    /// Expanded dimension of stage 2.
    pub expanded_dim: usize,
    /// Training samples per distinct node.
    pub samples_per_node: u64,
    /// Wall time of training this layer (seconds), including caching its outputs.
    pub seconds: f64,
    /// Directions dropped by the stage-1 whitening.
    pub stage1_dropped: DroppedStats,
    /// Directions dropped by the stage-2 whitening.
    pub stage2_dropped: DroppedStats,
    /// Node outputs left constant (0) because too few directions survived whitening, summed
    /// over the distinct nodes and both stages.
    pub missing_outputs: usize,
    /// Per distinct node, the stage-2 eigenvalues: the Delta values (Eq. 1) of the node's
    /// outputs on the (noisy) training data, ascending.
    pub delta: Vec<Vec<f64>>,
    /// Whether this layer's outputs were cached for training the layers above.
    pub cached_outputs: bool,
}

/// Training report of the whole network (serializable, e.g. next to the model file).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TrainReport {
    /// Training frames.
    pub frames: usize,
    /// Training sequences.
    pub sequences: usize,
    /// Per layer, bottom first.
    pub layers: Vec<LayerReport>,
    /// Delta (Eq. 1, [`metrics::delta`]) of each network output on the training frames,
    /// measured with the final (noise-free, clipped) network.
    pub output_delta: Vec<f64>,
    /// Total wall time (seconds).
    pub seconds: f64,
}

/// Deterministic seed for the sampled noise of one (layer, chunk, position) of the training
/// run `seed`. The seed and then each coordinate in turn go through the splitmix64 finalizer,
/// so any two tuples get unrelated seeds. (A single xor of the four, as before, gave seed 1's
/// position 0 the noise of seed 0's position 1.)
fn noise_seed(seed: u64, l: usize, chunk: usize, p: usize) -> u64 {
    let mix = |mut z: u64| {
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    let mut z = mix(seed.wrapping_add(0x9e37_79b9_7f4a_7c15));
    for v in [l, chunk, p] {
        z = mix(z ^ v as u64);
    }
    z
}

/// Fixed number of partial accumulators of a shared-weight layer (deterministic result,
/// independent of the thread count).
const PARTIALS: usize = 8;

/// Training context: frames, pair validity, the cache of a lower layer's outputs.
struct Trainer<'a> {
    cfg: &'a SfaConfig,
    pixels: &'a [u8],
    n: usize,
    /// `valid[t]`: frames t and t+1 are consecutive in one sequence.
    valid: Vec<bool>,
    seed: u64,
    /// `(layer, outputs of that layer for all frames)`.
    cache: Option<(usize, Vec<f32>)>,
    /// Polled before every chunk: set, training stops with [`SfaError::Interrupted`].
    interrupt: &'a AtomicBool,
}

enum Stage<'a> {
    /// Moments of the raw node inputs.
    Input,
    /// Moments of the expanded stage-1 outputs of these nodes.
    Expanded(&'a [LinearSfa]),
}

impl Trainer<'_> {
    /// Outputs of layer `upto - 1` (pixels in [0,1] if `upto == 0`) for frames `a..b`.
    fn inputs(&self, s: Stack<'_>, upto: usize, a: usize, b: usize) -> Vec<f32> {
        let fl = self.cfg.input_width * self.cfg.input_height;
        if upto == 0 {
            return self.pixels[a * fl..b * fl]
                .iter()
                .map(|&p| p as f32 * (1.0 / 255.0))
                .collect();
        }
        let out_len = s.geom[upto - 1].out_len();
        if let Some((cl, cache)) = &self.cache {
            if *cl == upto - 1 {
                return cache[a * out_len..b * out_len].to_vec();
            }
        }
        // start from the cached layer if it is below, else from the pixels
        let start = match &self.cache {
            Some((cl, _)) if *cl < upto - 1 => cl + 1,
            _ => 0,
        };
        let in_len = if start == 0 {
            fl
        } else {
            s.geom[start].in_len()
        };
        let mut out = vec![0.0f32; (b - a) * out_len];
        const SUB: usize = 8;
        out.par_chunks_mut(SUB * out_len).enumerate().for_each_init(
            || {
                (
                    SfaForward::for_geom(&s.geom[..upto], SUB),
                    Vec::<f32>::new(),
                )
            },
            |(fw, tmp), (i, o)| {
                let f0 = a + i * SUB;
                let nb = o.len() / out_len;
                tmp.clear();
                if start == 0 {
                    tmp.extend(
                        self.pixels[f0 * fl..(f0 + nb) * fl]
                            .iter()
                            .map(|&p| p as f32 * (1.0 / 255.0)),
                    );
                } else {
                    let cache = &self.cache.as_ref().expect("cache").1;
                    tmp.extend_from_slice(&cache[f0 * in_len..(f0 + nb) * in_len]);
                }
                fw.run(s, start, upto, tmp, nb);
                o.copy_from_slice(&fw.grids[upto - 1][..nb * out_len]);
            },
        );
        out
    }

    /// One streaming pass over all frames accumulating the moments of layer `l`'s nodes at
    /// `stage`; each group of nodes is solved as soon as its pass is done (so at most one
    /// group's accumulators live at a time). Returns one solution per distinct node.
    #[allow(clippy::too_many_arguments)]
    fn pass(
        &self,
        s: Stack<'_>,
        l: usize,
        stage: &Stage<'_>,
        out_dim: usize,
        params: SolveParams,
        pb: &ProgressBar,
    ) -> Result<Vec<(LinearSfa, SolveInfo)>, SfaError> {
        let g = &s.geom[l];
        let dim = match stage {
            Stage::Input => g.in_dim,
            Stage::Expanded(_) => g.exp_dim,
        };
        let npos = g.positions();
        let cf = self.cfg.chunk_frames;
        let nchunks = self.n.div_ceil(cf);
        // groups of positions, each entry: the positions feeding one accumulator
        let groups: Vec<Vec<Vec<usize>>> = if g.share_weights {
            let k = PARTIALS.min(npos);
            vec![(0..k).map(|i| (i..npos).step_by(k).collect()).collect()]
        } else {
            let per = self.group_size(dim);
            (0..npos)
                .collect::<Vec<_>>()
                .chunks(per)
                .map(|c| c.iter().map(|&p| vec![p]).collect())
                .collect()
        };
        let mut results = Vec::with_capacity(g.distinct_nodes());
        for group in &groups {
            let mut accs: Vec<Moments> = group.iter().map(|_| Moments::new(dim)).collect();
            for c in 0..nchunks {
                if self.interrupt.load(Ordering::SeqCst) {
                    return Err(SfaError::Interrupted);
                }
                let a = c * cf;
                let b = (a + cf).min(self.n);
                let b2 = (b + 1).min(self.n); // one extra frame for the last derivative pair
                let nf = b2 - a;
                let input = self.inputs(s, l, a, b2);
                let pairs: Vec<usize> = (a..b).filter(|&t| self.valid[t]).map(|t| t - a).collect();
                let in_len = g.in_len();
                accs.par_iter_mut()
                    .zip(group.par_iter())
                    .for_each(|(acc, positions)| {
                        let mut x = DMatrix::<f32>::zeros(g.in_dim, nf);
                        let (mut y1, mut e) = match stage {
                            Stage::Input => (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0)),
                            Stage::Expanded(_) => (
                                DMatrix::<f32>::zeros(g.reduce_dim, nf),
                                DMatrix::<f32>::zeros(g.exp_dim, nf),
                            ),
                        };
                        for &p in positions {
                            let xs = x.as_mut_slice();
                            for f in 0..nf {
                                gather(
                                    g,
                                    &input[f * in_len..(f + 1) * in_len],
                                    p,
                                    &mut xs[f * g.in_dim..(f + 1) * g.in_dim],
                                );
                            }
                            match stage {
                                Stage::Input => acc.add_block(&x, b - a, &pairs),
                                Stage::Expanded(st1) => {
                                    let node = if g.share_weights { 0 } else { p };
                                    apply_linear(&st1[node], &x, nf, &mut y1);
                                    expand_columns(&y1, nf, &mut e);
                                    if self.cfg.noise_mode == NoiseMode::Sampled
                                        && self.cfg.noise_std > 0.0
                                    {
                                        let mut rng = ChaCha8Rng::seed_from_u64(noise_seed(
                                            self.seed, l, c, p,
                                        ));
                                        let nd = Normal::new(0.0f32, self.cfg.noise_std as f32)
                                            .expect("noise_std validated");
                                        for v in e.as_mut_slice() {
                                            *v += nd.sample(&mut rng);
                                        }
                                    }
                                    acc.add_block(&e, b - a, &pairs);
                                }
                            }
                        }
                    });
                pb.inc(1);
            }
            if g.share_weights {
                let mut it = accs.into_iter();
                let mut m = it.next().expect("one partial");
                for o in it {
                    m.merge(&o);
                }
                results.push(solve_linear_sfa(&m, out_dim, params));
            } else {
                results.extend(
                    accs.par_iter()
                        .map(|m| solve_linear_sfa(m, out_dim, params))
                        .collect::<Vec<_>>(),
                );
            }
        }
        Ok(results)
    }

    /// Unshared nodes whose accumulators of `dim` inputs fit `max_accumulator_bytes` (at
    /// least one): the positions of one pass of [`Trainer::pass`].
    fn group_size(&self, dim: usize) -> usize {
        (self.cfg.max_accumulator_bytes / Moments::bytes_for(dim)).max(1)
    }

    fn groups_count(&self, g: &LayerGeom, dim: usize) -> usize {
        if g.share_weights {
            1
        } else {
            g.positions().div_ceil(self.group_size(dim))
        }
    }
}

/// Trains the network bottom-up, one layer at a time, on the same frame sequence (paper
/// Sec. 2), streaming the frames in chunks of `cfg.chunk_frames` and accumulating moments in
/// parallel on the rayon pool. The time derivative never crosses the boundary between two
/// sequences of `frames.sequence_lengths`. `seed` drives [`NoiseMode::Sampled`] (the default
/// [`NoiseMode::Expected`] is deterministic and ignores it). `progress` shows one progress bar
/// per layer on stderr.
pub fn train(
    cfg: &SfaConfig,
    frames: &Frames<'_>,
    seed: u64,
    progress: bool,
) -> Result<(SfaNetwork, TrainReport), SfaError> {
    train_interruptible(cfg, frames, seed, progress, &AtomicBool::new(false))
}

/// [`train`] that stops with [`SfaError::Interrupted`] before the next chunk once `interrupt`
/// is set (Ctrl-C or SIGTERM in `train-sfa`).
pub fn train_interruptible(
    cfg: &SfaConfig,
    frames: &Frames<'_>,
    seed: u64,
    progress: bool,
    interrupt: &AtomicBool,
) -> Result<(SfaNetwork, TrainReport), SfaError> {
    let t_all = Instant::now();
    cfg.validate().map_err(SfaError::Config)?;
    if (frames.width, frames.height) != (cfg.input_width, cfg.input_height) {
        return Err(SfaError::InputSize {
            expected_width: cfg.input_width,
            expected_height: cfg.input_height,
            width: frames.width,
            height: frames.height,
        });
    }
    let n: usize = frames.sequence_lengths.iter().sum();
    let fl = cfg.input_width * cfg.input_height;
    if frames.pixels.len() != n * fl {
        return Err(SfaError::Frames(format!(
            "pixels has {} bytes, expected {}x{} pixels x {n} frames (sum of sequence_lengths) = {}",
            frames.pixels.len(),
            frames.width,
            frames.height,
            n * fl
        )));
    }
    let mut starts = vec![false; n + 1];
    let mut pos = 0;
    for &len in frames.sequence_lengths {
        starts[pos] = true;
        pos += len;
    }
    starts[n] = true;
    let valid: Vec<bool> = (0..n).map(|t| !starts[t + 1]).collect();
    if !valid.iter().any(|&v| v) {
        return Err(SfaError::Frames(format!(
            "no two consecutive frames in one sequence ({n} frames in {} sequences): the time \
             derivative (Eq. 1) needs sequences of length >= 2",
            frames.sequence_lengths.len()
        )));
    }
    let geom = cfg.geometry();
    for (l, g) in geom.iter().enumerate() {
        let samples = n * if g.share_weights { g.positions() } else { 1 };
        if samples < g.in_dim {
            return Err(SfaError::TooFewSamples {
                layer: l,
                dim: g.in_dim,
                samples,
            });
        }
    }
    let mut tr = Trainer {
        cfg,
        pixels: frames.pixels,
        n,
        valid,
        seed,
        cache: None,
        interrupt,
    };
    let mut layers: Vec<Vec<SfaNode>> = Vec::new();
    let mut reports = Vec::new();
    let nchunks = n.div_ceil(cfg.chunk_frames);
    for (l, g) in geom.iter().enumerate() {
        let t0 = Instant::now();
        let will_cache = l + 1 < geom.len() && n * g.out_len() * 4 <= cfg.cache_bytes;
        let steps = (tr.groups_count(g, g.in_dim) + tr.groups_count(g, g.exp_dim)) * nchunks
            + usize::from(will_cache);
        let pb = if progress {
            ProgressBar::with_draw_target(Some(steps as u64), ProgressDrawTarget::stderr())
        } else {
            ProgressBar::hidden()
        };
        pb.set_style(
            ProgressStyle::with_template(
                "SFA layer {msg} [{elapsed_precise}] {bar:40} {pos}/{len} chunks",
            )
            .expect("template"),
        );
        pb.set_message(format!("{}/{}", l + 1, geom.len()));
        let s = Stack {
            geom: &geom,
            layers: &layers,
            clip: cfg.clip,
        };
        let p1 = SolveParams {
            rel_threshold: cfg.whitening_threshold,
            min_variance: cfg.min_variance,
            noise_var: 0.0,
        };
        let st1 = tr.pass(s, l, &Stage::Input, g.reduce_dim, p1, &pb)?;
        let (st1_w, st1_i): (Vec<_>, Vec<_>) = st1.into_iter().unzip();
        let p2 = SolveParams {
            noise_var: if cfg.noise_mode == NoiseMode::Expected {
                cfg.noise_std * cfg.noise_std
            } else {
                0.0
            },
            ..p1
        };
        let st2 = tr.pass(s, l, &Stage::Expanded(&st1_w), g.out_dim, p2, &pb)?;
        let (st2_w, st2_i): (Vec<_>, Vec<_>) = st2.into_iter().unzip();
        let nodes: Vec<SfaNode> = st1_w
            .into_iter()
            .zip(st2_w)
            .map(|(stage1, stage2)| SfaNode { stage1, stage2 })
            .collect();
        layers.push(nodes);
        if will_cache {
            let s = Stack {
                geom: &geom,
                layers: &layers,
                clip: cfg.clip,
            };
            let out = tr.inputs(s, l + 1, 0, n);
            tr.cache = Some((l, out));
            pb.inc(1);
        }
        // The bar's length counts every chunk of every pass and the caching: it ends full.
        debug_assert_eq!(pb.position(), steps as u64, "layer {l}: progress steps");
        pb.finish_and_clear();
        reports.push(LayerReport {
            layer: l,
            positions: g.positions(),
            distinct_nodes: g.distinct_nodes(),
            share_weights: g.share_weights,
            input_dim: g.in_dim,
            expanded_dim: g.exp_dim,
            samples_per_node: (n * if g.share_weights { g.positions() } else { 1 }) as u64,
            seconds: t0.elapsed().as_secs_f64(),
            stage1_dropped: DroppedStats::from(st1_i.iter().map(|i| i.dropped).collect()),
            stage2_dropped: DroppedStats::from(st2_i.iter().map(|i| i.dropped).collect()),
            missing_outputs: st1_i.iter().chain(&st2_i).map(|i| i.missing).sum(),
            delta: st2_i.into_iter().map(|i| i.delta).collect(),
            cached_outputs: will_cache,
        });
    }
    let net = SfaNetwork {
        cfg: cfg.clone(),
        geom,
        layers,
        id: NetId::fresh(),
    };
    let outs = tr.inputs(net.stack(), net.layers.len(), 0, n);
    let od = net.output_dim();
    let output_delta = metrics::delta_f32(&outs, od, frames.sequence_lengths);
    let report = TrainReport {
        frames: n,
        sequences: frames.sequence_lengths.len(),
        layers: reports,
        output_delta,
        seconds: t_all.elapsed().as_secs_f64(),
    };
    Ok((net, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_layer_chunk_and_position_draws_its_own_noise() {
        // Sampled noise (NoiseMode::Sampled) seeds one ChaCha stream per (layer, chunk,
        // position) of a training seed: two of them sharing a stream would add the same noise
        // twice, in one run or in two runs of different seeds.
        let mut seen = std::collections::HashSet::new();
        for seed in [0u64, 1, 12_345, u64::MAX >> 1] {
            for l in 0..3 {
                for chunk in 0..8 {
                    for p in 0..300 {
                        let z = noise_seed(seed, l, chunk, p);
                        assert!(
                            seen.insert(z),
                            "seed {seed}, layer {l}, chunk {chunk}, p {p}"
                        );
                    }
                }
            }
        }
    }
}
