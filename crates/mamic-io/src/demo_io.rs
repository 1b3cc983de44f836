//! State-only demonstrations stored as MCAP, one JSON message per env step.
//!
//! Every step of every [`Trajectory`] becomes one message on [`DEMO_TOPIC`] (schema
//! [`DEMO_SCHEMA_NAME`], JSON encoding), so a demo file is readable from Python with the
//! `mcap` package and plottable in Foxglove (e.g. `/demo/step.dense_reward`):
//!
//! ```json
//! {"episode": 0, "t": 3, "scene": "push", "seed": 7,
//!  "observation": [...], "achieved_goal": [x, y, z], "desired_goal": [x, y, z], "dense_reward": -0.01,
//!  "action": [dx, dy, dz, grip], "reward": -1.0, "is_success": false}
//! ```
//!
//! An episode with T steps has messages t = 0..=T; `action`, `reward` and `is_success` (the
//! step taken from observation t) are present for t < T and absent at t = T, which marks the
//! episode's end. `log_time` counts steps across the whole file at 40 ms per step (Fetch's
//! control period), so it increases monotonically and Foxglove plays the demos back to back.
//!
//! Floats round-trip bit-identically: serde_json writes the shortest representation that
//! parses back to the same f64 and reads with its `float_roundtrip` feature. JSON has no NaN
//! or infinity, so [`write_demos`] refuses demos containing them.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::{json, Map, Value};

use crate::mcap_file::{McapOutput, RecordError, JSON_ENCODING};
use mamic_sim::trajectory::Trajectory;

/// Topic of the per-step messages.
pub const DEMO_TOPIC: &str = "/demo/step";
/// Schema name of the per-step messages.
pub const DEMO_SCHEMA_NAME: &str = "mamic.DemoStep";
/// Spacing of consecutive steps' `log_time`: 40 ms, one Fetch env step.
pub const STEP_NS: u64 = 40_000_000;
/// Bumped if the message layout ever changes incompatibly; stored in the channel metadata.
const FORMAT_VERSION: &str = "1";

/// Writes `demos` to `path` atomically (a temporary file renamed into place).
///
/// Fails without touching `path` if a demo's vectors have inconsistent lengths or hold a
/// non-finite number; the error names the demo, step and field.
pub fn write_demos(path: &Path, demos: &[Trajectory]) -> Result<(), RecordError> {
    for (episode, demo) in demos.iter().enumerate() {
        check_demo(episode, demo).map_err(|what| RecordError::InvalidInput {
            path: path.to_path_buf(),
            what,
        })?;
    }
    let mut out = McapOutput::create(path)?;
    let metadata = BTreeMap::from([("format_version".to_string(), FORMAT_VERSION.to_string())]);
    let channel =
        out.add_json_channel(DEMO_TOPIC, DEMO_SCHEMA_NAME, &demo_step_schema(), &metadata)?;
    let mut step_index: u64 = 0; // across the whole file, for a monotonic log_time
    for (episode, demo) in demos.iter().enumerate() {
        for t in 0..=demo.len() {
            let message = serde_json::to_vec(&StepOut::new(episode, t, demo))
                .expect("steps always serialise");
            // MCAP's sequence is informational only; wrapping past 2^32 steps is harmless.
            out.write_message(channel, step_index as u32, step_index * STEP_NS, &message)?;
            step_index += 1;
        }
    }
    out.commit()
}

