//! Hierarchical Slow Feature Analysis (Hafez et al., Sec. 2): a three-layer network of SFA
//! nodes (linear SFA -> quadratic expansion -> noise -> linear SFA) that maps 64x64 luminance
//! frames to 16 slow features, used as the state encoding of the ICAC agent.
//!
//! This file owns the module's shared types: the frame container [`Frames`] and the single
//! error enum [`SfaError`]. Submodules:
//! - [`config`]: [`SfaConfig`] / [`LayerConfig`] and validation,
//! - [`linear`]: linear SFA (Eqs. 1-4) with streaming moments,
//! - [`expand`]: quadratic expansion,
//! - [`gemm`]: the forward pass's `W x + b`, with nalgebra's bits and without its copies,
//! - [`node`]: one SFA node,
//! - [`network`]: training ([`train`]) and the forward pass ([`SfaForward`], with an [`SfaMemo`]
//!   per stream of frames that recalls the positions whose input did not change),
//! - [`model_file`]: the versioned, checksummed model file,
//! - [`metrics`]: Delta (Eq. 1) and linear-readout R^2,
//! - [`synth`]: synthetic moving-blob and stick-figure frames for tests and benchmarks.

use std::path::PathBuf;

pub mod config;
pub mod expand;
pub mod gemm;
pub mod linear;
pub mod metrics;
pub mod model_file;
pub mod network;
pub mod node;
pub mod synth;

pub use config::{LayerConfig, LayerGeom, NoiseMode, SfaConfig};
pub use network::{
    train, train_interruptible, DroppedStats, LayerReport, SfaForward, SfaMemo, SfaNetwork,
    TrainReport,
};

/// A batch of training frames: `sum(sequence_lengths)` frames of `width x height` u8
/// luminance pixels, row-major, back to back. Consecutive frames of one sequence are
/// consecutive in time; the time derivative is never taken across two sequences.
#[derive(Clone, Copy, Debug)]
pub struct Frames<'a> {
    /// Frame width in pixels.
    pub width: usize,
    /// Frame height in pixels.
    pub height: usize,
    /// `width * height * sum(sequence_lengths)` pixels.
    pub pixels: &'a [u8],
    /// Lengths of the consecutive sequences (e.g. episodes) the frames consist of.
    pub sequence_lengths: &'a [usize],
}

/// Errors of the SFA module.
#[derive(thiserror::Error, Debug)]
pub enum SfaError {
    /// Training was stopped (Ctrl-C, SIGTERM) between two chunks; nothing was returned.
    #[error("interrupted: SFA training stopped before it finished (nothing was written)")]
    Interrupted,
    /// The configuration failed [`SfaConfig::validate`].
    #[error("invalid SFA config: {0}")]
    Config(String),
    /// Frame or output buffers of the wrong size, or unusable sequences.
    #[error("frames: {0}")]
    Frames(String),
    /// Frames of another size than the model / config expects.
    #[error(
        "frames are {width}x{height} pixels but the SFA model expects \
         {expected_width}x{expected_height}"
    )]
    InputSize {
        /// Width the model expects.
        expected_width: usize,
        /// Height the model expects.
        expected_height: usize,
        /// Width given.
        width: usize,
        /// Height given.
        height: usize,
    },
    /// Fewer training samples than a node's input dimension (covariance would be singular).
    #[error(
        "layer {layer}: a node has input dimension {dim} but only {samples} training samples; \
         at least {dim} are needed (train on more frames)"
    )]
    TooFewSamples {
        /// Layer index (0 = bottom).
        layer: usize,
        /// Node input dimension.
        dim: usize,
        /// Samples available per node.
        samples: usize,
    },
    /// A model's geometry differs from what the caller expects.
    #[error("SFA model geometry mismatch: {0}")]
    Geometry(String),
    /// The file does not start with the model magic bytes.
    #[error("{path}: not an SFA model file (expected magic bytes {expected:?})")]
    NotAModel {
        /// The file.
        path: PathBuf,
        /// The magic bytes expected.
        expected: String,
    },
    /// The file has another format version.
    #[error("{path}: SFA model format version {found}, but this build reads version {expected}")]
    Version {
        /// The file.
        path: PathBuf,
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        expected: u32,
    },
    /// The file ends early.
    #[error("{path}: truncated SFA model file: {detail}")]
    Truncated {
        /// The file.
        path: PathBuf,
        /// What was missing.
        detail: String,
    },
    /// Checksum mismatch or inconsistent content.
    #[error("{path}: corrupt SFA model file: {detail}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// I/O error on a file.
    #[error("{path}: {source}")]
    FileIo {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Other I/O error.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// JSON (de)serialization error.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}
