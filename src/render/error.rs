//! The one error type of the `render` module.

use std::path::PathBuf;

/// Everything that can go wrong while setting up the renderer, rendering or writing images.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// A `RenderConfig` field is out of range; the message names the field and the accepted range.
    #[error("invalid render config: {0}")]
    InvalidConfig(String),
    /// The configured backend (`render.backend`) offered no adapter: no GPU driver and no
    /// software rasterizer for it. There is no fallback to the other backend: its frames differ.
    #[error(
        "no wgpu adapter for render.backend = \"{}\" ({}); the other backend is not tried, \
         because its frames, and so every run, differ. {}",
        backend.as_str(),
        backend_driver(*backend),
        backend_fix(*backend)
    )]
    NoAdapter {
        /// The backend asked for.
        backend: super::RenderBackend,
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

fn backend_driver(b: super::RenderBackend) -> &'static str {
    match b {
        super::RenderBackend::Vulkan => "no Vulkan driver found: neither a GPU's nor lavapipe",
        super::RenderBackend::Gl => "no OpenGL driver found through EGL",
    }
}

fn backend_fix(b: super::RenderBackend) -> &'static str {
    match b {
        super::RenderBackend::Vulkan => {
            "On a machine without a GPU run `scripts/setup.sh` (it installs lavapipe, \
             mesa-vulkan-drivers), or set render.backend = \"gl\" (--set render.backend=gl) \
             to render with OpenGL instead"
        }
        super::RenderBackend::Gl => {
            "Install Mesa's EGL and GL drivers (libegl1, libgl1-mesa-dri), or use the default \
             render.backend = \"vulkan\""
        }
    }
}
