"""Checks an episode recording with the official Python `mcap` package, the way Foxglove reads it.

Messages are protobuf (the Foxglove SDK's well-known schemas, carried in the file as
FileDescriptorSets); they are decoded with the official `mcap-protobuf-support` decoder from
the schemas in the file alone, and turned into dicts with protobuf's own json_format.

The recording comes from the environment variable MAMIC_RECORDING (a path to an .mcap file
written by `mamic_io::record::EpisodeRecorder`). When it is unset, the test produces one with

    cargo run -q -p mamic-io --example record_sample -- <tmp>/episode.mcap

and skips only if cargo is not available either.

Run from the repository root:  python -m pytest tests/python/test_mcap_foxglove.py
Needs: pip install mcap mcap-protobuf-support pytest
"""

import json
import math
import os
import shutil
import subprocess
from collections import defaultdict
from pathlib import Path
from typing import NamedTuple

import pytest
from google.protobuf.json_format import MessageToDict
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

REPO_ROOT = Path(__file__).resolve().parents[2]
SCHEMAS = {"/scene": "foxglove.SceneUpdate", "/tf": "foxglove.FrameTransforms"}
PRIMITIVE_KINDS = ("cubes", "spheres", "cylinders")
# `lifetime` is left unset (a message field: absent means zero, "until replaced").
ENTITY_FIELDS = (
    "timestamp", "frame_id", "id", "frame_locked", "metadata", "arrows",
    "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models",
)


class Recording(NamedTuple):
    path: Path
    # True when this test produced the file from the record_sample example, whose content is known.
    is_sample: bool


class Decoded(NamedTuple):
    topic: str
    log_time: int
    publish_time: int
    body: dict


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Recording:
    given = os.environ.get("MAMIC_RECORDING")
    if given:
        path = Path(given)
        if not path.is_file():
            pytest.fail(f"MAMIC_RECORDING={given} does not name an existing file")
        return Recording(path, is_sample=False)
    if shutil.which("cargo") is None:
        pytest.skip(
            "MAMIC_RECORDING is unset and cargo is not on PATH to produce a recording; set "
            "MAMIC_RECORDING to an .mcap file, e.g. one written by "
            "`cargo run -p mamic-io --example record_sample -- target/mcap-check/episode.mcap`"
        )
    out = tmp_path_factory.mktemp("mcap") / "episode.mcap"
    command = ["cargo", "run", "-q", "-p", "mamic-io", "--example", "record_sample", "--", str(out)]
    # The first run may compile the whole workspace (Rapier included): allow plenty of time.
    result = subprocess.run(command, cwd=REPO_ROOT, capture_output=True, text=True, timeout=1800)
    if result.returncode != 0:
        pytest.fail(f"{' '.join(command)} failed ({result.returncode}):\n{result.stderr}")
    return Recording(out, is_sample=True)


@pytest.fixture(scope="module")
def summary(recording):
    with open(recording.path, "rb") as f:
        found = make_reader(f).get_summary()
    assert found is not None, "the recording has no summary section"
    return found


def as_dict(message) -> dict:
    """All fields, defaults included (protobuf leaves zeros and empty lists off the wire)."""
    return MessageToDict(message, preserving_proto_field_name=True, always_print_fields_with_no_presence=True)


