//! `RenderConfig`: image size, camera, lighting and batching of the offscreen renderer, with
//! validation and the camera projection (usable without a GPU).

use serde::{Deserialize, Serialize};

use super::math;

/// Largest frame side accepted by [`RenderConfig::validate`].
pub const MAX_FRAME_SIDE: u32 = 1024;
/// Largest `batch` accepted by [`RenderConfig::validate`].
pub const MAX_BATCH: u32 = 1024;
/// Largest `supersample` accepted by [`RenderConfig::validate`].
pub const MAX_SUPERSAMPLE: u32 = 8;
/// Default [`RenderConfig::supersample`]: 1, one sample per pixel, as a plain camera sensor.
/// Measured with 2 on the paper's 50K-frame walk: the slow features get slower (Delta halved)
/// and the elbow readout better (R^2 sin/cos q2 0.52/0.23 -> 0.63/0.45), but the base-yaw
/// readout worse (sin q0 0.60 -> 0.52), CACLA learned no better from them, and every frame
/// costs 4x the pixels.
pub const DEFAULT_SUPERSAMPLE: u32 = 1;
/// Largest atlas side (pixels) accepted by [`RenderConfig::validate`]; wgpu's default
/// `max_texture_dimension_2d`, so any conforming device can hold the atlas.
pub const MAX_ATLAS_SIDE: u32 = 8192;

/// The wgpu backend that renders the frames (`render.backend`).
///
/// The backends rasterise a few edge pixels differently: on lavapipe/llvmpipe, over the paper's
/// random walk, 5 of 2,000 frames differ, by up to 6 pixels and 22 grey levels. A learner run
/// is chaotic, so that changes every later step of it and moves Table 1 within its intervals.
/// The backend is therefore chosen in the config (and so recorded in every output and its
/// config hash), never picked silently by what the machine happens to have.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RenderBackend {
    /// Vulkan: a GPU's driver, or lavapipe (Mesa's CPU driver, which `scripts/setup.sh`
    /// installs) where there is no GPU.
    #[default]
    Vulkan,
    /// OpenGL (Mesa's llvmpipe on a machine without a GPU): for machines where Vulkan cannot
    /// be installed. Its frames, and so its runs, differ from Vulkan's.
    Gl,
}

impl RenderBackend {
    /// The name in config files (`"vulkan"`, `"gl"`).
    pub fn as_str(self) -> &'static str {
        match self {
            RenderBackend::Vulkan => "vulkan",
            RenderBackend::Gl => "gl",
        }
    }
}

