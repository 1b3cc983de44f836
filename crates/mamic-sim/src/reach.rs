//! Where the arm can take the grip point, and how the gripper must tilt to get there.
//!
//! Fetch's gripper points straight down wherever the arm can hold it so; near the edge of
//! that region MuJoCo's soft weld lets the gripper tilt, and the arm reaches on (to x 1.74
//! at table height on the push table, where a vertical gripper stops at 1.50:
//! docs/fidelity.md). We model the arm's reach as a sphere the wrist-flex joint must stay
//! in (centred at the shoulder, of the straight arm's length) and tilt the gripper about
//! a horizontal axis, its fingertips forward and its wrist back towards the robot, by the
//! least angle that brings the wrist inside. The IK then places the links on that pose.
use crate::arm_model::ArmModel;
use crate::kinematics;
use crate::scene::SceneParams;
use nalgebra::{Isometry3, Unit, UnitQuaternion, Vector3};

/// The gripper link's orientation when it points straight down: 90 degrees about y, so
/// that its x axis (the approach direction) points down, as Fetch's mocap quaternion
/// (1, 0, 1, 0) does.
pub fn vertical_gripper() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2)
}

/// The reach sphere of the wrist and the tilt rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reach {
    /// Centre and radius of the sphere the wrist-flex joint must stay in.
    pub center: Vector3<f64>,
    pub radius: f64,
    /// Distance from the wrist-flex joint to the grip point along the gripper.
    pub wrist_to_grip: f64,
    /// The most the gripper tilts from vertical (rad).
    pub max_tilt: f64,
}

/// The most the gripper tilts. Beyond about 60 degrees the fingers of a gripper at table
/// height would meet the table before the grip point reaches it; the box of the
/// workspace stops the grip point well before that tilt is needed on every table.
pub const MAX_TILT: f64 = 1.0;

impl Reach {
    pub fn for_scene(arm: &ArmModel, params: &SceneParams) -> Self {
        let b = params.base_position();
        let base = Isometry3::translation(b[0], b[1], b[2]);
        // Straight arm (all joints 0): the pan, lift and wrist-flex joint positions give it.
        let q0 = vec![0.0; arm.dof()];
        let (frames, tip) = kinematics::forward(arm, &base, &q0);
        let pan = frames[0].translation.vector;
        let lift = frames[1].translation.vector;
        let wrist = frames[frames.len() - 2].translation.vector;
        let grip = tip.translation.vector + tip.rotation * arm.grip_site;
        let lift_offset = (lift - pan).xy().norm();
        Reach {
            center: Vector3::new(pan.x, pan.y, lift.z),
            radius: (wrist - lift).norm() + lift_offset - 0.01,
            wrist_to_grip: (grip - wrist).norm(),
            max_tilt: MAX_TILT,
        }
    }

    /// The horizontal direction from the shoulder to `p` (x when `p` is above it).
    fn outward(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let d = Vector3::new(p.x - self.center.x, p.y - self.center.y, 0.0);
        let n = d.norm();
        if n < 1e-9 {
            Vector3::x()
        } else {
            d / n
        }
    }

    /// The wrist's position for the grip point at `p` with the gripper tilted by `tilt`.
    fn wrist(&self, p: &Vector3<f64>, tilt: f64) -> Vector3<f64> {
        let up = Vector3::new(0.0, 0.0, tilt.cos()) - self.outward(p) * tilt.sin();
        p + up * self.wrist_to_grip
    }

    /// The least tilt (rad) that puts the wrist inside the sphere, or None if even the
    /// most tilt does not.
    ///
    /// With u = p - centre, rho its horizontal and zeta its vertical part, and h the wrist
    /// distance, |wrist - centre|^2 = |u|^2 + h^2 + 2h (zeta cos t - rho sin t); the bracket
    /// is A cos(t + phi) with A = |u|, phi = atan2(rho, zeta), so the sphere holds the wrist
    /// for t >= acos(k / A) - phi, k = (R^2 - |u|^2 - h^2) / 2h.
    pub fn tilt_for(&self, p: &Vector3<f64>) -> Option<f64> {
        let u = p - self.center;
        let h = self.wrist_to_grip;
        let (rho, zeta) = (u.xy().norm(), u.z);
        let a = u.norm();
        let k = (self.radius * self.radius - u.norm_squared() - h * h) / (2.0 * h);
        if a < 1e-9 || k >= a {
            return Some(0.0);
        }
        if k < -a {
            return None;
        }
        let tilt = ((k / a).acos() - rho.atan2(zeta)).max(0.0);
        // (The tolerance lets a point clamped onto the greatest tilt count as reached.)
        (tilt <= self.max_tilt + 1e-9).then_some(tilt.min(self.max_tilt))
    }