@pytest.fixture(scope="module")
def messages(recording) -> list:
    """All /scene and /tf messages, decoded, in file order."""
    decoded = []
    with open(recording.path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, proto in reader.iter_decoded_messages(topics=list(SCHEMAS), log_time_order=False):
            assert channel.message_encoding == "protobuf", channel.topic
            assert schema is not None and schema.name == SCHEMAS[channel.topic], channel.topic
            assert proto.DESCRIPTOR.full_name == SCHEMAS[channel.topic]
            decoded.append(Decoded(channel.topic, message.log_time, message.publish_time, as_dict(proto)))
    return decoded


def by_topic(messages, topic):
    return [m for m in messages if m.topic == topic]


def time_ns(stamp):
    """A google.protobuf.Timestamp as json_format writes it (RFC 3339), in nanoseconds."""
    from google.protobuf.timestamp_pb2 import Timestamp

    parsed = Timestamp()
    parsed.FromJsonString(stamp)
    return parsed.ToNanoseconds()


def test_channels_use_foxglove_protobuf_schemas(summary):
    schemas = {s.name: s for s in summary.schemas.values()}
    for topic, name in SCHEMAS.items():
        assert name in schemas, f"no {name} schema; found {sorted(schemas)}"
        schema = schemas[name]
        assert schema.encoding == "protobuf"
        from google.protobuf.descriptor_pb2 import FileDescriptorSet

        files = FileDescriptorSet.FromString(schema.data).file
        declared = {f"{f.package}.{m.name}" for f in files for m in f.message_type}
        assert name in declared, f"{name} is not declared by its own schema: {sorted(declared)}"
        channels = [c for c in summary.channels.values() if c.topic == topic]
        assert len(channels) == 1, f"expected one {topic} channel, found {len(channels)}"
        assert channels[0].message_encoding == "protobuf"
        assert summary.schemas[channels[0].schema_id].name == name


def test_every_frame_has_a_scene_update_and_transforms(messages, summary):
    scene, tf = by_topic(messages, "/scene"), by_topic(messages, "/tf")
    assert len(scene) > 0, "no /scene messages"
    assert len(scene) == len(tf)
    assert [m.log_time for m in scene] == [m.log_time for m in tf]
    counts = summary.statistics.channel_message_counts
    for channel_id, channel in summary.channels.items():
        if channel.topic in SCHEMAS:
            assert counts[channel_id] == len(by_topic(messages, channel.topic))


def test_timestamps_increase(messages):
    for topic in SCHEMAS:
        times = [m.log_time for m in by_topic(messages, topic)]
        assert all(a < b for a, b in zip(times, times[1:])), f"{topic} log times do not increase: {times}"
    for m in messages:
        assert m.publish_time == m.log_time


def test_entities_have_primitives_with_pose_size_and_color(messages):
    seen_kinds = set()
    for m in by_topic(messages, "/scene"):
        entities = m.body["entities"]
        assert entities, f"/scene at {m.log_time} has no entities"
        assert isinstance(m.body["deletions"], list)
        for entity in entities:
            missing = [f for f in ENTITY_FIELDS if f not in entity]
            assert not missing, f"entity {entity.get('id')} lacks {missing}"
            assert time_ns(entity["timestamp"]) == m.log_time
            assert entity["frame_id"] and entity["id"]
            assert sum(len(entity[kind]) for kind in PRIMITIVE_KINDS) > 0, f"entity {entity['id']} draws nothing"
            for kind in PRIMITIVE_KINDS:
                for primitive in entity[kind]:
                    check_primitive(kind, primitive, entity["id"])
                    seen_kinds.add(kind)
    assert seen_kinds == set(PRIMITIVE_KINDS), f"only {sorted(seen_kinds)} appear in the recording"


def check_primitive(kind, primitive, entity_id):
    where = f"{entity_id}.{kind}"
    pose = primitive["pose"]
    assert all(math.isfinite(pose["position"][axis]) for axis in "xyz"), where
    q = pose["orientation"]
    assert math.isclose(math.sqrt(sum(q[c] ** 2 for c in "xyzw")), 1.0, rel_tol=1e-4), f"{where}: {q}"
    assert all(primitive["size"][axis] > 0 for axis in "xyz"), f"{where}: {primitive['size']}"
    assert all(0.0 <= primitive["color"][c] <= 1.0 for c in "rgba"), f"{where}: {primitive['color']}"
    if kind == "cylinders":
        assert 0.0 <= primitive["bottom_scale"] <= 1.0 and 0.0 <= primitive["top_scale"] <= 1.0, where


def test_every_entity_frame_has_a_transform_from_world(messages):
    frames_at = defaultdict(set)
    for m in by_topic(messages, "/tf"):
        for transform in m.body["transforms"]:
            assert transform["parent_frame_id"] == "world"
            assert time_ns(transform["timestamp"]) == m.log_time
            assert all(math.isfinite(transform["translation"][axis]) for axis in "xyz")
            q = transform["rotation"]
            assert math.isclose(math.sqrt(sum(q[c] ** 2 for c in "xyzw")), 1.0, rel_tol=1e-4)
            frames_at[m.log_time].add(transform["child_frame_id"])
    for m in by_topic(messages, "/scene"):
        for entity in m.body["entities"]:
            assert entity["frame_id"] in frames_at[m.log_time] | {"world"}, (
                f"entity {entity['id']} uses frame {entity['frame_id']!r}, which /tf does not define at {m.log_time}"
            )


def test_sample_recording_content(recording, messages):
    if not recording.is_sample:
        pytest.skip("the recording comes from MAMIC_RECORDING, whose content is unknown")
    first = by_topic(messages, "/scene")[0].body
    ids = [e["id"] for e in first["entities"]]
    assert ids == ["table", "arm", "gripper", "object", "target", "receptor"]
    arm = first["entities"][1]
    # Two capsules (a cylinder and two spheres each) and one cylinder.
    assert (len(arm["cylinders"]), len(arm["spheres"])) == (3, 4)
    assert first["entities"][4]["spheres"][0]["color"]["a"] < 1.0, "the target is translucent"
    with open(recording.path, "rb") as f:
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert metadata.get("episode", {}).get("scene") == "push", metadata
