//! Configuration of the hierarchical SFA network: [`SfaConfig`], [`LayerConfig`], [`NoiseMode`],
//! their validation, and the derived per-layer geometry ([`LayerGeom`]).

use serde::{Deserialize, Serialize};

use crate::sfa::expand::expanded_dim;

/// How the training-time white noise of each node (paper Sec. 2, "White noise is then added to
/// avoid unwanted singularities") is applied.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum NoiseMode {
    /// Add the *expected* effect of i.i.d. Gaussian noise `n ~ N(0, noise_std^2 I)` to the
    /// moments: `C += noise_std^2 I` and `<xdot xdot^T> += 2 noise_std^2 I` (the derivative of
    /// white noise has twice its variance; cross terms vanish in expectation). This is the limit
    /// of [`NoiseMode::Sampled`] for infinitely many samples, deterministic, and free, whereas
    /// sampling costs ~6e9 Gaussian draws for layer 1 of the paper's network on 50k frames.
    Expected,
    /// Draw the noise with a ChaCha8 generator seeded from the training seed, the layer, the
    /// chunk and the field, and add it to the expanded signal before accumulating the moments.
    Sampled,
}

/// Geometry and sizes of one layer of SFA nodes.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LayerConfig {
    /// Side of the square receptive field, in cells of the layer below (pixels for layer 0,
    /// nodes of the previous layer otherwise). Default 8: the paper's layer-1 8x8 pixel fields.
    pub field: usize,
    /// Distance between neighbouring receptive fields, in cells. Default 4: the paper's
    /// "4-pixel overlap" of 8x8 fields on 64 pixels gives 15x15 nodes.
    pub stride: usize,
    /// Output dimension of the first (linear) SFA of each node, i.e. the dimension that is
    /// quadratically expanded. Default 32 (paper: "reduces the effective dimension ... to 32").
    pub reduce_dim: usize,
    /// Number of slow features each node outputs. Default 32 (paper: 32, 32, 16 per layer).
    pub out_dim: usize,
    /// `true`: one node is trained on the pooled fields of all positions of the layer and
    /// applied at every position (weight sharing as MDP's `CloneLayer`); `false`: every position
    /// has its own node trained on its own field. Default `true`: 225x more training samples per
    /// node, 225x less memory, and a single-frame forward pass that is one GEMM per stage.
    pub share_weights: bool,
}

impl Default for LayerConfig {
    fn default() -> Self {
        Self {
            field: 8,
            stride: 4,
            reduce_dim: 32,
            out_dim: 32,
            share_weights: true,
        }
    }
}

