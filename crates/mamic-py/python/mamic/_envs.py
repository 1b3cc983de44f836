"""gymnasium front ends over the Rust environments of mamic._mamic."""
import numpy as np
import gymnasium as gym
from gymnasium import spaces
from gymnasium.vector import VectorEnv
from gymnasium.error import Error as GymnasiumError
from gymnasium.utils import seeding
from gymnasium.vector.utils import batch_space

from . import _mamic


def _env_id(scene):
    """gymnasium id of a scene: "pick_and_place" -> "mamic/PickAndPlace-v0"."""
    return "mamic/" + "".join(part.capitalize() for part in scene.split("_")) + "-v0"


# gymnasium id -> (scene, air_goals): one id per Rust scene (so a new scene needs no
# change here), plus pick-and-place with its goals always in the air (the paper's
# "uniform").
ENV_IDS = {_env_id(scene): (scene, "half") for scene in _mamic.scene_names()}
ENV_IDS["mamic/PickAndPlaceUniform-v0"] = ("pick_and_place", "always")


def register_envs():
    """Registers every scene with gymnasium (idempotent)."""
    for env_id, (scene, air_goals) in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="mamic._envs:MamicEnv",
                kwargs={"scene": scene, "air_goals": air_goals},
                max_episode_steps=None,  # the env truncates itself at 50 steps, as Fetch's TimeLimit
            )


def _spaces(info):
    box = lambda n: spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)
    observation_space = spaces.Dict(
        {"observation": box(info.observation_size), "achieved_goal": box(3), "desired_goal": box(3)}
    )
    action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
    return observation_space, action_space


def _check_seed(seed):
    """A reset seed must be what gymnasium's own seeding takes, a non-negative Python
    int (``gymnasium.error.Error`` otherwise, as ``np_random`` raises it), and fit the
    Rust envs' 64-bit seeds."""
    if seed is None:
        return
    seeding.np_random(seed)
    if seed >= 2**64:
        raise GymnasiumError(f"Seed must be below 2**64 (the Rust environments' seeds are 64-bit), actual value: {seed}")


def _flags(info):
    """The receptor flags of one info dict or of a batch of them (SB3 passes an array of dicts)."""
    if info is None:
        return None
    if isinstance(info, dict):
        return info.get("receptor_activated")
    flags = [i.get("receptor_activated") for i in info]
    return None if any(f is None for f in flags) else np.asarray(flags, dtype=bool)


class MamicEnv(gym.Env):
    """One mamic scene with the Fetch goal-env API.

    ``step`` returns (obs, reward, terminated, truncated, info); truncated is True at
    step 50; ``info["is_success"]`` is 1.0 or 0.0 (Fetch's convention), and in the
    receptor scene ``info["receptor_activated"]`` carries the flag that
    ``compute_reward`` needs for relabelled goals.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, scene="push", air_goals="half", render_mode=None, width=480, height=360):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array'; got {render_mode!r}")
        self._env = _mamic.Env(scene, air_goals, width, height)
        info = self._env.info()
        self.scene = scene
        self.render_mode = render_mode
        self.observation_space, self.action_space = _spaces(info)
        self.max_episode_steps = info.max_episode_steps
        self.distance_threshold = info.distance_threshold
        self._has_receptor = info.has_receptor

    def reset(self, *, seed=None, options=None):
        _check_seed(seed)
        super().reset(seed=seed)
        if seed is None:
            # Draw the Rust env's seed from gymnasium's np_random, so that a seeded
            # first reset fixes every later episode too.
            seed = int(self.np_random.integers(0, 2**63 - 1))
        o, a, d = self._env.reset(seed)
        return {"observation": o, "achieved_goal": a, "desired_goal": d}, {}

    def step(self, action):
        o, a, d, reward, terminated, truncated, success, activated = self._env.step(action)
        info = {"is_success": 1.0 if success else 0.0}
        if activated is not None:
            info["receptor_activated"] = activated
        return {"observation": o, "achieved_goal": a, "desired_goal": d}, reward, terminated, truncated, info

    def compute_reward(self, achieved_goal, desired_goal, info):
        """Sparse reward 0/-1 for goals (3,) or batches (N, 3); `info` a dict or a batch of dicts."""
        return _mamic.compute_reward(self.scene, achieved_goal, desired_goal, _flags(info) if self._has_receptor else None)

    def render(self):
        if self.render_mode == "rgb_array":
            return self._env.render()
        return None


class MamicVectorEnv(VectorEnv):
    """N Rust environments stepped in one call (physics on threads, without the GIL).

    gymnasium's vector API with next-step autoreset: the step after an episode is
    truncated resets that environment (its action is ignored, reward 0)."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, scene, num_envs, threads=0, air_goals="half", seed=None):
        self._envs = _mamic.VecEnv(scene, num_envs, threads, air_goals)
        info = self._envs.info()
        self.scene = scene
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(info)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._has_receptor = info.has_receptor
        self._needs_reset = np.zeros(num_envs, dtype=bool)
        self._seed = seed

    def reset(self, *, seed=None, options=None):
        seed = self._seed if seed is None else seed
        # The single env's checks: gymnasium's error for a negative or non-integer seed.
        _check_seed(seed)
        super().reset(seed=seed)
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1, dtype=np.uint64)[0])
        self._seed = None
        o, a, d = self._envs.reset_seeded(seed)
        self._needs_reset[:] = False
        return {"observation": o, "achieved_goal": a, "desired_goal": d}, {}

    def step(self, actions):
        resetting = self._needs_reset.copy()
        o, a, d, reward, terminated, truncated, success, activated = self._envs.step(actions)
        if resetting.any():
            o, a, d = self._envs.reset_done(resetting.tolist())
            reward = np.where(resetting, 0.0, reward)
            terminated = np.where(resetting, False, terminated)
            truncated = np.where(resetting, False, truncated)
            success = np.where(resetting, False, success)
        self._needs_reset = terminated | truncated
        info = {"is_success": success.astype(np.float64), "_is_success": np.ones(self.num_envs, dtype=bool)}
        if activated is not None:
            info["receptor_activated"] = activated
            info["_receptor_activated"] = np.ones(self.num_envs, dtype=bool)
        return {"observation": o, "achieved_goal": a, "desired_goal": d}, reward, terminated, truncated, info

    def compute_reward(self, achieved_goal, desired_goal, info):
        if not self._has_receptor:
            flags = None
        elif isinstance(info, dict):  # the vector env's own info: arrays per key
            flags = info.get("receptor_activated")
        else:
            flags = _flags(info)
        return _mamic.compute_reward(self.scene, achieved_goal, desired_goal, flags)
