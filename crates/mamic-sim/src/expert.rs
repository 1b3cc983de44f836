//! Scripted experts: proportional controllers on the observation, one per scene.
//!
//! They read only what a policy sees (the observation dict), so their trajectories are
//! honest state-only demonstrations for the macro curriculum.
use crate::env::{FetchEnv, GoalEnv, GoalObs, MAX_EPISODE_STEPS};
use crate::error::Result;
use crate::scene::SceneKind;
use crate::trajectory::Trajectory;
use crate::world::ENV_DT;

/// Speed of the gripper at |a| = 1 in steady motion (m/s): 0.032 m per 0.04 s step.
const FULL_SPEED: f64 = 0.8;
/// Gain from position error (m) to action.
const GAIN: f64 = 20.0;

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
        SceneKind::Slide | SceneKind::SlideHard | SceneKind::SlideFar => {
            Box::new(SlideExpert::default())
        }
        SceneKind::PickAndPlace => Box::new(PickExpert::default()),
        SceneKind::Receptor => Box::new(PickExpert {
            via_receptor: true,
            ..PickExpert::default()
        }),
    }
}

type V3 = nalgebra::Vector3<f64>;

fn xy_dist(a: V3, b: V3) -> f64 {
    (a.x - b.x).hypot(a.y - b.y)
}
/// The first three numbers of `s` (a position in an observation).
fn v3(s: &[f64]) -> V3 {
    V3::new(s[0], s[1], s[2])
}

