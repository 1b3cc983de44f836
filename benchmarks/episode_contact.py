"""Did the gripper reach the object? Reads episodes recorded by `mamic eval --record`.

The paper says HER on the hard tasks "does not even learn to reach the object"; test
success alone cannot tell that from a policy that pushes the object the wrong way. This
reads the recording's /tf frames (foxglove.FrameTransforms) and prints, per episode, the
closest the gripper came to the object, how far the object moved, where it ended against
the target, and its heights above where it started (the highest, the last, and the
target's: a lift that overshoots the goal tells apart from one that never happens), then
the share of episodes in which the object moved at all and in which it was lifted. The
gripper's frame in a recording is its palm's collision box, 6.6 cm behind the grip point
(assets/fetch_arm.urdf), so the grip point came no nearer than "closest" minus 0.066 m;
the object's displacement is the measure that counts.

    for s in $(seq 1 10); do
      mamic eval RUN --episodes 1 --seed $s --record ep$s.mcap
    done
    python benchmarks/episode_contact.py ep*.mcap

Needs `mcap` and `mcap-protobuf-support` (the test venv, `.venv`, has both after
`bash scripts/test.sh`).
"""

import math
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

# The object counts as moved past this displacement (1 cm): resting contact and the
# solver's settling move it by millimetres.
MOVED_M = 0.01
# The object counts as lifted past this height above its start (2 cm): a push can tip
# or rock it by a centimetre, a grasp lifts it well clear.
LIFTED_M = 0.02


def episode_contact(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        start_object = None
        closest = math.inf
        highest = -math.inf
        last = None
        for _schema, _channel, _message, tf in reader.iter_decoded_messages(topics=["/tf"]):
            frames = {t.child_frame_id: t.translation for t in tf.transforms}
            try:
                gripper, obj, target = (
                    (frames[k].x, frames[k].y, frames[k].z) for k in ("gripper", "object", "target")
                )
            except KeyError as missing:
                sys.exit(f"{path}: /tf has no frame {missing}; record a scene with an object")
            if start_object is None:
                start_object = obj
            closest = min(closest, math.dist(gripper, obj))
            highest = max(highest, obj[2])
            last = (obj, target)
    if last is None:
        sys.exit(f"{path}: no /tf messages (was it written by `mamic eval --record`?)")
    obj, target = last
    base = start_object[2]
    heights = (highest - base, obj[2] - base, target[2] - base)
    return closest, math.dist(obj, start_object), math.dist(obj, target), heights


def main(paths):
    if not paths:
        sys.exit("usage: python benchmarks/episode_contact.py EPISODE.mcap...")
    moved = lifted = 0
    for path in paths:
        closest, displacement, to_target, (highest, last, target) = episode_contact(path)
        moved += displacement > MOVED_M
        lifted += highest > LIFTED_M
        print(
            f"{path}: gripper-object closest {closest:.3f} m, object moved {displacement:.3f} m,"
            f" object-target at the end {to_target:.3f} m; object above its start: highest"
            f" {highest:.3f} m, at the end {last:.3f} m (target {target:.3f} m)"
        )
    print(f"object moved > {MOVED_M} m in {moved} of {len(paths)} episodes")
    print(f"object lifted > {LIFTED_M} m in {lifted} of {len(paths)} episodes")


if __name__ == "__main__":
    main(sys.argv[1:])
