//! Offscreen wgpu renderer of the arm scene: boxes over a floor, seen by a fixed perspective
//! camera, Lambert + ambient shading, depth test, rendered to `width` x `height` frames of 8-bit
//! luminance (mono8, row-major, top row first). The goal sphere is never drawn: the paper keeps
//! the goal out of the visual input (Sec. 4), so this renderer has no notion of a goal.
//!
//! Same inputs give the same bytes, and `Renderer::render_batch` gives the same bytes as
//! `Renderer::render_one` frame by frame: everything a pixel depends on is computed in
//! frame-local coordinates (box vertices are snapped to the rasterizer's 1/256-pixel grid, box
//! depth is the analytic ray-plane distance, back faces are dropped per face, the static floor is
//! ray-cast once per atlas slot), so where a frame sits in the atlas cannot change it. Checked on
//! 20,000 random arm poses; without these measures about 1 frame in 400 differed in a pixel.
//! Bytes may differ on another Mesa/LLVM version or CPU: compare golden images with a tolerance.
//!
//! On a machine without a GPU this runs on lavapipe (Mesa's software Vulkan); see
//! `scripts/setup.sh`.

pub mod arm;
mod config;
mod error;
mod image;
mod math;
mod renderer;

pub use config::{
    RenderBackend, RenderConfig, DEFAULT_SUPERSAMPLE, MAX_ATLAS_SIDE, MAX_BATCH, MAX_FRAME_SIDE,
};
pub use error::RenderError;
pub use image::{upscale_nearest, write_png};
pub use renderer::Renderer;

/// One box of the scene: an oriented cuboid with a uniform grey albedo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxInstance {
    /// Centre in world coordinates (m).
    pub center: [f32; 3],
    /// Rotation matrix columns: the box's local x, y and z axes expressed in world coordinates
    /// (orthonormal, right-handed).
    pub axes: [[f32; 3]; 3],
    /// Half the box's size along its local x, y and z axes (m).
    pub half_extents: [f32; 3],
    /// Grey level (albedo), 0..1.
    pub albedo: f32,
}
