"""What a run's goal GAN looks like inside, from its checkpoint: whether D's hidden
units are on, what D scores, and whether G's tanh saturates.

    .venv/bin/python benchmarks/gan_units.py runs/fig5/receptor-mamic-seed0/checkpoint_latest.safetensors

For each goal set (the pools' desired and achieved goals, and 5000 of G's goals) it
prints D's mean and spread over that set and how many units of each hidden layer are on
(pre-activation > 0) per goal. A ReLU unit that is off for every goal gets no gradient
and stays off; where no unit of a layer is on for any goal, D is the constant its output
bias holds and G gets no gradient (docs/benchmarks.md, "the discriminator dies"). For G,
the share of draws with |tanh| > 0.99 per dimension and the mean of 1 - tanh^2, the
factor G's gradient passes through. Needs numpy and safetensors (the project's .venv).
"""
import json
import sys

import numpy as np
from safetensors import safe_open


def layers(tensors, prefix):
    count = sum(1 for k in tensors if k.startswith(prefix + ".") and k.endswith(".weight"))
    return [(tensors[f"{prefix}.{i}.weight"], tensors[f"{prefix}.{i}.bias"]) for i in range(count)]


def forward(net, x, slope):
    """The MLP's output and each hidden layer's pre-activation."""
    pre = []
    for i, (w, b) in enumerate(net):
        x = x @ w.T + b
        if i + 1 < len(net):
            pre.append(x)
            x = np.maximum(x, slope * x)
    return x[:, 0] if x.shape[1] == 1 else x, pre


def report(path):
    with safe_open(path, "np") as f:
        tensors = {k: f.get_tensor(k) for k in f.keys()}
        meta = f.metadata() or {}
    gans = sorted(k[: -len(".generator.0.weight")] for k in tensors if k.endswith(".generator.0.weight"))
    if not gans:
        print(f"{path}: no goal GAN in this checkpoint (a best checkpoint holds the policy only)")
        return
    for gan in gans:
        saved = json.loads(meta[gan])
        config, bounds = saved["config"], saved["bounds"]
        slope = 0.2 if config.get("discriminator_activation", "relu") == "leaky_relu" else 0.0
        lo, hi = np.array(bounds["lo"]), np.array(bounds["hi"])
        mid, reach = (lo + hi) / 2, (1 + config["margin"]) * (hi - lo) / 2
        book = gan.rsplit(".gan", 1)[0]
        alpha = json.loads(meta[book])["schedule"] if book in meta else {}
        g_net, d_net = layers(tensors, gan + ".generator"), layers(tensors, gan + ".discriminator")
        z = np.random.default_rng(0).random((5000, config["noise_size"])).astype(np.float32)
        u_generated = np.tanh(forward(g_net, z, 0.0)[0])
        print(f"{path}: {gan}, margin {config['margin']}, D {'leaky ReLU' if slope else 'ReLU'}, "
              f"alpha schedule {alpha}")
        print(f"  G: |tanh| > 0.99 share per dimension {np.round((np.abs(u_generated) > 0.99).mean(0), 3)}, "
              f"mean 1 - tanh^2 {np.round((1 - u_generated ** 2).mean(0), 3)}")
        sets = [("generated", u_generated)]
        for part in ("desired", "achieved"):
            pool = tensors.get(f"{book}.pools.{part}")
            if pool is not None and len(pool):
                sets.append((part, ((np.clip(pool, lo, hi) - mid) / reach).astype(np.float32)))
        for name, u in sets:
            score, pre = forward(d_net, u, slope)
            on = ", ".join(
                f"layer {i + 1}: {(p > 0).sum(1).mean():.1f} of {p.shape[1]} on per goal, "
                f"{int((p > 0).any(0).sum())} on for some goal" for i, p in enumerate(pre))
            print(f"  D on {name:9s} ({len(u)}): mean {score.mean():.3f}, std {score.std():.4f}; {on}")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for checkpoint in sys.argv[1:]:
        report(checkpoint)
