//! The goal-env API (gymnasium's GoalEnv, in Rust) and the Fetch-like environment.
//!
//! Observation layout (Fetch's, `FETCH_SPEC.md` §1.7), 25 components for object scenes:
//! 0-2 grip position, 3-5 object position, 6-8 object - grip, 9-10 finger openings
//! (right, left), 11-13 object Euler angles (Fetch's `mat2euler`), 14-16 object velocity
//! relative to the grip x dt, 17-19 object angular velocity x dt, 20-22 grip velocity
//! x dt, 23-24 finger velocities x dt (dt = 0.04 s).
//! `reach`: 10 components (grip position, finger openings, grip velocity x dt, finger
//! velocities x dt). `receptor`: the 25 plus the receptor's position (25-27) and the
//! activation flag (28, 0 or 1).
use crate::arm_model::ArmModel;
use crate::error::{Result, SimError};
use crate::kinematics::{self, IkSettings};
use crate::reach::{vertical_gripper, Reach};
use crate::scene::{sample_reset, Region, SceneConfig, SceneKind, SceneParams};
use crate::snapshot::{SceneSnapshot, ShapeInstance, ShapeKind};
use crate::world::{ObjectState, World, WorldState, ENV_DT, SUBSTEPS};
use mamic_util::rng::Rng;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use std::sync::Arc;

/// Episode length (Fetch's TimeLimit).
pub const MAX_EPISODE_STEPS: usize = 50;
/// Action size: dx, dy, dz, gripper.
pub const ACTION_SIZE: usize = 4;
/// Metres of gripper-target displacement per unit of action.
pub const ACTION_SCALE: f64 = 0.05;

/// What reset and step observe: gymnasium's goal-env dict.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalObs {
    pub observation: Vec<f64>,
    pub achieved_goal: [f64; 3],
    pub desired_goal: [f64; 3],
}

/// Per-step extras. `receptor_activated` is Some only in the receptor scene; it is the
/// information `compute_reward` needs to recompute a relabelled reward.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct StepInfo {
    pub is_success: bool,
    pub receptor_activated: Option<bool>,
}

/// Result of one env step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub obs: GoalObs,
    pub reward: f64,
    /// Always false: Fetch's tasks never terminate.
    pub terminated: bool,
    /// True at the 50th step.
    pub truncated: bool,
    pub info: StepInfo,
}

/// Batched info for `compute_reward`: one entry per row, or None where the scene ignores it.
#[derive(Clone, Copy, Debug, Default)]
pub struct RewardInfo<'a> {
    pub receptor_activated: Option<&'a [bool]>,
}

/// A goal space a learner can be conditioned on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GoalSpace {
    /// The grip point's position (observation 0..3).
    Gripper,
    /// The object's position (observation 3..6).
    Object,
}

/// Gymnasium's goal-env contract, which learners program against.
pub trait GoalEnv: Send {
    fn observation_size(&self) -> usize;
    fn goal_size(&self) -> usize {
        3
    }
    fn action_size(&self) -> usize {
        ACTION_SIZE
    }
    fn max_episode_steps(&self) -> usize {
        MAX_EPISODE_STEPS
    }
    /// Starts an episode; with Some(seed) the env's random number generator is reseeded first.
    fn reset(&mut self, seed: Option<u64>) -> GoalObs;
    fn step(&mut self, action: &[f64]) -> Result<Step>;
    /// Sparse reward for N rows of achieved and desired goals (flattened N x 3): 0 or -1.
    fn compute_reward(
        &self,
        achieved: &[f64],
        desired: &[f64],
        info: &RewardInfo,
    ) -> Result<Vec<f64>>;
    /// The box where goals can be achieved and every task goal lies (a curriculum maps
    /// its generated goals into it); None where the environment does not say.
    fn goal_region(&self) -> Option<Region> {
        None
    }
}

/// Sparse reward of one row: 0 if the goal is within the threshold (and, in the
/// receptor scene, the receptor was activated), else -1.
pub fn sparse_reward(
    achieved: &[f64],
    desired: &[f64],
    threshold: f64,
    activated: Option<bool>,
) -> f64 {
    if activated != Some(false) && goal_distance(achieved, desired) < threshold {
        0.0
    } else {
        -1.0
    }
}

