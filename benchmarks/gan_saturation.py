"""How saturated is the goal generator's tanh? Reads G from `mamic train` checkpoints.

mamic-goalgan squashes G's output y into the scene's goal box by u = tanh(y) (the box's
own coordinates, [-1, 1] per dimension). Where u sits near +-1, G's gradient through the
squash, 1 - u^2, is near 0, so the generator can hardly move that coordinate any more:
when alpha rises it cannot follow the desired goals there. This runs G (two ReLU layers,
weights from the checkpoint's `curriculum.gan.generator.*` tensors) on 4096 noise draws
z ~ U(0, 1)^4 and prints, per goal dimension, the share of draws with |u| > 0.99, the
mean gradient factor 1 - u^2 and the mean |y|.

    python benchmarks/gan_saturation.py runs/fig3/POINT/checkpoint_latest.safetensors ...

Needs only `torch` (the project's `.venv` has it after `bash scripts/setup-libtorch.sh`);
the safetensors header is read by hand, so the `safetensors` package is not needed.
"""

import json
import struct
import sys
from pathlib import Path

import torch

PREFIX = "curriculum.gan.generator."
LAYERS = 3
DRAWS = 4096


def generator_tensors(path):
    """The F32 tensors under PREFIX in the safetensors file at `path`, by name."""
    data = Path(path).read_bytes()
    (header_len,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + header_len])
    base = 8 + header_len
    tensors = {}
    for name, entry in header.items():
        if name.startswith(PREFIX) and entry["dtype"] == "F32":
            start, end = entry["data_offsets"]
            raw = bytearray(data[base + start : base + end])
            tensors[name] = torch.frombuffer(raw, dtype=torch.float32).reshape(entry["shape"])
    if not tensors:
        sys.exit(f"{path}: no tensors named {PREFIX}* (not a run with a goal GAN)")
    return tensors


def main(paths):
    if not paths:
        sys.exit(__doc__)
    generator = torch.Generator().manual_seed(0)
    noise = torch.rand(DRAWS, 4, generator=generator)
    for path in paths:
        weights = generator_tensors(path)
        h = noise
        for layer in range(LAYERS):
            h = h @ weights[f"{PREFIX}{layer}.weight"].T + weights[f"{PREFIX}{layer}.bias"]
            if layer < LAYERS - 1:
                h = h.relu()
        u = h.tanh()
        saturated = (u.abs() > 0.99).float().mean(0).tolist()
        gradient = (1 - u * u).mean(0).tolist()
        magnitude = h.abs().mean(0).tolist()
        print(
            f"{path}: share |u| > 0.99 {[round(x, 3) for x in saturated]}, "
            f"mean 1 - u^2 {[round(x, 3) for x in gradient]}, "
            f"mean |y| {[round(x, 2) for x in magnitude]}"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
