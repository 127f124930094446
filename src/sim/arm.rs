//! The rapier3d model of the arm: a fixed ground, a base yawing about z, a shoulder and an elbow
//! pitching about the base's y axis, as one multibody with position motors on every joint.

use super::kinematics::ArmGeometry;
use super::{clamp_joints, SimConfig, NUM_JOINTS};
use rapier3d::prelude::*;

/// Errors of the physics model.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// rapier refused to build the kinematic chain.
    #[error("rapier could not build the arm's multibody joint {0}")]
    Build(usize),
    /// The simulation produced a non-finite joint angle.
    #[error("the arm simulation diverged: joint {joint} is {value}")]
    Diverged {
        /// Joint index.
        joint: usize,
        /// The offending value.
        value: f32,
    },
}

/// What one [`Arm::step`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    /// Physics substeps taken until the joints settled (or `max_substeps`).
    pub substeps: usize,
    /// Whether every joint ended within the settle tolerance of its target.
    pub settled: bool,
}

/// The simulated arm. State is the rapier world plus the commanded joint angles.
pub struct Arm {
    world: PhysicsWorld,
    joints: [MultibodyJointHandle; NUM_JOINTS],
    forearm: RigidBodyHandle,
    target: [f32; 3],
    cfg: SimConfig,
    forearm_length: f32,
    time: f64,
}

