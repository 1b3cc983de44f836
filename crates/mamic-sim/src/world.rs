//! The Rapier world of one scene: table, object, gripper, fingers and the arm's links.
//!
//! How the arm is driven (the choice, and why):
//! - Fetch moves a mocap body welded softly to the gripper. Here the gripper (palm) is a
//!   dynamic body with locked rotation and no gravity whose velocity is steered each
//!   physics step by a critically-damped-ish spring towards the Cartesian target
//!   (natural frequency 30 rad/s, damping ratio 0.7). That reproduces Fetch's measured
//!   travel (about 0.032 m per env step at |a| = 1, 0.026 m on the first step from
//!   rest) while contacts still stop it: the gripper rests pressed on the table, and it
//!   cannot crush the object into the table.
//! - The fingers are dynamic bodies on prismatic joints with force-limited position
//!   motors (Fetch's position actuators), so grasping is friction, not glue.
//! - The arm's seven links follow the gripper by inverse kinematics every env step
//!   and are kinematic bodies that collide with the object. They cannot reach the
//!   table because the gripper cannot go below its top and the arm's links stay above
//!   the gripper (the tests check this).
//! - Physics step: 10 ms, 4 steps per env step (Fetch: 2 ms x 20 = 40 ms). Rapier's
//!   solver is stable at this step for these masses, and it is 5x cheaper than 2 ms.
use crate::arm_model::{ArmModel, LinkShape};
use crate::kinematics::{self, IkSettings};
use crate::reach::{vertical_gripper, Reach};
use crate::scene::{ObjectShape, SceneParams};
use crate::snapshot::{ShapeInstance, ShapeKind};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use std::sync::Arc;

/// Physics steps per env step.
pub const SUBSTEPS: usize = 4;
/// Length of one physics step (s).
pub const PHYSICS_DT: f64 = 0.01;
/// Length of one env step (s): Fetch's 20 x 2 ms.
pub const ENV_DT: f64 = PHYSICS_DT * SUBSTEPS as f64;
/// Gripper tracking spring: natural frequency (rad/s) and damping ratio.
const TRACK_OMEGA: f64 = 30.0;
const TRACK_ZETA: f64 = 0.7;
/// The most the gripper turns in one physics step (rad) towards the tilt it needs.
const MAX_TURN: f64 = 0.05;
/// Fetch's finger actuators, as MuJoCo runs them: a position servo of gain 30000 N/m on
/// a joint with armature 100 kg and damping 1000 N s/m, so per unit of armature
/// x'' = 300 (u - x) - 10 x', its control u = opening + a[3] kept in 0-0.2 (the joint's
/// range is 0-0.05, so an opening finger is driven towards 0.2 and opens in 2 steps,
/// a closing one towards 0 and closes in 3). Our fingers follow that response as a
/// reference (`FingerReference`), by stiff motors on their true (light) bodies: a
/// 100 kg finger squeezing a 2 kg block at MuJoCo's 750 N made Rapier's contacts slip
/// (a held block slid 3 cm down the fingers during a lift).
const FINGER_SERVO_GAIN: f64 = 300.0;
const FINGER_SERVO_DAMPING: f64 = 10.0;
const FINGER_CONTROL_MAX: f64 = 0.2;
/// How far the reference may run ahead of a blocked finger (m): the squeeze on a held
/// block, FINGER_STIFFNESS x this = 50 N per finger, as the grasp had before the
/// reference (and below the force cap, so the centring term below keeps working).
const FINGER_LEAD: f64 = 0.0025;
/// Finger motors: stiffness (N/m), damping (N s/m), force cap (N), tracking the
/// reference's position and rate on the 0.2 kg finger bodies. The damping, well above
/// critical, makes the motor follow the reference's rate within a physics step: at 126
/// (critical) the opening fingers' velocity observation was 0.59 of MuJoCo's, at 400
/// 0.75, at 1000 0.85 (docs/fidelity.md). A stiffer spring (1e5) moved the fingers by
/// position correction instead and lost held blocks.
const FINGER_STIFFNESS: f32 = 20000.0;
const FINGER_DAMPING: f32 = 1000.0;
const FINGER_MAX_FORCE: f32 = 200.0;
const FINGER_FRICTION: f32 = 1.0;
const GRIPPER_FRICTION: f32 = 1.0;
const CONTACT_HZ: f32 = 120.0;
/// The object's linear damping (1/s): a little air drag.
const OBJECT_LINEAR_DAMPING: f64 = 0.005;
const CONTACT_DAMPING: f32 = 5.0;