/// Parameters of the hierarchical SFA network and of its training.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SfaConfig {
    /// Width of the input frames in pixels. Default 64 (paper Sec. 2: 64x64 pixel input).
    pub input_width: usize,
    /// Height of the input frames in pixels. Default 64 (paper Sec. 2).
    pub input_height: usize,
    /// The layers, bottom (pixels) first. Default: the paper's three layers — 8x8 fields with
    /// stride 4 (15x15 nodes, 32 outputs), 6x6 fields with stride 3 (4x4 nodes, 32 outputs), and
    /// one 4x4 field (1 node, 16 outputs).
    pub layers: Vec<LayerConfig>,
    /// Standard deviation of the white noise added to the expanded signal of every node during
    /// training only. The paper gives no value. Default 0.05 (variance 0.0025): the expanded
    /// signals of the whitened unit-variance stage-1 outputs have variance ~1-2, so this is
    /// ~-28 dB — negligible for real slow directions, but it puts a variance floor under the
    /// near-singular directions of the expansion (e.g. sums of squares that are almost
    /// constant); with noise such a direction looks like white noise (Delta/variance = 2, the
    /// fastest possible signal) instead of a spuriously slow, hugely amplified one, which would
    /// blow up on unseen frames. The slow features of interest have Delta << 2, so a floor of
    /// 2 * 0.0025 = 0.005 in Delta barely changes their ordering.
    pub noise_std: f64,
    /// How the noise is applied. Default [`NoiseMode::Expected`]: exact in expectation and
    /// costs nothing; sampling it would cost more than the rest of layer-1 training.
    pub noise_mode: NoiseMode,
    /// If `Some(c)`, every node output is clipped to `[-c, c]` (in training and in use).
    /// Default `Some(4.0)`: as sklearn-sfa and the Wiskott lab's hierarchical networks do.
    /// Outputs have unit variance, so |y| > 4 is rare on training data, but frames unlike the
    /// training data (unseen arm poses in the RL phase) can push quadratic features far out,
    /// and a bounded state encoding keeps the ITM and the actor-critic sane.
    pub clip: Option<f32>,
    /// Relative whitening threshold: a covariance eigendirection is dropped when its eigenvalue
    /// is at or below `whitening_threshold * largest eigenvalue`. Default 1e-6: moments are
    /// accumulated from f32 products (epsilon 6e-8, summation error growing with sqrt of the
    /// block length), so eigenvalues below ~1e-6 of the largest cannot be told from rounding;
    /// whitening them would amplify rounding noise by > 1000x. Duplicated or constant pixels
    /// give exact zeros.
    pub whitening_threshold: f64,
    /// Absolute whitening floor: eigendirections with variance at or below this are dropped too
    /// (catches fields that are constant up to rounding, where the relative test cannot help).
    /// Default 1e-12: a single 1/255 step of one pixel in 50k frames of `[0, 1]` data already has
    /// variance ~3e-10, so only numerical zeros are removed.
    pub min_variance: f64,
    /// Number of frames processed per streaming chunk during training. Default 1024: the
    /// layer-2 input of 1025 frames (225 nodes x 32 outputs, f32) is ~30 MB, and each field's
    /// block (<= 1152 x 1025 f32) is large enough for efficient GEMM.
    pub chunk_frames: usize,
    /// Memory budget, in bytes, for the f64 moment accumulators of the nodes trained in one
    /// streaming pass; with `share_weights = false` nodes are trained in groups that fit.
    /// Default 512 MiB: layer 1 of the paper (225 nodes x 2 x 560^2 x 8 B = 1.1 GB) takes three
    /// passes over the (cheap) pixel data, layer 2 (16 x 21 MB) one pass.
    pub max_accumulator_bytes: usize,
    /// Memory budget, in bytes, for caching the outputs of a trained layer (f32) for the
    /// training of the layers above; a layer whose outputs do not fit is recomputed from the
    /// pixels chunk by chunk. Default 512 MiB: layer-2 outputs of 50k frames (102 MB) are
    /// cached, layer-1 outputs (1.44 GB) are recomputed, keeping the peak under 2 GiB.
    pub cache_bytes: usize,
}

impl Default for SfaConfig {
    fn default() -> Self {
        Self {
            input_width: 64,
            input_height: 64,
            layers: vec![
                LayerConfig::default(),
                LayerConfig {
                    field: 6,
                    stride: 3,
                    reduce_dim: 32,
                    out_dim: 32,
                    share_weights: true,
                },
                LayerConfig {
                    field: 4,
                    stride: 1,
                    reduce_dim: 32,
                    out_dim: 16,
                    share_weights: true,
                },
            ],
            noise_std: 0.05,
            noise_mode: NoiseMode::Expected,
            clip: Some(4.0),
            whitening_threshold: 1e-6,
            min_variance: 1e-12,
            chunk_frames: 1024,
            max_accumulator_bytes: 512 << 20,
            cache_bytes: 512 << 20,
        }
    }
}

