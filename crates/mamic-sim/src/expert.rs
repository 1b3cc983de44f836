//! Scripted experts: proportional controllers on the observation, one per scene.
//!
//! They read only what a policy sees (the observation dict), so their trajectories are
//! honest state-only demonstrations for the macro curriculum.
use crate::env::{FetchEnv, GoalEnv, GoalObs, MAX_EPISODE_STEPS};
use crate::error::Result;
use crate::scene::SceneKind;
use crate::trajectory::Trajectory;

/// Speed of the gripper at |a| = 1 in steady motion (m/s): 0.032 m per 0.04 s step.
const FULL_SPEED: f64 = 0.8;
/// Gain from position error (m) to action.
const GAIN: f64 = 20.0;
/// Deceleration of the puck on the slide table (m/s^2), measured in this world
/// (friction 0.1; see the `puck_slides_further_than_block` test).
const PUCK_DECELERATION: f64 = 0.98;

/// A scripted policy.
pub trait Expert: Send {
    /// Called at every reset.
    fn reset(&mut self) {}
    fn act(&mut self, obs: &GoalObs) -> [f64; 4];
}

/// The expert for a scene.
pub fn expert_for(kind: SceneKind) -> Box<dyn Expert> {
    match kind {
        SceneKind::Reach => Box::new(ReachExpert),
        SceneKind::Push | SceneKind::PushHard | SceneKind::PushFar => Box::new(PushExpert),
        SceneKind::Slide | SceneKind::SlideHard | SceneKind::SlideFar => Box::new(SlideExpert::default()),
        SceneKind::PickAndPlace => Box::new(PickExpert::default()),
        SceneKind::Receptor => Box::new(PickExpert { via_receptor: true, ..PickExpert::default() }),
    }
}

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn xy_dist(a: V3, b: V3) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}
fn v3(s: &[f64]) -> V3 {
    [s[0], s[1], s[2]]
}

/// Proportional move towards `target`, clipped per axis.
fn toward(grip: V3, target: V3, gripper: f64) -> [f64; 4] {
    let d = sub(target, grip);
    [(d[0] * GAIN).clamp(-1.0, 1.0), (d[1] * GAIN).clamp(-1.0, 1.0), (d[2] * GAIN).clamp(-1.0, 1.0), gripper]
}

/// An action that moves at `speed` (m/s) along the xy direction `dir` while holding
/// height `z`, scaled down as a whole if one axis would saturate.
fn velocity_action(grip: V3, dir: [f64; 2], speed: f64, z: f64) -> [f64; 4] {
    let mut a = [dir[0] * speed / FULL_SPEED, dir[1] * speed / FULL_SPEED];
    let peak = a[0].abs().max(a[1].abs());
    if peak > 1.0 {
        a = [a[0] / peak, a[1] / peak];
    }
    [a[0], a[1], ((z - grip[2]) * GAIN).clamp(-1.0, 1.0), -1.0]
}

struct ReachExpert;

impl Expert for ReachExpert {
    fn act(&mut self, obs: &GoalObs) -> [f64; 4] {
        toward(v3(&obs.observation), obs.desired_goal, -1.0)
    }
}

/// Pushes the object along the line to the goal: gets behind it (from above, so as
/// not to knock it), then pushes; re-approaches when the object drifts off the line.
struct PushExpert;

/// Half extents of the closed fingertips in the horizontal plane (world x, y): the
/// finger boxes are 0.027 m deep along x and the two together 0.028 m wide along y.
const FINGERTIP_HALF: [f64; 2] = [0.0135, 0.014];
/// Half size of the pushed cube.
const BLOCK_HALF: f64 = 0.025;
/// Gap left between fingertips and block when getting behind it.
const PUSH_CLEARANCE: f64 = 0.01;
/// The arm's reach at table height in the push scenes: a circle about the shoulder
/// (robot base at x = 0.692, y = 0.744) that the grip point stays inside, less a margin.
/// Objects near the far edge cannot be pushed straight back towards the robot.
const PUSH_REACH_CENTER: [f64; 2] = [0.7246, 0.7441];
const PUSH_REACH_RADIUS: f64 = 0.77;
/// Largest angle between the contact face's push direction and the way the pusher
/// moves: within the friction cone (friction 1, 45 degrees) with a margin, friction
/// drags the block along.
const MAX_DRAG_ANGLE: f64 = 0.6;
/// Feed-forward action along the drag direction (about 0.4 m/s).
const DRAG_SPEED: f64 = 0.5;

