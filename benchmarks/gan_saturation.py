"""How saturated is the goal generator's tanh, and are the discriminator's units alive?
Reads the goal GAN from `mamic train` checkpoints (micro-g's `curriculum.gan`, MaMiC's
`curriculum.micro.gan`).

mamic-goalgan squashes G's output y into its reach by u = tanh(y): the scene's goal box
widened by the GAN's margin (`curriculum.gan.margin`, 0 unless set; read from the
checkpoint), [-1, 1] per dimension, the box's faces at |u| = 1 / (1 + margin). Where u
sits near +-1, G's gradient through the squash, 1 - u^2, is near 0, so the generator can
hardly move that coordinate any more: when alpha rises it cannot follow the desired
goals there. This runs G (two ReLU layers, weights from the checkpoint's
`<gan>.generator.*` tensors) on 4096 noise draws z ~ U(0, 1)^4 and prints, per goal
dimension, the share of draws with |u| > 0.99, the mean gradient factor 1 - u^2 and the
mean |y|. Then, for the curriculum's pool of achieved goals, the share lying within 1 mm
of the box's floor (u_z = -1, which tanh only reaches as y goes to minus infinity) and
below it (u_z < -1): the floor is the box's lowest z (the object's resting height), or,
in a checkpoint that predates the saved box, the lowest goal of the desired pool.

Then D (`<gan>.discriminator.*`, ReLU or leaky ReLU hidden layers as the checkpoint's
config says) on G's draws and on the pools' desired and achieved goals: D's mean and
spread over each set, and per hidden layer the mean number of units on (input > 0) per
goal and the number on for some goal. A ReLU unit off for every goal gets no gradient and
never comes back; with no unit of a layer on, D is the constant its output bias holds
and G gets no gradient at all (docs/benchmarks.md, "the discriminator dies").

    python benchmarks/gan_saturation.py runs/fig3/POINT/checkpoint_latest.safetensors ...

Needs `torch` and `safetensors` (the project's `.venv` has both after
`bash scripts/test.sh`).
"""

import json
import sys

import torch
from safetensors import safe_open
from safetensors.torch import load_file

DRAWS = 4096
LEAKY_RELU_SLOPE = 0.2  # mamic_goalgan::LEAKY_RELU_SLOPE


def layers(tensors, prefix):
    """A network's (weight, bias) pairs in order; their count comes from the names."""
    found = []
    while f"{prefix}.{len(found)}.weight" in tensors:
        i = len(found)
        found.append((tensors[f"{prefix}.{i}.weight"], tensors[f"{prefix}.{i}.bias"]))
    return found


def forward(net, x, slope):
    """The network's output and each hidden layer's input (pre-activation)."""
    hidden = []
    for i, (weight, bias) in enumerate(net):
        x = x @ weight.T + bias
        if i < len(net) - 1:
            hidden.append(x)
            x = torch.maximum(x, slope * x)
    return x, hidden


def gan_meta(path, gan):
    """The GAN's saved config and box (config {} where the checkpoint predates them)."""
    with safe_open(path, "pt") as f:
        return json.loads((f.metadata() or {}).get(gan, "{}"))


def report(path):
    tensors = load_file(path)
    gans = sorted(k[: -len(".generator.0.weight")] for k in tensors if k.endswith(".generator.0.weight"))
    if not gans:
        sys.exit(f"{path}: no goal GAN's tensors (not a run with one, or a best checkpoint: "
                 "those hold the policy only)")
    generator = torch.Generator().manual_seed(0)
    noise = torch.rand(DRAWS, 4, generator=generator)
    for gan in gans:
        meta = gan_meta(path, gan)
        config = meta.get("config", {})
        margin = float(config.get("margin", 0.0))
        activation = config.get("discriminator_activation", "relu")
        y, _ = forward(layers(tensors, gan + ".generator"), noise, 0.0)
        u = y.tanh()
        saturated = (u.abs() > 0.99).float().mean(0).tolist()
        gradient = (1 - u * u).mean(0).tolist()
        magnitude = y.abs().mean(0).tolist()
        print(
            f"{path} ({gan}): margin {margin} (faces at |u| = {1 / (1 + margin):.3f}), "
            f"share |u| > 0.99 {[round(x, 3) for x in saturated]}, "
            f"mean 1 - u^2 {[round(x, 3) for x in gradient]}, "
            f"mean |y| {[round(x, 2) for x in magnitude]}"
        )
        pools = gan.rsplit(".gan", 1)[0] + ".pools."
        achieved, desired = tensors.get(pools + "achieved"), tensors.get(pools + "desired")
        if achieved is not None and desired is not None and achieved.shape[1] == 3:
            box = meta.get("bounds")
            floor = box["lo"][2] if box and len(box["lo"]) == 3 else desired[:, 2].min().item()
            on_floor = ((achieved[:, 2] - floor).abs() < 1e-3).double().mean().item()
            below = (achieved[:, 2] < floor - 1e-3).double().mean().item()
            print(
                f"  achieved pool ({achieved.shape[0]} goals): {on_floor:.3f} within 1 mm "
                f"of the floor z = {floor:.4f}, {below:.3f} below it"
            )
        discriminator = layers(tensors, gan + ".discriminator")
        if not discriminator or "bounds" not in meta:
            continue
        lo, hi = torch.tensor(meta["bounds"]["lo"]), torch.tensor(meta["bounds"]["hi"])
        mid, reach = (lo + hi) / 2, (1 + margin) * (hi - lo) / 2
        # D scores real goals clamped into the box, in its reach's coordinates; G's as u.
        sets = [("G's draws", u)]
        for name, pool in (("desired pool", desired), ("achieved pool", achieved)):
            if pool is not None and pool.shape[0] > 0 and pool.shape[1] == lo.numel():
                goals = torch.minimum(torch.maximum(pool.float(), lo), hi)
                sets.append((name, (goals - mid) / reach))
        slope = LEAKY_RELU_SLOPE if activation == "leaky_relu" else 0.0
        for name, inputs in sets:
            score, hidden = forward(discriminator, inputs, slope)
            units = "; ".join(
                f"layer {i + 1}: {(h > 0).sum(1).double().mean().item():.1f} of {h.shape[1]} on "
                f"per goal, {int((h > 0).any(0).sum())} for some goal"
                for i, h in enumerate(hidden)
            )
            print(
                f"  D ({activation}) on {name} ({inputs.shape[0]}): mean {score.mean().item():.3f}, "
                f"spread {score.std().item():.4f}; {units}"
            )


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for checkpoint in sys.argv[1:]:
        report(checkpoint)
