//! Forward and inverse kinematics of the arm chain (f64, nalgebra).
//!
//! The gripper is driven in Cartesian space like Fetch's mocap; these routines place
//! the arm's links so that the gripper link sits where the physics put the gripper.
//! IK is damped least squares on position and orientation, warm-started from the
//! previous solution, with a null-space pull towards a rest posture so that the
//! redundant (7th) degree of freedom stays put (elbow up, away from the table).
use crate::arm_model::ArmModel;
use nalgebra::{Isometry3, Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

/// World poses of every chain link and of the gripper link for joint positions `q`.
pub fn forward(
    arm: &ArmModel,
    base: &Isometry3<f64>,
    q: &[f64],
) -> (Vec<Isometry3<f64>>, Isometry3<f64>) {
    let mut links = Vec::with_capacity(arm.chain.len());
    let tip = forward_into(arm, base, q, &mut links);
    (links, tip)
}

/// [`forward`] into a caller's buffer (the IK runs it every iteration); returns the
/// gripper link's pose.
fn forward_into(
    arm: &ArmModel,
    base: &Isometry3<f64>,
    q: &[f64],
    links: &mut Vec<Isometry3<f64>>,
) -> Isometry3<f64> {
    links.clear();
    let mut frame = *base;
    for (joint, &angle) in arm.chain.iter().zip(q) {
        let rot =
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(joint.axis), angle);
        frame = frame * joint.origin * Isometry3::from_parts(Translation3::identity(), rot);
        links.push(frame);
    }
    frame * arm.gripper_offset
}

/// Settings of the IK solver.
#[derive(Clone, Copy, Debug)]
pub struct IkSettings {
    pub max_iterations: usize,
    /// Stop when the position error (m) and orientation error (rad) are both below this.
    pub tolerance: f64,
    /// Damping of the least-squares step (m).
    pub damping: f64,
    /// Gain of the null-space pull towards the rest posture, per iteration.
    pub rest_gain: f64,
}

impl Default for IkSettings {
    fn default() -> Self {
        IkSettings {
            max_iterations: 30,
            tolerance: 1e-5,
            damping: 0.02,
            rest_gain: 0.1,
        }
    }
}

/// Position error (m) above which a solve is retried without the pull to the rest posture.
const RETRY_WITHOUT_REST: f64 = 1e-3;

