//! The arm as described by its URDF: the serial chain from the base to the gripper,
//! the two prismatic fingers, and each link's collision shapes.
//!
//! Parsing goes through urdf-rs (re-exported by rapier3d-urdf). We only read the
//! description here; the bodies are built in `world.rs`, because the arm is driven
//! like Fetch's mocap (the gripper follows a Cartesian target and the joints follow by
//! inverse kinematics), not by joint motors.
use crate::error::{Result, SimError};
use crate::snapshot::ShapeKind;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d_urdf::urdf_rs;
use std::path::{Path, PathBuf};

/// A collision shape fixed in a link's frame.
#[derive(Clone, Debug)]
pub struct LinkShape {
    /// Pose of the shape's centre in the link frame; the shape's axis (cylinder, capsule) is its local z.
    pub origin: Isometry3<f64>,
    pub kind: ShapeKind,
}

/// One revolute joint of the arm's chain and the link it moves.
#[derive(Clone, Debug)]
pub struct ChainJoint {
    pub joint_name: String,
    pub link_name: String,
    /// Pose of the joint frame in the parent link frame (fixed joints before it folded in).
    pub origin: Isometry3<f64>,
    /// Unit rotation axis in the joint frame.
    pub axis: Vector3<f64>,
    pub lower: f64,
    pub upper: f64,
    pub shapes: Vec<LinkShape>,
}

/// One prismatic finger hanging from the gripper link.
#[derive(Clone, Debug)]
pub struct FingerModel {
    pub joint_name: String,
    /// Finger frame in the gripper-link frame at joint position 0 (closed).
    pub origin: Isometry3<f64>,
    /// Opening direction in the gripper-link frame.
    pub axis: Vector3<f64>,
    pub lower: f64,
    pub upper: f64,
    pub mass: f64,
    pub shapes: Vec<LinkShape>,
}

/// The whole arm.
#[derive(Clone, Debug)]
pub struct ArmModel {
    /// Shapes rigidly attached to the base (base and torso), in the base frame.
    pub base_shapes: Vec<(String, LinkShape)>,
    pub chain: Vec<ChainJoint>,
    /// Gripper-link frame in the last chain link's frame.
    pub gripper_offset: Isometry3<f64>,
    pub gripper_shapes: Vec<LinkShape>,
    pub gripper_mass: f64,
    /// The grip point (Fetch's `robot0:grip` site) in the gripper-link frame.
    pub grip_site: Vector3<f64>,
    /// Right finger first, then left (Fetch's order in the observation).
    pub fingers: [FingerModel; 2],
}

const BASE_LINK: &str = "base_link";
const GRIPPER_LINK: &str = "gripper_link";
const GRIP_SITE_LINK: &str = "grip_site";

/// Where the shipped arm description lives.
pub fn default_urdf_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/fetch_arm.urdf")
}

/// The shipped arm description, embedded so that a built binary needs no asset files.
pub const DEFAULT_URDF: &str = include_str!("../../../assets/fetch_arm.urdf");

impl ArmModel {
    /// Loads an arm description from a URDF file.
    pub fn from_urdf_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::UrdfRead {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Self::from_urdf_str(&text, path)
    }

    /// The arm shipped in `assets/fetch_arm.urdf`.
    pub fn fetch() -> Self {
        Self::from_urdf_str(DEFAULT_URDF, &default_urdf_path())
            .expect("the shipped URDF is valid (checked by tests)")
    }

    /// Parses URDF text; `path` only names the source in errors.
    pub fn from_urdf_str(text: &str, path: &Path) -> Result<Self> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| SimError::UrdfRead {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Parser {
            robot: &robot,
            path,
        }
        .parse()
    }

    /// How far the fingertips reach past the grip point along the approach axis (m):
    /// the grip point's height above a surface the gripper rests on.
    pub fn fingertip_past_grip(&self) -> f64 {
        let reach = |s: &LinkShape, origin: &Isometry3<f64>| {
            let centre = (origin * s.origin).translation.vector.x;
            let half = match s.kind {
                ShapeKind::Box { half_extents } => half_extents[0] as f64,
                ShapeKind::Sphere { radius } => radius as f64,
                ShapeKind::Cylinder {
                    radius,
                    half_height,
                }
                | ShapeKind::Capsule {
                    radius,
                    half_height,
                } => (radius + half_height) as f64,
            };
            centre + half
        };
        self.fingers
            .iter()
            .flat_map(|f| f.shapes.iter().map(move |s| reach(s, &f.origin)))
            .fold(f64::NEG_INFINITY, f64::max)
            - self.grip_site.x
    }

