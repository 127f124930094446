//! sim: the simulated 3-DoF arm. Owns the rapier3d multibody with stiff position motors
//! ([`Arm`]), the joint box, and the analytic forward kinematics beside it ([`kinematics`]).
//!
//! One agent step = add joint-angle changes to the commanded angles, clamp them to the joint box
//! in our own code (rapier's limits let a stiff motor push past 90 degrees), and substep the
//! physics until every joint has settled on its target.

pub mod arm;
pub mod kinematics;
pub mod oracle;

pub use arm::{Arm, SimError, StepOutcome};
pub use kinematics::{arm_pose, distance, tip_position, ArmGeometry, ArmPose, LinkBox};

use serde::{Deserialize, Serialize};

/// Each joint lives in [-JOINT_LIMIT, JOINT_LIMIT] radians (paper Sec. 4: [-pi/2, pi/2]^3).
pub const JOINT_LIMIT: f32 = std::f32::consts::FRAC_PI_2;

/// Number of joints of the arm (paper Sec. 4: 3-DoF).
pub const NUM_JOINTS: usize = 3;

/// Clamps a configuration to the joint box.
pub fn clamp_joints(q: [f32; 3]) -> [f32; 3] {
    q.map(|v| v.clamp(-JOINT_LIMIT, JOINT_LIMIT))
}

/// Physics parameters of the arm simulation.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics substep in seconds. 1/60 s: rapier's default, at which the motors below were
    /// measured to settle a 10-degree move in 3.5 substeps on average.
    pub dt: f32,
    /// Solver iterations per substep. 8: with rapier's default of 4 the shoulder settled 0.07-0.11
    /// degrees off its target under gravity; 8 brings the steady error to ~0.02 degrees.
    pub solver_iterations: usize,
    /// Position-motor stiffness (acceleration-based). 1e6: at 1e5 the shoulder sagged 0.11
    /// degrees under gravity (more than the settle tolerance), at 1e4 visibly.
    pub motor_stiffness: f32,
    /// Position-motor damping. 2000 = 2*sqrt(1e6): critically damped.
    pub motor_damping: f32,
    /// A step ends once every joint is within this many degrees of its target and (nearly) at rest.
    /// 0.1 degree: a tenth of the random walk's largest step.
    pub settle_tolerance_deg: f32,
    /// At most this many substeps per step. 12: the measured worst case was 8 for a 10-degree move.
    pub max_substeps: usize,
    /// Gravity along -z in m/s^2. 9.81: a real arm works against gravity; set 0 to switch it off.
    pub gravity: f32,
    /// Density of the links in kg/m^3 (their masses follow from the geometry). 500: light plastic
    /// and aluminium; with acceleration-based motors the value barely matters.
    pub density: f32,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt: 1.0 / 60.0,
            solver_iterations: 8,
            motor_stiffness: 1e6,
            motor_damping: 2000.0,
            settle_tolerance_deg: 0.1,
            max_substeps: 12,
            gravity: 9.81,
            density: 500.0,
        }
    }
}

impl SimConfig {
    /// Checks every value is in its accepted range.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.dt > 0.0 && self.dt <= 0.1) {
            return Err(format!("dt = {}: expected seconds in (0, 0.1]", self.dt));
        }
        if !(1..=100).contains(&self.solver_iterations) {
            return Err(format!(
                "solver_iterations = {}: expected an integer in [1, 100]",
                self.solver_iterations
            ));
        }
        if !(self.motor_stiffness > 0.0 && self.motor_stiffness.is_finite()) {
            return Err(format!(
                "motor_stiffness = {}: expected a number > 0",
                self.motor_stiffness
            ));
        }
        if !(self.motor_damping >= 0.0 && self.motor_damping.is_finite()) {
            return Err(format!(
                "motor_damping = {}: expected a number >= 0",
                self.motor_damping
            ));
        }
        if !(self.settle_tolerance_deg > 0.0 && self.settle_tolerance_deg <= 5.0) {
            return Err(format!(
                "settle_tolerance_deg = {}: expected degrees in (0, 5]",
                self.settle_tolerance_deg
            ));
        }
        if !(1..=1000).contains(&self.max_substeps) {
            return Err(format!(
                "max_substeps = {}: expected an integer in [1, 1000]",
                self.max_substeps
            ));
        }
        if !(self.gravity >= 0.0 && self.gravity <= 100.0) {
            return Err(format!(
                "gravity = {}: expected m/s^2 in [0, 100]",
                self.gravity
            ));
        }
        if !(self.density > 0.0 && self.density.is_finite()) {
            return Err(format!("density = {}: expected a number > 0", self.density));
        }
        Ok(())
    }
}
