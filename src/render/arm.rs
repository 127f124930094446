//! The arm as the renderer sees it: an [`ArmPose`] from `sim` turned into shaded boxes.

use super::BoxInstance;
use crate::sim::{arm_pose, ArmGeometry, ArmPose};

/// Grey levels of base column, upper arm, forearm and gripper. Distinct levels make each link
/// visible against the others and against the floor; the gripper is brightest so the tip, which
/// the task is about, stands out.
pub const LINK_ALBEDO: [f32; 4] = [0.55, 0.9, 0.75, 1.0];

/// The boxes of an arm pose.
pub fn pose_boxes(pose: &ArmPose) -> [BoxInstance; 4] {
    let mut out = [BoxInstance {
        center: [0.0; 3],
        axes: [[0.0; 3]; 3],
        half_extents: [0.0; 3],
        albedo: 0.0,
    }; 4];
    for (k, link) in pose.links.iter().enumerate() {
        out[k] = BoxInstance {
            center: link.center,
            axes: link.axes,
            half_extents: link.half_extents,
            albedo: LINK_ALBEDO[k],
        };
    }
    out
}

/// The boxes of the arm at joint angles `q` (analytic forward kinematics).
pub fn arm_boxes(geom: &ArmGeometry, q: [f32; 3]) -> [BoxInstance; 4] {
    pose_boxes(&arm_pose(geom, q))
}