/// How far behind the object's centre the grip point must stand, pushing along `dir`,
/// for the fingertips to clear the block (both are boxes, so it depends on the angle
/// between `dir` and the block's faces; `yaw` is the block's rotation about z).
fn push_standoff(dir: [f64; 2], yaw: f64) -> f64 {
    let (s, c) = yaw.sin_cos();
    // The direction in the block's frame, for the block's extent along it.
    let local = [dir[0] * c + dir[1] * s, -dir[0] * s + dir[1] * c];
    let block = BLOCK_HALF * (local[0].abs() + local[1].abs());
    let fingers = FINGERTIP_HALF[0] * dir[0].abs() + FINGERTIP_HALF[1] * dir[1].abs();
    block + fingers + PUSH_CLEARANCE
}

fn rotate(v: [f64; 2], angle: f64) -> [f64; 2] {
    let (s, c) = angle.sin_cos();
    [v[0] * c - v[1] * s, v[0] * s + v[1] * c]
}

fn reachable(p: [f64; 2]) -> bool {
    (p[0] - PUSH_REACH_CENTER[0]).hypot(p[1] - PUSH_REACH_CENTER[1]) <= PUSH_REACH_RADIUS
}

/// The push line and the way to move along it: towards the goal, unless standing behind
/// the object for that would take the grip point out of the arm's reach; then the
/// nearest direction whose standing point is reachable, and a motion turned from it
/// towards the goal as far as friction drags the block. That brings the object back
/// into reach, and the line turns to the goal as it goes.
fn push_directions(obj: V3, goal_dir: [f64; 2], yaw: f64) -> ([f64; 2], [f64; 2]) {
    const STEP: f64 = 5.0 * std::f64::consts::PI / 180.0;
    for k in 0..=18 {
        for sign in [1.0, -1.0] {
            let angle = sign * k as f64 * STEP;
            let dir = rotate(goal_dir, angle);
            let s = push_standoff(dir, yaw);
            if reachable([obj[0] - dir[0] * s, obj[1] - dir[1] * s]) {
                let back = -angle.clamp(-MAX_DRAG_ANGLE, MAX_DRAG_ANGLE);
                return (dir, rotate(dir, back));
            }
            if k == 0 {
                break;
            }
        }
    }
    (goal_dir, goal_dir)
}

impl Expert for PushExpert {
    fn act(&mut self, obs: &GoalObs) -> [f64; 4] {
        let o = &obs.observation;
        let grip = v3(o);
        let obj = v3(&o[3..]);
        let yaw = o[13];
        let goal = obs.desired_goal;
        let to_goal = [goal[0] - obj[0], goal[1] - obj[1]];
        let dist = to_goal[0].hypot(to_goal[1]);
        let low = obj[2] - 0.01;
        let high = obj[2] + 0.07;
        if dist < 0.01 {
            return toward(grip, [grip[0], grip[1], high], -1.0);
        }
        let goal_dir = [to_goal[0] / dist, to_goal[1] / dist];
        let (dir, motion) = push_directions(obj, goal_dir, yaw);
        let standoff = push_standoff(dir, yaw);
        let behind = [obj[0] - dir[0] * standoff, obj[1] - dir[1] * standoff, low];
        // Lateral offset of the grip point from the push line, and how far behind it is.
        let rel = [grip[0] - obj[0], grip[1] - obj[1]];
        let along = rel[0] * dir[0] + rel[1] * dir[1];
        let lateral = (rel[0] * dir[1] - rel[1] * dir[0]).abs();
        let dragging = motion != dir;
        // Dragging moves the grip off the push line until the block follows, so allow more.
        let max_lateral = if dragging { 0.025 } else { 0.012 };
        let in_line = lateral < max_lateral && along < -0.02 && along > -standoff - 0.03 && grip[2] < obj[2] + 0.02;
        if in_line && dragging {
            // Press the fingertips on the face (push along the line until the grip is
            // `press` behind the centre, deeper than touching) while moving along the
            // drag direction; sideways, friction is to carry the block with the grip.
            let press = standoff - PUSH_CLEARANCE - 0.01;
            let push = ((-along - press) * GAIN).clamp(-1.0, 1.0);
            let x = motion[0] * DRAG_SPEED + dir[0] * push;
            let y = motion[1] * DRAG_SPEED + dir[1] * push;
            return [x.clamp(-1.0, 1.0), y.clamp(-1.0, 1.0), ((low - grip[2]) * GAIN).clamp(-1.0, 1.0), -1.0];
        }
        if in_line {
            // Push: aim past the object's centre, towards the point that puts it on the goal.
            let s = standoff - 0.01;
            let push_to = [goal[0] - dir[0] * s, goal[1] - dir[1] * s, low];
            let lat_fix = [obj[0] - dir[0] * (-along), obj[1] - dir[1] * (-along)];
            let mut a = toward(grip, push_to, -1.0);
            a[0] = (a[0] + (lat_fix[0] - grip[0]) * GAIN).clamp(-1.0, 1.0);
            a[1] = (a[1] + (lat_fix[1] - grip[1]) * GAIN).clamp(-1.0, 1.0);
            return a;
        }
        let near_object = xy_dist(grip, obj) < standoff + 0.025;
        if near_object && grip[2] < high - 0.02 && xy_dist(grip, behind) > 0.015 {
            // Too close and too low to move sideways without knocking it: rise first.
            return toward(grip, [grip[0], grip[1], high], -1.0);
        }
        if xy_dist(grip, behind) > 0.008 {
            // Travel at the safe height above the block: higher, the arm reaches less far.
            return toward(grip, [behind[0], behind[1], high], -1.0);
        }
        toward(grip, behind, -1.0)
    }
}