/// The slide puck's contacts, made to behave like Fetch's soft MuJoCo contacts as
/// measured side by side (benchmarks/fidelity, docs/fidelity.md). Rapier's rigid
/// contacts give a puck that leaves the pusher at the pusher's speed and then brakes at
/// g mu until it stops; MuJoCo's puck leaves a full-speed stroke 1.33x faster than the
/// gripper, brakes at 0.89 m/s^2 above 0.3 m/s, at only 0.15 m/s^2 below 0.25 m/s, and
/// hardly at all below about 0.05 m/s, so that it creeps on instead of stopping.
pub(crate) mod puck {
    /// Restitution of the puck against the gripper, fingers and arm: the kick of the stroke.
    pub const PUSHER_RESTITUTION: f32 = 0.45;
    /// Puck-table friction coefficient while sliding fast (above `FAST_SPEED`).
    pub const FAST_FRICTION: f32 = 0.091;
    /// ... and while sliding slowly (`CREEP_SPEED` to `SLOW_SPEED`); it fades out below
    /// `CREEP_SPEED`, where MuJoCo's puck creeps on almost without braking.
    pub const SLOW_FRICTION: f32 = 0.0156;
    pub const CREEP_SPEED: f32 = 0.05;
    pub const SLOW_SPEED: f32 = 0.25;
    pub const FAST_SPEED: f32 = 0.30;

    /// How far (m) a puck sliding freely at `speed` (m/s) travels in `seconds`, by the
    /// friction law below stepped like the world (10 ms steps, the object's linear
    /// damping): what a scripted stroke aims with.
    pub fn coast_distance(speed: f64, seconds: f64) -> f64 {
        let dt = super::PHYSICS_DT;
        let (mut v, mut travelled, mut t) = (speed.max(0.0), 0.0, 0.0);
        while t < seconds && v > 0.0 {
            let braking = 9.81 * f64::from(table_friction(v as f32));
            v = ((v - braking * dt) / (1.0 + dt * super::OBJECT_LINEAR_DAMPING)).max(0.0);
            travelled += v * dt;
            t += dt;
        }
        travelled
    }

    /// The puck-table friction coefficient at horizontal puck speed `speed` (m/s).
    pub fn table_friction(speed: f32) -> f32 {
        if speed >= FAST_SPEED {
            FAST_FRICTION
        } else if speed > SLOW_SPEED {
            let t = (speed - SLOW_SPEED) / (FAST_SPEED - SLOW_SPEED);
            SLOW_FRICTION + t * (FAST_FRICTION - SLOW_FRICTION)
        } else if speed >= CREEP_SPEED {
            SLOW_FRICTION
        } else {
            SLOW_FRICTION * (speed / CREEP_SPEED).powi(12)
        }
    }
}

/// Friction of the object against the gripper's palm body (and the fingers of a
/// blocked gripper, which are part of it). Fetch's soft contacts let a block pushed
/// off-centre slide along the pusher by 2-3 cm as it turns; with the full coefficient
/// (1.0) it pivots on the pusher instead. Free fingers keep the object's own friction,
/// which grasping relies on.
const PUSHER_FRICTION: f32 = 0.08;

/// Sets the object's contact coefficients each physics step: against the table (the
/// slide puck's speed-dependent friction, see [`puck`]) and against the gripper.
struct ObjectContacts {
    object: ColliderHandle,
    object_body: RigidBodyHandle,
    is_puck: bool,
    table: ColliderHandle,
    palm_body: RigidBodyHandle,
}

impl PhysicsHooks for ObjectContacts {
    fn modify_solver_contacts(&self, context: &mut ContactModificationContext) {
        let (other, other_body) = if context.collider1 == self.object {
            (context.collider2, context.rigid_body2)
        } else if context.collider2 == self.object {
            (context.collider1, context.rigid_body1)
        } else {
            return;
        };
        let velocity = context.bodies[self.object_body].linvel();
        let speed = velocity.x.hypot(velocity.y);
        // The robot's bodies move; the table and the floor are fixed.
        let against_robot = other_body.is_some_and(|b| !context.bodies[b].is_fixed());
        let Some(manifold) = context.rigid_mut() else {
            return;
        };
        if other == self.table {
            if self.is_puck {
                *manifold.friction = puck::table_friction(speed);
            }
            return;
        }
        if other_body == Some(self.palm_body) {
            *manifold.friction = PUSHER_FRICTION;
        }
        if self.is_puck && against_robot {
            *manifold.restitution = puck::PUSHER_RESTITUTION;
        }
    }
}

