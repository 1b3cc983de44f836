//! The scenes: which table, which object, where things start, where goals go.
//!
//! Numbers are Gymnasium-Robotics' Fetch tasks (see shared/reference/FETCH_SPEC.md §1)
//! unless a scene is one of the paper's variants, whose regions are stated here.
use crate::error::{Result, SimError};
use mamic_util::rng::Rng;

/// Every scene, selectable by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SceneKind {
    Reach,
    Push,
    Slide,
    PickAndPlace,
    PushHard,
    SlideHard,
    PushFar,
    SlideFar,
    Receptor,
}

/// How often pick-and-place goals are in the air.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum AirGoals {
    /// Fetch's default: 50 % on the table, 50 % up to 0.45 m above it.
    #[default]
    Half,
    /// The paper's "uniform" setting: always in the air.
    Always,
}

impl AirGoals {
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "half" => Ok(AirGoals::Half),
            "always" => Ok(AirGoals::Always),
            other => Err(SimError::Invalid(format!(
                "unknown air-goal rule '{other}'; valid: half, always"
            ))),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            AirGoals::Half => "half",
            AirGoals::Always => "always",
        }
    }
}

impl SceneKind {
    pub const ALL: [SceneKind; 9] = [
        SceneKind::Reach,
        SceneKind::Push,
        SceneKind::Slide,
        SceneKind::PickAndPlace,
        SceneKind::PushHard,
        SceneKind::SlideHard,
        SceneKind::PushFar,
        SceneKind::SlideFar,
        SceneKind::Receptor,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Reach => "reach",
            SceneKind::Push => "push",
            SceneKind::Slide => "slide",
            SceneKind::PickAndPlace => "pick_and_place",
            SceneKind::PushHard => "push_hard",
            SceneKind::SlideHard => "slide_hard",
            SceneKind::PushFar => "push_far",
            SceneKind::SlideFar => "slide_far",
            SceneKind::Receptor => "receptor",
        }
    }

    /// Parses a scene name; an unknown name lists the valid ones.
    pub fn from_name(name: &str) -> Result<Self> {
        let wanted = name.trim().to_ascii_lowercase().replace('-', "_");
        Self::ALL
            .into_iter()
            .find(|k| k.name() == wanted)
            .ok_or_else(|| SimError::UnknownScene {
                name: name.to_string(),
                valid: Self::ALL.map(|k| k.name()).join(", "),
            })
    }

    /// The paper's variants: the goal is never already satisfied at reset.
    pub fn never_solved_at_reset(self) -> bool {
        matches!(
            self,
            SceneKind::PushHard
                | SceneKind::SlideHard
                | SceneKind::PushFar
                | SceneKind::SlideFar
                | SceneKind::Receptor
        )
    }

    pub fn has_object(self) -> bool {
        self != SceneKind::Reach
    }

    /// Slide-like scenes use the long low-friction table and a puck.
    pub fn is_slide(self) -> bool {
        matches!(
            self,
            SceneKind::Slide | SceneKind::SlideHard | SceneKind::SlideFar
        )
    }

    /// Fingers held closed (Fetch's `block_gripper`): reach, push and slide variants.
    pub fn gripper_blocked(self) -> bool {
        !matches!(self, SceneKind::PickAndPlace | SceneKind::Receptor)
    }
}

/// A scene and its options.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneConfig {
    pub kind: SceneKind,
    /// Only used by `pick_and_place`.
    pub air_goals: AirGoals,
}

impl SceneConfig {
    pub fn new(kind: SceneKind) -> Self {
        SceneConfig {
            kind,
            air_goals: AirGoals::default(),
        }
    }
    pub fn from_name(name: &str) -> Result<Self> {
        Ok(Self::new(SceneKind::from_name(name)?))
    }
    pub fn with_air_goals(mut self, air_goals: AirGoals) -> Self {
        self.air_goals = air_goals;
        self
    }
    /// A display name that includes the options, e.g. "pick_and_place(air=always)".
    pub fn label(&self) -> String {
        match self.kind {
            SceneKind::PickAndPlace => format!("pick_and_place(air={})", self.air_goals.name()),
            k => k.name().to_string(),
        }
    }
}

