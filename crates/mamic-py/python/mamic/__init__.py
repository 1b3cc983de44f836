"""mamic: goal-conditioned robot learning with curricula (MaMiC) on a Rapier Fetch-like arm.

Importing mamic registers every scene with gymnasium::

    import gymnasium as gym
    import mamic
    env = gym.make("mamic/Push-v0")
    obs, info = env.reset(seed=0)

The environments follow Gymnasium-Robotics' Fetch goal-env API (Dict observations,
``compute_reward`` on single goals and on batches). They need no PyTorch.
"""
from ._mamic import compute_reward as _compute_reward, scene_names
from ._envs import MamicEnv, MamicVectorEnv, ENV_IDS, register_envs
from ._train import train, resume, evaluate, extract, load, read_metrics, Policy
from ._sweep import sweep

__all__ = ["MamicEnv", "MamicVectorEnv", "ENV_IDS", "register_envs", "scene_names", "make_vec", "train", "resume", "evaluate", "extract", "load", "read_metrics", "Policy", "sweep"]
__version__ = "0.1.0"

register_envs()


def make_vec(scene, num_envs, threads=0, air_goals="half", seed=None):
    """A gymnasium VectorEnv of `num_envs` Rust environments stepped in one call on threads."""
    return MamicVectorEnv(scene, num_envs, threads=threads, air_goals=air_goals, seed=seed)
