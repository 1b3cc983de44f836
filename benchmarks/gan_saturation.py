"""How saturated is the goal generator's tanh? Reads G from `mamic train` checkpoints.

mamic-goalgan squashes G's output y into its reach by u = tanh(y): the scene's goal box
widened by the GAN's margin (`curriculum.gan.margin`, 0 unless set; read from the
checkpoint), [-1, 1] per dimension, the box's faces at |u| = 1 / (1 + margin). Where u
sits near +-1, G's gradient through the squash, 1 - u^2, is near 0, so the generator can
hardly move that coordinate any more: when alpha rises it cannot follow the desired
goals there. This runs G (two ReLU layers,
weights from the checkpoint's `curriculum.gan.generator.*` tensors) on 4096 noise draws
z ~ U(0, 1)^4 and prints, per goal dimension, the share of draws with |u| > 0.99, the
mean gradient factor 1 - u^2 and the mean |y|. Then, for the curriculum's pool of
achieved goals, the share lying within 1 mm of the box's floor (u_z = -1, which tanh
only reaches as y goes to minus infinity) and below it (u_z < -1): the floor is taken as
the lowest goal of the desired pool, the object's resting height in every object scene.

    python benchmarks/gan_saturation.py runs/fig3/POINT/checkpoint_latest.safetensors ...

Needs `torch` and `safetensors` (the project's `.venv` has both after
`bash scripts/test.sh`).
"""

import json
import sys

import torch
from safetensors import safe_open
from safetensors.torch import load_file

GAN = "curriculum.gan"
PREFIX = GAN + ".generator."
POOLS = "curriculum.pools."
DRAWS = 4096


def generator_layers(tensors):
    """G's (weight, bias) pairs in order; their count comes from the checkpoint's names."""
    layers = []
    while f"{PREFIX}{len(layers)}.weight" in tensors:
        i = len(layers)
        layers.append((tensors[f"{PREFIX}{i}.weight"], tensors[f"{PREFIX}{i}.bias"]))
    return layers


def margin_of(path):
    """The GAN's margin from the checkpoint's metadata (0 where it predates margins)."""
    with safe_open(path, "pt") as f:
        meta = json.loads((f.metadata() or {}).get(GAN, "{}"))
    return float(meta.get("config", {}).get("margin", 0.0))


def main(paths):
    if not paths:
        sys.exit(__doc__)
    generator = torch.Generator().manual_seed(0)
    noise = torch.rand(DRAWS, 4, generator=generator)
    for path in paths:
        tensors = load_file(path)
        layers = generator_layers(tensors)
        if not layers:
            sys.exit(f"{path}: no tensors named {PREFIX}* (not a run with a goal GAN)")
        h = noise
        for i, (weight, bias) in enumerate(layers):
            h = h @ weight.T + bias
            if i < len(layers) - 1:
                h = h.relu()
        u = h.tanh()
        saturated = (u.abs() > 0.99).float().mean(0).tolist()
        gradient = (1 - u * u).mean(0).tolist()
        magnitude = h.abs().mean(0).tolist()
        margin = margin_of(path)
        print(
            f"{path}: margin {margin} (faces at |u| = {1 / (1 + margin):.3f}), "
            f"share |u| > 0.99 {[round(x, 3) for x in saturated]}, "
            f"mean 1 - u^2 {[round(x, 3) for x in gradient]}, "
            f"mean |y| {[round(x, 2) for x in magnitude]}"
        )
        achieved, desired = tensors.get(POOLS + "achieved"), tensors.get(POOLS + "desired")
        if achieved is not None and desired is not None and achieved.shape[1] == 3:
            floor = desired[:, 2].min()
            on_floor = ((achieved[:, 2] - floor).abs() < 1e-3).double().mean().item()
            below = (achieved[:, 2] < floor - 1e-3).double().mean().item()
            print(
                f"  achieved pool ({achieved.shape[0]} goals): {on_floor:.3f} within 1 mm "
                f"of the floor z = {floor:.4f}, {below:.3f} below it"
            )


if __name__ == "__main__":
    main(sys.argv[1:])
