#!/usr/bin/env python3
"""Env steps/s of mamic through Python (gymnasium API), single env and vectorised, with
random actions; run it next to `mamic bench sim push` and the peer's FetchPush-v4."""
import argparse
import time

import numpy as np
import gymnasium as gym

import mamic

p = argparse.ArgumentParser()
p.add_argument("--scene", default="push")
p.add_argument("--seconds", type=float, default=5.0)
p.add_argument("--num-envs", type=int, default=8)
p.add_argument("--threads", type=int, default=2)
args = p.parse_args()


def single():
    env = mamic.MamicEnv(args.scene)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(1000, 4)).astype(np.float32)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < args.seconds:
        for a in actions:
            _, _, _, truncated, _ = env.step(a)
            if truncated:
                env.reset()
        steps += len(actions)
    return steps / (time.perf_counter() - start)


def vectorised():
    env = mamic.make_vec(args.scene, args.num_envs, threads=args.threads)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(100, args.num_envs, 4)).astype(np.float32)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < args.seconds:
        for a in actions:
            env.step(a)
        steps += len(actions) * args.num_envs
    return steps / (time.perf_counter() - start)


print(f"mamic {args.scene} through Python, 1 env: {single():.0f} env steps/s")
print(f"mamic {args.scene} through Python, {args.num_envs} envs on {args.threads} threads: {vectorised():.0f} env steps/s")