impl Arm {
    /// Builds the arm at q = 0 (upright).
    pub fn new(geom: &ArmGeometry, cfg: &SimConfig) -> Result<Self, SimError> {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -cfg.gravity);
        world.integration_parameters.dt = cfg.dt;
        world.integration_parameters.num_solver_iterations = cfg.solver_iterations;
        // The links never touch anything: no collisions, only mass from the colliders.
        let no_contact = InteractionGroups::none();
        let h = geom.base_height;
        let (l1, l2, w) = (
            geom.upper_arm_length,
            geom.forearm_length,
            geom.link_half_width,
        );
        let ground = world.insert_body(RigidBodyBuilder::fixed());
        let link = |world: &mut PhysicsWorld, origin: Vector, half: Vector, com: Vector| {
            world
                .insert(
                    RigidBodyBuilder::dynamic()
                        .translation(origin)
                        .can_sleep(false),
                    ColliderBuilder::cuboid(half.x, half.y, half.z)
                        .translation(com)
                        .density(cfg.density)
                        .collision_groups(no_contact)
                        .solver_groups(no_contact),
                )
                .0
        };
        let bw = geom.base_half_width;
        let base = link(
            &mut world,
            Vector::ZERO,
            Vector::new(bw, bw, h * 0.5),
            Vector::new(0.0, 0.0, h * 0.5),
        );
        let upper = link(
            &mut world,
            Vector::new(0.0, 0.0, h),
            Vector::new(w, w, l1 * 0.5),
            Vector::new(0.0, 0.0, l1 * 0.5),
        );
        let forearm = link(
            &mut world,
            Vector::new(0.0, 0.0, h + l1),
            Vector::new(w, w, l2 * 0.5),
            Vector::new(0.0, 0.0, l2 * 0.5),
        );
        let motor = |axis: Vector, anchor1: Vector| {
            RevoluteJointBuilder::new(axis)
                .local_anchor1(anchor1)
                .local_anchor2(Vector::ZERO)
                .motor_position(0.0, cfg.motor_stiffness, cfg.motor_damping)
                .limits([-super::JOINT_LIMIT, super::JOINT_LIMIT])
        };
        let j0 = world
            .insert_multibody_joint(ground, base, motor(Vector::Z, Vector::ZERO))
            .ok_or(SimError::Build(0))?;
        let j1 = world
            .insert_multibody_joint(base, upper, motor(Vector::Y, Vector::new(0.0, 0.0, h)))
            .ok_or(SimError::Build(1))?;
        let j2 = world
            .insert_multibody_joint(upper, forearm, motor(Vector::Y, Vector::new(0.0, 0.0, l1)))
            .ok_or(SimError::Build(2))?;
        Ok(Self {
            world,
            joints: [j0, j1, j2],
            forearm,
            target: [0.0; 3],
            cfg: cfg.clone(),
            forearm_length: l2,
            time: 0.0,
        })
    }

    /// Measured joint angles in radians.
    pub fn joints(&self) -> [f32; 3] {
        let mut q = [0.0; 3];
        for (k, h) in self.joints.iter().enumerate() {
            let (mb, id) = self
                .world
                .multibody_joints
                .get(*h)
                .expect("arm joint exists");
            // A revolute multibody joint's angle is its 4th generalised coordinate (about the
            // joint's local x axis, which the builder aligns with the given axis).
            q[k] = mb.link(id).expect("arm link exists").joint.coords()[3];
        }
        q
    }

    /// Commanded joint angles (always inside the joint box).
    pub fn target(&self) -> [f32; 3] {
        self.target
    }

    /// Simulated time in seconds since the arm was built.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Gripper tip in world coordinates, from rapier's forearm pose.
    pub fn tip(&self) -> [f32; 3] {
        let pose = self.world.bodies[self.forearm].position();
        let p = pose.transform_point(Vector::new(0.0, 0.0, self.forearm_length));
        [p.x, p.y, p.z]
    }

    fn set_targets(&mut self, q: [f32; 3]) {
        self.target = clamp_joints(q);
        for (k, h) in self.joints.iter().enumerate() {
            let (mb, id) = self
                .world
                .multibody_joints
                .get_mut(*h)
                .expect("arm joint exists");
            mb.link_mut(id)
                .expect("arm link exists")
                .joint
                .data
                .set_motor_position(
                    JointAxis::AngX,
                    self.target[k],
                    self.cfg.motor_stiffness,
                    self.cfg.motor_damping,
                );
        }
    }

    /// One agent step: command `target + delta` (clamped to the joint box) and substep until
    /// every joint is within the settle tolerance, at most `max_substeps` substeps.
    pub fn step(&mut self, delta: [f32; 3]) -> Result<StepOutcome, SimError> {
        let t = self.target;
        self.move_to([t[0] + delta[0], t[1] + delta[1], t[2] + delta[2]])
    }

    /// Commands absolute joint angles (clamped) and settles, as [`Arm::step`].
    pub fn move_to(&mut self, q: [f32; 3]) -> Result<StepOutcome, SimError> {
        self.set_targets(q);
        let tol = self.cfg.settle_tolerance_deg.to_radians();
        let mut substeps = 0;
        let mut settled = false;
        let mut prev = self.joints();
        while substeps < self.cfg.max_substeps {
            self.world.step();
            substeps += 1;
            self.time += f64::from(self.cfg.dt);
            let q = self.joints();
            for (k, v) in q.iter().enumerate() {
                if !v.is_finite() {
                    return Err(SimError::Diverged {
                        joint: k,
                        value: *v,
                    });
                }
            }
            // Settled = on target and (nearly) at rest: a joint that enters the tolerance band
            // still moving would overshoot out of it after the step has ended.
            let on_target = q.iter().zip(self.target).all(|(a, b)| (a - b).abs() <= tol);
            let at_rest = q.iter().zip(prev).all(|(a, b)| (a - b).abs() <= 0.25 * tol);
            if on_target && at_rest {
                settled = true;
                break;
            }
            prev = q;
        }
        Ok(StepOutcome { substeps, settled })
    }

    /// Drives the arm to `q` (clamped) from wherever it is, substepping until it has settled:
    /// used to place the arm at the start of an episode. Returns the substeps taken.
    pub fn reset_to(&mut self, q: [f32; 3]) -> Result<usize, SimError> {
        // Large moves take longer than a 10-degree step: allow many substeps.
        let q = clamp_joints(q);
        let mut total = 0;
        let start = self.target;
        // Approach in 10-degree increments so the motors never see a huge jump.
        let max_jump = q
            .iter()
            .zip(start)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        let n = (max_jump / 10f32.to_radians()).ceil().max(1.0) as usize;
        for i in 1..=n {
            let f = i as f32 / n as f32;
            let qi = [
                start[0] + (q[0] - start[0]) * f,
                start[1] + (q[1] - start[1]) * f,
                start[2] + (q[2] - start[2]) * f,
            ];
            total += self.move_to(qi)?.substeps;
        }
        Ok(total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::kinematics::tip_position;

    #[test]
    fn upright_at_start() {
        let arm = Arm::new(&ArmGeometry::default(), &SimConfig::default()).unwrap();
        let tip = arm.tip();
        assert!((tip[2] - 1.0).abs() < 1e-4, "{tip:?}");
        assert_eq!(arm.joints(), [0.0; 3]);
        let _ = tip_position;
    }
}
