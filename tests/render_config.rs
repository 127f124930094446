//! Render config and camera math without a GPU: validation names the field, serde rejects
//! unknown fields, the backend's names, and the default camera sees the whole arm workspace.

use serde::de::value::{Error as DeError, MapDeserializer};
use serde::Deserialize;
use sfa_icac::render::{RenderBackend, RenderConfig, RenderError, Renderer};

fn expect_err(cfg: RenderConfig, field: &str) {
    let err = cfg.validate().expect_err("config should be invalid");
    assert!(
        err.starts_with(field),
        "error for {field} does not name it: {err}"
    );
}

#[test]
fn invalid_fields_are_named() {
    let d = RenderConfig::default;
    expect_err(RenderConfig { width: 0, ..d() }, "width");
    expect_err(
        RenderConfig {
            height: 5000,
            ..d()
        },
        "height",
    );
    expect_err(RenderConfig { batch: 0, ..d() }, "batch");
    expect_err(
        RenderConfig {
            supersample: 0,
            ..d()
        },
        "supersample",
    );
    // 64 frames of 64x64 at 8x8 samples per pixel need a 4096 px atlas side: fine; 16x is not
    expect_err(
        RenderConfig {
            supersample: 9,
            ..d()
        },
        "supersample",
    );
    expect_err(
        RenderConfig {
            width: 256,
            height: 256,
            supersample: 8,
            ..d()
        },
        "batch",
    );
    expect_err(
        RenderConfig {
            batch: 1024,
            width: 1024,
            ..d()
        },
        "batch",
    );
    expect_err(
        RenderConfig {
            fov_y_deg: 0.0,
            ..d()
        },
        "fov_y_deg",
    );
    expect_err(
        RenderConfig {
            fov_y_deg: f32::NAN,
            ..d()
        },
        "fov_y_deg",
    );
    expect_err(RenderConfig { near: 0.0, ..d() }, "near");
    expect_err(RenderConfig { far: 0.05, ..d() }, "far");
    expect_err(
        RenderConfig {
            ambient: 1.5,
            ..d()
        },
        "ambient",
    );
    expect_err(
        RenderConfig {
            floor_albedo: -0.1,
            ..d()
        },
        "floor_albedo",
    );
    expect_err(
        RenderConfig {
            background: 2.0,
            ..d()
        },
        "background",
    );
    expect_err(
        RenderConfig {
            floor_size: 0.0,
            ..d()
        },
        "floor_size",
    );
    expect_err(
        RenderConfig {
            light_dir: [0.0; 3],
            ..d()
        },
        "light_dir",
    );
    expect_err(
        RenderConfig {
            // Parallel to the viewing direction: no well-defined camera roll.
            up: [0, 1, 2].map(|k| d().target[k] - d().eye[k]),
            ..d()
        },
        "up",
    );
    expect_err(
        RenderConfig {
            eye: [1.0, 1.0, -1.0],
            ..d()
        },
        "eye",
    );
    expect_err(
        RenderConfig {
            target: d().eye,
            ..d()
        },
        "target",
    );
    expect_err(
        RenderConfig {
            eye: [f32::INFINITY, 0.0, 1.0],
            ..d()
        },
        "eye",
    );
}

#[test]
fn renderer_rejects_invalid_config_before_touching_the_gpu() {
    let cfg = RenderConfig {
        width: 0,
        ..RenderConfig::default()
    };
    match Renderer::new(&cfg) {
        Err(RenderError::InvalidConfig(msg)) => assert!(msg.contains("width"), "{msg}"),
        other => panic!("expected InvalidConfig, got {other:?}"),
    }
}

#[test]
fn the_backend_is_read_from_its_name_and_written_back() {
    for (b, name) in [(RenderBackend::Vulkan, "vulkan"), (RenderBackend::Gl, "gl")] {
        assert_eq!(b.as_str(), name);
        let v = serde_json::to_value(b).unwrap();
        assert_eq!(v, serde_json::json!(name));
        assert_eq!(serde_json::from_value::<RenderBackend>(v).unwrap(), b);
    }
    assert_eq!(RenderConfig::default().backend, RenderBackend::Vulkan);
}

#[test]
fn serde_fills_defaults_and_rejects_unknown_fields() {
    let partial = MapDeserializer::<_, DeError>::new(vec![("width", 128u32)].into_iter());
    let cfg = RenderConfig::deserialize(partial).unwrap();
    assert_eq!(
        cfg,
        RenderConfig {
            width: 128,
            ..RenderConfig::default()
        }
    );
    let unknown = MapDeserializer::<_, DeError>::new(vec![("widht", 128u32)].into_iter());
    let err = RenderConfig::deserialize(unknown).unwrap_err().to_string();
    assert!(err.contains("widht"), "{err}");
}

/// The arm's reachable space lies in the sphere of radius 0.65 m about the shoulder (0, 0, 0.4),
/// above z = 0.05: every point of it must project inside the image.
#[test]
fn default_camera_sees_the_whole_reachable_space() {
    let cfg = RenderConfig::default();
    let (w, h) = (cfg.width as f32, cfg.height as f32);
    let mut min = [f32::MAX; 2];
    let mut max = [f32::MIN; 2];
    let (r, c) = (0.65f32, [0.0f32, 0.0, 0.4]);
    for i in 0..=36 {
        for j in 0..=72 {
            let theta = std::f32::consts::PI * i as f32 / 36.0;
            let phi = 2.0 * std::f32::consts::PI * j as f32 / 72.0;
            let p = [
                c[0] + r * theta.sin() * phi.cos(),
                c[1] + r * theta.sin() * phi.sin(),
                (c[2] + r * theta.cos()).max(0.05),
            ];
            let px = cfg
                .project_to_pixel(p)
                .expect("workspace point behind the camera");
            for k in 0..2 {
                min[k] = min[k].min(px[k]);
                max[k] = max[k].max(px[k]);
            }
            // At least one pixel of margin on every side.
            assert!(
                px[0] >= 1.0 && px[0] <= w - 1.0 && px[1] >= 1.0 && px[1] <= h - 1.0,
                "workspace point {p:?} projects to {px:?}, outside {w}x{h} minus 1 px"
            );
        }
    }
    // ...and fills most of it (the camera is as close as the margin allows).
    assert!(max[0] - min[0] > 0.8 * w, "x span {min:?}..{max:?}");
    assert!(max[1] - min[1] > 0.7 * h, "y span {min:?}..{max:?}");
}

#[test]
fn projection_directions_match_the_oblique_view() {
    let cfg = RenderConfig::default();
    let c = cfg.project_to_pixel([0.0, 0.0, 0.4]).unwrap();
    let up = cfg.project_to_pixel([0.0, 0.0, 0.7]).unwrap();
    let px = cfg.project_to_pixel([0.3, 0.0, 0.4]).unwrap();
    let py = cfg.project_to_pixel([0.0, 0.3, 0.4]).unwrap();
    assert!(
        up[1] < c[1] - 3.0,
        "+z must go up the image: {c:?} -> {up:?}"
    );
    assert!(px[0] > c[0] + 3.0, "+x must go right: {c:?} -> {px:?}");
    // +y goes away from the camera: up the image (and a little right).
    assert!(
        py[1] < c[1] - 1.0,
        "+y must go up the image: {c:?} -> {py:?}"
    );
}