/// The table: a fixed box whose top is at z = 0.4.
#[derive(Clone, Copy, Debug)]
pub struct TableSpec {
    pub center: [f64; 3],
    pub half_extents: [f64; 3],
    pub friction: f64,
}

impl TableSpec {
    pub fn top(&self) -> f64 {
        self.center[2] + self.half_extents[2]
    }
}

/// The object on the table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ObjectShape {
    /// Fetch's 5 cm cube.
    Cube { half: f64 },
    /// Fetch Slide's puck: a cylinder along z.
    Puck { radius: f64, half_height: f64 },
}

impl ObjectShape {
    pub fn half_height(&self) -> f64 {
        match *self {
            ObjectShape::Cube { half } => half,
            ObjectShape::Puck { half_height, .. } => half_height,
        }
    }
}

/// An axis-aligned box region (world coordinates): where the gripper may start, or where
/// goals lie ([`SceneParams::goal_region`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Region {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

/// The receptor site of Receptor-PickAndPlace: a cylinder standing on the table.
#[derive(Clone, Copy, Debug)]
pub struct ReceptorSpec {
    /// Horizontal radius within which the object's centre must pass.
    pub radius: f64,
    /// Height above the object's resting height below which the object's centre counts as inside.
    pub height: f64,
    /// Minimum xy distance of the receptor from the object at reset.
    pub min_object_distance: f64,
}

/// Everything that differs between scenes.
#[derive(Clone, Debug)]
pub struct SceneParams {
    pub kind: SceneKind,
    pub table: TableSpec,
    pub object: Option<ObjectShape>,
    pub object_mass: f64,
    pub object_friction: f64,
    /// Fetch's `slide0` joint value: the robot base's x is 0.2869 + this.
    pub base_slide_x: f64,
    /// Fetch's `gripper_extra_height`: raises the warm-up target of the gripper.
    pub gripper_extra_height: f64,
    pub obj_range: f64,
    pub target_range: f64,
    pub target_offset: [f64; 3],
    /// Probability that a goal is lifted into the air (pick-and-place only).
    pub air_probability: f64,
    /// Sparse-reward and success threshold (m).
    pub distance_threshold: f64,
    /// Where the gripper starts each episode; None = Fetch's fixed initial position.
    pub gripper_start: Option<Region>,
    pub receptor: Option<ReceptorSpec>,
}

const FETCH_TABLE: TableSpec = TableSpec {
    center: [1.3, 0.75, 0.2],
    half_extents: [0.25, 0.35, 0.2],
    friction: 1.0,
};
const SLIDE_TABLE: TableSpec = TableSpec {
    center: [1.32441906, 0.75018422, 0.2],
    half_extents: [0.625, 0.45, 0.2],
    friction: 0.1,
};
/// Height of the in-air goal lift (Fetch: U(0, 0.45)).
pub const AIR_GOAL_HEIGHT: f64 = 0.45;
/// Minimum xy distance of the object from the gripper at reset (Fetch's rejection rule).
pub const MIN_OBJECT_GRIPPER_XY: f64 = 0.1;
/// Minimum object-target distance in the hard scenes (guaranteed by their disjoint regions).
pub const PUSH_HARD_MIN_DISTANCE: f64 = 0.14;
pub const SLIDE_HARD_MIN_DISTANCE: f64 = 0.30;