mod groups {
    use rapier3d::prelude::{Group, InteractionGroups, InteractionTestMode};
    pub const TABLE: Group = Group::GROUP_1;
    pub const OBJECT: Group = Group::GROUP_2;
    pub const PALM: Group = Group::GROUP_3;
    pub const FINGER_R: Group = Group::GROUP_4;
    pub const FINGER_L: Group = Group::GROUP_5;
    pub const ARM: Group = Group::GROUP_6;
    fn g(member: Group, filter: Group) -> InteractionGroups {
        InteractionGroups::new(member, filter, InteractionTestMode::And)
    }
    pub fn table() -> InteractionGroups {
        g(TABLE, OBJECT | PALM | FINGER_R | FINGER_L)
    }
    pub fn object() -> InteractionGroups {
        g(OBJECT, Group::ALL)
    }
    pub fn palm() -> InteractionGroups {
        g(PALM, TABLE | OBJECT)
    }
    /// The two fingers never touch each other (Fetch excludes that contact too).
    pub fn finger(index: usize) -> InteractionGroups {
        g(if index == 0 { FINGER_R } else { FINGER_L }, TABLE | OBJECT)
    }
    pub fn arm() -> InteractionGroups {
        g(ARM, OBJECT)
    }
}

/// The state a world is rebuilt from at every reset.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldState {
    /// Gripper-link position, orientation (`reach`: straight down but at the edge of the
    /// reach) and velocity.
    pub gripper_position: Vector3<f64>,
    pub gripper_rotation: UnitQuaternion<f64>,
    pub gripper_velocity: Vector3<f64>,
    /// Finger joint positions (right, left).
    pub fingers: [f64; 2],
    /// Object pose and velocities.
    pub object: Option<ObjectState>,
    /// Arm joint angles.
    pub q: Vec<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectState {
    pub position: Vector3<f64>,
    pub rotation: UnitQuaternion<f64>,
    pub linvel: Vector3<f64>,
    pub angvel: Vector3<f64>,
}

struct Fingers {
    bodies: [RigidBodyHandle; 2],
    joints: [ImpulseJointHandle; 2],
    /// Where Fetch's actuator would have the fingers now.
    reference: FingerReference,
}

/// The opening (per finger, m) and its rate that Fetch's finger actuator would produce.
#[derive(Clone, Copy, Debug)]
struct FingerReference {
    opening: f64,
    rate: f64,
}

impl FingerReference {
    /// One physics step of x'' = gain (u - x) - damping x' within the joint's range;
    /// when the fingers are `blocked` (touching the object), held within FINGER_LEAD of
    /// their mean opening `actual` (moving at `actual_rate`), as MuJoCo's blocked finger
    /// stays where the object holds it.
    fn step(
        &mut self,
        control: f64,
        range: (f64, f64),
        blocked: bool,
        actual: f64,
        actual_rate: f64,
    ) {
        // In 1 ms steps, as MuJoCo's 2 ms ones: a 10 ms Euler step of this response
        // opens the fingers 25 % faster than it.
        const SPLIT: usize = 10;
        let dt = PHYSICS_DT / SPLIT as f64;
        for _ in 0..SPLIT {
            let accel =
                FINGER_SERVO_GAIN * (control - self.opening) - FINGER_SERVO_DAMPING * self.rate;
            self.rate += accel * dt;
            self.opening += self.rate * dt;
            if self.opening <= range.0 || self.opening >= range.1 {
                self.opening = self.opening.clamp(range.0, range.1);
                self.rate = 0.0;
            }
        }
        if blocked && (self.opening - actual).abs() > FINGER_LEAD {
            self.opening = actual + FINGER_LEAD.copysign(self.opening - actual);
            self.rate = actual_rate;
        }
    }
}

/// One scene's physics.
pub struct World {
    physics: PhysicsWorld,
    arm: Arc<ArmModel>,
    params: Arc<SceneParams>,
    base: Isometry3<f64>,
    gripper: RigidBodyHandle,
    fingers: Option<Fingers>,
    object: Option<RigidBodyHandle>,
    arm_links: Vec<RigidBodyHandle>,
    q: Vec<f64>,
    q_rest: Vec<f64>,
    /// Cartesian target of the grip point.
    grip_target: Vector3<f64>,
    /// Commanded opening of each finger (m).
    finger_command: f64,
    /// The object's contact model (scenes with an object).
    object_contacts: Option<ObjectContacts>,
    /// How the gripper tilts at the edge of the arm's reach; None holds it vertical.
    reach: Option<Reach>,
}