/// Moves `q` so that the gripper link reaches `target` (position and orientation).
/// Returns the remaining position error in metres.
///
/// Near a joint limit the pull towards the rest posture can hold the solution at the
/// limit short of the target (high above the table close to the robot, the shoulder
/// lift stops at 70 degrees up and the elbow cannot swing out); the arm's links then
/// sit centimetres away from the gripper and hit what it holds. So a solve that stays
/// short of the target with a joint at its limit is continued without the pull, which
/// finds the other posture (upper arm rolled sideways) where one exists.
pub fn solve(
    arm: &ArmModel,
    base: &Isometry3<f64>,
    target: &Isometry3<f64>,
    q: &mut [f64],
    rest: &[f64],
    settings: &IkSettings,
) -> f64 {
    let n = arm.chain.len();
    let mut links = Vec::with_capacity(n);
    // The Jacobian, column by column (6 x n, one column per joint), and the pull
    // towards the rest posture.
    let mut jac = vec![Vector6::<f64>::zeros(); n];
    let mut pull = vec![0.0; n];
    let mut pos_err = f64::INFINITY;
    for rest_gain in [settings.rest_gain, 0.0] {
        for _ in 0..settings.max_iterations {
            let tip = forward_into(arm, base, q, &mut links);
            let dp = target.translation.vector - tip.translation.vector;
            let dr = orientation_error(&tip.rotation, &target.rotation);
            pos_err = dp.norm();
            if pos_err < settings.tolerance && dr.norm() < settings.tolerance {
                break;
            }
            let err = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
            // Damped least squares with the rest pull k (rest - q) in the null space:
            //   dq = J+ e + (I - J+ J) pull,  J+ = J^T (J J^T + lambda^2 I)^-1
            //      = J^T (J J^T + lambda^2 I)^-1 (e - J pull) + pull,
            // one 6 x 6 Cholesky solve instead of an inverse and n x n products.
            let mut jjt = Matrix6::identity() * (settings.damping * settings.damping);
            let mut j_pull = Vector6::zeros();
            for i in 0..n {
                let axis = links[i].rotation * arm.chain[i].axis;
                let lin = axis.cross(&(tip.translation.vector - links[i].translation.vector));
                jac[i] = Vector6::new(lin.x, lin.y, lin.z, axis.x, axis.y, axis.z);
                pull[i] = rest_gain * (rest[i] - q[i]);
                jjt.ger(1.0, &jac[i], &jac[i], 1.0);
                j_pull += jac[i] * pull[i];
            }
            let Some(cholesky) = jjt.cholesky() else {
                break;
            };
            let y = cholesky.solve(&(err - j_pull));
            for (i, joint) in arm.chain.iter().enumerate() {
                q[i] = (q[i] + jac[i].dot(&y) + pull[i]).clamp(joint.lower, joint.upper);
            }
        }
        // Retry only where the pull is what holds the arm back: a joint pressed against
        // its limit. Short of the target with no joint at a limit, the target is out of
        // reach (as it often is at the slide table's far end) and a retry would not help.
        let at_limit = arm
            .chain
            .iter()
            .zip(q.iter())
            .any(|(joint, &angle)| angle <= joint.lower || angle >= joint.upper);
        if pos_err <= RETRY_WITHOUT_REST || rest_gain == 0.0 || !at_limit {
            break;
        }
    }
    pos_err
}

/// Rotation vector taking `current` to `target` (small-angle orientation error).
fn orientation_error(current: &UnitQuaternion<f64>, target: &UnitQuaternion<f64>) -> Vector3<f64> {
    let rc: Matrix3<f64> = current.to_rotation_matrix().into_inner();
    let rt: Matrix3<f64> = target.to_rotation_matrix().into_inner();
    let mut e = Vector3::zeros();
    for k in 0..3 {
        e += rc.column(k).cross(&rt.column(k));
    }
    e * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{FetchEnv, GoalEnv};
    use crate::scene::{SceneConfig, SceneKind};

    /// High above the table close to the robot (where the receptor expert lifts its
    /// block), the rest-posture pull alone stops short at the shoulder lift's limit;
    /// the retry without it reaches the target with the upper arm rolled sideways.
    #[test]
    fn reaches_high_targets_near_the_robot_with_the_upper_arm_rolled() {
        let mut env = FetchEnv::new(SceneConfig::new(SceneKind::PickAndPlace));
        env.reset(Some(0));
        let (arm, base) = (ArmModel::fetch(), *env.world().base());
        let rest = env.world().joint_angles().to_vec();
        let target = Isometry3::from_parts(
            Translation3::new(1.216, 0.834, 0.756),
            crate::reach::vertical_gripper(),
        );
        // As many iterations as a reset's solve gets (steps warm-start 30 at a time).
        let settings = IkSettings {
            max_iterations: 300,
            ..IkSettings::default()
        };
        let mut q = rest.clone();
        let err = solve(&arm, &base, &target, &mut q, &rest, &settings);
        assert!(err < 1e-4, "position error {err} m");
        assert!(
            (q[2] - rest[2]).abs() > 0.5,
            "upper arm roll {} (rest {}): the pull alone reaches this?",
            q[2],
            rest[2]
        );
        for (joint, angle) in arm.chain.iter().zip(&q) {
            assert!(
                (joint.lower..=joint.upper).contains(angle),
                "joint {} at {angle}",
                joint.link_name
            );
        }
    }
}