    /// Number of arm degrees of freedom.
    pub fn dof(&self) -> usize {
        self.chain.len()
    }
}

struct Parser<'a> {
    robot: &'a urdf_rs::Robot,
    path: &'a Path,
}

impl Parser<'_> {
    fn invalid(&self, element: impl Into<String>, reason: impl Into<String>) -> SimError {
        SimError::UrdfInvalid {
            path: self.path.to_path_buf(),
            element: element.into(),
            reason: reason.into(),
        }
    }

    fn link(&self, name: &str) -> Result<&urdf_rs::Link> {
        self.robot
            .links
            .iter()
            .find(|l| l.name == name)
            .ok_or_else(|| self.invalid(format!("<link name=\"{name}\">"), "missing"))
    }

    fn child_joints(&self, parent: &str) -> Vec<&urdf_rs::Joint> {
        self.robot
            .joints
            .iter()
            .filter(|j| j.parent.link == parent)
            .collect()
    }

    fn shapes(&self, link: &urdf_rs::Link) -> Result<Vec<LinkShape>> {
        link.collision
            .iter()
            .map(|c| {
                let element = format!("<link name=\"{}\"><collision>", link.name);
                let kind =
                    match &c.geometry {
                        urdf_rs::Geometry::Box { size } => ShapeKind::Box {
                            half_extents: [
                                size[0] as f32 / 2.0,
                                size[1] as f32 / 2.0,
                                size[2] as f32 / 2.0,
                            ],
                        },
                        urdf_rs::Geometry::Cylinder { radius, length } => ShapeKind::Cylinder {
                            radius: *radius as f32,
                            half_height: *length as f32 / 2.0,
                        },
                        urdf_rs::Geometry::Capsule { radius, length } => ShapeKind::Capsule {
                            radius: *radius as f32,
                            half_height: *length as f32 / 2.0,
                        },
                        urdf_rs::Geometry::Sphere { radius } => ShapeKind::Sphere {
                            radius: *radius as f32,
                        },
                        urdf_rs::Geometry::Mesh { .. } => return Err(self.invalid(
                            element,
                            "mesh geometry is not supported; use box, cylinder, capsule or sphere",
                        )),
                    };
                if !kind.has_valid_lengths() {
                    return Err(self.invalid(element, "shape dimensions must be positive"));
                }
                Ok(LinkShape {
                    origin: pose(&c.origin),
                    kind,
                })
            })
            .collect()
    }

    fn mass(&self, link: &urdf_rs::Link) -> Result<f64> {
        let mass = link.inertial.mass.value;
        if mass.is_finite() && mass > 0.0 {
            Ok(mass)
        } else {
            Err(self.invalid(
                format!("<link name=\"{}\"><inertial><mass>", link.name),
                format!("mass must be positive, got {mass}"),
            ))
        }
    }

    fn parse(&self) -> Result<ArmModel> {
        let base = self.link(BASE_LINK)?;
        let mut base_shapes: Vec<(String, LinkShape)> = self
            .shapes(base)?
            .into_iter()
            .map(|s| (BASE_LINK.to_string(), s))
            .collect();

        // Walk the serial chain: fixed joints fold into the next origin, revolute joints are DoFs.
        let mut chain: Vec<ChainJoint> = Vec::new();
        let mut pending = Isometry3::identity();
        let mut current = BASE_LINK.to_string();
        while current != GRIPPER_LINK {
            let joints = self.child_joints(&current);
            let joint = match joints.as_slice() {
                [j] => *j,
                [] => {
                    return Err(self.invalid(
                        format!("<link name=\"{current}\">"),
                        format!("the chain from {BASE_LINK} never reaches {GRIPPER_LINK}"),
                    ))
                }
                _ => {
                    return Err(self.invalid(
                        format!("<link name=\"{current}\">"),
                        "the arm must be a serial chain: more than one child joint",
                    ))
                }
            };
            let element = format!("<joint name=\"{}\">", joint.name);
            let child = self.link(&joint.child.link)?;
            let origin = pending * pose(&joint.origin);
            match joint.joint_type {
                urdf_rs::JointType::Fixed => {
                    pending = origin;
                    if chain.is_empty() {
                        // Still on the base: the torso's shapes ride with the base.
                        for s in self.shapes(child)? {
                            base_shapes.push((
                                child.name.clone(),
                                LinkShape {
                                    origin: origin * s.origin,
                                    kind: s.kind,
                                },
                            ));
                        }
                    } else if child.name != GRIPPER_LINK && !child.collision.is_empty() {
                        return Err(self.invalid(element, format!("a fixed link with collision shapes inside the arm chain is not supported (the chain must end at {GRIPPER_LINK})")));
                    }
                }
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let axis =
                        Vector3::new(joint.axis.xyz[0], joint.axis.xyz[1], joint.axis.xyz[2]);
                    if axis.norm() < 1e-9 {
                        return Err(self.invalid(element, "joint axis is zero"));
                    }
                    let (lower, upper) =
                        if matches!(joint.joint_type, urdf_rs::JointType::Continuous) {
                            (-std::f64::consts::TAU, std::f64::consts::TAU)
                        } else {
                            (joint.limit.lower, joint.limit.upper)
                        };
                    if !(lower < upper) {
                        return Err(self.invalid(
                            format!("{element}<limit>"),
                            format!("lower {lower} must be below upper {upper}"),
                        ));
                    }
                    chain.push(ChainJoint {
                        joint_name: joint.name.clone(),
                        link_name: child.name.clone(),
                        origin,
                        axis: axis.normalize(),
                        lower,
                        upper,
                        shapes: self.shapes(child)?,
                    });
                    pending = Isometry3::identity();
                }
                _ => {
                    return Err(self.invalid(
                        element,
                        "arm chain joints must be revolute, continuous or fixed",
                    ))
                }
            }
            current = child.name.clone();
        }
        if chain.len() < 6 {
            return Err(self.invalid(
                format!("<link name=\"{GRIPPER_LINK}\">"),
                format!(
                    "the arm needs at least 6 revolute joints to hold the gripper's pose, found {}",
                    chain.len()
                ),
            ));
        }
        let gripper = self.link(GRIPPER_LINK)?;
        let grip_joint = self
            .child_joints(GRIPPER_LINK)
            .into_iter()
            .find(|j| j.child.link == GRIP_SITE_LINK)
            .ok_or_else(|| {
                self.invalid(
                    format!("<link name=\"{GRIP_SITE_LINK}\">"),
                    format!("missing, or not attached to {GRIPPER_LINK} by a joint"),
                )
            })?;
        let fingers: Vec<FingerModel> = self
            .child_joints(GRIPPER_LINK)
            .into_iter()
            .filter(|j| matches!(j.joint_type, urdf_rs::JointType::Prismatic))
            .map(|j| {
                let link = self.link(&j.child.link)?;
                let axis = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
                if axis.norm() < 1e-9 {
                    return Err(
                        self.invalid(format!("<joint name=\"{}\">", j.name), "joint axis is zero")
                    );
                }
                if !(j.limit.lower < j.limit.upper) {
                    return Err(self.invalid(
                        format!("<joint name=\"{}\"><limit>", j.name),
                        "lower must be below upper",
                    ));
                }
                Ok(FingerModel {
                    joint_name: j.name.clone(),
                    origin: pose(&j.origin),
                    axis: axis.normalize(),
                    lower: j.limit.lower,
                    upper: j.limit.upper,
                    mass: self.mass(link)?,
                    shapes: self.shapes(link)?,
                })
            })
            .collect::<Result<_>>()?;
        let fingers: [FingerModel; 2] = fingers.try_into().map_err(|f: Vec<FingerModel>| {
            self.invalid(
                format!("<link name=\"{GRIPPER_LINK}\">"),
                format!(
                    "expected exactly 2 prismatic finger joints, found {}",
                    f.len()
                ),
            )
        })?;
        for f in &fingers {
            if f.shapes.is_empty() {
                return Err(self.invalid(
                    format!("<joint name=\"{}\">", f.joint_name),
                    "finger link has no collision shape",
                ));
            }
        }
        Ok(ArmModel {
            base_shapes,
            chain,
            gripper_offset: pending,
            gripper_shapes: self.shapes(gripper)?,
            gripper_mass: self.mass(gripper)?,
            grip_site: pose(&grip_joint.origin).translation.vector,
            fingers,
        })
    }
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let rot = UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]);
    Isometry3::from_parts(Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]), rot)
}