fn v3(v: Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}
fn nv(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}
fn rot(q: &UnitQuaternion<f64>) -> Rotation {
    let c = q.quaternion().coords;
    Rotation::from_xyzw(c.x as f32, c.y as f32, c.z as f32, c.w as f32).normalize()
}
fn nrot(q: Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
        q.w as f64, q.x as f64, q.y as f64, q.z as f64,
    ))
}
fn pose(iso: &Isometry3<f64>) -> Pose {
    Pose::from_parts(v3(iso.translation.vector), rot(&iso.rotation))
}

/// A Rapier collider for one URDF shape, placed at `origin` in its body's frame.
fn collider_for(shape: &LinkShape) -> ColliderBuilder {
    let builder = match shape.kind {
        ShapeKind::Box { half_extents: h } => ColliderBuilder::cuboid(h[0], h[1], h[2]),
        ShapeKind::Capsule {
            radius,
            half_height,
        } => ColliderBuilder::capsule_z(half_height, radius),
        ShapeKind::Sphere { radius } => ColliderBuilder::ball(radius),
        // Rapier's cylinders stand along y; ours along z.
        ShapeKind::Cylinder {
            radius,
            half_height,
        } => {
            return ColliderBuilder::cylinder(half_height, radius).position(pose(
                &(shape.origin
                    * UnitQuaternion::from_axis_angle(
                        &Vector3::x_axis(),
                        std::f64::consts::FRAC_PI_2,
                    )),
            ))
        }
    };
    builder.position(pose(&shape.origin))
}

/// A finger's collider (index 0 right, 1 left): its friction and contact groups,
/// whether it rides on the palm (blocked gripper) or on its own body.
fn finger_collider(shape: &LinkShape, index: usize) -> ColliderBuilder {
    collider_for(shape)
        .friction(FINGER_FRICTION)
        .friction_combine_rule(CoefficientCombineRule::Max)
        .collision_groups(groups::finger(index))
}

impl World {
    /// Builds the world with every body at `state`.
    pub fn build(arm: Arc<ArmModel>, params: Arc<SceneParams>, state: &WorldState) -> Self {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -9.81);
        physics.integration_parameters.dt = PHYSICS_DT as f32;
        // Keep resting contacts within about a millimetre (the default allows 5 mm).
        physics
            .integration_parameters
            .normalized_allowed_linear_error = 0.001;
        // Speculative contacts reach only 2 mm (default 20 mm): with the default, an open
        // finger passing 2 cm beside the block's top edge got contacts that held the
        // gripper up (issue found by the pick-and-place expert; see tests).
        physics
            .integration_parameters
            .normalized_prediction_distance = 0.002;
        // Stiffer contacts than Rapier's defaults (30 Hz, damping ratio 10): 120 Hz, 5, so that a
        // squeezed block is not sunk into by the fingers.
        physics.integration_parameters.contact_softness =
            SpringCoefficients::new(CONTACT_HZ, CONTACT_DAMPING);
        // One Coulomb friction constraint per contact point. Rapier's default (Simplified)
        // adds a "twist" constraint that stops all rotation in a contact's plane: a block
        // pushed off-centre then hardly yawed (0.02-0.1 of MuJoCo's yaw, docs/fidelity.md).
        physics.integration_parameters.friction_model = FrictionModel::Coulomb;

        let table = params.table;
        let table_body = physics.insert_body(RigidBodyBuilder::fixed());
        let c = table.center;
        let h = table.half_extents;
        let table_collider = physics.insert_collider(
            ColliderBuilder::cuboid(h[0] as f32, h[1] as f32, h[2] as f32)
                .translation(Vector::new(c[0] as f32, c[1] as f32, c[2] as f32))
                .friction(table.friction as f32)
                .friction_combine_rule(CoefficientCombineRule::Max)
                .collision_groups(groups::table()),
            Some(table_body),
        );
        // The floor, so that an object pushed off the table comes to rest.
        physics.insert_collider(
            ColliderBuilder::cuboid(3.0, 3.0, 0.05)
                .translation(Vector::new(1.0, 0.75, -0.05))
                .collision_groups(groups::table()),
            Some(table_body),
        );

