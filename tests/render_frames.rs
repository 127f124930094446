//! Rendering with the real device (lavapipe in CI): determinism, batch == one-by-one, poses
//! change frames, empty scene, projection of a known point, the arm stays inside the image, the
//! configured backend and no other.

use sfa_icac::render::arm::arm_boxes;

fn arm_like_boxes(q: [f32; 3]) -> [sfa_icac::render::BoxInstance; 4] {
    arm_boxes(&sfa_icac::sim::ArmGeometry::default(), q)
}
use sfa_icac::render::{BoxInstance, RenderBackend, RenderConfig, RenderError, Renderer};

const I3: [[f32; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// A renderer or a failed test that says how to get an adapter (never a silent pass).
fn renderer(cfg: &RenderConfig) -> Renderer {
    Renderer::new(cfg).unwrap_or_else(|e| panic!("{e}"))
}

fn frame(r: &mut Renderer, boxes: &[BoxInstance]) -> Vec<u8> {
    let mut out = vec![0u8; r.frame_len()];
    r.render_one(boxes, &mut out).unwrap();
    out
}

fn deg(q: [f32; 3]) -> [f32; 3] {
    q.map(f32::to_radians)
}

/// Deterministic pseudo-random joint angles in [-pi/2, pi/2]^3.
fn random_poses(n: usize, mut seed: u64) -> Vec<[BoxInstance; 4]> {
    let mut next = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * std::f32::consts::PI
    };
    (0..n)
        .map(|_| arm_like_boxes([next(), next(), next()]))
        .collect()
}

fn cube(center: [f32; 3], half: f32) -> BoxInstance {
    BoxInstance {
        center,
        axes: I3,
        half_extents: [half; 3],
        albedo: 1.0,
    }
}

/// Pixels that differ from `empty`: their count and centroid (pixel-centre coordinates).
fn diff_centroid(img: &[u8], empty: &[u8], w: usize) -> (usize, [f32; 2]) {
    let (mut n, mut sx, mut sy) = (0usize, 0.0f32, 0.0f32);
    for (i, (a, b)) in img.iter().zip(empty).enumerate() {
        if a != b {
            n += 1;
            sx += (i % w) as f32 + 0.5;
            sy += (i / w) as f32 + 0.5;
        }
    }
    (n, [sx / n.max(1) as f32, sy / n.max(1) as f32])
}

#[test]
fn adapter_summary_names_adapter_and_backend() {
    let r = renderer(&RenderConfig::default());
    let s = r.adapter_summary();
    println!("{s}");
    assert!(s.contains("backend") && s.contains("device type"), "{s}");
}

#[test]
fn same_boxes_give_identical_bytes_across_calls_and_renderers() {
    let cfg = RenderConfig::default();
    let boxes = arm_like_boxes(deg([30.0, 45.0, -60.0]));
    let mut a = renderer(&cfg);
    let first = frame(&mut a, &boxes);
    assert_eq!(first.len(), 64 * 64);
    assert_eq!(first, frame(&mut a, &boxes));
    let mut b = renderer(&cfg);
    assert_eq!(first, frame(&mut b, &boxes));
}

#[test]
fn batch_equals_one_by_one_across_chunks_and_box_counts() {
    let cfg = RenderConfig::default(); // batch 64: 1000 frames = 15 x 64 + 40
    let mut r = renderer(&cfg);
    let poses = random_poses(1000, 7);
    let mut frames: Vec<&[BoxInstance]> = poses.iter().map(|p| &p[..]).collect();
    frames[3] = &[]; // empty scene in the middle
    frames[70] = &poses[70][..2]; // fewer boxes
    let many: Vec<BoxInstance> = (0..20)
        .map(|i| cube([-0.5 + 0.05 * i as f32, 0.1, 0.3], 0.02))
        .collect();
    frames[100] = &many; // more boxes than the initial per-frame capacity
    let mut batch = vec![0u8; frames.len() * r.frame_len()];
    r.render_batch(&frames, &mut batch).unwrap();
    for (i, f) in frames.iter().enumerate() {
        let one = frame(&mut r, f);
        assert!(
            one == batch[i * 4096..(i + 1) * 4096],
            "frame {i}: batch differs from one-by-one"
        );
    }
    // Every box instance beyond the atlas capacity: a whole chunk with 20 boxes per frame.
    let frames2 = vec![&many[..]; 64];
    let mut batch2 = vec![0u8; 64 * 4096];
    r.render_batch(&frames2, &mut batch2).unwrap();
    let one = frame(&mut r, &many);
    for i in 0..64 {
        assert!(
            one == batch2[i * 4096..(i + 1) * 4096],
            "frame {i} of 20-box chunk differs"
        );
    }
}

#[test]
fn odd_sizes_and_small_atlas_read_back_unsheared() {
    // 48x40 needs row padding (48 bytes per row -> 256), batch 5 is a 3x2 atlas with a hole.
    let cfg = RenderConfig {
        width: 48,
        height: 40,
        batch: 5,
        ..RenderConfig::default()
    };
    let mut r = renderer(&cfg);
    let empty = frame(&mut r, &[]);
    let probe = [cube(cfg.target, 0.04)];
    let img = frame(&mut r, &probe);
    let (n, c) = diff_centroid(&img, &empty, 48);
    let want = cfg.project_to_pixel(cfg.target).unwrap();
    assert!(
        n > 0 && (c[0] - want[0]).abs() < 1.0 && (c[1] - want[1]).abs() < 1.0,
        "{n} {c:?} vs {want:?}"
    );
    let poses = random_poses(12, 3);
    let frames: Vec<&[BoxInstance]> = poses.iter().map(|p| &p[..]).collect();
    let mut batch = vec![0u8; frames.len() * r.frame_len()];
    r.render_batch(&frames, &mut batch).unwrap();
    for (i, f) in frames.iter().enumerate() {
        assert!(
            frame(&mut r, f) == batch[i * 1920..(i + 1) * 1920],
            "frame {i}"
        );
    }
}

#[test]
fn each_joint_changes_the_frame() {
    let mut r = renderer(&RenderConfig::default());
    let base = [20.0, 30.0, 40.0];
    let img0 = frame(&mut r, &arm_like_boxes(deg(base)));
    for j in 0..3 {
        let mut q = base;
        q[j] += 5.0;
        let img = frame(&mut r, &arm_like_boxes(deg(q)));
        let changed = img.iter().zip(&img0).filter(|(a, b)| a != b).count();
        println!("joint {j} +5 deg: {changed} pixels change");
        assert!(
            changed >= 3,
            "joint {j} +5 deg changed only {changed} pixels"
        );
    }
}

#[test]
fn empty_scene_is_floor_and_background_only() {
    let cfg = RenderConfig::default();
    let mut r = renderer(&cfg);
    let img = frame(&mut r, &[]);
    let floor = (cfg.floor_luminance() * 255.0).round() as i32;
    let bg = (cfg.background * 255.0).round() as i32;
    let near = |v: u8, l: i32| (v as i32 - l).abs() <= 1;
    assert!(
        img.iter().all(|&v| near(v, floor) || near(v, bg)),
        "levels other than floor {floor} / background {bg}"
    );
    assert!(near(img[32 * 64 + 32], floor), "image centre is not floor");
    assert!(near(img[0], bg), "top-left corner is not background");
    let floor_px = img.iter().filter(|&&v| near(v, floor)).count();
    assert!(floor_px > 2048, "floor covers only {floor_px} pixels");
}

#[test]
fn cube_lands_where_the_projection_says() {
    let cfg = RenderConfig::default();
    let mut r = renderer(&cfg);
    let empty = frame(&mut r, &[]);
    let mut seen = Vec::new();
    for offset in [
        [0.0, 0.0, 0.0],
        [0.3, 0.0, 0.0],
        [0.0, 0.0, 0.3],
        [0.0, 0.3, 0.0],
    ] {
        let p = [
            cfg.target[0] + offset[0],
            cfg.target[1] + offset[1],
            cfg.target[2] + offset[2],
        ];
        let img = frame(&mut r, &[cube(p, 0.03)]);
        let (n, c) = diff_centroid(&img, &empty, 64);
        let want = cfg.project_to_pixel(p).unwrap();
        assert!(n >= 4, "cube at {p:?} covers {n} pixels");
        assert!(
            (c[0] - want[0]).abs() < 1.0 && (c[1] - want[1]).abs() < 1.0,
            "cube at {p:?}: centroid {c:?}, projection {want:?}"
        );
        seen.push(c);
    }
    assert!(
        (seen[0][0] - 32.0).abs() < 1.0 && (seen[0][1] - 32.0).abs() < 1.0,
        "target not at centre: {:?}",
        seen[0]
    );
    assert!(
        seen[1][0] > seen[0][0] + 3.0,
        "+x should move right: {seen:?}"
    );
    assert!(seen[2][1] < seen[0][1] - 3.0, "+z should move up: {seen:?}");
}

#[test]
fn box_faces_get_distinct_shades_and_the_floor_hides_what_is_below_it() {
    let cfg = RenderConfig::default();
    let mut r = renderer(&cfg);
    // A big cube at the origin: the camera sees its top (lit most), -y and +x faces.
    let img = frame(
        &mut r,
        &[BoxInstance {
            albedo: 0.9,
            ..cube([0.0, 0.0, 0.25], 0.25)
        }],
    );
    let mut levels: Vec<u8> = img.clone();
    levels.sort_unstable();
    levels.dedup();
    // Background, floor and three distinct face shades.
    assert!(levels.len() >= 5, "levels {levels:?}");
    // Under the floor nothing shows; half sunk, only the upper half shows.
    let empty = frame(&mut r, &[]);
    assert!(
        frame(&mut r, &[cube([0.2, 0.1, -0.3], 0.2)]) == empty,
        "box under the floor is visible"
    );
    let sunk = diff_centroid(&frame(&mut r, &[cube([0.2, 0.1, 0.0], 0.2)]), &empty, 64).0;
    let above = diff_centroid(&frame(&mut r, &[cube([0.2, 0.1, 0.2], 0.2)]), &empty, 64).0;
    assert!(
        sunk > 20 && sunk < above,
        "half-sunk box covers {sunk} px, whole box {above} px"
    );
}

#[test]
fn arm_stays_inside_the_image_at_extreme_poses() {
    let cfg = RenderConfig::default();
    let mut r = renderer(&cfg);
    let empty = frame(&mut r, &[]);
    let mut poses = Vec::new();
    for a in [-90.0, 0.0, 90.0] {
        for b in [-90.0, 0.0, 90.0] {
            for c in [-90.0, 0.0, 90.0] {
                poses.push(arm_like_boxes(deg([a, b, c])));
            }
        }
    }
    poses.extend(random_poses(37, 11));
    let frames: Vec<&[BoxInstance]> = poses.iter().map(|p| &p[..]).collect();
    let mut out = vec![0u8; frames.len() * 4096];
    r.render_batch(&frames, &mut out).unwrap();
    for (i, img) in out.chunks_exact(4096).enumerate() {
        let mut n = 0;
        for (p, (a, b)) in img.iter().zip(&empty).enumerate() {
            if a != b {
                n += 1;
                let (x, y) = (p % 64, p / 64);
                assert!(
                    x > 0 && x < 63 && y > 0 && y < 63,
                    "pose {i}: arm pixel at border ({x}, {y})"
                );
            }
        }
        assert!(n > 30, "pose {i}: only {n} arm pixels");
    }
}

#[test]
fn wrong_output_length_is_an_error() {
    let mut r = renderer(&RenderConfig::default());
    let mut out = vec![0u8; 100];
    match r.render_one(&[], &mut out) {
        Err(RenderError::OutputSize {
            expected: 4096,
            got: 100,
            ..
        }) => {}
        other => panic!("expected OutputSize, got {other:?}"),
    }
    let boxes = arm_like_boxes([0.0; 3]);
    let frames = [&boxes[..], &boxes[..]];
    assert!(matches!(
        r.render_batch(&frames, &mut vec![0u8; 4096]),
        Err(RenderError::OutputSize { .. })
    ));
}

#[test]
fn supersampled_frame_is_the_box_filtered_large_frame() {
    // supersample 2 at 64x64 must equal rendering 128x128 and averaging 2x2 blocks (rounded),
    // one by one and in a batch (odd batch: a partial last atlas row).
    let ss = RenderConfig {
        supersample: 2,
        batch: 5,
        ..RenderConfig::default()
    };
    let big = RenderConfig {
        width: 128,
        height: 128,
        supersample: 1,
        batch: 5,
        ..RenderConfig::default()
    };
    let (mut rs, mut rb) = (renderer(&ss), renderer(&big));
    assert_eq!(rs.frame_len(), 64 * 64);
    let poses = random_poses(7, 11);
    let frames: Vec<&[BoxInstance]> = poses.iter().map(|p| &p[..]).collect();
    let mut batch = vec![0u8; frames.len() * 64 * 64];
    rs.render_batch(&frames, &mut batch).unwrap();
    let mut smooth_levels = 0;
    for (k, boxes) in frames.iter().enumerate() {
        let large = frame(&mut rb, boxes);
        let want: Vec<u8> = (0..64 * 64)
            .map(|i| {
                let (r, c) = (i / 64 * 2, i % 64 * 2);
                let s: u32 = [(r, c), (r, c + 1), (r + 1, c), (r + 1, c + 1)]
                    .iter()
                    .map(|&(y, x)| u32::from(large[y * 128 + x]))
                    .sum();
                ((s + 2) / 4) as u8
            })
            .collect();
        let one = frame(&mut rs, boxes);
        assert_eq!(one, want, "pose {k}: render_one");
        assert_eq!(
            &batch[k * 4096..(k + 1) * 4096],
            &want[..],
            "pose {k}: batch"
        );
        // edges now have intermediate grey levels that the 1-sample render never produces
        let plain = frame(&mut renderer(&RenderConfig::default()), boxes);
        let levels = |f: &[u8]| f.iter().collect::<std::collections::BTreeSet<_>>().len();
        smooth_levels += usize::from(levels(&one) > levels(&plain));
    }
    assert!(
        smooth_levels >= 6,
        "{smooth_levels} of 7 frames gained grey levels"
    );
}

#[test]
fn half_turn_of_the_yaw_with_mirrored_pitches_gives_the_same_image() {
    // The square links are symmetric under a half turn, so (q0, q1, q2) and (q0 - pi, -q1, -q2)
    // are the same picture; at the yaw limit both lie in the joint box. This is why no image
    // feature can read sin q0 out everywhere (examples/readout_ceiling.rs).
    let mut r = renderer(&RenderConfig::default());
    let h = std::f32::consts::FRAC_PI_2;
    let a = frame(&mut r, &arm_like_boxes([h, 0.5, 0.3]));
    let b = frame(&mut r, &arm_like_boxes([-h, -0.5, -0.3]));
    let same = a.iter().zip(&b).filter(|(x, y)| x == y).count();
    assert!(same >= 64 * 64 - 4, "only {same} of 4096 pixels agree");
    // away from the limit the mirrored pose is another picture
    let c = frame(&mut r, &arm_like_boxes([1.2, 0.5, 0.3]));
    let d = frame(&mut r, &arm_like_boxes([-1.2, -0.5, -0.3]));
    assert!(c.iter().zip(&d).filter(|(x, y)| x != y).count() > 100);
}

#[test]
fn the_renderer_uses_the_configured_backend_and_no_other() {
    let vulkan = Renderer::new(&RenderConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let s = vulkan.adapter_summary();
    assert!(s.contains("(Vulkan backend"), "{s}");
    let gl = RenderConfig {
        backend: RenderBackend::Gl,
        ..RenderConfig::default()
    };
    match Renderer::new(&gl) {
        Ok(r) => {
            let s = r.adapter_summary();
            assert!(s.contains("(Gl backend"), "{s}");
        }
        // A machine without Mesa's GL (a fresh Debian has none until something installs it):
        // the error must name the backend asked for, not pick Vulkan.
        Err(e @ RenderError::NoAdapter { .. }) => {
            let m = e.to_string();
            assert!(m.contains("render.backend = \"gl\""), "{m}");
        }
        Err(e) => panic!("{e}"),
    }
}