/// Derived geometry of one layer (all sizes in cells / floats).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Eq)]
pub struct LayerGeom {
    /// Width of the input grid (cells).
    pub in_w: usize,
    /// Height of the input grid (cells).
    pub in_h: usize,
    /// Channels per input cell (1 for pixels, the lower layer's `out_dim` otherwise).
    pub in_ch: usize,
    /// Field side in cells.
    pub field: usize,
    /// Stride in cells.
    pub stride: usize,
    /// Nodes per row.
    pub nodes_x: usize,
    /// Nodes per column.
    pub nodes_y: usize,
    /// Input dimension of one node: `field^2 * in_ch`.
    pub in_dim: usize,
    /// Stage-1 output dimension.
    pub reduce_dim: usize,
    /// Dimension after quadratic expansion.
    pub exp_dim: usize,
    /// Output dimension of one node.
    pub out_dim: usize,
    /// Weight sharing across positions.
    pub share_weights: bool,
}

impl LayerGeom {
    /// Number of node positions.
    pub fn positions(&self) -> usize {
        self.nodes_x * self.nodes_y
    }
    /// Number of distinct trained nodes (1 when weights are shared).
    pub fn distinct_nodes(&self) -> usize {
        if self.share_weights {
            1
        } else {
            self.positions()
        }
    }
    /// Floats in one frame's input grid.
    pub fn in_len(&self) -> usize {
        self.in_w * self.in_h * self.in_ch
    }
    /// Floats in one frame's output grid.
    pub fn out_len(&self) -> usize {
        self.positions() * self.out_dim
    }
}