/// Reads back what [`write_demos`] wrote: the same trajectories, bit for bit.
///
/// Messages may come in any order (they are sorted by episode and step), and other
/// topics are ignored. Errors name the file and what is wrong with it.
pub fn read_demos(path: &Path) -> Result<Vec<Trajectory>, RecordError> {
    let format_error = |what: String| RecordError::Format {
        path: path.to_path_buf(),
        what,
    };
    let bytes = fs::read(path).map_err(|cause| RecordError::Io {
        path: path.to_path_buf(),
        action: "read",
        cause,
    })?;
    let steps = read_steps(path, &bytes)?;
    if steps.is_empty() {
        let topics = channel_topics(path, &bytes)?;
        if !topics.iter().any(|t| t == DEMO_TOPIC) {
            let found = if topics.is_empty() {
                "none".to_string()
            } else {
                topics.join(", ")
            };
            return Err(format_error(format!(
                "no {DEMO_TOPIC} channel (topics: {found}); is this a demonstration file?"
            )));
        }
    }
    assemble(steps).map_err(format_error)
}

// ---------------------------------------------------------------------------------------
// Writing.
// ---------------------------------------------------------------------------------------

/// One step as written; borrows from the trajectory.
#[derive(Serialize)]
struct StepOut<'a> {
    episode: usize,
    t: usize,
    scene: &'a str,
    seed: u64,
    observation: &'a [f64],
    achieved_goal: &'a [f64; 3],
    desired_goal: &'a [f64; 3],
    dense_reward: f64,
    // Absent at the final observation, where no step was taken.
    #[serde(skip_serializing_if = "Option::is_none")]
    action: Option<&'a [f64; 4]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    reward: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    is_success: Option<bool>,
}

impl<'a> StepOut<'a> {
    /// Step `t` of `demo`; `check_demo` has made sure every index exists.
    fn new(episode: usize, t: usize, demo: &'a Trajectory) -> Self {
        Self {
            episode,
            t,
            scene: &demo.scene,
            seed: demo.seed,
            observation: &demo.observations[t],
            achieved_goal: &demo.achieved_goals[t],
            desired_goal: &demo.desired_goals[t],
            dense_reward: demo.dense_rewards[t],
            action: demo.actions.get(t),
            reward: demo.rewards.get(t).copied(),
            is_success: demo.successes.get(t).copied(),
        }
    }
}

/// Checks that `demo`'s vectors line up (T + 1 per-observation entries, T per-step
/// entries) and that every number is finite.
fn check_demo(episode: usize, demo: &Trajectory) -> Result<(), String> {
    let steps = demo.len();
    let lengths = [
        ("observations", demo.observations.len(), steps + 1),
        ("achieved_goals", demo.achieved_goals.len(), steps + 1),
        ("desired_goals", demo.desired_goals.len(), steps + 1),
        ("dense_rewards", demo.dense_rewards.len(), steps + 1),
        ("rewards", demo.rewards.len(), steps),
        ("successes", demo.successes.len(), steps),
    ];
    for (field, actual, expected) in lengths {
        if actual != expected {
            return Err(format!(
                "demo {episode} has {steps} actions, so needs {expected} {field}, but has {actual}"
            ));
        }
    }
    for t in 0..=steps {
        let values: [(&str, &[f64]); 6] = [
            ("observation", &demo.observations[t]),
            ("achieved_goal", &demo.achieved_goals[t]),
            ("desired_goal", &demo.desired_goals[t]),
            ("dense_reward", std::slice::from_ref(&demo.dense_rewards[t])),
            (
                "action",
                demo.actions
                    .get(t)
                    .map(|a| a.as_slice())
                    .unwrap_or_default(),
            ),
            (
                "reward",
                demo.rewards
                    .get(t)
                    .map(std::slice::from_ref)
                    .unwrap_or_default(),
            ),
        ];
        for (field, numbers) in values {
            if let Some(i) = numbers.iter().position(|v| !v.is_finite()) {
                return Err(format!(
                    "demo {episode}, step {t}: {field}[{i}] is {}, which JSON cannot store",
                    numbers[i]
                ));
            }
        }
    }
    Ok(())
}

