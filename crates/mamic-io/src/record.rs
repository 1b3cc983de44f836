//! Recording episodes as MCAP files that Foxglove's 3-D panel plays back.
//!
//! An [`EpisodeRecorder`] logs each [`SceneSnapshot`] through the Foxglove SDK as a
//! `/scene` (`foxglove.SceneUpdate`) and a `/tf` (`foxglove.FrameTransforms`) message (see
//! [`crate::scene_messages`] for how shapes become entities), protobuf-encoded with the
//! SDK's schemas, onto the SDK's MCAP writer. Both messages carry
//! `log_time = publish_time = snapshot.time` in nanoseconds. Optional key/value pairs (e.g.
//! the scene name) go into an MCAP metadata record named [`EPISODE_METADATA_NAME`].
//!
//! Files are written atomically: everything goes to a temporary file next to the target,
//! which [`EpisodeRecorder::finish`] renames over it. A recorder dropped without `finish`
//! removes its temporary file and leaves whatever was at the target untouched.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::{Arc, Mutex};

use foxglove::{Context, McapWriterHandle};

use mamic_sim::snapshot::SceneSnapshot;
use mamic_util::atomic::PendingFile;

pub use crate::mcap_file::RecordError;
use crate::mcap_file::{commit_buffered, seconds_to_ns, write_options};
use crate::scene_messages::SceneChannels;
pub use crate::scene_messages::{SCENE_TOPIC, TF_TOPIC, WORLD_FRAME};

/// Name of the MCAP metadata record holding [`EpisodeRecorder::create_with_metadata`]'s pairs.
pub const EPISODE_METADATA_NAME: &str = "episode";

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
    // Fields drop in order: the channels and the writer (which finishes the file) before
    // the temporary file is removed.
    channels: SceneChannels,
    /// `None` only while `finish` takes it apart.
    writer: Option<McapWriterHandle<WatchedFile>>,
    /// The recorder's own context, so that its channels reach this file and nothing else.
    _context: Arc<Context>,
    file_error: Arc<Mutex<Option<io::Error>>>,
    pending: Option<PendingFile>,
    dest: std::path::PathBuf,
    frames_written: u32,
    last_time_ns: Option<u64>,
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
        let (pending, file) = PendingFile::create(path).map_err(|cause| RecordError::Io {
            path: path.to_path_buf(),
            action: "create a temporary file beside it",
            cause,
        })?;
        let sdk_error = |cause| RecordError::Foxglove {
            path: path.to_path_buf(),
            cause,
        };
        let file_error = Arc::new(Mutex::new(None));
        let watched = WatchedFile {
            inner: BufWriter::new(file),
            first_error: Arc::clone(&file_error),
        };
        let context = Context::new();
        // On an error, `pending` drops and removes the temporary file.
        let writer = context
            .mcap_writer_with_options(write_options())
            .create(watched)
            .map_err(sdk_error)?;
        let pairs: BTreeMap<String, String> = metadata
            .iter()
            .map(|&(k, v)| (k.to_string(), v.to_string()))
            .collect();
        // The SDK skips an empty map itself.
        writer
            .write_metadata(EPISODE_METADATA_NAME, pairs)
            .map_err(sdk_error)?;
        Ok(Self {
            channels: SceneChannels::new(&context),
            writer: Some(writer),
            _context: context,
            file_error,
            pending: Some(pending),
            dest: path.to_path_buf(),
            frames_written: 0,
            last_time_ns: None,
        })
    }

    /// The path the recording will have once finished.
    pub fn path(&self) -> &Path {
        &self.dest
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
        self.channels
            .log(snapshot, time_ns)
            .map_err(|what| self.invalid(what))?;
        self.check_file()?;
        self.frames_written += 1;
        self.last_time_ns = Some(time_ns);
        Ok(())
    }

    /// Completes the file and moves it to its path, replacing any file there.
    pub fn finish(mut self) -> Result<(), RecordError> {
        let writer = self.writer.take().expect("finish runs once");
        // On any error below, `self` drops and removes the temporary file.
        let watched = writer.close().map_err(|cause| RecordError::Foxglove {
            path: self.dest.clone(),
            cause,
        })?;
        self.check_file()?;
        let pending = self.pending.take().expect("finish runs once");
        commit_buffered(&self.dest, watched.inner, pending)
    }

    /// The first write error the file saw, if any. The SDK only logs a failed write (its
    /// sinks cannot return errors to the channel that logged), so the file keeps it for us.
    fn check_file(&self) -> Result<(), RecordError> {
        let error = self
            .file_error
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .take();
        match error {
            Some(cause) => Err(self.io_error("write", cause)),
            None => Ok(()),
        }
    }

    fn io_error(&self, action: &'static str, cause: io::Error) -> RecordError {
        RecordError::Io {
            path: self.dest.clone(),
            action,
            cause,
        }
    }

    fn invalid(&self, what: String) -> RecordError {
        RecordError::InvalidInput {
            path: self.dest.clone(),
            what,
        }
    }

    fn check_time(&self, seconds: f64) -> Result<u64, RecordError> {
        let time_ns = seconds_to_ns(seconds).ok_or_else(|| {
            self.invalid(format!(
                "frame time {seconds} s is not a non-negative finite time"
            ))
        })?;
        match self.last_time_ns {
            // Foxglove plays messages in log-time order; one episode's time only moves forward.
            Some(last) if time_ns < last => Err(self.invalid(format!(
                "frame time {seconds} s is earlier than the previous frame's {} s (one recorder holds one episode)",
                last as f64 * 1e-9
            ))),
            _ => Ok(time_ns),
        }
    }
}

