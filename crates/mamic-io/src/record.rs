//! Recording episodes as MCAP files that Foxglove's 3-D panel plays back.
//!
//! An [`EpisodeRecorder`] turns each [`SceneSnapshot`] into two JSON messages that use
//! Foxglove's well-known schemas:
//!
//! * `/scene` (`foxglove.SceneUpdate`): one `SceneEntity` per logical body. Shapes are
//!   grouped into bodies by the part of their name before the first `/`, so
//!   `arm/shoulder_pan_link/0` and `arm/elbow_link/0` both belong to the entity `arm`.
//! * `/tf` (`foxglove.FrameTransforms`): a transform `world -> <body>` per body, placed at
//!   the body's first shape. Entity primitives are posed relative to their body frame
//!   (and `frame_locked`), so a body's frame can be followed or plotted in Foxglove.
//!
//! Both messages carry `log_time = publish_time = snapshot.time` in nanoseconds.
//! Optional key/value pairs (e.g. the scene name) go into an MCAP metadata record named
//! [`EPISODE_METADATA_NAME`].
//!
//! Files are written atomically: everything goes to a temporary file next to the target,
//! which [`EpisodeRecorder::finish`] renames over it. A recorder dropped without `finish`
//! removes its temporary file and leaves whatever was at the target untouched.
//!
//! [`RecordError`] is shared with [`crate::demo_io`].

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{McapError, WriteOptions, Writer};
use nalgebra::{Quaternion as NaQuaternion, UnitQuaternion, Vector3 as NaVector3};

use mamic_sim::snapshot::{SceneSnapshot, ShapeInstance, ShapeKind};
use mamic_util::atomic::PendingFile;

/// Topic of the `foxglove.SceneUpdate` messages.
pub const SCENE_TOPIC: &str = "/scene";
/// Topic of the `foxglove.FrameTransforms` messages.
pub const TF_TOPIC: &str = "/tf";
/// The fixed frame every body frame hangs off.
pub const WORLD_FRAME: &str = "world";
/// Name of the MCAP metadata record holding [`EpisodeRecorder::create_with_metadata`]'s pairs.
pub const EPISODE_METADATA_NAME: &str = "episode";

/// The MCAP well-known encodings used for every channel this crate writes.
pub(crate) const JSON_ENCODING: &str = "json";
pub(crate) const JSONSCHEMA_ENCODING: &str = "jsonschema";

/// Anything that can go wrong writing or reading an MCAP file. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file system refused: opening, writing, renaming, ...
    #[error("{}: could not {action}: {cause}", .path.display())]
    Io {
        path: PathBuf,
        action: &'static str,
        cause: io::Error,
    },
    /// The MCAP writer failed (usually an I/O error underneath).
    #[error("{}: writing MCAP failed: {}", .path.display(), describe_mcap_error(.cause))]
    McapWrite { path: PathBuf, cause: McapError },
    /// The file is not an MCAP file, or is damaged.
    #[error("{}: not a readable MCAP file: {}", .path.display(), describe_mcap_error(.cause))]
    McapRead { path: PathBuf, cause: McapError },
    /// The file is valid MCAP but its content is not what we expect (a missing channel,
    /// a malformed message, ...). `what` says which message and field.
    #[error("{}: {what}", .path.display())]
    Format { path: PathBuf, what: String },
    /// The data handed to a writer cannot be stored (e.g. a NaN, which JSON cannot hold).
    /// Nothing of the offending frame or demo has been written.
    #[error("{}: cannot write: {what}", .path.display())]
    InvalidInput { path: PathBuf, what: String },
}

/// `McapError::Io`'s own message hides the underlying error; spell it out.
fn describe_mcap_error(error: &McapError) -> String {
    match error {
        McapError::Io(inner) => format!("{error}: {inner}"),
        McapError::Parse(inner) => format!("{error}: {inner}"),
        other => other.to_string(),
    }
}

// ---------------------------------------------------------------------------------------
// Atomic MCAP output, shared with demo_io.
// ---------------------------------------------------------------------------------------

/// An MCAP writer on a temporary file that becomes `dest` only on [`McapOutput::commit`].
pub(crate) struct McapOutput {
    /// `None` only transiently, while `commit` or `drop` takes it apart.
    writer: Option<Writer<BufWriter<File>>>,
    /// The temporary file (removed when dropped uncommitted).
    pending: Option<PendingFile>,
    dest: PathBuf,
}

impl McapOutput {
    /// Opens a fresh temporary file in `dest`'s directory (same file system, so the final
    /// rename is atomic) and starts an MCAP stream in it.
    pub(crate) fn create(dest: &Path) -> Result<Self, RecordError> {
        let (pending, file) = PendingFile::create(dest).map_err(|cause| RecordError::Io {
            path: dest.to_path_buf(),
            action: "create a temporary file beside it",
            cause,
        })?;
        let options = WriteOptions::new()
            // One recorder per env is common: don't spawn a zstd thread pool for each.
            .compression_threads(0);
        // On an error, `pending` drops and removes the temporary file.
        let writer =
            options
                .create(BufWriter::new(file))
                .map_err(|cause| RecordError::McapWrite {
                    path: dest.to_path_buf(),
                    cause,
                })?;
        Ok(Self {
            writer: Some(writer),
            pending: Some(pending),
            dest: dest.to_path_buf(),
        })
    }

    /// The final path, for error messages.
    pub(crate) fn dest(&self) -> &Path {
        &self.dest
    }

    pub(crate) fn writer(&mut self) -> &mut Writer<BufWriter<File>> {
        self.writer
            .as_mut()
            .expect("the writer is only taken by commit or drop")
    }

    /// Wraps an MCAP error with the destination path.
    pub(crate) fn write_error(&self, cause: McapError) -> RecordError {
        RecordError::McapWrite {
            path: self.dest().to_path_buf(),
            cause,
        }
    }

    /// Adds a JSON channel with a JSON-schema schema, returning its channel id.
    pub(crate) fn add_json_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &serde_json::Value,
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16, RecordError> {
        let schema_bytes = serde_json::to_vec(schema).expect("a JSON value always serialises");
        let writer = self.writer();
        let added = writer
            .add_schema(schema_name, JSONSCHEMA_ENCODING, &schema_bytes)
            .and_then(|schema_id| writer.add_channel(schema_id, topic, JSON_ENCODING, metadata));
        added.map_err(|cause| self.write_error(cause))
    }