/// The JSON schema of a `mamic.DemoStep` message.
fn demo_step_schema() -> Value {
    let number = |description: &str| json!({ "type": "number", "description": description });
    let vector = |len: Option<usize>, description: &str| {
        let mut schema =
            json!({ "type": "array", "items": { "type": "number" }, "description": description });
        if let Some(len) = len {
            schema["minItems"] = json!(len);
            schema["maxItems"] = json!(len);
        }
        schema
    };
    json!({
        "title": DEMO_SCHEMA_NAME,
        "description": "One env step of a state-only demonstration. action, reward and is_success describe the step taken from this observation and are absent at the episode's final observation.",
        "type": "object",
        "properties": {
            "episode": { "type": "integer", "minimum": 0, "description": "Index of the demonstration in the file" },
            "t": { "type": "integer", "minimum": 0, "description": "Step index within the episode: 0 after reset, T at the final observation" },
            "scene": { "type": "string", "description": "Scene name, e.g. push" },
            "seed": { "type": "integer", "minimum": 0, "description": "Seed passed to reset for this episode" },
            "observation": vector(None, "Observation vector"),
            "achieved_goal": vector(Some(3), "Achieved goal (x, y, z)"),
            "desired_goal": vector(Some(3), "Desired goal (x, y, z)"),
            "dense_reward": number("Negated squared distance between achieved and desired goal"),
            "action": vector(Some(4), "Action applied from this observation, after clipping (dx, dy, dz, gripper)"),
            "reward": number("Sparse reward of the step (0 or -1)"),
            "is_success": { "type": "boolean", "description": "info.is_success after the step" },
        },
        "required": ["episode", "t", "scene", "seed", "observation", "achieved_goal", "desired_goal", "dense_reward"],
    })
}

// ---------------------------------------------------------------------------------------
// Reading.
// ---------------------------------------------------------------------------------------

/// One step as read back, with the taken-step part present for t < T.
#[derive(Debug)]
struct StepIn {
    episode: usize,
    t: usize,
    scene: String,
    seed: u64,
    observation: Vec<f64>,
    achieved_goal: [f64; 3],
    desired_goal: [f64; 3],
    dense_reward: f64,
    taken: Option<TakenStep>,
}

#[derive(Debug)]
struct TakenStep {
    action: [f64; 4],
    reward: f64,
    is_success: bool,
}

/// Decodes every `/demo/step` message in file order.
/// A chunk may claim at most this many times its compressed size once decompressed (our
/// demos compress about 3-4x), and at most `MAX_CHUNK_BYTES`.
const MAX_CHUNK_RATIO: u64 = 100;
const MAX_CHUNK_BYTES: u64 = 1 << 32;

/// Checks every chunk before mcap's reader streams it: its claimed size is plausible, it
/// decompresses to exactly that size, and every record inside it fits in it. mcap 0.26's
/// streaming reader reserves a chunk's claimed size, and a record's claimed length inside
/// a chunk, before it checks them: a damaged file aborted the process on a failed
/// allocation (found by tests/fuzz_demo_reader.rs). Here each chunk is decompressed into
/// a buffer bounded by its checked size and its records are read from that buffer.
fn check_chunks(path: &Path, bytes: &[u8]) -> Result<(), RecordError> {
    let read_error = |cause| RecordError::McapRead {
        path: path.to_path_buf(),
        cause,
    };
    let damaged = |what: String| RecordError::Format {
        path: path.to_path_buf(),
        what: format!("{what}: the file is damaged"),
    };
    for record in mcap::read::LinearReader::new(bytes).map_err(read_error)? {
        // A read error is reported by the message reader that follows, with its context
        // (and the iterator may repeat it forever: stop here).
        let Ok(record) = record else { break };
        let mcap::records::Record::Chunk { header, data } = record else {
            continue;
        };
        let limit = (header.compressed_size.saturating_mul(MAX_CHUNK_RATIO) + (1 << 20))
            .min(MAX_CHUNK_BYTES);
        if header.uncompressed_size > limit {
            return Err(damaged(format!(
                "a chunk claims {} bytes decompressed from {} (at most {limit})",
                header.uncompressed_size, header.compressed_size
            )));
        }
        let size = header.uncompressed_size as usize;
        let decompressed = match header.compression.as_str() {
            "" => data.to_vec(),
            "zstd" => zstd::bulk::decompress(&data, size)
                .map_err(|e| damaged(format!("a zstd chunk does not decompress ({e})")))?,
            "lz4" => {
                let mut out = Vec::with_capacity(size);
                let decoder = lz4::Decoder::new(&data[..])
                    .map_err(|e| damaged(format!("an lz4 chunk does not decompress ({e})")))?;
                std::io::Read::read_to_end(
                    &mut std::io::Read::take(decoder, size as u64 + 1),
                    &mut out,
                )
                .map_err(|e| damaged(format!("an lz4 chunk does not decompress ({e})")))?;
                out
            }
            other => {
                return Err(damaged(format!(
                    "a chunk has unknown compression {other:?}"
                )))
            }
        };
        if decompressed.len() != size {
            return Err(damaged(format!(
                "a chunk decompresses to {} bytes, not the {size} it claims",
                decompressed.len()
            )));
        }
        for inner in mcap::read::LinearReader::sans_magic(&decompressed) {
            inner.map_err(read_error)?;
        }
    }
    Ok(())
}