        let mut object_collider = None;
        let object = state.object.map(|o| {
            let shape = params.object.expect("object state implies an object");
            let body = physics.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(Pose::from_parts(v3(o.position), rot(&o.rotation)))
                    .linvel(v3(o.linvel))
                    .angvel(v3(o.angvel))
                    .linear_damping(OBJECT_LINEAR_DAMPING as f32)
                    .angular_damping(0.005)
                    .can_sleep(false),
            );
            let is_puck = matches!(shape, ObjectShape::Puck { .. });
            let collider = match shape {
                ObjectShape::Cube { half } => {
                    ColliderBuilder::cuboid(half as f32, half as f32, half as f32)
                }
                ObjectShape::Puck {
                    radius,
                    half_height,
                } => ColliderBuilder::cylinder(half_height as f32, radius as f32)
                    .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0)),
            };
            let collider = physics.insert_collider(
                collider
                    .mass(params.object_mass as f32)
                    .friction(params.object_friction as f32)
                    .friction_combine_rule(CoefficientCombineRule::Max)
                    .collision_groups(groups::object())
                    .active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS),
                Some(body),
            );
            object_collider = Some((collider, body, is_puck));
            body
        });

        let g_rot = state.gripper_rotation;
        let gripper_pose = Isometry3::from_parts(Translation3::from(state.gripper_position), g_rot);
        // Contacts never turn the gripper (its rotations are locked: infinite inertia);
        // `physics_step` turns it, by its angular velocity, to the tilt its position needs.
        let gripper = physics.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(pose(&gripper_pose))
                .linvel(v3(state.gripper_velocity))
                .lock_rotations()
                .gravity_scale(0.0)
                .can_sleep(false),
        );
        let object_contacts =
            object_collider.map(|(object, object_body, is_puck)| ObjectContacts {
                object,
                object_body,
                is_puck,
                table: table_collider,
                palm_body: gripper,
            });
        let palm_volume: f32 = arm.gripper_shapes.len().max(1) as f32;
        for shape in &arm.gripper_shapes {
            physics.insert_collider(
                collider_for(shape)
                    .mass(arm.gripper_mass as f32 / palm_volume)
                    .friction(GRIPPER_FRICTION)
                    .friction_combine_rule(CoefficientCombineRule::Max)
                    .collision_groups(groups::palm()),
                Some(gripper),
            );
        }
        let fingers = if params.kind.gripper_blocked() {
            // Fetch's block_gripper: fingers held at 0; they are part of the palm body.
            for (i, finger) in arm.fingers.iter().enumerate() {
                for shape in &finger.shapes {
                    let placed = LinkShape {
                        origin: finger.origin * shape.origin,
                        kind: shape.kind,
                    };
                    physics
                        .insert_collider(finger_collider(&placed, i).density(0.0), Some(gripper));
                }
            }
            None
        } else {
            let mut bodies = Vec::new();
            let mut joints = Vec::new();
            for (i, finger) in arm.fingers.iter().enumerate() {
                let opening = state.fingers[i];
                let local = finger.origin * Translation3::from(finger.axis * opening);
                let body = physics.insert_body(
                    RigidBodyBuilder::dynamic()
                        .pose(pose(&(gripper_pose * local)))
                        .linvel(v3(state.gripper_velocity))
                        .gravity_scale(0.0)
                        .can_sleep(false),
                );
                let volume = finger.shapes.len() as f32;
                for shape in &finger.shapes {
                    physics.insert_collider(
                        finger_collider(shape, i).mass(finger.mass as f32 / volume),
                        Some(body),
                    );
                }
                let joint = PrismaticJointBuilder::new(v3(finger.axis))
                    .local_anchor1(v3(finger.origin.translation.vector))
                    .local_anchor2(Vector::ZERO)
                    .limits([finger.lower as f32, finger.upper as f32])
                    .motor_model(MotorModel::ForceBased)
                    .motor_position(opening as f32, FINGER_STIFFNESS, FINGER_DAMPING)
                    .motor_max_force(FINGER_MAX_FORCE)
                    .contacts_enabled(false);
                joints.push(physics.insert_impulse_joint(gripper, body, joint));
                bodies.push(body);
            }
            Some(Fingers {
                bodies: [bodies[0], bodies[1]],
                joints: [joints[0], joints[1]],
                reference: FingerReference {
                    opening: 0.5 * (state.fingers[0] + state.fingers[1]),
                    rate: 0.0,
                },
            })
        };

        let base_xyz = params.base_position();
        let base = Isometry3::translation(base_xyz[0], base_xyz[1], base_xyz[2]);
        let base_body = physics.insert_body(RigidBodyBuilder::fixed().pose(pose(&base)));
        for (_, shape) in &arm.base_shapes {
            physics.insert_collider(
                collider_for(shape).collision_groups(groups::arm()),
                Some(base_body),
            );
        }
        let (frames, _) = kinematics::forward(&arm, &base, &state.q);
        let arm_links = arm
            .chain
            .iter()
            .zip(&frames)
            .map(|(joint, frame)| {
                let body = physics
                    .insert_body(RigidBodyBuilder::kinematic_position_based().pose(pose(frame)));
                for shape in &joint.shapes {
                    physics.insert_collider(
                        collider_for(shape).collision_groups(groups::arm()),
                        Some(body),
                    );
                }
                body
            })
            .collect();
        let grip_target = state.gripper_position + g_rot * arm.grip_site;
        let reach = Reach::for_scene(&arm, &params);
        World {
            physics,
            q_rest: state.q.clone(),
            q: state.q.clone(),
            arm,
            params,
            base,
            gripper,
            fingers,
            object,
            arm_links,
            grip_target,
            finger_command: state.fingers[0].max(state.fingers[1]),
            object_contacts,
            reach: Some(reach),
        }
    }

    /// Holds the gripper vertical wherever it is. For the warm-up only, which starts from
    /// Fetch's straight arm with the gripper far outside the reach: tilting there would
    /// leave the arm in another posture (upper arm rolled) at the end of the warm-up.
    pub fn without_tilt(mut self) -> Self {
        self.reach = None;
        self
    }

    pub fn params(&self) -> &SceneParams {
        &self.params
    }
    pub fn arm(&self) -> &ArmModel {
        &self.arm
    }
    pub fn base(&self) -> &Isometry3<f64> {
        &self.base
    }
    /// Current arm joint angles.
    pub fn joint_angles(&self) -> &[f64] {
        &self.q
    }
    /// Sets the posture the IK's redundant degree of freedom is pulled towards.
    pub fn set_rest_posture(&mut self, q: &[f64]) {
        self.q_rest = q.to_vec();
    }

    /// The grip point offset from the gripper-link origin, in world coordinates.
    fn grip_offset(&self) -> Vector3<f64> {
        nrot(*self.body(self.gripper).rotation()) * self.arm.grip_site
    }

    fn body(&self, h: RigidBodyHandle) -> &RigidBody {
        &self.physics.bodies[h]
    }

    /// World position of the grip point (Fetch's `robot0:grip` site).
    pub fn grip_position(&self) -> Vector3<f64> {
        nv(self.body(self.gripper).translation()) + self.grip_offset()
    }
    /// Velocity of the grip point (m/s).
    pub fn grip_velocity(&self) -> Vector3<f64> {
        nv(self
            .body(self.gripper)
            .velocity_at_point(v3(self.grip_position())))
    }
    pub fn grip_target(&self) -> Vector3<f64> {
        self.grip_target
    }

    /// Finger joint positions and velocities (right, left): opening of each finger (m).
    pub fn fingers(&self) -> ([f64; 2], [f64; 2]) {
        let Some(f) = &self.fingers else {
            return ([0.0; 2], [0.0; 2]);
        };
        let palm = self.body(self.gripper);
        let palm_pose = palm.position();
        let mut q = [0.0; 2];
        let mut qd = [0.0; 2];
        for i in 0..2 {
            let finger = self.body(f.bodies[i]);
            let model = &self.arm.fingers[i];
            let local = palm_pose.inverse_transform_point(finger.translation());
            q[i] = (nv(local) - model.origin.translation.vector).dot(&model.axis);
            let rel = palm_pose.inverse_transform_vector(finger.linvel() - palm.linvel());
            qd[i] = nv(rel).dot(&model.axis);
        }
        (q, qd)
    }

    pub fn object_state(&self) -> Option<ObjectState> {
        self.object.map(|h| {
            let b = self.body(h);
            ObjectState {
                position: nv(b.translation()),
                rotation: nrot(*b.rotation()),
                linvel: nv(b.linvel()),
                angvel: nv(b.angvel()),
            }
        })
    }

    /// Sets the Cartesian target of the grip point and, when the gripper is not
    /// blocked, the fingers' target opening (m, per finger).
    pub fn set_targets(&mut self, grip_target: Vector3<f64>, finger_target: Option<f64>) {
        self.grip_target = grip_target;
        if let Some(target) = finger_target {
            let model = &self.arm.fingers[0];
            self.finger_command = target.clamp(model.lower, FINGER_CONTROL_MAX);
        }
    }

    /// Whether either finger is in contact with the object.
    fn fingers_touch_the_object(&self) -> bool {
        let (Some(f), Some(hooks)) = (&self.fingers, &self.object_contacts) else {
            return false;
        };
        f.bodies.iter().any(|&finger| {
            self.body(finger).colliders().iter().any(|&collider| {
                self.physics
                    .narrow_phase
                    .contact_pair(collider, hooks.object)
                    .is_some_and(|pair| pair.has_any_active_contact())
            })
        })
    }

    /// Drives the fingers along the actuator's reference, and towards each other's mirror
    /// image: a parallel gripper's fingers are coupled, so a held block stays centred
    /// instead of sliding along the closing axis when the gripper accelerates sideways.
    fn drive_fingers(&mut self) {
        let (q, qd) = self.fingers();
        let model = &self.arm.fingers[0];
        let range = (model.lower, model.upper);
        let control = self.finger_command;
        let blocked = self.fingers_touch_the_object();
        let Some(f) = &mut self.fingers else { return };
        let mean = 0.5 * (q[0] + q[1]);
        let start = f.reference.opening;
        f.reference
            .step(control, range, blocked, mean, 0.5 * (qd[0] + qd[1]));
        // The motor corrects the error from where the reference was at the start of
        // this step and moves at the reference's mean rate over the step: aiming at its
        // end position and its end rate would count the step's motion twice.
        let rate = (f.reference.opening - start) / PHYSICS_DT;
        let joints = f.joints;
        for i in 0..2 {
            let mirror_error = 0.5 * (q[i] - q[1 - i]);
            let target = (start - mirror_error) as f32;
            if let Some(joint) = self.physics.impulse_joints.get_mut(joints[i], true) {
                joint.data.set_motor(
                    JointAxis::LinX,
                    target,
                    rate as f32,
                    FINGER_STIFFNESS,
                    FINGER_DAMPING,
                );
            }
        }
    }

    /// Runs one physics step: steers the gripper towards its target, then steps Rapier.
    pub fn physics_step(&mut self) {
        let p = self.grip_position();
        let v = self.grip_velocity();
        let accel = (self.grip_target - p) * (TRACK_OMEGA * TRACK_OMEGA)
            - v * (2.0 * TRACK_ZETA * TRACK_OMEGA);
        let v_new = v + accel * PHYSICS_DT;
        // Turn towards the tilt the grip point's position needs, about the grip point, so
        // that turning does not move it. At most MAX_TURN per physics step: the tilt
        // changes by about 0.1 rad per 3 cm step at full speed, well within it, and a
        // faster turn would move the grip point (Rapier turns the body about its centre of
        // mass by the angle, not by its first-order velocity).
        let gripper = &mut self.physics.bodies[self.gripper];
        let current = nrot(*gripper.rotation());
        let wanted = self
            .reach
            .map_or_else(vertical_gripper, |reach| reach.gripper_orientation(&p));
        let mut turn = (wanted * current.inverse()).scaled_axis();
        if turn.norm() > MAX_TURN {
            turn *= MAX_TURN / turn.norm();
        }
        let omega = turn / PHYSICS_DT;
        let com = nv(gripper.center_of_mass());
        gripper.set_angvel(v3(omega), true);
        gripper.set_linvel(v3(v_new - omega.cross(&(p - com))), true);
        self.drive_fingers();
        match &self.object_contacts {
            Some(hooks) => self.physics.step_with_events(hooks, &()),
            None => self.physics.step(),
        }
    }

    /// How far (m) the arm's last link, as the joint angles place it, is from the gripper.
    pub fn arm_link_error(&self) -> f64 {
        let (_, tip) = kinematics::forward(&self.arm, &self.base, &self.q);
        (tip.translation.vector - nv(self.body(self.gripper).translation())).norm()
    }

    /// Places the arm's links on the gripper by inverse kinematics. Returns the IK's
    /// remaining position error (m).
    pub fn follow_gripper(&mut self, settings: &IkSettings) -> f64 {
        let gripper = self.body(self.gripper);
        let target = Isometry3::from_parts(
            Translation3::from(nv(gripper.translation())),
            nrot(*gripper.rotation()),
        );
        let err = kinematics::solve(
            &self.arm,
            &self.base,
            &target,
            &mut self.q,
            &self.q_rest,
            settings,
        );
        let (frames, _) = kinematics::forward(&self.arm, &self.base, &self.q);
        for (handle, frame) in self.arm_links.iter().zip(&frames) {
            self.physics.bodies[*handle].set_next_kinematic_position(pose(frame));
        }
        err
    }

    /// Everything needed to rebuild this world as it is now.
    pub fn state(&self) -> WorldState {
        WorldState {
            gripper_position: nv(self.body(self.gripper).translation()),
            gripper_rotation: nrot(*self.body(self.gripper).rotation()),
            gripper_velocity: nv(self.body(self.gripper).linvel()),
            fingers: self.fingers().0,
            object: self.object_state(),
            q: self.q.clone(),
        }
    }

    /// World shapes of the robot (base, links, palm, fingers), the table and the object.
    pub fn shapes(&self) -> Vec<ShapeInstance> {
        let mut out = Vec::new();
        let t = self.params.table;
        out.push(instance(
            "table".into(),
            ShapeKind::Box {
                half_extents: t.half_extents.map(|x| x as f32),
            },
            &Isometry3::translation(t.center[0], t.center[1], t.center[2]),
            [0.62, 0.47, 0.33, 1.0],
        ));
        for (i, (link, shape)) in self.arm.base_shapes.iter().enumerate() {
            out.push(instance(
                format!("arm/{link}/{i}"),
                shape.kind,
                &(self.base * shape.origin),
                [0.75, 0.75, 0.78, 1.0],
            ));
        }
        let (frames, _) = kinematics::forward(&self.arm, &self.base, &self.q);
        for (joint, frame) in self.arm.chain.iter().zip(&frames) {
            for (i, shape) in joint.shapes.iter().enumerate() {
                let color = if joint.link_name.contains("roll") {
                    [0.85, 0.85, 0.88, 1.0]
                } else {
                    [0.25, 0.35, 0.65, 1.0]
                };
                out.push(instance(
                    format!("arm/{}/{i}", joint.link_name),
                    shape.kind,
                    &(frame * shape.origin),
                    color,
                ));
            }
        }
        let palm = self.body(self.gripper).position();
        let palm_iso = Isometry3::from_parts(
            Translation3::from(nv(palm.translation)),
            nrot(palm.rotation),
        );
        for (i, shape) in self.arm.gripper_shapes.iter().enumerate() {
            out.push(instance(
                format!("gripper/palm/{i}"),
                shape.kind,
                &(palm_iso * shape.origin),
                [0.2, 0.2, 0.22, 1.0],
            ));
        }
        let (q, _) = self.fingers();
        for (f, finger) in self.arm.fingers.iter().enumerate() {
            let local = finger.origin * Translation3::from(finger.axis * q[f]);
            for (i, shape) in finger.shapes.iter().enumerate() {
                out.push(instance(
                    format!("gripper/finger{f}/{i}"),
                    shape.kind,
                    &(palm_iso * local * shape.origin),
                    [0.1, 0.1, 0.1, 1.0],
                ));
            }
        }
        if let (Some(o), Some(shape)) = (self.object_state(), self.params.object) {
            let kind = match shape {
                ObjectShape::Cube { half } => ShapeKind::Box {
                    half_extents: [half as f32; 3],
                },
                ObjectShape::Puck {
                    radius,
                    half_height,
                } => ShapeKind::Cylinder {
                    radius: radius as f32,
                    half_height: half_height as f32,
                },
            };
            out.push(instance(
                "object".into(),
                kind,
                &Isometry3::from_parts(Translation3::from(o.position), o.rotation),
                [0.95, 0.75, 0.1, 1.0],
            ));
        }
        out
    }

    /// Whether any arm link (base and torso excluded) overlaps the table.
    pub fn arm_intersects_table(&self) -> bool {
        let t = self.params.table;
        let table_shape = Cuboid::new(Vector::new(
            t.half_extents[0] as f32,
            t.half_extents[1] as f32,
            t.half_extents[2] as f32,
        ));
        let table_pose = Pose::from_translation(Vector::new(
            t.center[0] as f32,
            t.center[1] as f32,
            t.center[2] as f32,
        ));
        let (frames, _) = kinematics::forward(&self.arm, &self.base, &self.q);
        self.arm.chain.iter().zip(&frames).any(|(joint, frame)| {
            joint.shapes.iter().any(|s| {
                let c = collider_for(s).build();
                let world = pose(frame) * *c.position();
                rapier3d::parry::query::intersection_test(
                    &table_pose,
                    &table_shape,
                    &world,
                    c.shape(),
                )
                .map(|hit| hit.intersecting)
                .unwrap_or(false)
            })
        })
    }
}

fn instance(name: String, kind: ShapeKind, iso: &Isometry3<f64>, color: [f32; 4]) -> ShapeInstance {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion().coords;
    ShapeInstance {
        name,
        kind,
        position: [t.x as f32, t.y as f32, t.z as f32],
        rotation: [q.x as f32, q.y as f32, q.z as f32, q.w as f32],
        color,
    }
}