pub fn goal_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// The dense signal the macro curriculum reads: minus the squared goal distance.
pub fn dense_reward(achieved: &[f64], desired: &[f64]) -> f64 {
    -a_minus_b_squared(achieved, desired)
}

fn a_minus_b_squared(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Checks that an action is 4 finite numbers and clips it to [-1, 1].
pub fn validate_action(action: &[f64]) -> Result<[f64; ACTION_SIZE]> {
    if action.len() != ACTION_SIZE {
        return Err(SimError::ActionLength {
            got: action.len(),
            expected: ACTION_SIZE,
        });
    }
    let mut out = [0.0; ACTION_SIZE];
    for (i, (&a, o)) in action.iter().zip(&mut out).enumerate() {
        if !a.is_finite() {
            return Err(SimError::ActionNotFinite { index: i, value: a });
        }
        *o = a.clamp(-1.0, 1.0);
    }
    Ok(out)
}

/// The box and reach limits the gripper target is kept in.
#[derive(Clone, Copy, Debug)]
pub struct Workspace {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    /// What the arm reaches, tilting the gripper at the edge.
    pub reach: Reach,
}

impl Workspace {
    fn for_scene(arm: &ArmModel, params: &SceneParams) -> Self {
        let b = params.base_position();
        // The target may sit 5 mm below the height at which the fingertips touch the table, so
        // that the gripper rests pressed lightly on it, as Fetch's does.
        let lowest = params.table.top() + arm.fingertip_past_grip() - 0.005;
        Workspace {
            lo: [b[0] + 0.25, b[1] - 0.6, lowest],
            hi: [b[0] + 1.05, b[1] + 0.6, 0.95],
            reach: Reach::for_scene(arm, params),
        }
    }

    /// The nearest point to `p` inside the workspace.
    pub fn clamp(&self, p: Vector3<f64>) -> Vector3<f64> {
        let q = Vector3::new(
            p.x.clamp(self.lo[0], self.hi[0]),
            p.y.clamp(self.lo[1], self.hi[1]),
            p.z.clamp(self.lo[2], self.hi[2]),
        );
        self.reach.clamp(q)
    }
}

/// The Fetch-like environment of one scene.
pub struct FetchEnv {
    config: SceneConfig,
    params: Arc<SceneParams>,
    arm: Arc<ArmModel>,
    workspace: Workspace,
    /// The state after warm-up; every reset rebuilds the world from it.
    initial: WorldState,
    /// Fetch's `initial_gripper_xpos` and `height_offset`.
    initial_grip: [f64; 3],
    height_offset: f64,
    world: World,
    rng: Rng,
    goal: [f64; 3],
    receptor: Option<[f64; 3]>,
    activated: bool,
    steps: usize,
    started: bool,
    ik: IkSettings,
}

impl FetchEnv {
    /// Builds a scene with the shipped arm.
    pub fn new(config: SceneConfig) -> Self {
        Self::with_arm(config, Arc::new(ArmModel::fetch()))
    }

    /// Builds a scene by name ("push", "pick_and_place", ...).
    pub fn from_name(name: &str) -> Result<Self> {
        Ok(Self::new(SceneConfig::from_name(name)?))
    }

    /// Builds a scene with a given arm, and warms it up like Fetch's `_env_setup`.
    pub fn with_arm(config: SceneConfig, arm: Arc<ArmModel>) -> Self {
        let params = Arc::new(SceneParams::for_config(&config));
        let workspace = Workspace::for_scene(&arm, &params);
        let b = params.base_position();
        let base = nalgebra::Isometry3::translation(b[0], b[1], b[2]);
        let q0 = vec![0.0; arm.dof()];
        let (_, tip) = kinematics::forward(&arm, &base, &q0);
        let object = params.object.map(|shape| {
            let xy = if params.kind.is_slide() {
                [1.7, 1.1]
            } else {
                [1.25, 0.53]
            };
            ObjectState {
                position: Vector3::new(xy[0], xy[1], params.table.top() + shape.half_height()),
                rotation: UnitQuaternion::identity(),
                linvel: Vector3::zeros(),
                angvel: Vector3::zeros(),
            }
        });
        let start = WorldState {
            gripper_position: tip.translation.vector,
            gripper_rotation: vertical_gripper(),
            gripper_velocity: Vector3::zeros(),
            fingers: [0.0; 2],
            object,
            q: q0,
        };
        let mut world = World::build(arm.clone(), params.clone(), &start).without_tilt();
        // Warm-up: Fetch moves the mocap (the gripper link) to grip + (-0.498, 0.005, -0.431 +
        // extra height), where grip is the grip point of the straight arm (gripper pointing
        // forward), and runs 10 env steps. Our gripper already points down, so the target
        // of our grip point is that mocap target plus the pointing-down grip offset.
        let fetch_grip = tip.translation.vector + tip.rotation * arm.grip_site;
        let link_to_grip = vertical_gripper() * arm.grip_site;
        let mocap = fetch_grip + Vector3::new(-0.498, 0.005, -0.431 + params.gripper_extra_height);
        let target = workspace.clamp(mocap + link_to_grip);
        let ik = IkSettings::default();
        world.set_targets(target, None);
        for _ in 0..10 {
            for _ in 0..SUBSTEPS {
                world.physics_step();
            }
            world.follow_gripper(&ik);
        }
        let mut initial = world.state();
        // Start every episode at rest, as Fetch's snapshot after settling is (nearly) at rest.
        initial.gripper_velocity = Vector3::zeros();
        let g = world.grip_position();
        let height_offset = initial.object.map(|o| o.position.z).unwrap_or(0.0);
        world.set_rest_posture(&initial.q);
        FetchEnv {
            config,
            params,
            arm,
            workspace,
            initial,
            initial_grip: [g.x, g.y, g.z],
            height_offset,
            world,
            rng: Rng::new(0),
            goal: [g.x, g.y, g.z],
            receptor: None,
            activated: false,
            steps: 0,
            started: false,
            ik,
        }
    }

    pub fn config(&self) -> &SceneConfig {
        &self.config
    }
    pub fn params(&self) -> &SceneParams {
        &self.params
    }
    pub fn kind(&self) -> SceneKind {
        self.params.kind
    }
    pub fn world(&self) -> &World {
        &self.world
    }
    pub fn workspace(&self) -> &Workspace {
        &self.workspace
    }
    /// Fetch's `initial_gripper_xpos` (after warm-up).
    pub fn initial_gripper_position(&self) -> [f64; 3] {
        self.initial_grip
    }
    /// Fetch's `height_offset`: the object's resting centre height.
    pub fn height_offset(&self) -> f64 {
        self.height_offset
    }
    pub fn goal(&self) -> [f64; 3] {
        self.goal
    }
    pub fn receptor_position(&self) -> Option<[f64; 3]> {
        self.receptor
    }
    pub fn receptor_activated(&self) -> bool {
        self.activated
    }
    pub fn elapsed_steps(&self) -> usize {
        self.steps
    }

    /// The current position in a goal space (for sub-goal conditioning).
    pub fn goal_space_value(&self, space: GoalSpace) -> [f64; 3] {
        let p = match space {
            GoalSpace::Gripper => self.world.grip_position(),
            GoalSpace::Object => self
                .world
                .object_state()
                .map(|o| o.position)
                .unwrap_or_else(|| self.world.grip_position()),
        };
        [p.x, p.y, p.z]
    }

    fn achieved_goal(&self) -> [f64; 3] {
        let space = if self.params.object.is_some() {
            GoalSpace::Object
        } else {
            GoalSpace::Gripper
        };
        self.goal_space_value(space)
    }

    pub fn observation_size_for(kind: SceneKind) -> usize {
        match kind {
            SceneKind::Reach => 10,
            SceneKind::Receptor => 29,
            _ => 25,
        }
    }

    /// The observation dict now.
    pub fn observe(&self) -> GoalObs {
        let w = &self.world;
        let grip = w.grip_position();
        let grip_vel = w.grip_velocity() * ENV_DT;
        let (fingers, finger_vel) = w.fingers();
        let mut o = Vec::with_capacity(Self::observation_size_for(self.kind()));
        o.extend_from_slice(grip.as_slice());
        if let Some(obj) = w.object_state() {
            o.extend_from_slice(obj.position.as_slice());
            o.extend_from_slice((obj.position - grip).as_slice());
            o.extend_from_slice(&fingers);
            o.extend_from_slice(&mat2euler(&obj.rotation.to_rotation_matrix().into_inner()));
            o.extend_from_slice((obj.linvel * ENV_DT - grip_vel).as_slice());
            o.extend_from_slice((obj.angvel * ENV_DT).as_slice());
            o.extend_from_slice(grip_vel.as_slice());
            o.extend(finger_vel.iter().map(|v| v * ENV_DT));
            if let Some(r) = self.receptor {
                o.extend_from_slice(&r);
                o.push(if self.activated { 1.0 } else { 0.0 });
            }
        } else {
            o.extend_from_slice(&fingers);
            o.extend_from_slice(grip_vel.as_slice());
            o.extend(finger_vel.iter().map(|v| v * ENV_DT));
        }
        GoalObs {
            observation: o,
            achieved_goal: self.achieved_goal(),
            desired_goal: self.goal,
        }
    }

    fn info(&self) -> StepInfo {
        let activated = self.receptor.map(|_| self.activated);
        let r = sparse_reward(
            &self.achieved_goal(),
            &self.goal,
            self.params.distance_threshold,
            activated,
        );
        StepInfo {
            is_success: r == 0.0,
            receptor_activated: activated,
        }
    }

    /// Whether the object is inside the receptor site now.
    fn object_in_receptor(&self) -> bool {
        let (Some(r), Some(spec), Some(o)) = (
            self.receptor,
            self.params.receptor,
            self.world.object_state(),
        ) else {
            return false;
        };
        let p = o.position;
        (p.x - r[0]).hypot(p.y - r[1]) < spec.radius && p.z < self.height_offset + spec.height
    }

    /// What is where, for the renderer and the Foxglove recorder.
    pub fn snapshot(&self) -> SceneSnapshot {
        let mut shapes = self.world.shapes();
        let identity = [0.0, 0.0, 0.0, 1.0];
        if let Some(r) = self.receptor {
            let spec = self
                .params
                .receptor
                .expect("receptor position implies a receptor");
            let color = if self.activated {
                [0.1, 0.95, 0.2, 0.55]
            } else {
                [0.1, 0.7, 0.2, 0.4]
            };
            let top = self.params.table.top();
            let half = (self.height_offset + spec.height - top) as f32 / 2.0;
            shapes.push(ShapeInstance {
                name: "receptor".into(),
                kind: ShapeKind::Cylinder {
                    radius: spec.radius as f32,
                    half_height: half,
                },
                position: [r[0] as f32, r[1] as f32, top as f32 + half],
                rotation: identity,
                color,
            });
        }
        shapes.push(ShapeInstance {
            name: "target".into(),
            kind: ShapeKind::Sphere { radius: 0.02 },
            position: self.goal.map(|x| x as f32),
            rotation: identity,
            color: [0.95, 0.1, 0.1, 0.6],
        });
        SceneSnapshot {
            time: self.steps as f64 * ENV_DT,
            shapes,
        }
    }
}

impl GoalEnv for FetchEnv {
    fn observation_size(&self) -> usize {
        Self::observation_size_for(self.kind())
    }

    fn reset(&mut self, seed: Option<u64>) -> GoalObs {
        if let Some(seed) = seed {
            self.rng = Rng::new(seed);
        }
        let sample = sample_reset(
            &self.params,
            &mut self.rng,
            self.initial_grip,
            self.height_offset,
        );
        let mut state = self.initial.clone();
        if let (Some(obj), Some(xy)) = (state.object.as_mut(), sample.object_xy) {
            obj.position.x = xy[0];
            obj.position.y = xy[1];
        }
        if let Some(start) = sample.gripper_start {
            let start = Vector3::from(start);
            state.gripper_rotation = self.workspace.reach.gripper_orientation(&start);
            state.gripper_position = start - state.gripper_rotation * self.arm.grip_site;
            let base = *self.world.base();
            let target = nalgebra::Isometry3::from_parts(
                nalgebra::Translation3::from(state.gripper_position),
                state.gripper_rotation,
            );
            let settings = IkSettings {
                max_iterations: 300,
                ..self.ik
            };
            kinematics::solve(
                &self.arm,
                &base,
                &target,
                &mut state.q,
                &self.initial.q,
                &settings,
            );
        }
        self.world = World::build(self.arm.clone(), self.params.clone(), &state);
        self.world.set_rest_posture(&self.initial.q);
        self.goal = sample.goal;
        self.receptor = sample.receptor;
        self.activated = false;
        self.steps = 0;
        self.started = true;
        self.observe()
    }

    fn step(&mut self, action: &[f64]) -> Result<Step> {
        if !self.started {
            return Err(SimError::NotReset);
        }
        let a = validate_action(action)?;
        let grip = self.world.grip_position();
        let target = self
            .workspace
            .clamp(grip + Vector3::new(a[0], a[1], a[2]) * ACTION_SCALE);
        let fingers = if self.params.kind.gripper_blocked() {
            None
        } else {
            // Fetch's position actuators: each finger's target is its opening plus a[3].
            let (q, _) = self.world.fingers();
            Some(0.5 * (q[0] + q[1]) + a[3])
        };
        self.world.set_targets(target, fingers);
        for _ in 0..SUBSTEPS {
            self.world.physics_step();
            if !self.activated && self.object_in_receptor() {
                self.activated = true;
            }
        }
        self.world.follow_gripper(&self.ik);
        self.steps += 1;
        let obs = self.observe();
        let info = self.info();
        let reward = sparse_reward(
            &obs.achieved_goal,
            &obs.desired_goal,
            self.params.distance_threshold,
            info.receptor_activated,
        );
        Ok(Step {
            obs,
            reward,
            terminated: false,
            truncated: self.steps >= MAX_EPISODE_STEPS,
            info,
        })
    }

    fn compute_reward(
        &self,
        achieved: &[f64],
        desired: &[f64],
        info: &RewardInfo,
    ) -> Result<Vec<f64>> {
        compute_reward_batch(
            self.params.distance_threshold,
            self.kind() == SceneKind::Receptor,
            achieved,
            desired,
            info,
        )
    }

    fn goal_region(&self) -> Option<Region> {
        Some(
            self.params
                .goal_region(self.initial_grip, self.height_offset),
        )
    }
}

/// Batched sparse reward: rows of 3; `needs_activation` means the receptor flag gates it.
pub fn compute_reward_batch(
    threshold: f64,
    needs_activation: bool,
    achieved: &[f64],
    desired: &[f64],
    info: &RewardInfo,
) -> Result<Vec<f64>> {
    if achieved.len() % 3 != 0 {
        return Err(SimError::GoalShape {
            what: "achieved_goal",
            expected: achieved.len() / 3,
            got: achieved.len(),
        });
    }
    let n = achieved.len() / 3;
    if desired.len() != achieved.len() {
        return Err(SimError::GoalShape {
            what: "desired_goal",
            expected: n,
            got: desired.len(),
        });
    }
    let flags = match (needs_activation, info.receptor_activated) {
        (true, Some(f)) if f.len() == n => Some(f),
        (true, Some(f)) => {
            return Err(SimError::Invalid(format!(
                "info.receptor_activated has {} entries; expected {n}, one per goal row",
                f.len()
            )))
        }
        (true, None) => {
            return Err(SimError::Invalid(
                "the receptor scene's reward needs info.receptor_activated".into(),
            ))
        }
        (false, _) => None,
    };
    Ok((0..n)
        .map(|i| {
            sparse_reward(
                &achieved[3 * i..3 * i + 3],
                &desired[3 * i..3 * i + 3],
                threshold,
                flags.map(|f| f[i]),
            )
        })
        .collect())
}

/// Fetch's `rotations.mat2euler` (MuJoCo-style relative 'xyz' Euler angles).
pub fn mat2euler(m: &Matrix3<f64>) -> [f64; 3] {
    let cy = m[(2, 2)].hypot(m[(1, 2)]);
    if cy > f64::EPSILON * 4.0 {
        [
            -m[(1, 2)].atan2(m[(2, 2)]),
            -(-m[(0, 2)]).atan2(cy),
            -m[(0, 1)].atan2(m[(0, 0)]),
        ]
    } else {
        [0.0, -(-m[(0, 2)]).atan2(cy), -(-m[(1, 0)]).atan2(m[(1, 1)])]
    }
}