fn read_steps(path: &Path, bytes: &[u8]) -> Result<Vec<StepIn>, RecordError> {
    let mcap_error = |cause| RecordError::McapRead {
        path: path.to_path_buf(),
        cause,
    };
    check_chunks(path, bytes)?;
    let mut steps = Vec::new();
    for message in mcap::MessageStream::new(bytes).map_err(mcap_error)? {
        let message = message.map_err(mcap_error)?;
        if message.channel.topic != DEMO_TOPIC {
            continue;
        }
        let index = steps.len();
        let describe = |problem: String| RecordError::Format {
            path: path.to_path_buf(),
            what: format!(
                "{DEMO_TOPIC} message #{index} (log_time {} ns): {problem}",
                message.log_time
            ),
        };
        if message.channel.message_encoding != JSON_ENCODING {
            return Err(describe(format!(
                "encoding is {:?}, expected \"json\"",
                message.channel.message_encoding
            )));
        }
        steps.push(parse_step(&message.data).map_err(describe)?);
    }
    Ok(steps)
}

/// Parses one message. Going through a `Value` field by field lets errors name the field
/// (serde_json's own errors only give a column). Unknown fields are ignored.
fn parse_step(data: &[u8]) -> Result<StepIn, String> {
    let value: Value = serde_json::from_slice(data).map_err(|e| format!("not valid JSON: {e}"))?;
    let Value::Object(mut fields) = value else {
        return Err("not a JSON object".to_string());
    };
    let action = optional::<[f64; 4]>(&mut fields, "action")?;
    let reward = optional::<f64>(&mut fields, "reward")?;
    let is_success = optional::<bool>(&mut fields, "is_success")?;
    let taken =
        match (action, reward, is_success) {
            (Some(action), Some(reward), Some(is_success)) => Some(TakenStep {
                action,
                reward,
                is_success,
            }),
            (None, None, None) => None,
            _ => return Err(
                "action, reward and is_success must be all present (t < T) or all absent (t = T)"
                    .to_string(),
            ),
        };
    Ok(StepIn {
        episode: required(&mut fields, "episode")?,
        t: required(&mut fields, "t")?,
        scene: required(&mut fields, "scene")?,
        seed: required(&mut fields, "seed")?,
        observation: required(&mut fields, "observation")?,
        achieved_goal: required(&mut fields, "achieved_goal")?,
        desired_goal: required(&mut fields, "desired_goal")?,
        dense_reward: required(&mut fields, "dense_reward")?,
        taken,
    })
}

fn required<T: DeserializeOwned>(fields: &mut Map<String, Value>, name: &str) -> Result<T, String> {
    optional(fields, name)?.ok_or_else(|| format!("missing field `{name}`"))
}