    /// Writes one message whose log and publish times are both `time_ns`.
    pub(crate) fn write_message(
        &mut self,
        channel_id: u16,
        sequence: u32,
        time_ns: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        let written = self.writer().write_to_known_channel(&header, data);
        written.map_err(|cause| self.write_error(cause))
    }

    /// Finishes the MCAP stream, flushes it to disk and renames it over `dest`.
    pub(crate) fn commit(mut self) -> Result<(), RecordError> {
        let mut writer = self.writer.take().expect("commit runs once");
        // On any error below, `self` drops and removes the temporary file.
        if let Err(cause) = writer.finish() {
            return Err(self.write_error(cause));
        }
        let file = writer
            .into_inner()
            .into_inner()
            .map_err(|e| self.io_error("flush", e.into_error()))?;
        let pending = self.pending.take().expect("commit runs once");
        pending
            .commit(file)
            .map_err(|e| self.io_error("sync and rename the finished file into place", e))
    }

    fn io_error(&self, action: &'static str, cause: io::Error) -> RecordError {
        RecordError::Io {
            path: self.dest().to_path_buf(),
            action,
            cause,
        }
    }
}

impl Drop for McapOutput {
    fn drop(&mut self) {
        if let Some(writer) = self.writer.take() {
            // `into_inner` skips the summary that `Writer`'s own Drop would write: the file
            // is about to be deleted anyway. Dropping the file closes it before `pending`
            // (dropped after this) removes it.
            drop(writer.into_inner());
        }
    }
}

/// Seconds to MCAP nanoseconds, or `None` if negative, non-finite or beyond u64.
pub(crate) fn seconds_to_ns(seconds: f64) -> Option<u64> {
    let ns = (seconds * 1e9).round();
    // 2^64 is exactly representable; anything at or above it does not fit. NaN fails too.
    (0.0..18_446_744_073_709_551_616.0)
        .contains(&ns)
        .then_some(ns as u64)
}

// ---------------------------------------------------------------------------------------
// The recorder.
// ---------------------------------------------------------------------------------------

/// Writes one episode, frame by frame, as an MCAP file for Foxglove's 3-D panel.
///
/// ```no_run
/// # use std::path::Path;
/// # use mamic_io::record::EpisodeRecorder;
/// # use mamic_sim::snapshot::SceneSnapshot;
/// # fn frames() -> Vec<SceneSnapshot> { vec![] }
/// let mut recorder = EpisodeRecorder::create_with_metadata(Path::new("push.mcap"), &[("scene", "push")])?;
/// for snapshot in frames() {
///     recorder.write_frame(&snapshot)?;
/// }
/// recorder.finish()?; // without this, nothing appears at push.mcap
/// # Ok::<(), mamic_io::record::RecordError>(())
/// ```
pub struct EpisodeRecorder {
    out: McapOutput,
    scene_channel: u16,
    tf_channel: u16,
    frames_written: u32,
    last_time_ns: Option<u64>,
    /// Entity ids of the previous frame, to delete bodies that have since disappeared.
    previous_entities: Vec<String>,
}

impl EpisodeRecorder {
    /// Starts recording to `path`, which appears (or is replaced) only on [`Self::finish`].
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        Self::create_with_metadata(path, &[])
    }

    /// Like [`Self::create`], and stores `metadata` (e.g. `("scene", "push")`, `("seed", "3")`)
    /// in an MCAP metadata record named [`EPISODE_METADATA_NAME`]. Later duplicates of a key win.
    pub fn create_with_metadata(
        path: &Path,
        metadata: &[(&str, &str)],
    ) -> Result<Self, RecordError> {
        let mut out = McapOutput::create(path)?;
        let no_metadata = BTreeMap::new();
        let scene_channel = out.add_json_channel(
            SCENE_TOPIC,
            "foxglove.SceneUpdate",
            &schema::scene_update(),
            &no_metadata,
        )?;
        let tf_channel = out.add_json_channel(
            TF_TOPIC,
            "foxglove.FrameTransforms",
            &schema::frame_transforms(),
            &no_metadata,
        )?;
        if !metadata.is_empty() {
            let record = Metadata {
                name: EPISODE_METADATA_NAME.to_string(),
                metadata: metadata
                    .iter()
                    .map(|&(k, v)| (k.to_string(), v.to_string()))
                    .collect(),
            };
            out.writer()
                .write_metadata(&record)
                .map_err(|cause| out.write_error(cause))?;
        }
        Ok(Self {
            out,
            scene_channel,
            tf_channel,
            frames_written: 0,
            last_time_ns: None,
            previous_entities: Vec::new(),
        })
    }

    /// The path the recording will have once finished.
    pub fn path(&self) -> &Path {
        self.out.dest()
    }

    /// Number of frames written so far.
    pub fn frames_written(&self) -> u32 {
        self.frames_written
    }

    /// Appends one frame: a `/scene` and a `/tf` message stamped `snapshot.time`.
    ///
    /// Fails with [`RecordError::InvalidInput`], writing nothing, if the time is negative,
    /// non-finite or earlier than the previous frame's, or if a shape has a non-finite
    /// number, a zero quaternion or an empty body name. The recorder stays usable after
    /// such an error, so the frames before, say, a physics blow-up can still be finished.
    pub fn write_frame(&mut self, snapshot: &SceneSnapshot) -> Result<(), RecordError> {
        let time_ns = self.check_time(snapshot.time)?;
        let frame = frame::build(snapshot, time_ns, &self.previous_entities).map_err(|what| {
            RecordError::InvalidInput {
                path: self.out.dest().to_path_buf(),
                what,
            }
        })?;
        let scene = serde_json::to_vec(&frame.scene).expect("message structs always serialise");
        let tf = serde_json::to_vec(&frame.transforms).expect("message structs always serialise");
        let sequence = self.frames_written;
        // Transforms first, so that a player has the body frames when the entities arrive.
        self.out
            .write_message(self.tf_channel, sequence, time_ns, &tf)?;
        self.out
            .write_message(self.scene_channel, sequence, time_ns, &scene)?;
        self.frames_written += 1;
        self.last_time_ns = Some(time_ns);
        self.previous_entities = frame.entity_ids;
        Ok(())
    }

    /// Completes the file and moves it to its path, replacing any file there.
    pub fn finish(self) -> Result<(), RecordError> {
        self.out.commit()
    }

    fn check_time(&self, seconds: f64) -> Result<u64, RecordError> {
        let invalid = |what| RecordError::InvalidInput {
            path: self.out.dest().to_path_buf(),
            what,
        };
        let time_ns = seconds_to_ns(seconds).ok_or_else(|| {
            invalid(format!(
                "frame time {seconds} s is not a non-negative finite time"
            ))
        })?;
        match self.last_time_ns {
            // Foxglove plays messages in log-time order; one episode's time only moves forward.
            Some(last) if time_ns < last => Err(invalid(format!(
                "frame time {seconds} s is earlier than the previous frame's {} s (one recorder holds one episode)",
                last as f64 * 1e-9
            ))),
            _ => Ok(time_ns),
        }
    }
}

