//! The one error type of the `render` module.

use std::path::PathBuf;

/// Everything that can go wrong while setting up the renderer, rendering or writing images.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// A `RenderConfig` field is out of range; the message names the field and the accepted range.
    #[error("invalid render config: {0}")]
    InvalidConfig(String),
    /// Neither Vulkan nor GL offered an adapter (no GPU and no software rasterizer installed).
    #[error(
        "no wgpu adapter found (tried {tried}); on a machine without a GPU install the lavapipe \
         software rasterizer: run `scripts/setup.sh` (it installs mesa-vulkan-drivers)"
    )]
    NoAdapter {
        /// The backends that were tried, in order.
        tried: String,
    },
    /// The adapter refused to create a device.
    #[error("could not create a wgpu device on adapter {adapter}: {source}")]
    RequestDevice {
        /// Name of the adapter that refused.
        adapter: String,
        /// The wgpu error.
        source: wgpu::RequestDeviceError,
    },
    /// The frame atlas (`batch` frames of `width` x `height`) is larger than the device allows.
    #[error(
        "frame atlas of {cols}x{rows} frames = {atlas_width}x{atlas_height} px exceeds the \
         device's max texture dimension {max}; lower `batch`, `width` or `height`"
    )]
    AtlasTooLarge {
        /// Frames per atlas row.
        cols: u32,
        /// Frame rows in the atlas.
        rows: u32,
        /// Atlas width in pixels.
        atlas_width: u32,
        /// Atlas height in pixels.
        atlas_height: u32,
        /// The device's `max_texture_dimension_2d`.
        max: u32,
    },
    /// The output slice given to a render call does not hold exactly frames x width x height bytes.
    #[error("output buffer has {got} bytes, expected {expected} ({frames} frames x {width}x{height} mono8)")]
    OutputSize {
        /// Number of frames requested.
        frames: usize,
        /// Frame width in pixels.
        width: u32,
        /// Frame height in pixels.
        height: u32,
        /// Bytes expected.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// Waiting for the GPU or mapping the readback buffer failed.
    #[error("GPU readback failed: {0}")]
    Readback(String),
    /// An image buffer does not match the stated width and height.
    #[error("image data has {got} bytes, expected {expected} for {width}x{height} mono8")]
    ImageSize {
        /// Image width in pixels.
        width: u32,
        /// Image height in pixels.
        height: u32,
        /// Bytes expected (width x height).
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// Creating, writing or renaming an image file failed.
    #[error("could not write {}: {source}", path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The PNG encoder failed.
    #[error("could not encode PNG {}: {source}", path.display())]
    Png {
        /// The file concerned.
        path: PathBuf,
        /// The encoder error.
        source: png::EncodingError,
    },
}