/// The field's value, `None` if absent or null.
fn optional<T: DeserializeOwned>(
    fields: &mut Map<String, Value>,
    name: &str,
) -> Result<Option<T>, String> {
    match fields.remove(name) {
        None | Some(Value::Null) => Ok(None),
        Some(value) => serde_json::from_value(value)
            .map(Some)
            .map_err(|e| format!("field `{name}`: {e}")),
    }
}

/// The sorted topics of the channels in the file's summary: tells an empty demo file from
/// some other MCAP file, as a message stream only shows channels that have messages.
fn channel_topics(path: &Path, bytes: &[u8]) -> Result<Vec<String>, RecordError> {
    let summary = mcap::Summary::read(bytes).map_err(|cause| RecordError::McapRead {
        path: path.to_path_buf(),
        cause,
    })?;
    let mut topics: Vec<String> = summary
        .iter()
        .flat_map(|s| s.channels.values())
        .map(|c| c.topic.clone())
        .collect();
    topics.sort();
    topics.dedup();
    Ok(topics)
}

/// Orders steps by (episode, t) and rebuilds the trajectories, checking that episodes
/// are numbered 0.. without gaps and each runs t = 0..=T with its end marked.
fn assemble(mut steps: Vec<StepIn>) -> Result<Vec<Trajectory>, String> {
    steps.sort_by_key(|s| (s.episode, s.t));
    let mut demos: Vec<Trajectory> = Vec::new();
    let mut finished = true; // whether the last demo in `demos` has seen its final step
    for step in steps {
        let at = format!("episode {}, t {}", step.episode, step.t);
        // Sorting guarantees step.episode >= the episode of the previous step.
        match demos.len() {
            n if !finished && step.episode + 1 == n => {} // the next step of the current demo
            n if !finished => return Err(truncated(n - 1)),
            n if step.episode == n => {
                if step.t != 0 {
                    return Err(format!(
                        "{at}: episode {} starts at t {}, not 0",
                        step.episode, step.t
                    ));
                }
                demos.push(empty_trajectory(&step));
            }
            n if step.episode < n => {
                return Err(format!("{at}: step after the episode's final observation"))
            }
            n => return Err(format!("{at}: episode {n} is missing")),
        }
        let demo = demos.last_mut().expect("pushed above");
        if step.t != demo.observations.len() {
            return Err(format!(
                "{at}: expected t {} next (a step is missing or repeated)",
                demo.observations.len()
            ));
        }
        if step.scene != demo.scene || step.seed != demo.seed {
            return Err(format!(
                "{at}: scene/seed {}/{} differ from the episode's {}/{}",
                step.scene, step.seed, demo.scene, demo.seed
            ));
        }
        finished = step.taken.is_none();
        push_step(demo, step);
    }
    if !finished {
        return Err(truncated(demos.len() - 1));
    }
    Ok(demos)
}

fn truncated(episode: usize) -> String {
    format!(
        "episode {episode} is truncated: its last step has an action but no following observation"
    )
}

fn empty_trajectory(first: &StepIn) -> Trajectory {
    Trajectory {
        scene: first.scene.clone(),
        seed: first.seed,
        observations: Vec::new(),
        achieved_goals: Vec::new(),
        desired_goals: Vec::new(),
        dense_rewards: Vec::new(),
        actions: Vec::new(),
        rewards: Vec::new(),
        successes: Vec::new(),
    }
}