impl SceneParams {
    pub fn for_config(config: &SceneConfig) -> Self {
        use SceneKind::*;
        let kind = config.kind;
        let slide = kind.is_slide();
        let object = if !kind.has_object() {
            None
        } else if slide {
            Some(ObjectShape::Puck {
                radius: 0.025,
                half_height: 0.02,
            })
        } else {
            Some(ObjectShape::Cube { half: 0.025 })
        };
        let air_probability = match (kind, config.air_goals) {
            (PickAndPlace, AirGoals::Half) => 0.5,
            (PickAndPlace, AirGoals::Always) => 1.0,
            _ => 0.0,
        };
        let gripper_start = match kind {
            // Far scenes: the gripper starts high above the robot-side edge of the table,
            // anywhere across its width: at least 10 cm (xy) and 0.25 m from the object.
            PushFar => Some(Region {
                lo: [0.98, 0.45, 0.65],
                hi: [1.09, 1.05, 0.85],
            }),
            SlideFar => Some(Region {
                lo: [0.62, 0.45, 0.65],
                hi: [0.75, 1.05, 0.85],
            }),
            _ => None,
        };
        SceneParams {
            kind,
            table: if slide { SLIDE_TABLE } else { FETCH_TABLE },
            object,
            object_mass: 2.0,
            object_friction: if slide { 0.1 } else { 1.0 },
            base_slide_x: match kind {
                Reach => 0.4049,
                _ if slide => 0.05,
                _ => 0.405,
            },
            gripper_extra_height: match kind {
                Reach | PickAndPlace | Receptor => 0.2,
                _ if slide => -0.02,
                _ => 0.0,
            },
            obj_range: if slide { 0.1 } else { 0.15 },
            target_range: if slide { 0.3 } else { 0.15 },
            target_offset: if slide { [0.4, 0.0, 0.0] } else { [0.0; 3] },
            air_probability,
            distance_threshold: 0.05,
            gripper_start,
            receptor: (kind == Receptor).then_some(ReceptorSpec {
                radius: 0.05,
                height: 0.05,
                min_object_distance: 0.12,
            }),
        }
    }

    /// Robot base position (Fetch's base_link) in the world.
    pub fn base_position(&self) -> [f64; 3] {
        [0.2869 + self.base_slide_x, 0.2641 + 0.48, 0.0]
    }

    /// The feasible goal region: where this scene's goals can be achieved, a box that
    /// holds every goal `sample_reset` draws (`gripper` and `height` as there). Object
    /// scenes: over the table top, at the object's resting height (push, slide and their
    /// variants: a flat box, `lo[2] == hi[2]`) or up to [`AIR_GOAL_HEIGHT`] above it
    /// (pick-and-place, receptor); reach: the cube around the gripper's start its goals
    /// come from. It is the whole table and not just the box the task's goals come from,
    /// because a curriculum's goals start from where the object already goes: in the hard
    /// scenes the object starts outside the target box.
    pub fn goal_region(&self, gripper: [f64; 3], height: f64) -> Region {
        if self.kind == SceneKind::Reach {
            let r = 0.15;
            return Region {
                lo: gripper.map(|g| g - r),
                hi: gripper.map(|g| g + r),
            };
        }
        let (c, h) = (self.table.center, self.table.half_extents);
        let lift = if self.air_probability > 0.0 || self.kind == SceneKind::Receptor {
            AIR_GOAL_HEIGHT
        } else {
            0.0
        };
        Region {
            lo: [c[0] - h[0], c[1] - h[1], height],
            hi: [c[0] + h[0], c[1] + h[1], height + lift],
        }
    }
}

/// What a reset draws: where the object, the goal and the receptor are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResetSample {
    pub object_xy: Option<[f64; 2]>,
    pub goal: [f64; 3],
    pub receptor: Option<[f64; 3]>,
    pub gripper_start: Option<[f64; 3]>,
}

