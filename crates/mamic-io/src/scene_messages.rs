//! A scene snapshot as Foxglove's well-known messages (the SDK's types, protobuf on the
//! wire), and [`SceneChannels`], the pair of channels a recording and a live view log them on.
//!
//! * `/scene` (`foxglove.SceneUpdate`): one `SceneEntity` per logical body. Shapes are
//!   grouped into bodies by the part of their name before the first `/`, so
//!   `arm/shoulder_pan_link/0` and `arm/elbow_link/0` both belong to the entity `arm`.
//! * `/tf` (`foxglove.FrameTransforms`): a transform `world -> <body>` per body, placed at
//!   the body's first shape. Entity primitives are posed relative to their body frame
//!   (and `frame_locked`), so a body's frame can be followed or plotted in Foxglove.

use std::sync::Arc;

use foxglove::messages::{
    scene_entity_deletion, Color, CubePrimitive, CylinderPrimitive, FrameTransform,
    FrameTransforms, Pose, Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate,
    SpherePrimitive, Timestamp, Vector3,
};
use foxglove::{Channel, Context};
use nalgebra::{Quaternion as NaQuaternion, UnitQuaternion, Vector3 as NaVector3};

use mamic_sim::snapshot::{SceneSnapshot, ShapeInstance, ShapeKind};

/// Topic of the `foxglove.SceneUpdate` messages.
pub const SCENE_TOPIC: &str = "/scene";
/// Topic of the `foxglove.FrameTransforms` messages.
pub const TF_TOPIC: &str = "/tf";
/// The fixed frame every body frame hangs off.
pub const WORLD_FRAME: &str = "world";

/// The `/scene` and `/tf` channels of one Foxglove context, and what the previous frame
/// showed (to delete bodies that disappear).
pub(crate) struct SceneChannels {
    scene: Channel<SceneUpdate>,
    transforms: Channel<FrameTransforms>,
    previous_entities: Vec<String>,
}

impl SceneChannels {
    pub(crate) fn new(context: &Arc<Context>) -> Self {
        Self {
            scene: context.channel_builder(SCENE_TOPIC).build(),
            transforms: context.channel_builder(TF_TOPIC).build(),
            previous_entities: Vec::new(),
        }
    }

    /// Whether any sink (a file, a subscribed live client) receives what is logged.
    #[cfg(feature = "live")]
    pub(crate) fn has_receivers(&self) -> bool {
        self.scene.has_sinks() || self.transforms.has_sinks()
    }

    /// Logs `snapshot` stamped `time_ns`: the transforms first, so that a player has the
    /// body frames when the entities arrive. An invalid snapshot (a non-finite number, a
    /// zero quaternion, a shape without a body name) logs nothing and says what is wrong.
    pub(crate) fn log(&mut self, snapshot: &SceneSnapshot, time_ns: u64) -> Result<(), String> {
        let frame = build(snapshot, time_ns, &self.previous_entities)?;
        self.transforms.log_with_time(&frame.transforms, time_ns);
        self.scene.log_with_time(&frame.scene, time_ns);
        self.previous_entities = frame.entity_ids;
        Ok(())
    }
}

/// The two messages of one frame, and the entity ids they contain.
struct Frame {
    scene: SceneUpdate,
    transforms: FrameTransforms,
    entity_ids: Vec<String>,
}