fn push_step(demo: &mut Trajectory, step: StepIn) {
    demo.observations.push(step.observation);
    demo.achieved_goals.push(step.achieved_goal);
    demo.desired_goals.push(step.desired_goal);
    demo.dense_rewards.push(step.dense_reward);
    if let Some(taken) = step.taken {
        demo.actions.push(taken.action);
        demo.rewards.push(taken.reward);
        demo.successes.push(taken.is_success);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::tests::TestDir;
    use crate::record::EpisodeRecorder;
    use mamic_sim::snapshot::SceneSnapshot;

    /// A demo of `steps` steps whose numbers are awkward for text round trips.
    fn demo(scene: &str, seed: u64, steps: usize) -> Trajectory {
        let awkward = [
            0.1 + 0.2,
            1e-300,
            -0.0,
            5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
            -1.0 / 3.0,
            123_456_789.123_456_79,
        ];
        let at = |t: usize, i: usize| awkward[(t + i) % awkward.len()] * [1.0, -1.0][(t + i) % 2];
        let observations = (0..=steps)
            .map(|t| (0..10).map(|i| at(t, i)).collect())
            .collect();
        Trajectory {
            scene: scene.to_string(),
            seed,
            observations,
            achieved_goals: (0..=steps)
                .map(|t| [at(t, 0), at(t, 1), at(t, 2)])
                .collect(),
            desired_goals: (0..=steps)
                .map(|_| [1.3, 0.75 + 1e-17, 0.424_999_999_999_999_96])
                .collect(),
            dense_rewards: (0..=steps).map(|t| -at(t, 3).abs()).collect(),
            actions: (0..steps)
                .map(|t| [at(t, 4), -1.0, 1.0, at(t, 5)])
                .collect(),
            rewards: (0..steps)
                .map(|t| if t + 1 == steps { 0.0 } else { -1.0 })
                .collect(),
            successes: (0..steps).map(|t| t + 1 == steps).collect(),
        }
    }

    /// Compares bit patterns, so that -0.0 vs 0.0 (equal as floats) counts as a difference.
    fn bits(demos: &[Trajectory]) -> Vec<Vec<u64>> {
        demos
            .iter()
            .map(|d| {
                let mut all: Vec<f64> = d.observations.concat();
                all.extend(d.achieved_goals.iter().chain(&d.desired_goals).flatten());
                all.extend(&d.dense_rewards);
                all.extend(d.actions.iter().flatten());
                all.extend(&d.rewards);
                all.iter().map(|v| v.to_bits()).collect()
            })
            .collect()
    }

    fn demo_messages(path: &Path) -> Vec<mcap::Message<'static>> {
        let bytes = fs::read(path).unwrap();
        mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(Result::unwrap)
            .collect()
    }

    /// Writes one `/demo/step` channel holding `payloads` as messages.
    fn write_raw(path: &Path, payloads: &[&str]) {
        let mut out = McapOutput::create(path).unwrap();
        let channel = out
            .add_json_channel(
                DEMO_TOPIC,
                DEMO_SCHEMA_NAME,
                &demo_step_schema(),
                &BTreeMap::new(),
            )
            .unwrap();
        for (i, payload) in payloads.iter().enumerate() {
            out.write_message(channel, i as u32, i as u64 * STEP_NS, payload.as_bytes())
                .unwrap();
        }
        out.commit().unwrap();
    }

    fn read_error(path: &Path) -> String {
        read_demos(path)
            .expect_err("reading should fail")
            .to_string()
    }

    #[test]
    fn demos_round_trip_bit_identically() {
        let dir = TestDir::new("demo-round-trip");
        let path = dir.join("demos.mcap");
        let demos = vec![
            demo("push", 7, 5),
            demo("reach", u64::MAX, 0),
            demo("pick_and_place", 0, 2),
        ];
        write_demos(&path, &demos).unwrap();
        let back = read_demos(&path).unwrap();
        assert_eq!(back, demos);
        assert_eq!(bits(&back), bits(&demos));
        assert!(back[0].observations[0]
            .iter()
            .any(|v| v.to_bits() == (-0.0f64).to_bits()));
    }

    #[test]
    fn an_empty_demo_list_round_trips() {
        let dir = TestDir::new("demo-empty");
        let path = dir.join("demos.mcap");
        write_demos(&path, &[]).unwrap();
        assert_eq!(read_demos(&path).unwrap(), Vec::<Trajectory>::new());
    }

    #[test]
    fn demo_messages_have_the_documented_layout() {
        let dir = TestDir::new("demo-layout");
        let path = dir.join("demos.mcap");
        write_demos(&path, &[demo("push", 3, 2), demo("push", 4, 1)]).unwrap();
        let messages = demo_messages(&path);
        assert_eq!(messages.len(), 3 + 2);
        let channel = &messages[0].channel;
        let schema = channel.schema.as_ref().unwrap();
        assert_eq!(
            (channel.topic.as_str(), channel.message_encoding.as_str()),
            (DEMO_TOPIC, "json")
        );
        assert_eq!(
            (schema.name.as_str(), schema.encoding.as_str()),
            (DEMO_SCHEMA_NAME, "jsonschema")
        );

        let times: Vec<u64> = messages.iter().map(|m| m.log_time).collect();
        assert_eq!(times, [0, 1, 2, 3, 4].map(|i| i * STEP_NS));
        let steps: Vec<Value> = messages
            .iter()
            .map(|m| serde_json::from_slice(&m.data).unwrap())
            .collect();
        let keys = |v: &Value| v.as_object().unwrap().keys().cloned().collect::<Vec<_>>();
        assert_eq!(
            keys(&steps[0]),
            [
                "achieved_goal",
                "action",
                "dense_reward",
                "desired_goal",
                "episode",
                "is_success",
                "observation",
                "reward",
                "scene",
                "seed",
                "t"
            ]
        );
        assert!(steps[2].get("action").is_none() && steps[2]["t"] == 2 && steps[2]["episode"] == 0);
        assert_eq!(
            (steps[3]["episode"].as_u64(), steps[3]["seed"].as_u64()),
            (Some(1), Some(4))
        );
    }

    #[test]
    fn a_missing_file_names_the_path() {
        let dir = TestDir::new("demo-missing");
        let path = dir.join("nope.mcap");
        let error = read_error(&path);
        assert!(
            error.contains("nope.mcap") && error.contains("could not read"),
            "{error}"
        );
    }

    #[test]
    fn a_garbage_file_names_the_path() {
        let dir = TestDir::new("demo-garbage");
        let path = dir.join("garbage.mcap");
        fs::write(&path, b"this is not an MCAP file at all, just some text").unwrap();
        let error = read_error(&path);
        assert!(
            error.contains("garbage.mcap") && error.contains("not a readable MCAP file"),
            "{error}"
        );
    }

    #[test]
    fn a_truncated_file_is_an_error() {
        let dir = TestDir::new("demo-truncated");
        let path = dir.join("cut.mcap");
        write_demos(&path, &[demo("push", 1, 3)]).unwrap();
        let bytes = fs::read(&path).unwrap();
        fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let error = read_error(&path);
        assert!(error.contains("cut.mcap"), "{error}");
    }

    #[test]
    fn a_file_without_the_demo_channel_names_the_path_and_topic() {
        let dir = TestDir::new("demo-wrong-channel");
        let path = dir.join("episode.mcap");
        let mut recorder = EpisodeRecorder::create(&path).unwrap();
        recorder.write_frame(&SceneSnapshot::default()).unwrap();
        recorder.finish().unwrap();
        let error = read_error(&path);
        assert!(
            error.contains("episode.mcap")
                && error.contains("no /demo/step channel (topics: /scene, /tf)"),
            "{error}"
        );
    }

    #[test]
    fn malformed_messages_name_the_path_and_field() {
        let dir = TestDir::new("demo-malformed");
        let path = dir.join("bad.mcap");
        let good_end = r#"{"episode":0,"t":0,"scene":"push","seed":1,"observation":[1.0],"achieved_goal":[0,0,0],"desired_goal":[0,0,0],"dense_reward":0}"#;
        let cases = [
            (
                good_end.replace(r#""observation":[1.0],"#, ""),
                "missing field `observation`",
            ),
            (
                good_end.replace("[1.0]", r#"["one"]"#),
                "field `observation`",
            ),
            (
                good_end.replace(r#""achieved_goal":[0,0,0]"#, r#""achieved_goal":[0,0]"#),
                "field `achieved_goal`",
            ),
            (
                good_end.replace(
                    r#""dense_reward":0"#,
                    r#""dense_reward":0,"action":[0,0,0,0]"#,
                ),
                "all present",
            ),
            ("not json".to_string(), "not valid JSON"),
            ("[1, 2]".to_string(), "not a JSON object"),
        ];
        write_raw(&path, &[good_end]);
        assert_eq!(
            read_demos(&path).unwrap().len(),
            1,
            "the unmodified message is valid"
        );
        for (payload, expected) in cases {
            write_raw(&path, &[&payload]);
            let error = read_error(&path);
            assert!(
                error.contains("bad.mcap") && error.contains(expected),
                "{payload}: {error}"
            );
        }
    }

    #[test]
    fn inconsistent_step_sequences_are_errors() {
        let dir = TestDir::new("demo-sequence");
        let path = dir.join("seq.mcap");
        let step = |episode: usize, t: usize, last: bool| {
            let taken = if last {
                ""
            } else {
                r#","action":[0,0,0,0],"reward":-1,"is_success":false"#
            };
            format!(
                r#"{{"episode":{episode},"t":{t},"scene":"push","seed":1,"observation":[],"achieved_goal":[0,0,0],"desired_goal":[0,0,0],"dense_reward":0{taken}}}"#
            )
        };
        let cases = [
            (vec![step(0, 0, false)], "truncated"),
            (vec![step(0, 0, false), step(0, 2, true)], "expected t 1"),
            (
                vec![step(0, 0, true), step(0, 1, true)],
                "after the episode's final observation",
            ),
            (
                vec![step(0, 0, true), step(2, 0, true)],
                "episode 1 is missing",
            ),
            (vec![step(0, 1, true)], "starts at t 1"),
        ];
        for (payloads, expected) in cases {
            let payloads: Vec<&str> = payloads.iter().map(String::as_str).collect();
            write_raw(&path, &payloads);
            let error = read_error(&path);
            assert!(
                error.contains("seq.mcap") && error.contains(expected),
                "{expected}: {error}"
            );
        }
        // Out-of-order messages are fine: the reader sorts by (episode, t).
        let shuffled = [step(1, 0, true), step(0, 1, true), step(0, 0, false)];
        write_raw(
            &path,
            &shuffled.iter().map(String::as_str).collect::<Vec<_>>(),
        );
        let demos = read_demos(&path).unwrap();
        assert_eq!(
            demos.iter().map(Trajectory::len).collect::<Vec<_>>(),
            [1, 0]
        );
    }

    #[test]
    fn unwritable_demos_are_refused_and_the_existing_file_kept() {
        let dir = TestDir::new("demo-invalid");
        let path = dir.join("demos.mcap");
        fs::write(&path, b"precious").unwrap();

        let mut nan = demo("push", 1, 3);
        nan.observations[2][4] = f64::NAN;
        let error = write_demos(&path, &[demo("push", 0, 1), nan])
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("demos.mcap") && error.contains("demo 1, step 2: observation[4] is NaN"),
            "{error}"
        );

        let mut short = demo("push", 1, 3);
        short.rewards.pop();
        let error = write_demos(&path, &[short]).unwrap_err().to_string();
        assert!(error.contains("needs 3 rewards, but has 2"), "{error}");

        assert_eq!(fs::read(&path).unwrap(), b"precious");
        assert_eq!(
            fs::read_dir(&*dir).unwrap().count(),
            1,
            "no temporary file left behind"
        );
    }
}