/// Strikes the puck so that it coasts to the goal: gets a run-up behind it, then moves
/// at the speed whose coasting distance equals the remaining distance.
#[derive(Default)]
struct SlideExpert {
    striking: bool,
    released: bool,
}

impl Expert for SlideExpert {
    fn reset(&mut self) {
        *self = SlideExpert::default();
    }
    fn act(&mut self, obs: &GoalObs) -> [f64; 4] {
        let o = &obs.observation;
        let grip = v3(o);
        let puck = v3(&o[3..]);
        let goal = obs.desired_goal;
        let to_goal = [goal[0] - puck[0], goal[1] - puck[1]];
        let dist = to_goal[0].hypot(to_goal[1]);
        let dir = if dist > 1e-6 { [to_goal[0] / dist, to_goal[1] / dist] } else { [1.0, 0.0] };
        let low = puck[2] - 0.005;
        let high = puck[2] + 0.07;
        if self.released {
            return [0.0, 0.0, ((high - grip[2]) * GAIN).clamp(-1.0, 1.0), -1.0];
        }
        let rel = [grip[0] - puck[0], grip[1] - puck[1]];
        let along = rel[0] * dir[0] + rel[1] * dir[1];
        let lateral = (rel[0] * dir[1] - rel[1] * dir[0]).abs();
        if self.striking {
            // Relative speed of puck and grip along the line (obs 14..16 is (v_obj - v_grip) dt).
            let separating = (o[14] * dir[0] + o[15] * dir[1]) / crate::world::ENV_DT;
            if along < -0.07 && separating > 0.05 {
                self.released = true;
                return [0.0, 0.0, 0.0, -1.0];
            }
            let speed = (2.0 * PUCK_DECELERATION * (dist - 0.01).max(0.0)).sqrt();
            let mut a = velocity_action(grip, dir, speed, low);
            let lat_fix = [puck[0] - dir[0] * (-along) - grip[0], puck[1] - dir[1] * (-along) - grip[1]];
            a[0] = (a[0] + lat_fix[0] * GAIN).clamp(-1.0, 1.0);
            a[1] = (a[1] + lat_fix[1] * GAIN).clamp(-1.0, 1.0);
            return a;
        }
        let run_up = [puck[0] - dir[0] * 0.12, puck[1] - dir[1] * 0.12, low];
        if xy_dist(grip, run_up) < 0.01 && grip[2] < puck[2] + 0.01 && lateral < 0.01 {
            self.striking = true;
            return velocity_action(grip, dir, 0.0, low);
        }
        if xy_dist(grip, puck) < 0.07 && grip[2] < high - 0.02 && xy_dist(grip, run_up) > 0.01 {
            return toward(grip, [grip[0], grip[1], high], -1.0);
        }
        if xy_dist(grip, run_up) > 0.01 {
            return toward(grip, [run_up[0], run_up[1], high], -1.0);
        }
        toward(grip, run_up, -1.0)
    }
}