/// Settings of the offscreen renderer. World frame: z up, floor is the plane z = 0.
///
/// Unknown fields are rejected and missing ones take the defaults below, so a config file only
/// needs the fields it changes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// Frame width in pixels. Default 64: the paper's vision sensor gives 64x64 frames (Sec. 4).
    /// Any width works; rows are padded for the GPU copy internally.
    pub width: u32,
    /// Frame height in pixels. Default 64, as `width`.
    pub height: u32,
    /// Camera position (m). Default `[0.70, -1.51, 1.48]`: in front of the arm (-y), to its side
    /// (+x, about 65 degrees round from the x axis) and about 33 degrees above the shoulder, so
    /// base yaw, shoulder pitch and elbow pitch all move the arm across the image; as close as
    /// the reachable space (the sphere of radius 0.65 m about the shoulder, above z = 0.05)
    /// allows with >= 2 px margin at 64x64. Fitting that sphere rather than its bounding box
    /// makes the arm 1.45x larger in the image (its reach spans ~29 px instead of ~20).
    pub eye: [f32; 3],
    /// Point the camera looks at (m). Default `[0, 0, 0.4]`: the shoulder, the centre of the
    /// reachable space.
    pub target: [f32; 3],
    /// Camera up hint. Default `[0, 0, 1]`: world z is up, so the floor stays level in the image.
    pub up: [f32; 3],
    /// Vertical field of view in degrees. Default 40: a moderate lens; narrower needs a far
    /// camera for the same framing and gains little, wider distorts near links.
    pub fov_y_deg: f32,
    /// Near clip distance (m). Default 0.1: far less than the ~1.5 m from camera to workspace.
    pub near: f32,
    /// Far clip distance (m). Default 10: beyond the farthest floor corner (~5 m) with room.
    pub far: f32,
    /// Direction in which the light travels (from the light to the scene); need not be unit.
    /// Default `[-0.3, 0.5, -0.8]`: from above, in front and a little to the camera side, so
    /// the three box faces the camera sees get three different shades.
    pub light_dir: [f32; 3],
    /// Ambient fraction of the lighting, 0..1: luminance = albedo * (ambient + (1 - ambient) *
    /// max(0, n . l)). Default 0.3: faces turned from the light stay visible against the floor.
    pub ambient: f32,
    /// Grey level (albedo) of the floor, 0..1. Default 0.4: darker than the arm links (which the
    /// scene gives albedo ~0.9), brighter than the background.
    pub floor_albedo: f32,
    /// Side of the square floor centred at the origin (m). Default 3: covers everything the
    /// camera sees below the workspace, with the floor's far edge visible against the background.
    pub floor_size: f32,
    /// Luminance of the background (where no floor or box is seen), 0..1. Default 0.1: dark, so
    /// the horizon region differs from both floor and arm.
    pub background: f32,
    /// Supersampling factor: each frame is rasterised at `supersample` times the width and
    /// height and every output pixel is the mean of its `supersample^2` samples (a box filter,
    /// rounded to the nearest grey level). 1 = one sample per pixel (aliased edges).
    /// See [`DEFAULT_SUPERSAMPLE`] for the default and why.
    pub supersample: u32,
    /// Frames per atlas (one submit, one copy, one readback) in `render_batch`. Default 64:
    /// measured ~25,000 frames/s on lavapipe for 16..64 frames per atlas versus ~4,000 frames/s
    /// for one frame per submit; 64 frames of 64x64 R8 is a 512x512 atlas (256 KiB).
    pub batch: u32,
    /// The wgpu backend ([`RenderBackend`]). Default `vulkan`: what `scripts/setup.sh`
    /// installs (lavapipe) and what made Table 1 in docs/RESULTS.md; a machine without it
    /// stops with an error rather than falling back to GL, whose frames differ.
    pub backend: RenderBackend,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            width: 64,
            height: 64,
            eye: [0.70, -1.51, 1.48],
            target: [0.0, 0.0, 0.4],
            up: [0.0, 0.0, 1.0],
            fov_y_deg: 40.0,
            near: 0.1,
            far: 10.0,
            light_dir: [-0.3, 0.5, -0.8],
            ambient: 0.3,
            floor_albedo: 0.4,
            floor_size: 3.0,
            background: 0.1,
            supersample: DEFAULT_SUPERSAMPLE,
            batch: 64,
            backend: RenderBackend::Vulkan,
        }
    }
}

fn finite3(v: [f32; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn unit_interval(name: &str, v: f32) -> Result<(), String> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(format!("{name} must be in [0, 1], got {v}"))
    }
}

