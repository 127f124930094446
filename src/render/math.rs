//! Small column-major 4x4 matrix and 3-vector helpers for the camera (no external math crate).

/// A column-major 4x4 matrix: `m[c][r]` is column `c`, row `r` (the layout WGSL's `mat4x4<f32>`
/// expects in a uniform buffer).
pub(crate) type Mat4 = [[f32; 4]; 4];

pub(crate) fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub(crate) fn length(a: [f32; 3]) -> f32 {
    dot(a, a).sqrt()
}

/// `a / |a|`; the caller guarantees `|a| > 0` (checked by `RenderConfig::validate`).
pub(crate) fn normalize(a: [f32; 3]) -> [f32; 3] {
    let l = length(a);
    [a[0] / l, a[1] / l, a[2] / l]
}

/// `a * b` for column-major matrices.
pub(crate) fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut out = [[0.0f32; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[k][r] * b[c][k]).sum();
        }
    }
    out
}

/// `m * v`.
pub(crate) fn transform(m: &Mat4, v: [f32; 4]) -> [f32; 4] {
    let mut out = [0.0f32; 4];
    for (r, o) in out.iter_mut().enumerate() {
        *o = (0..4).map(|k| m[k][r] * v[k]).sum();
    }
    out
}

/// Orthonormal camera basis `(right, up, forward)` looking from `eye` at `target`.
pub(crate) fn camera_basis(eye: [f32; 3], target: [f32; 3], up: [f32; 3]) -> [[f32; 3]; 3] {
    let f = normalize(sub(target, eye));
    let r = normalize(cross(f, up));
    let u = cross(r, f);
    [r, u, f]
}

/// Right-handed view matrix (camera looks down its -z axis, +y up).
pub(crate) fn look_at(eye: [f32; 3], target: [f32; 3], up: [f32; 3]) -> Mat4 {
    let [r, u, f] = camera_basis(eye, target, up);
    [
        [r[0], u[0], -f[0], 0.0],
        [r[1], u[1], -f[1], 0.0],
        [r[2], u[2], -f[2], 0.0],
        [-dot(r, eye), -dot(u, eye), dot(f, eye), 1.0],
    ]
}

/// Right-handed perspective projection with wgpu's clip-space depth range `[0, 1]`
/// (near plane -> 0, far plane -> 1).
pub(crate) fn perspective(fov_y_rad: f32, aspect: f32, near: f32, far: f32) -> Mat4 {
    let f = 1.0 / (fov_y_rad * 0.5).tan();
    let z = far / (near - far);
    [
        [f / aspect, 0.0, 0.0, 0.0],
        [0.0, f, 0.0, 0.0],
        [0.0, 0.0, z, -1.0],
        [0.0, 0.0, near * z, 0.0],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_maps_eye_to_origin_and_target_to_minus_z() {
        let eye = [1.0, -2.0, 3.0];
        let target = [0.0, 0.5, 0.2];
        let v = look_at(eye, target, [0.0, 0.0, 1.0]);
        let e = transform(&v, [eye[0], eye[1], eye[2], 1.0]);
        assert!(e[..3].iter().all(|x| x.abs() < 1e-5), "{e:?}");
        let t = transform(&v, [target[0], target[1], target[2], 1.0]);
        let d = length(sub(target, eye));
        assert!(t[0].abs() < 1e-5 && t[1].abs() < 1e-5, "{t:?}");
        assert!((t[2] + d).abs() < 1e-5, "{t:?}");
    }

    #[test]
    fn perspective_maps_near_to_0_and_far_to_1() {
        let p = perspective(1.0, 1.0, 0.1, 10.0);
        let n = transform(&p, [0.0, 0.0, -0.1, 1.0]);
        let f = transform(&p, [0.0, 0.0, -10.0, 1.0]);
        assert!((n[2] / n[3]).abs() < 1e-6);
        assert!((f[2] / f[3] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn mul_matches_sequential_transform() {
        let a = look_at([2.0, 1.0, 1.5], [0.0, 0.0, 0.3], [0.0, 0.0, 1.0]);
        let b = perspective(0.8, 1.3, 0.1, 5.0);
        let ab = mul(&b, &a);
        let v = [0.3, -0.2, 0.7, 1.0];
        let x = transform(&ab, v);
        let y = transform(&b, transform(&a, v));
        for k in 0..4 {
            assert!((x[k] - y[k]).abs() < 1e-5);
        }
    }
}