/// The temporary file under the SDK's MCAP writer, keeping the first write error.
struct WatchedFile {
    inner: BufWriter<File>,
    first_error: Arc<Mutex<Option<io::Error>>>,
}

impl WatchedFile {
    fn watch<T>(&mut self, result: io::Result<T>) -> io::Result<T> {
        if let Err(error) = &result {
            let mut first = self
                .first_error
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            if first.is_none() {
                *first = Some(io::Error::new(error.kind(), error.to_string()));
            }
        }
        result
    }
}

impl Write for WatchedFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let result = self.inner.write(buf);
        self.watch(result)
    }
    fn flush(&mut self) -> io::Result<()> {
        let result = self.inner.flush();
        self.watch(result)
    }
}

impl Seek for WatchedFile {
    fn seek(&mut self, position: SeekFrom) -> io::Result<u64> {
        let result = self.inner.seek(position);
        self.watch(result)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use foxglove::messages::{FrameTransforms, SceneUpdate, Timestamp};
    use foxglove::Decode;
    use mamic_sim::snapshot::{ShapeInstance, ShapeKind};
    use std::fs;
    use std::path::PathBuf;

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

    fn scene_update(message: &mcap::Message) -> SceneUpdate {
        SceneUpdate::decode(&message.data[..]).unwrap()
    }

    fn transforms(message: &mcap::Message) -> FrameTransforms {
        FrameTransforms::decode(&message.data[..]).unwrap()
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
            let schema = channel.schema.as_ref().expect("channel has a schema");
            assert_eq!(channel.message_encoding, "protobuf");
            assert_eq!(
                (schema.name.as_str(), schema.encoding.as_str()),
                (schema_name, "protobuf")
            );
            assert!(!schema.data.is_empty(), "the schema holds its descriptors");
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

        let update = scene_update(second_on(&messages, SCENE_TOPIC));
        let entities = &update.entities;
        let ids: Vec<&str> = entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["table", "arm", "gripper", "object", "target"]);
        let arm = &entities[1];
        // The capsule is a cylinder and two spheres; the cylinder is one more cylinder.
        assert_eq!((arm.cylinders.len(), arm.spheres.len()), (2, 2));
        assert_eq!(arm.frame_id, "arm");
        assert!(arm.frame_locked);
        assert_eq!(arm.timestamp, Some(Timestamp::new(0, 40_000_000)));
        let object = &entities[3];
        let cube = &object.cubes[0];
        let size = cube.size.unwrap();
        assert_eq!([size.x, size.y, size.z], [0.05f32 as f64; 3]);
        let position = cube.pose.unwrap().position.unwrap();
        assert_eq!([position.x, position.y, position.z], [0.0; 3]);
        assert_eq!(entities[4].spheres[0].color.unwrap().a, 0.3f32 as f64);

        // The capsule's end spheres sit half_height along the body's z axis.
        let caps: Vec<f64> = arm
            .spheres
            .iter()
            .map(|s| s.pose.unwrap().position.unwrap().z)
            .collect();
        assert!(
            (caps[0] + 0.1).abs() < 1e-6 && (caps[1] - 0.1).abs() < 1e-6,
            "{caps:?}"
        );

        let tf = transforms(second_on(&messages, TF_TOPIC));
        let object_tf = tf
            .transforms
            .iter()
            .find(|t| t.child_frame_id == "object")
            .unwrap();
        assert_eq!(object_tf.parent_frame_id, WORLD_FRAME);
        assert_eq!(object_tf.translation.unwrap().x as f32, 1.3f32 + 0.01);
    }

    #[test]
    fn bodies_that_disappear_are_deleted() {
        let dir = TestDir::new("deletions");
        let path = dir.join("episode.mcap");
        let mut frames = snapshots(2);
        frames[1].shapes.retain(|s| s.name != "target");
        record(&path, &frames);
        let second_scene = scene_update(second_on(&messages(&path), SCENE_TOPIC));
        let deletions = &second_scene.deletions;
        assert_eq!(deletions.len(), 1);
        assert_eq!(deletions[0].id, "target");
        assert_eq!(deletions[0].r#type, 0, "MATCHING_ID");
        assert_eq!(deletions[0].timestamp, Some(Timestamp::new(0, 40_000_000)));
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
    fn seconds_convert_to_nanoseconds() {
        assert_eq!(seconds_to_ns(0.04), Some(40_000_000));
        assert_eq!(seconds_to_ns(1.5), Some(1_500_000_000));
        assert_eq!(seconds_to_ns(-1e-3), None);
        assert_eq!(seconds_to_ns(f64::NAN), None);
        assert_eq!(seconds_to_ns(1e20), None);
    }
}