impl RenderConfig {
    /// Checks every field; the error names the field and its accepted range.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if !(1..=MAX_FRAME_SIDE).contains(&v) {
                return Err(format!(
                    "{name} must be in 1..={MAX_FRAME_SIDE} pixels, got {v}"
                ));
            }
        }
        if !(1..=MAX_BATCH).contains(&self.batch) {
            return Err(format!(
                "batch must be in 1..={MAX_BATCH} frames, got {}",
                self.batch
            ));
        }
        if !(1..=MAX_SUPERSAMPLE).contains(&self.supersample) {
            return Err(format!(
                "supersample must be in 1..={MAX_SUPERSAMPLE} samples per pixel side, got {}",
                self.supersample
            ));
        }
        let (cols, rows) = self.atlas_grid();
        let (rw, rh) = (
            self.width * self.supersample,
            self.height * self.supersample,
        );
        if cols * rw > MAX_ATLAS_SIDE || rows * rh > MAX_ATLAS_SIDE {
            return Err(format!(
                "batch {} of {}x{} frames (rasterised at {rw}x{rh}, supersample {}) needs a \
                 {}x{} px atlas; each side must be <= {MAX_ATLAS_SIDE}: lower batch or supersample",
                self.batch,
                self.width,
                self.height,
                self.supersample,
                cols * rw,
                rows * rh
            ));
        }
        for (name, v) in [
            ("eye", self.eye),
            ("target", self.target),
            ("up", self.up),
            ("light_dir", self.light_dir),
        ] {
            if !finite3(v) {
                return Err(format!("{name} must be finite, got {v:?}"));
            }
        }
        if self.eye[2] <= 0.0 {
            return Err(format!(
                "eye must be above the floor (eye[2] > 0), got {:?}",
                self.eye
            ));
        }
        let view = math::sub(self.target, self.eye);
        if math::length(view) < 1e-3 {
            return Err("target must be at least 1 mm from eye".into());
        }
        if math::length(self.up) < 1e-6 {
            return Err("up must be a non-zero vector".into());
        }
        let sin = math::length(math::cross(math::normalize(view), math::normalize(self.up)));
        if sin < 1e-3 {
            return Err("up must not be parallel to the view direction (target - eye)".into());
        }
        if math::length(self.light_dir) < 1e-6 {
            return Err("light_dir must be a non-zero vector".into());
        }
        if !(self.fov_y_deg > 1.0 && self.fov_y_deg < 170.0) {
            return Err(format!(
                "fov_y_deg must be in (1, 170) degrees, got {}",
                self.fov_y_deg
            ));
        }
        if !(self.near > 0.0 && self.near.is_finite()) {
            return Err(format!("near must be > 0 m, got {}", self.near));
        }
        if !(self.far > self.near && self.far.is_finite() && self.far / self.near <= 1e6) {
            return Err(format!(
                "far must be > near ({}) and <= 1e6 * near, got {}",
                self.near, self.far
            ));
        }
        unit_interval("ambient", self.ambient)?;
        unit_interval("floor_albedo", self.floor_albedo)?;
        unit_interval("background", self.background)?;
        if !(self.floor_size > 0.0 && self.floor_size <= 1000.0) {
            return Err(format!(
                "floor_size must be in (0, 1000] m, got {}",
                self.floor_size
            ));
        }
        Ok(())
    }

    /// The configuration the rasteriser works at: `width` and `height` multiplied by
    /// `supersample`, one sample per pixel; everything else unchanged.
    pub fn raster(&self) -> RenderConfig {
        RenderConfig {
            width: self.width * self.supersample,
            height: self.height * self.supersample,
            supersample: 1,
            ..self.clone()
        }
    }

    /// Bytes in one mono8 frame: `width * height`.
    pub fn frame_len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Atlas layout `(columns, rows)` for `batch` frames: as square as possible.
    pub fn atlas_grid(&self) -> (u32, u32) {
        let b = self.batch.max(1);
        let mut cols = 1;
        while cols * cols < b {
            cols += 1;
        }
        (cols, b.div_ceil(cols))
    }

    /// World-to-clip matrix of the camera, column-major (`m[column][row]`, the layout of WGSL
    /// `mat4x4<f32>`), right-handed view, clip depth in `[0, 1]`.
    pub fn view_proj(&self) -> [[f32; 4]; 4] {
        let view = math::look_at(self.eye, self.target, self.up);
        let aspect = self.width as f32 / self.height as f32;
        let proj = math::perspective(self.fov_y_deg.to_radians(), aspect, self.near, self.far);
        math::mul(&proj, &view)
    }

    /// Where a world point lands in the image, in pixel units: x to the right from the left
    /// edge, y down from the top edge (pixel `(i, j)` covers `[i, i + 1) x [j, j + 1)`). `None`
    /// when the point is not in front of the camera (at or behind the near plane).
    pub fn project_to_pixel(&self, world: [f32; 3]) -> Option<[f32; 2]> {
        let c = math::transform(&self.view_proj(), [world[0], world[1], world[2], 1.0]);
        if c[3] < self.near {
            return None;
        }
        let (nx, ny) = (c[0] / c[3], c[1] / c[3]);
        Some([
            (nx + 1.0) * 0.5 * self.width as f32,
            (1.0 - ny) * 0.5 * self.height as f32,
        ])
    }

    /// Luminance of the lit floor (its normal is +z), 0..1.
    pub fn floor_luminance(&self) -> f32 {
        let l = math::normalize(self.light_dir);
        self.floor_albedo * (self.ambient + (1.0 - self.ambient) * (-l[2]).max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid() {
        RenderConfig::default().validate().unwrap();
    }

    #[test]
    fn atlas_grid_is_square_enough() {
        let mut c = RenderConfig::default();
        for (b, g) in [
            (1, (1, 1)),
            (2, (2, 1)),
            (5, (3, 2)),
            (64, (8, 8)),
            (65, (9, 8)),
        ] {
            c.batch = b;
            assert_eq!(c.atlas_grid(), g, "batch {b}");
            assert!(g.0 * g.1 >= b);
        }
    }

    #[test]
    fn target_projects_to_image_centre() {
        let c = RenderConfig::default();
        let p = c.project_to_pixel(c.target).unwrap();
        assert!(
            (p[0] - 32.0).abs() < 1e-3 && (p[1] - 32.0).abs() < 1e-3,
            "{p:?}"
        );
        assert!(c.project_to_pixel(c.eye).is_none());
    }
}