/// Draws a reset. `gripper` is Fetch's initial grip position after warm-up and `height`
/// the object's resting centre height (Fetch's `height_offset`). The draw order follows
/// Fetch's where the scene is Fetch's own: object tries (2 each), goal (3), air coin.
pub fn sample_reset(p: &SceneParams, rng: &mut Rng, gripper: [f64; 3], height: f64) -> ResetSample {
    use SceneKind::*;
    let [gx, gy, gz] = gripper;
    let mut object_xy = None;
    if p.object.is_some() {
        let region = match p.kind {
            PushHard => ([-0.15, -0.15], [0.15, -0.07]),
            SlideHard => ([-0.1, -0.1], [0.05, 0.1]),
            _ => ([-p.obj_range; 2], [p.obj_range; 2]),
        };
        let mut xy = [gx, gy];
        while (xy[0] - gx).hypot(xy[1] - gy) < MIN_OBJECT_GRIPPER_XY {
            xy = [
                gx + rng.uniform(region.0[0], region.1[0]),
                gy + rng.uniform(region.0[1], region.1[1]),
            ];
        }
        object_xy = Some(xy);
    }
    let draw_goal = |rng: &mut Rng| match p.kind {
        Reach => [
            gx + rng.uniform(-0.15, 0.15),
            gy + rng.uniform(-0.15, 0.15),
            gz + rng.uniform(-0.15, 0.15),
        ],
        PushHard => {
            let x = gx + rng.uniform(-0.15, 0.15);
            let y = gy + rng.uniform(0.07, 0.15);
            [x, y, height]
        }
        SlideHard => {
            let x = gx + rng.uniform(0.45, 0.7);
            let y = gy + rng.uniform(-0.25, 0.25);
            [x, y, height]
        }
        Receptor => {
            let x = gx + rng.uniform(-p.target_range, p.target_range);
            let y = gy + rng.uniform(-p.target_range, p.target_range);
            [x, y, height + rng.uniform(0.1, AIR_GOAL_HEIGHT)]
        }
        _ => {
            let r = p.target_range;
            let o = p.target_offset;
            let x = gx + rng.uniform(-r, r) + o[0];
            let y = gy + rng.uniform(-r, r) + o[1];
            // Fetch draws a z and then overwrites it with the table height; keep the draw so
            // that the stream of random numbers matches Fetch's order.
            let _unused_z = gz + rng.uniform(-r, r) + o[2];
            let mut z = height;
            if p.air_probability > 0.0 && rng.unit() < p.air_probability {
                z += rng.uniform(0.0, AIR_GOAL_HEIGHT);
            }
            [x, y, z]
        }
    };
    let mut goal = draw_goal(rng);
    // The paper's variants never start with the task solved (Fetch's own scenes may, as
    // Fetch's do). Hard and receptor scenes cannot by construction; far scenes redraw.
    if let (true, Some([ox, oy])) = (p.kind.never_solved_at_reset(), object_xy) {
        while (goal[0] - ox).hypot(goal[1] - oy).hypot(goal[2] - height) < p.distance_threshold {
            goal = draw_goal(rng);
        }
    }
    let receptor = p.receptor.map(|spec| {
        let obj = object_xy.expect("the receptor scene has an object");
        loop {
            let xy = [
                gx + rng.uniform(-p.obj_range, p.obj_range),
                gy + rng.uniform(-p.obj_range, p.obj_range),
            ];
            if (xy[0] - obj[0]).hypot(xy[1] - obj[1]) >= spec.min_object_distance {
                break [xy[0], xy[1], height];
            }
        }
    });
    let gripper_start = p.gripper_start.map(|r| {
        [
            rng.uniform(r.lo[0], r.hi[0]),
            rng.uniform(r.lo[1], r.hi[1]),
            rng.uniform(r.lo[2], r.hi[2]),
        ]
    });
    ResetSample {
        object_xy,
        goal,
        receptor,
        gripper_start,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::FetchEnv;

    #[test]
    fn every_sampled_goal_lies_in_the_scene_goal_region() {
        let mut configs: Vec<SceneConfig> =
            SceneKind::ALL.into_iter().map(SceneConfig::new).collect();
        configs.push(SceneConfig::new(SceneKind::PickAndPlace).with_air_goals(AirGoals::Always));
        for config in configs {
            let env = FetchEnv::new(config.clone());
            let (gripper, height) = (env.initial_gripper_position(), env.height_offset());
            let region = env.params().goal_region(gripper, height);
            assert!(
                (0..3).all(|i| region.lo[i] <= region.hi[i]),
                "{}: {region:?}",
                config.label()
            );
            let flat = region.lo[2] == region.hi[2];
            let expect_flat = config.kind.has_object()
                && !matches!(config.kind, SceneKind::PickAndPlace | SceneKind::Receptor);
            assert_eq!(flat, expect_flat, "{}: {region:?}", config.label());
            let mut rng = Rng::new(7);
            for _ in 0..10_000 {
                let goal = sample_reset(env.params(), &mut rng, gripper, height).goal;
                assert!(
                    (0..3).all(|i| region.lo[i] <= goal[i] && goal[i] <= region.hi[i]),
                    "{}: goal {goal:?} outside {region:?}",
                    config.label()
                );
            }
        }
    }
}