fn timestamp(ns: u64) -> Timestamp {
    // Seconds beyond u32 are the year 2106 for wall-clock stamps; episode times are small.
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

/// Builds the messages for `snapshot`; `previous_entities` are deleted unless present
/// again. Errors describe the offending shape.
fn build(
    snapshot: &SceneSnapshot,
    time_ns: u64,
    previous_entities: &[String],
) -> Result<Frame, String> {
    let stamp = Some(timestamp(time_ns));
    let mut entities = Vec::new();
    let mut transforms = Vec::new();
    for (body, shapes) in group_by_body(&snapshot.shapes)? {
        let anchor = Placement::of(shapes[0])?;
        transforms.push(FrameTransform {
            timestamp: stamp,
            parent_frame_id: WORLD_FRAME.to_string(),
            child_frame_id: body.to_string(),
            translation: Some(vector(anchor.position)),
            rotation: Some(quaternion(anchor.rotation)),
        });
        let mut entity = SceneEntity {
            timestamp: stamp,
            frame_id: body.to_string(),
            id: body.to_string(),
            // No lifetime: visible until the next frame replaces it (same id).
            lifetime: None,
            // Follow the body frame as /tf moves it, between scene updates too.
            frame_locked: true,
            ..Default::default()
        };
        for shape in shapes {
            add_primitives(&mut entity, shape, anchor.relative(&Placement::of(shape)?));
        }
        entities.push(entity);
    }
    let entity_ids: Vec<String> = entities.iter().map(|e| e.id.clone()).collect();
    let deletions = previous_entities
        .iter()
        .filter(|id| !entity_ids.contains(id))
        .map(|id| SceneEntityDeletion {
            timestamp: stamp,
            r#type: scene_entity_deletion::Type::MatchingId as i32,
            id: id.clone(),
        })
        .collect();
    Ok(Frame {
        scene: SceneUpdate {
            deletions,
            entities,
        },
        transforms: FrameTransforms { transforms },
        entity_ids,
    })
}

/// Groups shapes by the name part before the first '/', in order of first appearance.
fn group_by_body(shapes: &[ShapeInstance]) -> Result<Vec<(&str, Vec<&ShapeInstance>)>, String> {
    let mut bodies: Vec<(&str, Vec<&ShapeInstance>)> = Vec::new();
    for shape in shapes {
        let body = shape.name.split('/').next().unwrap_or_default();
        if body.is_empty() {
            return Err(format!(
                "shape {:?} has no body name before its first '/'",
                shape.name
            ));
        }
        match bodies.iter_mut().find(|(name, _)| *name == body) {
            Some((_, members)) => members.push(shape),
            None => bodies.push((body, vec![shape])),
        }
    }
    Ok(bodies)
}

/// A validated pose (in the world, or relative to a body's frame).
struct Placement {
    position: NaVector3<f32>,
    rotation: UnitQuaternion<f32>,
}

impl Placement {
    /// The shape's pose, after checking that every number of the shape is usable.
    fn of(shape: &ShapeInstance) -> Result<Self, String> {
        check_finite(shape)?;
        let [x, y, z, w] = shape.rotation;
        let rotation = UnitQuaternion::try_new(NaQuaternion::new(w, x, y, z), 1e-6)
            .ok_or_else(|| format!("shape {:?} has a zero rotation quaternion", shape.name))?;
        Ok(Self {
            position: NaVector3::from(shape.position),
            rotation,
        })
    }

    /// `world` expressed in the frame `self`.
    fn relative(&self, world: &Placement) -> Placement {
        let inverse = self.rotation.inverse();
        Placement {
            position: inverse * (world.position - self.position),
            rotation: inverse * world.rotation,
        }
    }

    /// This pose moved by `distance` along its own z axis.
    fn offset_along_z(&self, distance: f32) -> Placement {
        Placement {
            position: self.position + self.rotation * NaVector3::new(0.0, 0.0, distance),
            rotation: self.rotation,
        }
    }

    fn pose(&self) -> Option<Pose> {
        Some(Pose {
            position: Some(vector(self.position)),
            orientation: Some(quaternion(self.rotation)),
        })
    }
}

fn check_finite(shape: &ShapeInstance) -> Result<(), String> {
    let dimensions: Vec<f32> = shape.kind.lengths().iter().map(|&(_, v)| v).collect();
    let fields: [(&str, &[f32]); 4] = [
        ("position", &shape.position),
        ("rotation", &shape.rotation),
        ("color", &shape.color),
        ("size", &dimensions),
    ];
    for (field, values) in fields {
        if values.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "shape {:?} has a non-finite {field}: {values:?}",
                shape.name
            ));
        }
    }
    Ok(())
}

fn vector(v: NaVector3<f32>) -> Vector3 {
    let v = v.cast::<f64>();
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn quaternion(q: UnitQuaternion<f32>) -> Quaternion {
    Quaternion {
        x: q.i.into(),
        y: q.j.into(),
        z: q.k.into(),
        w: q.w.into(),
    }
}

/// Diameters or edge lengths along x, y and z.
fn size(x: f32, y: f32, z: f32) -> Option<Vector3> {
    Some(vector(NaVector3::new(x, y, z)))
}

/// Appends the Foxglove primitives that draw `shape` at `placement` (in the body frame).
fn add_primitives(entity: &mut SceneEntity, shape: &ShapeInstance, placement: Placement) {
    let [r, g, b, a] = shape.color.map(f64::from);
    let color = Some(Color { r, g, b, a });
    let sphere = |at: &Placement, radius: f32| SpherePrimitive {
        pose: at.pose(),
        size: size(2.0 * radius, 2.0 * radius, 2.0 * radius),
        color,
    };
    let cylinder = |radius: f32, half_height: f32| CylinderPrimitive {
        pose: placement.pose(),
        // The bounding box; the flat faces are perpendicular to z.
        size: size(2.0 * radius, 2.0 * radius, 2.0 * half_height),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color,
    };
    match shape.kind {
        ShapeKind::Box {
            half_extents: [x, y, z],
        } => entity.cubes.push(CubePrimitive {
            pose: placement.pose(),
            size: size(2.0 * x, 2.0 * y, 2.0 * z),
            color,
        }),
        ShapeKind::Sphere { radius } => entity.spheres.push(sphere(&placement, radius)),
        ShapeKind::Cylinder {
            radius,
            half_height,
        } => entity.cylinders.push(cylinder(radius, half_height)),
        ShapeKind::Capsule {
            radius,
            half_height,
        } => {
            // Foxglove has no capsule: a cylinder plus a sphere on each end cap.
            for end in [-half_height, half_height] {
                let cap = placement.offset_along_z(end);
                entity.spheres.push(sphere(&cap, radius));
            }
            entity.cylinders.push(cylinder(radius, half_height));
        }
    }
}