    /// The nearest point to `p` (along the line from the shoulder through its wrist) that
    /// the arm reaches with at most the greatest tilt.
    pub fn clamp(&self, p: Vector3<f64>) -> Vector3<f64> {
        if self.tilt_for(&p).is_some() {
            return p;
        }
        let wrist = self.wrist(&p, self.max_tilt);
        let d = wrist - self.center;
        self.center + d * (self.radius / d.norm()) - (wrist - p)
    }

    /// The gripper link's orientation with the grip point at `p` (inside the reach).
    pub fn gripper_orientation(&self, p: &Vector3<f64>) -> UnitQuaternion<f64> {
        let tilt = self.tilt_for(p).unwrap_or(self.max_tilt);
        if tilt == 0.0 {
            return vertical_gripper();
        }
        // Rotating about outward x z by +tilt turns the approach direction (down) outward.
        let axis = Unit::new_normalize(self.outward(p).cross(&Vector3::z()));
        UnitQuaternion::from_axis_angle(&axis, tilt) * vertical_gripper()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{SceneConfig, SceneKind};

    fn push_reach() -> Reach {
        let params = SceneParams::for_config(&SceneConfig::new(SceneKind::Push));
        Reach::for_scene(&ArmModel::fetch(), &params)
    }

    #[test]
    fn the_tilt_puts_the_wrist_on_the_sphere_and_no_further() {
        let reach = push_reach();
        for x in [1.3, 1.5, 1.6, 1.7] {
            let p = Vector3::new(x, 0.75, 0.42);
            let Some(tilt) = reach.tilt_for(&p) else {
                panic!("x {x} out of reach")
            };
            let d = (reach.wrist(&p, tilt) - reach.center).norm();
            if tilt > 0.0 {
                assert!((d - reach.radius).abs() < 1e-9, "x {x}: wrist at {d}");
            } else {
                assert!(d <= reach.radius, "x {x}: wrist at {d}");
            }
            // The orientation's approach axis (gripper x) is tilted by that angle from down.
            let approach = reach.gripper_orientation(&p) * Vector3::x();
            assert!((approach.z + tilt.cos()).abs() < 1e-9);
            assert!(approach.x >= -1e-12, "tilts towards the robot at x {x}");
        }
    }

    #[test]
    fn clamped_points_lie_at_the_edge_of_the_reach() {
        let reach = push_reach();
        let p = reach.clamp(Vector3::new(2.5, 0.75, 0.42));
        let tilt = reach.tilt_for(&p).expect("clamped into reach");
        assert!((tilt - reach.max_tilt).abs() < 1e-6, "tilt {tilt}");
    }

    /// Across the far half of the push and slide tables, at table height, out to where
    /// the workspace box stops the gripper (x = base + 1.05), the tilted pose the reach
    /// asks for is one the arm's IK reaches (the links stay on the gripper).
    #[test]
    fn the_arm_reaches_the_tilted_poses_at_table_height() {
        use crate::env::{FetchEnv, GoalEnv};
        use crate::kinematics::{solve, IkSettings};
        use nalgebra::Translation3;
        for kind in [SceneKind::Push, SceneKind::Slide] {
            let mut env = FetchEnv::new(SceneConfig::new(kind));
            env.reset(Some(0));
            let arm = ArmModel::fetch();
            let params = SceneParams::for_config(&SceneConfig::new(kind));
            let reach = Reach::for_scene(&arm, &params);
            let (base, rest) = (*env.world().base(), env.world().joint_angles().to_vec());
            let z = params.table.top() + arm.fingertip_past_grip();
            let far = params.base_position()[0] + 1.05;
            let settings = IkSettings {
                max_iterations: 300,
                ..IkSettings::default()
            };
            let mut most_tilt: f64 = 0.0;
            for y in [0.45, 0.6, 0.75, 0.9, 1.05] {
                for i in 0..=20 {
                    let x = far - 0.4 + 0.02 * i as f64;
                    let p = reach.clamp(Vector3::new(x, y, z));
                    let rotation = reach.gripper_orientation(&p);
                    most_tilt = most_tilt.max(reach.tilt_for(&p).unwrap());
                    let link = Translation3::from(p - rotation * arm.grip_site);
                    let mut q = rest.clone();
                    let err = solve(
                        &arm,
                        &base,
                        &Isometry3::from_parts(link, rotation),
                        &mut q,
                        &rest,
                        &settings,
                    );
                    assert!(err < 0.002, "{kind:?} at ({x:.3}, {y}): IK error {err} m");
                }
            }
            assert!(
                most_tilt > 0.5,
                "{kind:?}: the gripper hardly tilts ({most_tilt} rad)"
            );
        }
    }
}