/// Turning a snapshot into Foxglove messages.
mod frame {
    use super::msg::*;
    use super::*;

    /// The two messages of one frame, and the entity ids they contain.
    pub(super) struct Frame {
        pub scene: SceneUpdate,
        pub transforms: FrameTransforms,
        pub entity_ids: Vec<String>,
    }

    /// Builds the messages for `snapshot`; `previous_entities` are deleted unless present
    /// again. Errors describe the offending shape.
    pub(super) fn build(
        snapshot: &SceneSnapshot,
        time_ns: u64,
        previous_entities: &[String],
    ) -> Result<Frame, String> {
        let timestamp = Time::from_ns(time_ns);
        let mut entities = Vec::new();
        let mut transforms = Vec::new();
        for (body, shapes) in group_by_body(&snapshot.shapes)? {
            let anchor = Placement::of(shapes[0])?;
            transforms.push(FrameTransform {
                timestamp,
                parent_frame_id: WORLD_FRAME.to_string(),
                child_frame_id: body.to_string(),
                translation: Vector3::from(anchor.position),
                rotation: Quaternion::from(anchor.rotation),
            });
            entities.push(body_entity(body, &shapes, &anchor, timestamp)?);
        }
        let entity_ids: Vec<String> = entities.iter().map(|e| e.id.clone()).collect();
        let deletions = previous_entities
            .iter()
            .filter(|id| !entity_ids.contains(id))
            .map(|id| SceneEntityDeletion {
                timestamp,
                kind: SceneEntityDeletion::MATCHING_ID,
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

    /// A validated world pose.
    pub(super) struct Placement {
        pub position: NaVector3<f32>,
        pub rotation: UnitQuaternion<f32>,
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
        fn relative(&self, world: &Placement) -> Pose {
            let inverse = self.rotation.inverse();
            Pose {
                position: Vector3::from(inverse * (world.position - self.position)),
                orientation: Quaternion::from(inverse * world.rotation),
            }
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

    /// One entity in the body's own frame, holding the primitives of all its shapes.
    fn body_entity(
        body: &str,
        shapes: &[&ShapeInstance],
        anchor: &Placement,
        timestamp: Time,
    ) -> Result<SceneEntity, String> {
        let mut entity = SceneEntity::new(body, timestamp);
        for shape in shapes {
            let pose = anchor.relative(&Placement::of(shape)?);
            add_primitives(&mut entity, shape, pose);
        }
        Ok(entity)
    }

    /// Appends the Foxglove primitives that draw `shape` at `pose`.
    fn add_primitives(entity: &mut SceneEntity, shape: &ShapeInstance, pose: Pose) {
        let color = Color::from(shape.color);
        match shape.kind {
            ShapeKind::Box {
                half_extents: [x, y, z],
            } => {
                entity.cubes.push(CubePrimitive {
                    pose,
                    size: Vector3 {
                        x: 2.0 * x,
                        y: 2.0 * y,
                        z: 2.0 * z,
                    },
                    color,
                });
            }
            ShapeKind::Sphere { radius } => entity
                .spheres
                .push(SpherePrimitive::new(pose, radius, color)),
            ShapeKind::Cylinder {
                radius,
                half_height,
            } => {
                entity
                    .cylinders
                    .push(CylinderPrimitive::new(pose, radius, half_height, color));
            }
            ShapeKind::Capsule {
                radius,
                half_height,
            } => {
                // Foxglove has no capsule: a cylinder plus a sphere on each end cap.
                for end in [-half_height, half_height] {
                    let cap = pose.offset_along_z(end);
                    entity
                        .spheres
                        .push(SpherePrimitive::new(cap, radius, color));
                }
                entity
                    .cylinders
                    .push(CylinderPrimitive::new(pose, radius, half_height, color));
            }
        }
    }
}

/// Serde mirrors of the Foxglove message types we write; field names are Foxglove's.
mod msg {
    use nalgebra::{UnitQuaternion, Vector3 as NaVector3};
    use serde::ser::{SerializeSeq, Serializer};
    use serde::Serialize;

    #[derive(Clone, Copy, Debug, Serialize)]
    pub struct Time {
        pub sec: u64,
        pub nsec: u32,
    }

    impl Time {
        pub fn from_ns(ns: u64) -> Self {
            Self {
                sec: ns / 1_000_000_000,
                nsec: (ns % 1_000_000_000) as u32,
            }
        }
    }

    #[derive(Clone, Copy, Debug, Serialize)]
    pub struct Duration {
        pub sec: i64,
        pub nsec: u32,
    }

    // f32 throughout: the snapshot is f32, and serde_json prints f32 shortest-first
    // ("0.1", not "0.10000000149011612").
    #[derive(Clone, Copy, Debug, Serialize)]
    pub struct Vector3 {
        pub x: f32,
        pub y: f32,
        pub z: f32,
    }

    impl From<NaVector3<f32>> for Vector3 {
        fn from(v: NaVector3<f32>) -> Self {
            Self {
                x: v.x,
                y: v.y,
                z: v.z,
            }
        }
    }

    #[derive(Clone, Copy, Debug, Serialize)]
    pub struct Quaternion {
        pub x: f32,
        pub y: f32,
        pub z: f32,
        pub w: f32,
    }

    impl From<UnitQuaternion<f32>> for Quaternion {
        fn from(q: UnitQuaternion<f32>) -> Self {
            Self {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            }
        }
    }

    #[derive(Clone, Copy, Debug, Serialize)]
    pub struct Pose {
        pub position: Vector3,
        pub orientation: Quaternion,
    }

    impl Pose {
        /// This pose moved by `distance` along its own z axis.
        pub fn offset_along_z(&self, distance: f32) -> Pose {
            let q = self.orientation;
            let rotation =
                UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z));
            let p = self.position;
            let moved =
                NaVector3::new(p.x, p.y, p.z) + rotation * NaVector3::new(0.0, 0.0, distance);
            Pose {
                position: Vector3::from(moved),
                orientation: self.orientation,
            }
        }
    }

    #[derive(Clone, Copy, Debug, Serialize)]
    pub struct Color {
        pub r: f32,
        pub g: f32,
        pub b: f32,
        pub a: f32,
    }

    impl From<[f32; 4]> for Color {
        fn from([r, g, b, a]: [f32; 4]) -> Self {
            Self { r, g, b, a }
        }
    }

    #[derive(Debug, Serialize)]
    pub struct CubePrimitive {
        pub pose: Pose,
        pub size: Vector3,
        pub color: Color,
    }

    #[derive(Debug, Serialize)]
    pub struct SpherePrimitive {
        pub pose: Pose,
        /// Diameters along each axis.
        pub size: Vector3,
        pub color: Color,
    }

    impl SpherePrimitive {
        pub fn new(pose: Pose, radius: f32, color: Color) -> Self {
            let d = 2.0 * radius;
            Self {
                pose,
                size: Vector3 { x: d, y: d, z: d },
                color,
            }
        }
    }

    #[derive(Debug, Serialize)]
    pub struct CylinderPrimitive {
        pub pose: Pose,
        /// Bounding box; the flat faces are perpendicular to z.
        pub size: Vector3,
        pub bottom_scale: f32,
        pub top_scale: f32,
        pub color: Color,
    }

    impl CylinderPrimitive {
        pub fn new(pose: Pose, radius: f32, half_height: f32, color: Color) -> Self {
            let d = 2.0 * radius;
            Self {
                pose,
                size: Vector3 {
                    x: d,
                    y: d,
                    z: 2.0 * half_height,
                },
                bottom_scale: 1.0,
                top_scale: 1.0,
                color,
            }
        }
    }

    #[derive(Debug, Serialize)]
    pub struct KeyValuePair {
        pub key: String,
        pub value: String,
    }

    /// A primitive list we never fill (arrows, lines, ...): Foxglove's schema requires the
    /// field, so it is written as `[]`.
    #[derive(Debug, Default)]
    pub struct NoPrimitives;

    impl Serialize for NoPrimitives {
        fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
            serializer.serialize_seq(Some(0))?.end()
        }
    }

    #[derive(Debug, Serialize)]
    pub struct SceneEntity {
        pub timestamp: Time,
        pub frame_id: String,
        pub id: String,
        pub lifetime: Duration,
        pub frame_locked: bool,
        pub metadata: Vec<KeyValuePair>,
        pub arrows: NoPrimitives,
        pub cubes: Vec<CubePrimitive>,
        pub spheres: Vec<SpherePrimitive>,
        pub cylinders: Vec<CylinderPrimitive>,
        pub lines: NoPrimitives,
        pub triangles: NoPrimitives,
        pub texts: NoPrimitives,
        pub models: NoPrimitives,
    }

    impl SceneEntity {
        /// An empty entity drawn in the frame named like the body.
        pub fn new(body: &str, timestamp: Time) -> Self {
            Self {
                timestamp,
                frame_id: body.to_string(),
                id: body.to_string(),
                // Zero: visible until the next frame replaces it (same id).
                lifetime: Duration { sec: 0, nsec: 0 },
                // Follow the body frame as /tf moves it, between scene updates too.
                frame_locked: true,
                metadata: Vec::new(),
                arrows: NoPrimitives,
                cubes: Vec::new(),
                spheres: Vec::new(),
                cylinders: Vec::new(),
                lines: NoPrimitives,
                triangles: NoPrimitives,
                texts: NoPrimitives,
                models: NoPrimitives,
            }
        }
    }

    #[derive(Debug, Serialize)]
    pub struct SceneEntityDeletion {
        pub timestamp: Time,
        #[serde(rename = "type")]
        pub kind: u8,
        pub id: String,
    }

    impl SceneEntityDeletion {
        /// `foxglove.SceneEntityDeletionType.MATCHING_ID`.
        pub const MATCHING_ID: u8 = 0;
    }

    #[derive(Debug, Serialize)]
    pub struct SceneUpdate {
        pub deletions: Vec<SceneEntityDeletion>,
        pub entities: Vec<SceneEntity>,
    }

    #[derive(Debug, Serialize)]
    pub struct FrameTransform {
        pub timestamp: Time,
        pub parent_frame_id: String,
        pub child_frame_id: String,
        pub translation: Vector3,
        pub rotation: Quaternion,
    }

    #[derive(Debug, Serialize)]
    pub struct FrameTransforms {
        pub transforms: Vec<FrameTransform>,
    }
}

/// Foxglove's JSON schemas for `foxglove.SceneUpdate` and `foxglove.FrameTransforms`, built
/// from the same parts as the ones Foxglove generates (foxglove-sdk `schemas/jsonschema`),
/// so titles, descriptions and `required` lists match. The recently added, optional
/// provenance fields (`message_id`, `lineage`) are left out as we never write them.
mod schema {
    use serde_json::{json, Value};

    pub fn scene_update() -> Value {
        object_schema(
            "foxglove.SceneUpdate",
            "An update to the entities displayed in a 3D scene",
            json!({
                "deletions": array(scene_entity_deletion(), "Scene entities to delete"),
                "entities": array(scene_entity(), "Scene entities to add or replace"),
            }),
            &["deletions", "entities"],
        )
    }

    pub fn frame_transforms() -> Value {
        object_schema(
            "foxglove.FrameTransforms",
            "An array of FrameTransform messages",
            json!({ "transforms": array(frame_transform(), "Array of transforms") }),
            &["transforms"],
        )
    }

    /// A top-level schema: an object plus Foxglove's generator comment.
    fn object_schema(
        title: &str,
        description: &str,
        properties: Value,
        required: &[&str],
    ) -> Value {
        let mut schema = object(title, description, properties, required);
        schema["$comment"] = json!("Generated by https://github.com/foxglove/foxglove-sdk");
        schema
    }

    fn frame_transform() -> Value {
        object(
            "foxglove.FrameTransform",
            concat!(
                "A transform between two reference frames in 3D space. The transform defines the position and orientation of a child frame within a parent frame. Foxglove applies the translation first and then the rotation.",
                "\n\nExamples:\n\nExample 1: With translation (x=1, y=0, z=0) and identity rotation (x=0, y=0, z=0, w=1), a point at (x=0, y=0, z=0) in the child frame maps to (x=1, y=0, z=0) in the parent frame.",
                "\n\nExample 2: With translation (x=1, y=2, z=0) and a 90-degree rotation around the z-axis (x=0, y=0, z=0.707, w=0.707), a point at (x=1, y=0, z=0) in the child frame maps to (x=-1, y=3, z=0) in the parent frame.",
            ),
            json!({
                "timestamp": time("Timestamp of transform"),
                "parent_frame_id": string("Name of the parent frame"),
                "child_frame_id": string("Name of the child frame"),
                "translation": vector3("Translation component of the transform, representing the position of the child frame's origin in the parent frame."),
                "rotation": quaternion("Rotation component of the transform, representing the orientation of the child frame in the parent frame"),
            }),
            &["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
        )
    }

    fn scene_entity_deletion() -> Value {
        object(
            "foxglove.SceneEntityDeletion",
            "Command to remove previously published entities",
            json!({
                "timestamp": time("Timestamp of the deletion. Only matching entities earlier than this timestamp will be deleted."),
                "type": enumeration("foxglove.SceneEntityDeletionType", "Type of deletion action to perform", &[
                    ("MATCHING_ID", 0, "Delete the existing entity on the same topic that has the provided `id`"),
                    ("ALL", 1, "Delete all existing entities on the same topic"),
                ]),
                "id": string("Identifier which must match if `type` is `MATCHING_ID`."),
            }),
            &["timestamp", "type", "id"],
        )
    }

    fn scene_entity() -> Value {
        object(
            "foxglove.SceneEntity",
            "A visual element in a 3D scene. An entity may be composed of multiple primitives which all share the same frame of reference.",
            json!({
                "timestamp": time("Timestamp of the entity"),
                "frame_id": string("Frame of reference"),
                "id": string("Identifier for the entity. A entity will replace any prior entity on the same topic with the same `id`."),
                "lifetime": duration("Length of time (relative to `timestamp`) after which the entity should be automatically removed. Zero value indicates the entity should remain visible until it is replaced or deleted."),
                "frame_locked": boolean("Whether the entity should keep its location in the fixed frame (false) or follow the frame specified in `frame_id` as it moves relative to the fixed frame (true)"),
                "metadata": array(key_value_pair(), "Additional user-provided metadata associated with the entity. Keys must be unique."),
                "arrows": array(arrow(), "Arrow primitives"),
                "cubes": array(cube(), "Cube primitives"),
                "spheres": array(sphere(), "Sphere primitives"),
                "cylinders": array(cylinder(), "Cylinder primitives"),
                "lines": array(line(), "Line primitives"),
                "triangles": array(triangles(), "Triangle list primitives"),
                "texts": array(text(), "Text primitives"),
                "models": array(model(), "Model primitives"),
            }),
            &[
                "timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows", "cubes", "spheres",
                "cylinders", "lines", "triangles", "texts", "models",
            ],
        )
    }

    fn key_value_pair() -> Value {
        object(
            "foxglove.KeyValuePair",
            "A key with its associated value",
            json!({ "key": string("Key"), "value": string("Value") }),
            &["key", "value"],
        )
    }

    fn arrow() -> Value {
        object(
            "foxglove.ArrowPrimitive",
            "A primitive representing an arrow",
            json!({
                "pose": pose("Position of the arrow's tail and orientation of the arrow. Identity orientation means the arrow points in the +x direction."),
                "shaft_length": number("Length of the arrow shaft"),
                "shaft_diameter": number("Diameter of the arrow shaft"),
                "head_length": number("Length of the arrow head"),
                "head_diameter": number("Diameter of the arrow head"),
                "color": color("Color of the arrow"),
            }),
            &[
                "pose",
                "shaft_length",
                "shaft_diameter",
                "head_length",
                "head_diameter",
                "color",
            ],
        )
    }

    fn cube() -> Value {
        object(
            "foxglove.CubePrimitive",
            "A primitive representing a cube or rectangular prism",
            json!({
                "pose": pose("Position of the center of the cube and orientation of the cube"),
                "size": vector3("Size of the cube along each axis"),
                "color": color("Color of the cube"),
            }),
            &["pose", "size", "color"],
        )
    }

    fn sphere() -> Value {
        object(
            "foxglove.SpherePrimitive",
            "A primitive representing a sphere or ellipsoid",
            json!({
                "pose": pose("Position of the center of the sphere and orientation of the sphere"),
                "size": vector3("Size (diameter) of the sphere along each axis"),
                "color": color("Color of the sphere"),
            }),
            &["pose", "size", "color"],
        )
    }

    fn cylinder() -> Value {
        object(
            "foxglove.CylinderPrimitive",
            "A primitive representing a cylinder, elliptic cylinder, or truncated cone",
            json!({
                "pose": pose("Position of the center of the cylinder and orientation of the cylinder. The flat face(s) are perpendicular to the z-axis."),
                "size": vector3("Size of the cylinder's bounding box"),
                "bottom_scale": number("0-1, ratio of the diameter of the cylinder's bottom face (min z) to the bottom of the bounding box"),
                "top_scale": number("0-1, ratio of the diameter of the cylinder's top face (max z) to the top of the bounding box"),
                "color": color("Color of the cylinder"),
            }),
            &["pose", "size", "bottom_scale", "top_scale", "color"],
        )
    }

    const INDICES_DESCRIPTION: &str = "Indices into the `points` and `colors` attribute arrays, which can be used to avoid duplicating attribute data.\n\nIf omitted or empty, indexing will not be used. This default behavior is equivalent to specifying [0, 1, ..., N-1] for the indices (where N is the number of `points` provided).";

    fn line() -> Value {
        object(
            "foxglove.LinePrimitive",
            "A primitive representing a series of points connected by lines",
            json!({
                "type": enumeration("foxglove.LineType", "Drawing primitive to use for lines", &[
                    ("LINE_STRIP", 0, "Connected line segments: 0-1, 1-2, ..., (n-1)-n"),
                    ("LINE_LOOP", 1, "Closed polygon: 0-1, 1-2, ..., (n-1)-n, n-0"),
                    ("LINE_LIST", 2, "Individual line segments: 0-1, 2-3, 4-5, ..."),
                ]),
                "pose": pose("Origin of lines relative to reference frame"),
                "thickness": number("Line thickness"),
                "scale_invariant": boolean("Indicates whether `thickness` is a fixed size in screen pixels (true), or specified in world coordinates and scales with distance from the camera (false)"),
                "points": array(point3(), "Points along the line"),
                "color": color("Solid color to use for the whole line. Ignored if `colors` is non-empty."),
                "colors": array(color("A color in RGBA format"), "Per-point colors (if non-empty, must have the same length as `points`)."),
                "indices": indices(INDICES_DESCRIPTION),
            }),
            &[
                "type",
                "pose",
                "thickness",
                "scale_invariant",
                "points",
                "color",
                "colors",
                "indices",
            ],
        )
    }

    fn triangles() -> Value {
        object(
            "foxglove.TriangleListPrimitive",
            "A primitive representing a set of triangles or a surface tiled by triangles",
            json!({
                "pose": pose("Origin of triangles relative to reference frame"),
                "points": array(point3(), "Vertices to use for triangles, interpreted as a list of triples (0-1-2, 3-4-5, ...)"),
                "color": color("Solid color to use for the whole shape. Ignored if `colors` is non-empty."),
                "colors": array(color("A color in RGBA format"), "Per-vertex colors (if specified, must have the same length as `points`)."),
                "indices": indices(INDICES_DESCRIPTION),
            }),
            &["pose", "points", "color", "colors", "indices"],
        )
    }

    fn text() -> Value {
        object(
            "foxglove.TextPrimitive",
            "A primitive representing a text label",
            json!({
                "pose": pose("Position of the center of the text box and orientation of the text. Identity orientation means the text is oriented in the xy-plane and flows from -x to +x."),
                "billboard": boolean("Whether the text should respect `pose.orientation` (false) or always face the camera (true)"),
                "font_size": number("Font size (height of one line of text)"),
                "scale_invariant": boolean("Indicates whether `font_size` is a fixed size in screen pixels (true), or specified in world coordinates and scales with distance from the camera (false)"),
                "color": color("Color of the text"),
                "text": string("Text"),
            }),
            &[
                "pose",
                "billboard",
                "font_size",
                "scale_invariant",
                "color",
                "text",
            ],
        )
    }

    fn model() -> Value {
        object(
            "foxglove.ModelPrimitive",
            "A primitive representing a 3D model file loaded from an external URL or embedded data",
            json!({
                "pose": pose("Origin of model relative to reference frame"),
                "scale": vector3("Scale factor to apply to the model along each axis"),
                "color": color("Solid color to use for the whole model if `override_color` is true."),
                "override_color": boolean("Whether to use the color specified in `color` instead of any materials embedded in the original model."),
                "url": string("URL pointing to model file. One of `url` or `data` should be non-empty."),
                "media_type": string("[Media type](https://developer.mozilla.org/en-US/docs/Web/HTTP/Basics_of_HTTP/MIME_types) of embedded model (e.g. `model/gltf-binary`). Required if `data` is provided instead of `url`. Overrides the inferred media type if `url` is provided."),
                "data": {
                    "type": "string",
                    "contentEncoding": "base64",
                    "description": "Embedded model. One of `url` or `data` should be non-empty. If `data` is non-empty, `media_type` must be set to indicate the type of the data.",
                },
            }),
            &[
                "pose",
                "scale",
                "color",
                "override_color",
                "url",
                "media_type",
                "data",
            ],
        )
    }

    // Building blocks shared by the schemas above.

    fn object(title: &str, description: &str, properties: Value, required: &[&str]) -> Value {
        json!({
            "title": title,
            "description": description,
            "type": "object",
            "properties": properties,
            "required": required,
        })
    }

    fn array(items: Value, description: &str) -> Value {
        json!({ "type": "array", "items": items, "description": description })
    }

    fn typed(kind: &str, description: &str) -> Value {
        json!({ "type": kind, "description": description })
    }

    fn number(description: &str) -> Value {
        typed("number", description)
    }

    fn string(description: &str) -> Value {
        typed("string", description)
    }

    fn boolean(description: &str) -> Value {
        typed("boolean", description)
    }

    fn indices(description: &str) -> Value {
        array(json!({ "type": "integer", "minimum": 0 }), description)
    }

    fn enumeration(title: &str, description: &str, variants: &[(&str, u8, &str)]) -> Value {
        let one_of: Vec<Value> = variants
            .iter()
            .map(|&(name, value, about)| json!({ "title": name, "const": value, "description": about }))
            .collect();
        json!({ "title": title, "description": description, "oneOf": one_of })
    }

    fn time(description: &str) -> Value {
        json!({
            "type": "object",
            "title": "time",
            "properties": {
                "sec": { "type": "integer", "minimum": 0 },
                "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 },
            },
            "description": description,
        })
    }

    fn duration(description: &str) -> Value {
        json!({
            "type": "object",
            "title": "duration",
            "properties": {
                "sec": { "type": "integer" },
                "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 },
            },
            "description": description,
        })
    }

    fn vector3(description: &str) -> Value {
        xyz("foxglove.Vector3", description, "length")
    }

    fn point3() -> Value {
        xyz(
            "foxglove.Point3",
            "A point representing a position in 3D space",
            "position",
        )
    }

    /// Vector3 and Point3 differ only in title and the last word of each description.
    fn xyz(title: &str, description: &str, noun: &str) -> Value {
        let axis = |name: &str| number(&format!("{name} coordinate {noun}"));
        object(
            title,
            description,
            json!({ "x": axis("x"), "y": axis("y"), "z": axis("z") }),
            &["x", "y", "z"],
        )
    }

    fn quaternion(description: &str) -> Value {
        let part = |name: &str| number(&format!("{name} value"));
        object(
            "foxglove.Quaternion",
            description,
            json!({ "x": part("x"), "y": part("y"), "z": part("z"), "w": part("w") }),
            &["x", "y", "z", "w"],
        )
    }

    fn pose(description: &str) -> Value {
        object(
            "foxglove.Pose",
            description,
            json!({
                "position": vector3("Point denoting position in 3D space"),
                "orientation": quaternion("Quaternion denoting orientation in 3D space"),
            }),
            &["position", "orientation"],
        )
    }

    fn color(description: &str) -> Value {
        let channel = |name: &str| number(&format!("{name} value between 0 and 1"));
        object(
            "foxglove.Color",
            description,
            json!({ "r": channel("Red"), "g": channel("Green"), "b": channel("Blue"), "a": channel("Alpha") }),
            &["r", "g", "b", "a"],
        )
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::fs;
    use std::sync::Arc;

    /// A fresh, empty directory for one test, removed when dropped. Per process, so that
    /// concurrent test runs don't clash.
    pub(crate) struct TestDir(PathBuf);

    impl TestDir {
        pub(crate) fn new(name: &str) -> Self {
            let dir =
                std::env::temp_dir().join(format!("mamic-sim-test-{}-{name}", std::process::id()));
            let _ = fs::remove_dir_all(&dir);
            fs::create_dir_all(&dir).unwrap();
            Self(dir)
        }
    }

    impl std::ops::Deref for TestDir {
        type Target = Path;
        fn deref(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for TestDir {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    fn shape(name: &str, kind: ShapeKind, position: [f32; 3]) -> ShapeInstance {
        ShapeInstance {
            name: name.to_string(),
            kind,
            position,
            rotation: [0.0, 0.0, 0.0, 1.0],
            color: [0.5, 0.5, 0.5, 1.0],
        }
    }

    /// `n` frames of a small scene with every shape kind; the object slides along x.
    fn snapshots(n: usize) -> Vec<SceneSnapshot> {
        (0..n)
            .map(|i| {
                let x = 1.3 + 0.01 * i as f32;
                SceneSnapshot {
                    time: 0.04 * i as f64,
                    shapes: vec![
                        shape(
                            "table",
                            ShapeKind::Box {
                                half_extents: [0.25, 0.35, 0.2],
                            },
                            [1.3, 0.75, 0.2],
                        ),
                        shape(
                            "arm/upperarm/0",
                            ShapeKind::Capsule {
                                radius: 0.05,
                                half_height: 0.1,
                            },
                            [1.0, 0.75, 0.7],
                        ),
                        shape(
                            "arm/forearm/0",
                            ShapeKind::Cylinder {
                                radius: 0.04,
                                half_height: 0.1,
                            },
                            [1.1, 0.75, 0.6],
                        ),
                        shape(
                            "gripper/left",
                            ShapeKind::Box {
                                half_extents: [0.01, 0.01, 0.03],
                            },
                            [x, 0.74, 0.5],
                        ),
                        shape(
                            "object",
                            ShapeKind::Box {
                                half_extents: [0.025; 3],
                            },
                            [x, 0.75, 0.425],
                        ),
                        ShapeInstance {
                            color: [1.0, 0.0, 0.0, 0.3],
                            ..shape(
                                "target",
                                ShapeKind::Sphere { radius: 0.02 },
                                [1.4, 0.8, 0.425],
                            )
                        },
                    ],
                }
            })
            .collect()
    }

    fn record(path: &Path, frames: &[SceneSnapshot]) {
        let mut recorder =
            EpisodeRecorder::create_with_metadata(path, &[("scene", "push")]).unwrap();
        for frame in frames {
            recorder.write_frame(frame).unwrap();
        }
        recorder.finish().unwrap();
    }

    fn messages(path: &Path) -> Vec<mcap::Message<'static>> {
        let bytes = fs::read(path).unwrap();
        mcap::MessageStream::new(&bytes)
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap()
    }

    /// The second frame's message on `topic`.
    fn second_on<'a>(
        messages: &'a [mcap::Message<'static>],
        topic: &str,
    ) -> &'a mcap::Message<'static> {
        messages
            .iter()
            .filter(|m| m.channel.topic == topic)
            .nth(1)
            .expect("two frames recorded")
    }

    fn json(message: &mcap::Message) -> serde_json::Value {
        serde_json::from_slice(&message.data).unwrap()
    }

    /// Files in `dir` other than `keep`: leftovers such as temporary files.
    fn other_files(dir: &Path, keep: &str) -> Vec<String> {
        fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|name| name != keep)
            .collect()
    }

    #[test]
    fn recorded_episode_has_scene_and_tf_channels_with_foxglove_schemas() {
        let dir = TestDir::new("channels");
        let path = dir.join("episode.mcap");
        record(&path, &snapshots(5));

        let messages = messages(&path);
        let on = |topic: &str| {
            messages
                .iter()
                .filter(|m| m.channel.topic == topic)
                .collect::<Vec<_>>()
        };
        let (scene, tf) = (on(SCENE_TOPIC), on(TF_TOPIC));
        assert_eq!((scene.len(), tf.len(), messages.len()), (5, 5, 10));
        for (messages, schema_name) in [
            (&scene, "foxglove.SceneUpdate"),
            (&tf, "foxglove.FrameTransforms"),
        ] {
            let channel = &messages[0].channel;
            let schema: &Arc<mcap::Schema> = channel.schema.as_ref().expect("channel has a schema");
            assert_eq!(channel.message_encoding, "json");
            assert_eq!(
                (schema.name.as_str(), schema.encoding.as_str()),
                (schema_name, "jsonschema")
            );
            let parsed: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
            assert_eq!(parsed["title"], schema_name);
        }
        let times: Vec<u64> = scene.iter().map(|m| m.log_time).collect();
        assert_eq!(times, [0, 40_000_000, 80_000_000, 120_000_000, 160_000_000]);
        assert!(scene.iter().all(|m| m.publish_time == m.log_time));

        let bytes = fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes)
            .unwrap()
            .expect("file has a summary");
        assert_eq!(summary.metadata_indexes.len(), 1);
        let metadata = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
        assert_eq!(metadata.name, EPISODE_METADATA_NAME);
        assert_eq!(metadata.metadata["scene"], "push");
    }

    #[test]
    fn scene_update_groups_shapes_into_bodies_with_foxglove_fields() {
        let dir = TestDir::new("entities");
        let path = dir.join("episode.mcap");
        record(&path, &snapshots(2));
        let messages = messages(&path);

        let update = json(second_on(&messages, SCENE_TOPIC));
        let entities = update["entities"].as_array().unwrap();
        let ids: Vec<&str> = entities.iter().map(|e| e["id"].as_str().unwrap()).collect();
        assert_eq!(ids, ["table", "arm", "gripper", "object", "target"]);
        let arm = &entities[1];
        // The capsule is a cylinder and two spheres; the cylinder is one more cylinder.
        assert_eq!(arm["cylinders"].as_array().unwrap().len(), 2);
        assert_eq!(arm["spheres"].as_array().unwrap().len(), 2);
        assert_eq!(arm["frame_id"], "arm");
        assert_eq!(
            arm["timestamp"],
            serde_json::json!({"sec": 0, "nsec": 40_000_000})
        );
        for field in [
            "arrows",
            "lines",
            "triangles",
            "texts",
            "models",
            "metadata",
        ] {
            assert_eq!(arm[field], serde_json::json!([]), "{field}");
        }
        let object = &entities[3];
        let cube = &object["cubes"][0];
        assert_eq!(
            cube["size"],
            serde_json::json!({"x": 0.05, "y": 0.05, "z": 0.05})
        );
        assert_eq!(
            cube["pose"]["position"],
            serde_json::json!({"x": 0.0, "y": 0.0, "z": 0.0})
        );
        assert_eq!(entities[4]["spheres"][0]["color"]["a"], 0.3);

        // The capsule's end spheres sit half_height along the body's z axis.
        let caps: Vec<f64> = arm["spheres"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["pose"]["position"]["z"].as_f64().unwrap())
            .collect();
        assert!(
            (caps[0] + 0.1).abs() < 1e-6 && (caps[1] - 0.1).abs() < 1e-6,
            "{caps:?}"
        );

        let tf = json(second_on(&messages, TF_TOPIC));
        let object_tf = tf["transforms"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["child_frame_id"] == "object")
            .unwrap();
        assert_eq!(object_tf["parent_frame_id"], WORLD_FRAME);
        assert_eq!(
            object_tf["translation"]["x"].as_f64().unwrap() as f32,
            1.3f32 + 0.01
        );
    }

    #[test]
    fn bodies_that_disappear_are_deleted() {
        let dir = TestDir::new("deletions");
        let path = dir.join("episode.mcap");
        let mut frames = snapshots(2);
        frames[1].shapes.retain(|s| s.name != "target");
        record(&path, &frames);
        let second_scene = json(second_on(&messages(&path), SCENE_TOPIC));
        assert_eq!(
            second_scene["deletions"],
            serde_json::json!([{"timestamp": {"sec": 0, "nsec": 40_000_000}, "type": 0, "id": "target"}])
        );
    }

    #[test]
    fn invalid_frames_are_rejected_and_the_recorder_stays_usable() {
        let dir = TestDir::new("invalid");
        let path = dir.join("episode.mcap");
        let mut recorder = EpisodeRecorder::create(&path).unwrap();
        let good = snapshots(3);
        recorder.write_frame(&good[1]).unwrap();

        let mut nan = good[2].clone();
        nan.shapes[4].position[0] = f32::NAN;
        let error = recorder.write_frame(&nan).unwrap_err().to_string();
        assert!(
            error.contains("episode.mcap")
                && error.contains("\"object\"")
                && error.contains("position"),
            "{error}"
        );

        let error = recorder.write_frame(&good[0]).unwrap_err().to_string();
        assert!(error.contains("earlier than the previous frame"), "{error}");

        recorder.write_frame(&good[2]).unwrap();
        recorder.finish().unwrap();
        assert_eq!(messages(&path).len(), 4);
    }

    #[test]
    fn dropping_an_unfinished_recorder_keeps_the_existing_file_and_leaves_no_temp_file() {
        let dir = TestDir::new("drop");
        let path = dir.join("episode.mcap");
        fs::write(&path, b"precious").unwrap();

        let mut recorder = EpisodeRecorder::create(&path).unwrap();
        recorder.write_frame(&snapshots(1)[0]).unwrap();
        assert_eq!(
            other_files(&dir, "episode.mcap").len(),
            1,
            "the temporary file exists while recording"
        );
        drop(recorder);

        assert_eq!(fs::read(&path).unwrap(), b"precious");
        assert_eq!(other_files(&dir, "episode.mcap"), Vec::<String>::new());
    }

    #[test]
    fn finishing_replaces_an_existing_file_and_leaves_no_temp_file() {
        let dir = TestDir::new("replace");
        let path = dir.join("episode.mcap");
        fs::write(&path, b"old").unwrap();
        record(&path, &snapshots(2));
        assert_eq!(messages(&path).len(), 4);
        assert_eq!(other_files(&dir, "episode.mcap"), Vec::<String>::new());
    }

    #[test]
    fn creating_in_a_missing_directory_names_the_path() {
        let dir = TestDir::new("missing-dir");
        let path = dir.join("no/such/dir/episode.mcap");
        let error = EpisodeRecorder::create(&path)
            .err()
            .expect("creation fails")
            .to_string();
        assert!(error.contains("no/such/dir/episode.mcap"), "{error}");
    }

    #[test]
    fn schemas_name_every_field_the_messages_use() {
        // Walks a message alongside its schema: every field written must be declared.
        fn check(message: &serde_json::Value, schema: &serde_json::Value, at: &str) {
            match message {
                serde_json::Value::Object(fields) => {
                    for (name, value) in fields {
                        let field_schema = &schema["properties"][name];
                        assert!(!field_schema.is_null(), "{at}.{name} is not in the schema");
                        check(value, field_schema, &format!("{at}.{name}"));
                    }
                    for required in schema["required"].as_array().into_iter().flatten() {
                        assert!(
                            fields.contains_key(required.as_str().unwrap()),
                            "{at} lacks required {required}"
                        );
                    }
                }
                serde_json::Value::Array(items) => items
                    .iter()
                    .for_each(|item| check(item, &schema["items"], &format!("{at}[]"))),
                _ => {}
            }
        }
        let dir = TestDir::new("schema-fields");
        let path = dir.join("episode.mcap");
        let mut frames = snapshots(2);
        frames[1].shapes.pop(); // so that the second update holds a deletion
        record(&path, &frames);
        for message in messages(&path) {
            let schema: serde_json::Value =
                serde_json::from_slice(&message.channel.schema.as_ref().unwrap().data).unwrap();
            check(&json(&message), &schema, &message.channel.topic);
        }
    }

    #[test]
    fn seconds_convert_to_nanoseconds() {
        assert_eq!(seconds_to_ns(0.04), Some(40_000_000));
        assert_eq!(seconds_to_ns(1.5), Some(1_500_000_000));
        assert_eq!(seconds_to_ns(-1e-3), None);
        assert_eq!(seconds_to_ns(f64::NAN), None);
        assert_eq!(seconds_to_ns(1e20), None);
    }
}