/// Baselines' scripted pick-and-place (FETCH_SPEC §2.6), as a small state machine:
/// open above the object, descend, close, then carry (through the receptor first when
/// asked); if the object is lost, start over.
#[derive(Default)]
struct PickExpert {
    via_receptor: bool,
    phase: PickPhase,
    /// The object's height when grasped (it starts on the table).
    table_height: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
enum PickPhase {
    #[default]
    Approach,
    Descend,
    Close(usize),
    Carry,
}

/// Env steps the fingers get to close before lifting.
const CLOSE_STEPS: usize = 4;

impl Expert for PickExpert {
    fn reset(&mut self) {
        self.phase = PickPhase::Approach;
    }
    fn act(&mut self, obs: &GoalObs) -> [f64; 4] {
        let o = &obs.observation;
        let grip = v3(o);
        let obj = v3(&o[3..]);
        let held = xy_dist(grip, obj) < 0.02 && (grip[2] - obj[2]).abs() < 0.02;
        match self.phase {
            PickPhase::Approach => {
                let above = [obj[0], obj[1], obj[2] + 0.05];
                if xy_dist(grip, obj) < 0.008 && (grip[2] - above[2]).abs() < 0.02 {
                    self.phase = PickPhase::Descend;
                }
                if grip[2] < obj[2] + 0.04 && xy_dist(grip, obj) > 0.03 {
                    // Low and beside the object: rise before moving over it.
                    return toward(grip, [grip[0], grip[1], above[2]], 1.0);
                }
                toward(grip, above, 1.0)
            }
            PickPhase::Descend => {
                if (grip[2] - obj[2]).abs() < 0.006 {
                    self.phase = PickPhase::Close(0);
                }
                if xy_dist(grip, obj) > 0.02 {
                    self.phase = PickPhase::Approach;
                }
                toward(grip, obj, 1.0)
            }
            PickPhase::Close(n) => {
                if n == 0 {
                    self.table_height = obj[2];
                }
                self.phase = if n + 1 >= CLOSE_STEPS { PickPhase::Carry } else { PickPhase::Close(n + 1) };
                [0.0, 0.0, 0.0, -1.0]
            }
            PickPhase::Carry => {
                if !held {
                    self.phase = PickPhase::Approach;
                    return toward(grip, [grip[0], grip[1], grip[2] + 0.05], 1.0);
                }
                let target = if self.via_receptor && o[28] < 0.5 {
                    // Into the receptor site, just above the table.
                    [o[25], o[26], o[27] + 0.015]
                } else {
                    obs.desired_goal
                };
                // Lift clear of the table before travelling sideways.
                let clear = self.table_height + 0.02;
                let waypoint = if xy_dist(obj, target) > 0.03 && obj[2] < clear && target[2] > obj[2] - 0.01 {
                    [obj[0], obj[1], clear + 0.01]
                } else {
                    target
                };
                let offset = sub(grip, obj);
                toward(grip, [waypoint[0] + offset[0], waypoint[1] + offset[1], waypoint[2] + offset[2]], -1.0)
            }
        }
    }
}

/// Runs one expert episode from `seed` and records it.
pub fn run_episode(env: &mut FetchEnv, expert: &mut dyn Expert, seed: u64) -> Result<Trajectory> {
    expert.reset();
    let mut obs = env.reset(Some(seed));
    let mut t = Trajectory {
        scene: env.kind().name().to_string(),
        seed,
        observations: vec![obs.observation.clone()],
        achieved_goals: vec![obs.achieved_goal],
        desired_goals: vec![obs.desired_goal],
        dense_rewards: vec![crate::env::dense_reward(&obs.achieved_goal, &obs.desired_goal)],
        actions: Vec::with_capacity(MAX_EPISODE_STEPS),
        rewards: Vec::with_capacity(MAX_EPISODE_STEPS),
        successes: Vec::with_capacity(MAX_EPISODE_STEPS),
    };
    loop {
        let action = expert.act(&obs);
        let step = env.step(&action)?;
        obs = step.obs;
        t.actions.push(action);
        t.rewards.push(step.reward);
        t.successes.push(step.info.is_success);
        t.observations.push(obs.observation.clone());
        t.achieved_goals.push(obs.achieved_goal);
        t.desired_goals.push(obs.desired_goal);
        t.dense_rewards.push(crate::env::dense_reward(&obs.achieved_goal, &obs.desired_goal));
        if step.truncated || step.terminated {
            return Ok(t);
        }
    }
}