impl SfaConfig {
    /// Checks every field; the message names the offending field, its value and the accepted
    /// range. Call once before any work (training and loading do).
    pub fn validate(&self) -> Result<(), String> {
        if self.input_width == 0 || self.input_height == 0 {
            return Err(format!(
                "input_width = {}, input_height = {}: both must be >= 1",
                self.input_width, self.input_height
            ));
        }
        if self.layers.is_empty() {
            return Err("layers is empty: at least one layer is required".into());
        }
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(format!(
                "noise_std = {}: must be finite and >= 0",
                self.noise_std
            ));
        }
        if let Some(c) = self.clip {
            if !(c.is_finite() && c > 0.0) {
                return Err(format!("clip = Some({c}): must be finite and > 0, or None"));
            }
        }
        if !(self.whitening_threshold.is_finite()
            && self.whitening_threshold >= 0.0
            && self.whitening_threshold < 1.0)
        {
            return Err(format!(
                "whitening_threshold = {}: must be in [0, 1)",
                self.whitening_threshold
            ));
        }
        if !(self.min_variance.is_finite() && self.min_variance >= 0.0) {
            return Err(format!(
                "min_variance = {}: must be finite and >= 0",
                self.min_variance
            ));
        }
        if self.chunk_frames < 2 {
            return Err(format!(
                "chunk_frames = {}: must be >= 2",
                self.chunk_frames
            ));
        }
        let (mut w, mut h, mut ch) = (self.input_width, self.input_height, 1usize);
        for (i, l) in self.layers.iter().enumerate() {
            let unit = if i == 0 { "pixels" } else { "nodes" };
            if l.field == 0 || l.field > w.min(h) {
                return Err(format!(
                    "layers[{i}].field = {}: must be in 1..={} (the {w}x{h} {unit} below)",
                    l.field,
                    w.min(h)
                ));
            }
            if l.stride == 0 {
                return Err(format!("layers[{i}].stride = 0: must be >= 1"));
            }
            for (side, name) in [(w, "width"), (h, "height")] {
                if (side - l.field) % l.stride != 0 {
                    return Err(format!(
                        "layers[{i}].stride = {s}: fields of {f} with stride {s} do not tile {side} \
                         {unit} ({name}); expected ({side} - {f}) % stride == 0",
                        s = l.stride,
                        f = l.field
                    ));
                }
            }
            let in_dim = l.field * l.field * ch;
            if l.reduce_dim == 0 || l.reduce_dim > in_dim {
                return Err(format!(
                    "layers[{i}].reduce_dim = {}: must be in 1..={in_dim} (the node input dimension)",
                    l.reduce_dim
                ));
            }
            let e = expanded_dim(l.reduce_dim);
            if l.out_dim == 0 || l.out_dim > e {
                return Err(format!(
                    "layers[{i}].out_dim = {}: must be in 1..={e} (the expanded dimension)",
                    l.out_dim
                ));
            }
            w = (w - l.field) / l.stride + 1;
            h = (h - l.field) / l.stride + 1;
            ch = l.out_dim;
        }
        Ok(())
    }

    /// Per-layer geometry. Call after [`SfaConfig::validate`] succeeded.
    pub fn geometry(&self) -> Vec<LayerGeom> {
        let (mut w, mut h, mut ch) = (self.input_width, self.input_height, 1usize);
        let mut out = Vec::with_capacity(self.layers.len());
        for l in &self.layers {
            let nx = (w - l.field) / l.stride + 1;
            let ny = (h - l.field) / l.stride + 1;
            out.push(LayerGeom {
                in_w: w,
                in_h: h,
                in_ch: ch,
                field: l.field,
                stride: l.stride,
                nodes_x: nx,
                nodes_y: ny,
                in_dim: l.field * l.field * ch,
                reduce_dim: l.reduce_dim,
                exp_dim: expanded_dim(l.reduce_dim),
                out_dim: l.out_dim,
                share_weights: l.share_weights,
            });
            w = nx;
            h = ny;
            ch = l.out_dim;
        }
        out
    }

    /// Output dimension of the network (the top layer's positions times its `out_dim`).
    pub fn output_dim(&self) -> usize {
        self.geometry().last().map_or(0, LayerGeom::out_len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_the_paper_network() {
        let c = SfaConfig::default();
        c.validate().unwrap();
        let g = c.geometry();
        assert_eq!((g[0].nodes_x, g[0].nodes_y, g[0].in_dim), (15, 15, 64));
        assert_eq!((g[1].nodes_x, g[1].nodes_y, g[1].in_dim), (4, 4, 1152));
        assert_eq!((g[2].nodes_x, g[2].nodes_y, g[2].in_dim), (1, 1, 512));
        assert_eq!(g[0].exp_dim, 560);
        assert_eq!(c.output_dim(), 16);
    }

    #[test]
    fn bad_stride_names_the_field() {
        let mut c = SfaConfig::default();
        c.layers[1].stride = 4;
        let e = c.validate().unwrap_err();
        assert!(e.contains("layers[1].stride = 4"), "{e}");
        assert!(e.contains("(15 - 6) % stride == 0"), "{e}");
    }

    #[test]
    fn bad_dims_are_rejected() {
        let mut c = SfaConfig::default();
        c.layers[0].reduce_dim = 65;
        assert!(c
            .validate()
            .unwrap_err()
            .contains("layers[0].reduce_dim = 65"));
        let mut c = SfaConfig::default();
        c.layers[2].out_dim = 561;
        assert!(c
            .validate()
            .unwrap_err()
            .contains("layers[2].out_dim = 561"));
        let c = SfaConfig {
            noise_std: -1.0,
            ..SfaConfig::default()
        };
        assert!(c.validate().unwrap_err().contains("noise_std"));
    }

    /// A small valid two-layer network on a non-square input (6 wide, 4 high), so that a
    /// check that mixed up width and height, or a layer's grid and the one below, would show.
    /// Layer 0: fields of 2 with stride 2 -> 3 x 2 nodes, in_dim 4, reduce 3 -> 9 expanded,
    /// 2 outputs. Layer 1: fields of 2 with stride 1 on the 3 x 2 grid -> 2 x 1 nodes, in_dim
    /// 2 * 2 * 2 = 8.
    fn tiny() -> SfaConfig {
        SfaConfig {
            input_width: 6,
            input_height: 4,
            layers: vec![
                LayerConfig {
                    field: 2,
                    stride: 2,
                    reduce_dim: 3,
                    out_dim: 2,
                    share_weights: true,
                },
                LayerConfig {
                    field: 2,
                    stride: 1,
                    reduce_dim: 8,
                    out_dim: 44,
                    share_weights: false,
                },
            ],
            ..SfaConfig::default()
        }
    }

    #[test]
    fn every_check_accepts_its_bound_and_rejects_the_value_beyond() {
        tiny().validate().unwrap();
        // (what is changed, the edit, None when it is accepted or a part of the error)
        type Edit = fn(&mut SfaConfig);
        let cases: Vec<(&str, Edit, Option<&str>)> = vec![
            ("width 0", |c| c.input_width = 0, Some("input_width = 0")),
            ("height 0", |c| c.input_height = 0, Some("input_height = 0")),
            ("no layers", |c| c.layers.clear(), Some("layers is empty")),
            ("noise 0", |c| c.noise_std = 0.0, None),
            ("noise < 0", |c| c.noise_std = -1e-300, Some("noise_std")),
            (
                "noise inf",
                |c| c.noise_std = f64::INFINITY,
                Some("noise_std"),
            ),
            ("noise NaN", |c| c.noise_std = f64::NAN, Some("noise_std")),
            ("no clip", |c| c.clip = None, None),
            ("clip tiny", |c| c.clip = Some(1e-30), None),
            ("clip 0", |c| c.clip = Some(0.0), Some("clip = Some(0)")),
            ("clip inf", |c| c.clip = Some(f32::INFINITY), Some("clip")),
            ("clip NaN", |c| c.clip = Some(f32::NAN), Some("clip")),
            ("white 0", |c| c.whitening_threshold = 0.0, None),
            ("white < 1", |c| c.whitening_threshold = 0.999, None),
            (
                "white 1",
                |c| c.whitening_threshold = 1.0,
                Some("whitening_threshold = 1"),
            ),
            (
                "white < 0",
                |c| c.whitening_threshold = -1e-9,
                Some("whitening_threshold"),
            ),
            (
                "white NaN",
                |c| c.whitening_threshold = f64::NAN,
                Some("whitening_threshold"),
            ),
            ("floor 0", |c| c.min_variance = 0.0, None),
            (
                "floor < 0",
                |c| c.min_variance = -1e-300,
                Some("min_variance"),
            ),
            (
                "floor inf",
                |c| c.min_variance = f64::INFINITY,
                Some("min_variance"),
            ),
            ("chunk 2", |c| c.chunk_frames = 2, None),
            ("chunk 1", |c| c.chunk_frames = 1, Some("chunk_frames = 1")),
            (
                "field 0",
                |c| c.layers[0].field = 0,
                Some("layers[0].field = 0"),
            ),
            // The smaller side (the height, 4) bounds the field; 4 = 0 (mod stride 2) tiles
            // (alone: layer 1 would not fit on the 2 x 1 grid it leaves).
            (
                "field = height",
                |c| {
                    c.layers.truncate(1);
                    c.layers[0].field = 4;
                },
                None,
            ),
            (
                "field > height",
                |c| c.layers[0].field = 5,
                Some("must be in 1..=4"),
            ),
            (
                "stride 0",
                |c| c.layers[0].stride = 0,
                Some("layers[0].stride = 0"),
            ),
            // 6 - 2 = 4 is not a multiple of 3 (width); 4 - 2 = 2 is not either (height).
            ("stride 3", |c| c.layers[0].stride = 3, Some("(width)")),
            // Width 6 - 2 = 4 tiles with stride 4, the height's 4 - 2 = 2 does not.
            ("stride 4", |c| c.layers[0].stride = 4, Some("(height)")),
            (
                "reduce 0",
                |c| c.layers[0].reduce_dim = 0,
                Some("layers[0].reduce_dim = 0"),
            ),
            ("reduce = in", |c| c.layers[0].reduce_dim = 4, None),
            (
                "reduce > in",
                |c| c.layers[0].reduce_dim = 5,
                Some("must be in 1..=4"),
            ),
            (
                "out 0",
                |c| c.layers[0].out_dim = 0,
                Some("layers[0].out_dim = 0"),
            ),
            // reduce_dim 3 expands to 3 + 6 = 9 (and layer 1's in_dim grows with out_dim).
            ("out = expanded", |c| c.layers[0].out_dim = 9, None),
            (
                "out > expanded",
                |c| c.layers[0].out_dim = 10,
                Some("must be in 1..=9"),
            ),
            // Layer 1 sees layer 0's 3 x 2 grid of 2 channels: in_dim 8, field <= 2.
            (
                "reduce > in, layer 1",
                |c| c.layers[1].reduce_dim = 9,
                Some("layers[1].reduce_dim = 9: must be in 1..=8"),
            ),
            (
                "field > grid, layer 1",
                |c| c.layers[1].field = 3,
                Some("the 3x2 nodes below"),
            ),
            // reduce 8 expands to 8 + 36 = 44.
            (
                "out > expanded, layer 1",
                |c| c.layers[1].out_dim = 45,
                Some("must be in 1..=44"),
            ),
        ];
        for (what, edit, rejected) in cases {
            let mut c = tiny();
            edit(&mut c);
            match (c.validate(), rejected) {
                (Ok(()), None) => {}
                (Err(e), Some(part)) => assert!(e.contains(part), "{what}: {e}"),
                (r, _) => panic!("{what}: expected {rejected:?}, got {r:?}"),
            }
        }
    }

    #[test]
    fn geometry_follows_each_layer_from_the_grid_below() {
        let c = tiny();
        let g = c.geometry();
        assert_eq!(g.len(), 2);
        let l0 = &g[0];
        assert_eq!((l0.in_w, l0.in_h, l0.in_ch), (6, 4, 1));
        assert_eq!((l0.field, l0.stride, l0.nodes_x, l0.nodes_y), (2, 2, 3, 2));
        assert_eq!(
            (l0.in_dim, l0.reduce_dim, l0.exp_dim, l0.out_dim),
            (4, 3, 9, 2)
        );
        assert_eq!((l0.positions(), l0.distinct_nodes()), (6, 1));
        assert_eq!((l0.in_len(), l0.out_len()), (24, 12));
        let l1 = &g[1];
        assert_eq!((l1.in_w, l1.in_h, l1.in_ch), (3, 2, 2));
        assert_eq!((l1.field, l1.stride, l1.nodes_x, l1.nodes_y), (2, 1, 2, 1));
        assert_eq!(
            (l1.in_dim, l1.reduce_dim, l1.exp_dim, l1.out_dim),
            (8, 8, 44, 44)
        );
        assert!(!l1.share_weights);
        assert_eq!((l1.positions(), l1.distinct_nodes()), (2, 2));
        assert_eq!((l1.in_len(), l1.out_len()), (12, 88));
        assert_eq!(c.output_dim(), 88);
        let none = SfaConfig {
            layers: vec![],
            ..SfaConfig::default()
        };
        assert_eq!(none.output_dim(), 0);
    }

    #[test]
    fn config_roundtrips_json_and_rejects_unknown_fields() {
        let c = SfaConfig::default();
        let s = serde_json::to_string(&c).unwrap();
        let d: SfaConfig = serde_json::from_str(&s).unwrap();
        assert_eq!(c, d);
        assert!(serde_json::from_str::<SfaConfig>(r#"{"nosie_std": 1.0}"#).is_err());
        let partial: SfaConfig = serde_json::from_str(r#"{"noise_std": 0.1}"#).unwrap();
        assert_eq!(partial.layers.len(), 3);
    }
}