/// Proportional move towards `target`, clipped per axis.
fn toward(grip: V3, target: V3, gripper: f64) -> [f64; 4] {
    let d = target - grip;
    [
        (d[0] * GAIN).clamp(-1.0, 1.0),
        (d[1] * GAIN).clamp(-1.0, 1.0),
        (d[2] * GAIN).clamp(-1.0, 1.0),
        gripper,
    ]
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
        toward(v3(&obs.observation), V3::from(obs.desired_goal), -1.0)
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

impl Expert for PushExpert {
    fn act(&mut self, obs: &GoalObs) -> [f64; 4] {
        let o = &obs.observation;
        let grip = v3(o);
        let obj = v3(&o[3..]);
        let yaw = o[13];
        let goal = V3::from(obs.desired_goal);
        let to_goal = [goal[0] - obj[0], goal[1] - obj[1]];
        let dist = to_goal[0].hypot(to_goal[1]);
        let low = obj[2] - 0.01;
        let high = obj[2] + 0.06;
        if dist < 0.01 {
            return toward(grip, V3::new(grip[0], grip[1], high), -1.0);
        }
        // The arm reaches behind every block of the push scenes, the gripper tilting at
        // the far edge (reach.rs): the push line is always the line to the goal.
        let dir = [to_goal[0] / dist, to_goal[1] / dist];
        let standoff = push_standoff(dir, yaw);
        let behind = V3::new(obj[0] - dir[0] * standoff, obj[1] - dir[1] * standoff, low);
        // Lateral offset of the grip point from the push line, and how far behind it is.
        let rel = [grip[0] - obj[0], grip[1] - obj[1]];
        let along = rel[0] * dir[0] + rel[1] * dir[1];
        let lateral = (rel[0] * dir[1] - rel[1] * dir[0]).abs();
        let in_line =
            lateral < 0.012 && along < -0.02 && along > -standoff - 0.03 && grip[2] < obj[2] + 0.02;
        if in_line {
            // Push: aim past the object's centre, towards the point that puts it on the goal.
            let s = standoff - 0.01;
            let push_to = V3::new(goal[0] - dir[0] * s, goal[1] - dir[1] * s, low);
            let lat_fix = [obj[0] - dir[0] * (-along), obj[1] - dir[1] * (-along)];
            let mut a = toward(grip, push_to, -1.0);
            let x = (push_to[0] - grip[0] + lat_fix[0] - grip[0]) * GAIN;
            let y = (push_to[1] - grip[1] + lat_fix[1] - grip[1]) * GAIN;
            // Scaled as a whole, not clipped per axis: a clipped push runs at 45 degrees
            // off its line, and the block (which slides along the pusher) is lost.
            let peak = x.abs().max(y.abs()).max(1.0);
            (a[0], a[1]) = (x / peak, y / peak);
            return a;
        }
        let near_object = xy_dist(grip, obj) < standoff + 0.025;
        if near_object && grip[2] < high - 0.02 && xy_dist(grip, behind) > 0.015 {
            // Too close and too low to move sideways without knocking it: rise first.
            return toward(grip, V3::new(grip[0], grip[1], high), -1.0);
        }
        if xy_dist(grip, behind) > 0.008 {
            // Travel at the safe height above the block: higher, the arm reaches less far.
            return toward(grip, V3::new(behind[0], behind[1], high), -1.0);
        }
        toward(grip, behind, -1.0)
    }
}

/// Slides the puck to the goal: gets behind it on the line to the goal, pushes it in
/// contact (fingers grip the puck's side by friction, so it goes where the grip goes)
/// while steering the grip back onto the line, and brakes once the puck moves fast
/// enough to coast the rest of the way. If the puck comes to rest short and within
/// reach, it starts over.
#[derive(Default)]
struct SlideExpert {
    phase: SlidePhase,
    /// How far (rad) the grip's motion is turned from the line to the goal: the puck
    /// slips along the fingertips' flat face, so it moves closer to the face's normal
    /// than the grip does; this offset is learnt during the push from its velocity.
    steer: f64,
    /// Steps since the reset: the stroke aims at where the puck is when the episode ends.
    steps: usize,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
enum SlidePhase {
    #[default]
    Approach,
    Push,
    Released,
}

/// Puck radius.
const PUCK_RADIUS: f64 = 0.025;
/// Gap between fingertips and puck at the start of the push.
const SLIDE_GAP: f64 = 0.003;
/// Where the stroke must end: a circle about the shoulder (base at x = 0.337) inside
/// which the gripper still points straight down. Beyond it the gripper tilts (reach.rs)
/// and its fingertips meet the puck at an angle; letting the stroke run on to the edge
/// of the reach (radius 0.85-1.0) changed the three slide scenes' success by -0.03 to
/// +0.04 (seeds 0-199), so the stroke keeps to the vertical region.
const SLIDE_REACH_CENTER: [f64; 2] = [0.3696, 0.7441];
const SLIDE_STROKE_END_RADIUS: f64 = 0.77;
/// Gain of the steering offset per step, per radian of missed direction, and its limit.
const STEER_GAIN: f64 = 1.0;
const MAX_STEER: f64 = 0.6;
/// Gain from the grip's error off its contact point to action, and how far into the
/// puck the contact point is pressed.
const CONTACT_GAIN: f64 = 20.0;
const SLIDE_PRESS: f64 = 0.003;
/// Largest increase of the grip's speed over the puck's per step (m/s).
const SLIDE_SPEED_STEP: f64 = 0.25;
/// Angle-ish (direction component) below which the contact slides from the corner
/// towards the middle of the fingertips' face.
const CORNER_BLEND: f64 = 0.15;

/// Puck velocity (m/s, xy) from the observation: (v_obj - v_grip) dt + v_grip dt.
fn puck_velocity(o: &[f64]) -> [f64; 2] {
    [
        (o[14] + o[20]) / crate::world::ENV_DT,
        (o[15] + o[21]) / crate::world::ENV_DT,
    ]
}

/// The speed at which the puck, left alone, has coasted `dist` when the episode ends in
/// `seconds` (the puck slides on at a creep rather than stopping: see `world::puck`).
fn coasting_speed(dist: f64, seconds: f64) -> f64 {
    if dist <= 0.0 {
        return 0.0;
    }
    // Bisection: the distance grows with the speed.
    let (mut lo, mut hi) = (0.0, 3.0);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if crate::world::puck::coast_distance(mid, seconds) < dist {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// Where the grip point must be, relative to the puck's centre, for the fingertips to
/// touch it so that it is pushed along `dir`: the contact normal must point along
/// `dir`, and on the fingertips' box only a corner has oblique normals, so the corner
/// facing `dir` touches the puck (blended into the face's middle near an axis).
fn puck_contact_offset(dir: [f64; 2]) -> [f64; 2] {
    let corner = |d: f64, half: f64| half * (d / CORNER_BLEND).clamp(-1.0, 1.0);
    [
        -PUCK_RADIUS * dir[0] - corner(dir[0], FINGERTIP_HALF[0]),
        -PUCK_RADIUS * dir[1] - corner(dir[1], FINGERTIP_HALF[1]),
    ]
}

impl SlideExpert {
    fn approach(&mut self, grip: V3, puck: V3, dir: [f64; 2], low: f64, high: f64) -> [f64; 4] {
        let c = puck_contact_offset(dir);
        let start = V3::new(
            puck[0] + c[0] - dir[0] * SLIDE_GAP,
            puck[1] + c[1] - dir[1] * SLIDE_GAP,
            low,
        );
        let off = xy_dist(grip, start);
        if off < 0.006 && grip[2] < puck[2] + 0.005 {
            self.phase = SlidePhase::Push;
        }
        if xy_dist(grip, puck) < 0.08 && grip[2] < high - 0.02 && off > 0.01 {
            // Low beside the puck: rise before moving, so as not to knock it.
            return toward(grip, V3::new(grip[0], grip[1], high), -1.0);
        }
        if off > 0.006 {
            return toward(grip, V3::new(start[0], start[1], high), -1.0);
        }
        toward(grip, start, -1.0)
    }

    fn push(
        &mut self,
        o: &[f64],
        grip: V3,
        puck: V3,
        dir: [f64; 2],
        dist: f64,
        low: f64,
    ) -> [f64; 4] {
        let v = puck_velocity(o);
        let v_along = v[0] * dir[0] + v[1] * dir[1];
        let seconds_left = MAX_EPISODE_STEPS.saturating_sub(self.steps) as f64 * ENV_DT;
        let needed = coasting_speed(dist - 0.01, seconds_left);
        let from_center = (grip[0] - SLIDE_REACH_CENTER[0]).hypot(grip[1] - SLIDE_REACH_CENTER[1]);
        if v_along >= needed || from_center > SLIDE_STROKE_END_RADIUS {
            self.phase = SlidePhase::Released;
            return [0.0, 0.0, 0.0, -1.0];
        }
        if v[0].hypot(v[1]) > 0.1 {
            // Turn the grip's motion by the angle the puck's motion misses the goal line by.
            let miss = (dir[1] * v[0] - dir[0] * v[1]).atan2(dir[0] * v[0] + dir[1] * v[1]);
            self.steer = (self.steer + STEER_GAIN * miss).clamp(-MAX_STEER, MAX_STEER);
        }
        // Move at the needed speed, and hold the contact point (pressed in a little).
        let c = puck_contact_offset(dir);
        let contact = [
            puck[0] + c[0] + dir[0] * SLIDE_PRESS,
            puck[1] + c[1] + dir[1] * SLIDE_PRESS,
        ];
        // Speed up gradually: a jolt makes the puck bounce off ahead, faster than the grip.
        let speed = needed.min(v_along.max(0.0) + SLIDE_SPEED_STEP);
        let mut a = velocity_action(grip, rotate(dir, self.steer), speed, low);
        // Only sideways: along the line, the speed alone sets how hard the puck is pushed.
        let err = [contact[0] - grip[0], contact[1] - grip[1]];
        let side = [-dir[1], dir[0]];
        let lateral = err[0] * side[0] + err[1] * side[1];
        a[0] = (a[0] + side[0] * lateral * CONTACT_GAIN).clamp(-1.0, 1.0);
        a[1] = (a[1] + side[1] * lateral * CONTACT_GAIN).clamp(-1.0, 1.0);
        a
    }
}

impl Expert for SlideExpert {
    fn reset(&mut self) {
        *self = SlideExpert::default();
    }
    fn act(&mut self, obs: &GoalObs) -> [f64; 4] {
        let o = &obs.observation;
        let grip = v3(o);
        let puck = v3(&o[3..]);
        let goal = V3::from(obs.desired_goal);
        let to_goal = [goal[0] - puck[0], goal[1] - puck[1]];
        let action = self.act_towards(o, grip, puck, to_goal);
        self.steps += 1;
        action
    }
}

impl SlideExpert {
    fn act_towards(&mut self, o: &[f64], grip: V3, puck: V3, to_goal: [f64; 2]) -> [f64; 4] {
        let dist = to_goal[0].hypot(to_goal[1]);
        let dir = if dist > 1e-6 {
            [to_goal[0] / dist, to_goal[1] / dist]
        } else {
            [1.0, 0.0]
        };
        let low = puck[2] - 0.005;
        let high = puck[2] + 0.07;
        match self.phase {
            SlidePhase::Approach => {
                self.steer = 0.0;
                self.approach(grip, puck, dir, low, high)
            }
            SlidePhase::Push => self.push(o, grip, puck, dir, dist, low),
            SlidePhase::Released => {
                let v = puck_velocity(o);
                // Creeping counts as at rest: the puck slides on slowly rather than stopping.
                let at_rest = v[0].hypot(v[1]) < crate::world::puck::CREEP_SPEED as f64;
                if at_rest && dist > 0.03 {
                    self.phase = SlidePhase::Approach;
                }
                [0.0, 0.0, ((high - grip[2]) * GAIN).clamp(-1.0, 1.0), -1.0]
            }
        }
    }
}

/// Baselines' scripted pick-and-place (FETCH_SPEC §2.6), as a small state machine:
/// open above the object, descend, close, then carry (through the receptor first when
/// asked); if the object is lost, start over.
#[derive(Default)]
struct PickExpert {
    via_receptor: bool,
    /// Receptor: the block has been brought to the receptor's centre (it activates on
    /// entering the receptor's rim; the expert still goes to the centre, so that the
    /// demonstrations pass through the receptor, not its edge).
    at_receptor: bool,
    /// Steps left to hold the block still in the receptor.
    dwell: usize,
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
/// Steps the receptor expert holds the block still in the receptor.
const RECEPTOR_DWELL: usize = 2;
/// Largest upward action while carrying.
const CARRY_LIFT: f64 = 0.6;

impl Expert for PickExpert {
    fn reset(&mut self) {
        self.phase = PickPhase::Approach;
        self.at_receptor = false;
        self.dwell = 0;
    }
    fn act(&mut self, obs: &GoalObs) -> [f64; 4] {
        let o = &obs.observation;
        let grip = v3(o);
        let obj = v3(&o[3..]);
        // Held: between the fingers, which rest on its faces (a lost block lets them
        // close to 0). It may slip down a little in the grasp and still be carried.
        let fingers_on_block = o[9] + o[10] > 0.02;
        let held =
            fingers_on_block && xy_dist(grip, obj) < 0.025 && (grip[2] - obj[2]).abs() < 0.04;
        match self.phase {
            PickPhase::Approach => {
                let above = V3::new(obj[0], obj[1], obj[2] + 0.05);
                if xy_dist(grip, obj) < 0.008 && (grip[2] - above[2]).abs() < 0.02 {
                    self.phase = PickPhase::Descend;
                }
                if grip[2] < obj[2] + 0.04 && xy_dist(grip, obj) > 0.03 {
                    // Low and beside the object: rise before moving over it.
                    return toward(grip, V3::new(grip[0], grip[1], above[2]), 1.0);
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
                self.phase = if n + 1 >= CLOSE_STEPS {
                    PickPhase::Carry
                } else {
                    PickPhase::Close(n + 1)
                };
                [0.0, 0.0, 0.0, -1.0]
            }
            PickPhase::Carry => {
                if !held {
                    self.phase = PickPhase::Approach;
                    return toward(grip, V3::new(grip[0], grip[1], grip[2] + 0.05), 1.0);
                }
                if self.via_receptor && !self.at_receptor {
                    let site = V3::new(o[25], o[26], o[27] + 0.015);
                    self.at_receptor = o[28] >= 0.5 && xy_dist(obj, site) < 0.01;
                    if self.at_receptor {
                        self.dwell = RECEPTOR_DWELL;
                    }
                }
                if self.dwell > 0 {
                    // Hold the block still in the receptor before carrying it on, as one
                    // would to make sure it registers.
                    self.dwell -= 1;
                    return [0.0, 0.0, 0.0, -1.0];
                }
                let target = if self.via_receptor && !self.at_receptor {
                    // Into the receptor site, just above the table.
                    V3::new(o[25], o[26], o[27] + 0.015)
                } else {
                    V3::from(obs.desired_goal)
                };
                // Lift clear of the table before travelling sideways, and travel no lower
                // than that: aiming straight at a low target (the receptor, just above the
                // table) sank the block below the clearance on the way, and each lift
                // again made a staircase of spikes in the demonstrations' dense reward.
                let clear = self.table_height + 0.02;
                let far = xy_dist(obj, target) > 0.03;
                let waypoint = if far && obj[2] < clear - 0.005 && target[2] > obj[2] - 0.01 {
                    V3::new(obj[0], obj[1], clear + 0.01)
                } else if far {
                    V3::new(target[0], target[1], target[2].max(clear + 0.01))
                } else {
                    target
                };
                let offset = grip - obj;
                let mut a = toward(grip, waypoint + offset, -1.0);
                // Lift gently: at full speed the block slips down out of the grasp.
                a[2] = a[2].min(CARRY_LIFT);
                a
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
        dense_rewards: vec![crate::env::dense_reward(
            &obs.achieved_goal,
            &obs.desired_goal,
        )],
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
        t.dense_rewards.push(crate::env::dense_reward(
            &obs.achieved_goal,
            &obs.desired_goal,
        ));
        if step.truncated || step.terminated {
            return Ok(t);
        }
    }
}
