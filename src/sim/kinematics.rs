//! Arm geometry and analytic forward kinematics: joint angles -> link poses and the gripper tip.
//!
//! Frames are drawn from these poses (see `render::arm`), so a frame is a function of the joint
//! angles alone. The rapier model in [`super::arm`] is built from the same geometry, and a test
//! checks that both agree on the tip position.

use serde::{Deserialize, Serialize};

/// Dimensions of the 3-DoF arm, in metres (world is z-up, the floor is z = 0).
///
/// The paper's V-REP arm is not specified; these sizes keep the tip above the floor in every
/// configuration (lowest tip: `base_height - forearm_length` = 0.1 m) and give links a few pixels
/// of width in a 64x64 frame of the whole workspace.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ArmGeometry {
    /// Height of the shoulder joint above the floor (top of the base column). 0.4 m: larger than
    /// the forearm so the tip can never go below the floor.
    pub base_height: f32,
    /// Half width of the square base column. 0.08 m: wide enough that its yaw is visible.
    pub base_half_width: f32,
    /// Shoulder-to-elbow length. 0.3 m.
    pub upper_arm_length: f32,
    /// Elbow-to-tip length. 0.3 m.
    pub forearm_length: f32,
    /// Half width of both arm links. 0.03 m: about 3 pixels wide at 64x64.
    pub link_half_width: f32,
    /// Half size of the gripper cube drawn at the tip. 0.02 m.
    pub gripper_half_size: f32,
}

impl Default for ArmGeometry {
    fn default() -> Self {
        Self {
            base_height: 0.4,
            base_half_width: 0.08,
            upper_arm_length: 0.3,
            forearm_length: 0.3,
            link_half_width: 0.03,
            gripper_half_size: 0.02,
        }
    }
}

impl ArmGeometry {
    /// Checks every dimension is positive and the tip stays above the floor.
    pub fn validate(&self) -> Result<(), String> {
        for (key, v) in [
            ("base_height", self.base_height),
            ("base_half_width", self.base_half_width),
            ("upper_arm_length", self.upper_arm_length),
            ("forearm_length", self.forearm_length),
            ("link_half_width", self.link_half_width),
            ("gripper_half_size", self.gripper_half_size),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 10.0) {
                return Err(format!(
                    "{key} = {v}: expected a length in metres in (0, 10)"
                ));
            }
        }
        if self.forearm_length >= self.base_height {
            return Err(format!(
                "forearm_length = {}: expected less than base_height = {} so the tip stays above the floor",
                self.forearm_length, self.base_height
            ));
        }
        Ok(())
    }

    /// Largest distance of the tip from the shoulder.
    pub fn reach(&self) -> f32 {
        self.upper_arm_length + self.forearm_length
    }
}

/// One rigid box of the arm in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkBox {
    /// Centre of the box.
    pub center: [f32; 3],
    /// Rotation matrix columns: the box's local x, y, z axes in world coordinates.
    pub axes: [[f32; 3]; 3],
    /// Half extents along the local axes.
    pub half_extents: [f32; 3],
}

/// World poses of the four drawn parts of the arm at one configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmPose {
    /// Base column, base upper arm, forearm, gripper.
    pub links: [LinkBox; 4],
    /// Gripper tip (end of the forearm).
    pub tip: [f32; 3],
}

/// Rotation R_z(yaw) * R_y(pitch) as columns.
fn rot_zy(yaw: f32, pitch: f32) -> [[f32; 3]; 3] {
    let (sy, cy) = yaw.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    // R_z = [[cy,-sy,0],[sy,cy,0],[0,0,1]], R_y = [[cp,0,sp],[0,1,0],[-sp,0,cp]]
    [
        [cy * cp, sy * cp, -sp],
        [-sy, cy, 0.0],
        [cy * sp, sy * sp, cp],
    ]
}

fn add_scaled(a: [f32; 3], d: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] + d[0] * s, a[1] + d[1] * s, a[2] + d[2] * s]
}

/// Analytic forward kinematics of every drawn part.
///
/// Joint 0 yaws the base about the world z axis; joints 1 (shoulder) and 2 (elbow) pitch about
/// the base's local y axis. At q = 0 the arm points straight up; a positive pitch tilts it
/// towards the base's local +x.
pub fn arm_pose(geom: &ArmGeometry, q: [f32; 3]) -> ArmPose {
    let base_axes = rot_zy(q[0], 0.0);
    let upper_axes = rot_zy(q[0], q[1]);
    let fore_axes = rot_zy(q[0], q[1] + q[2]);
    let shoulder = [0.0, 0.0, geom.base_height];
    let elbow = add_scaled(shoulder, upper_axes[2], geom.upper_arm_length);
    let tip = add_scaled(elbow, fore_axes[2], geom.forearm_length);
    let w = geom.link_half_width;
    let g = geom.gripper_half_size;
    ArmPose {
        links: [
            LinkBox {
                center: [0.0, 0.0, geom.base_height * 0.5],
                axes: base_axes,
                half_extents: [
                    geom.base_half_width,
                    geom.base_half_width,
                    geom.base_height * 0.5,
                ],
            },
            LinkBox {
                center: add_scaled(shoulder, upper_axes[2], geom.upper_arm_length * 0.5),
                axes: upper_axes,
                half_extents: [w, w, geom.upper_arm_length * 0.5],
            },
            LinkBox {
                center: add_scaled(elbow, fore_axes[2], geom.forearm_length * 0.5),
                axes: fore_axes,
                half_extents: [w, w, geom.forearm_length * 0.5],
            },
            LinkBox {
                center: tip,
                axes: fore_axes,
                half_extents: [g, g, g],
            },
        ],
        tip,
    }
}

/// Tip position by analytic forward kinematics.
pub fn tip_position(geom: &ArmGeometry, q: [f32; 3]) -> [f32; 3] {
    let r = geom.upper_arm_length * q[1].sin() + geom.forearm_length * (q[1] + q[2]).sin();
    let z = geom.base_height
        + geom.upper_arm_length * q[1].cos()
        + geom.forearm_length * (q[1] + q[2]).cos();
    [r * q[0].cos(), r * q[0].sin(), z]
}

/// Euclidean distance between two points.
pub fn distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn pose_tip_matches_closed_form() {
        let g = ArmGeometry::default();
        for q in [
            [0.0, 0.0, 0.0],
            [0.3, -1.2, 0.7],
            [-1.5, 1.5, 1.5],
            [1.0, 0.4, -1.5],
        ] {
            let a = arm_pose(&g, q).tip;
            let b = tip_position(&g, q);
            for k in 0..3 {
                assert_abs_diff_eq!(a[k], b[k], epsilon = 1e-6);
            }
        }
        // Upright arm: tip straight above the shoulder.
        let t = tip_position(&g, [0.7, 0.0, 0.0]);
        assert_abs_diff_eq!(t[2], 1.0, epsilon = 1e-6);
        // Shoulder at +90 degrees, yaw 0: arm horizontal along +x.
        let t = tip_position(&g, [0.0, std::f32::consts::FRAC_PI_2, 0.0]);
        assert_abs_diff_eq!(t[0], 0.6, epsilon = 1e-6);
        assert_abs_diff_eq!(t[2], 0.4, epsilon = 1e-6);
    }

    #[test]
    fn axes_are_orthonormal() {
        let r = rot_zy(0.8, -0.4);
        for i in 0..3 {
            for j in 0..3 {
                let d: f32 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                assert_abs_diff_eq!(d, if i == j { 1.0 } else { 0.0 }, epsilon = 1e-6);
            }
        }
    }
}
