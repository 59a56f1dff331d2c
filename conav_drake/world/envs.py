"""Gymnasium faces of CoNavWorld: a vector env (B episodes) and a single env (for env_checker)."""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from conav_drake.world.config import ScenarioConfig
from conav_drake.world.world import CoNavWorld


class CoNavVectorEnv(VectorEnv):
    """B episodes stepped together; ended episodes reset in the same step (SAME_STEP autoreset)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, config: ScenarioConfig, num_envs: int, seed: int | None = None):
        self.world = CoNavWorld(config, num_envs, seed)
        self.num_envs = num_envs
        self.single_observation_space = self.world.single_observation_space
        self.single_action_space = self.world.single_action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        return self.world.reset(seed=seed), {}

    def step(self, actions):
        return self.world.step(np.asarray(actions))


class CoNavEnv(gymnasium.Env):
    """One episode at a time (B = 1), unbatched observations and actions."""

    metadata = {"render_modes": []}

    def __init__(self, config: ScenarioConfig, seed: int | None = None):
        self.world = CoNavWorld(config, 1, seed)
        self.observation_space = self.world.single_observation_space
        self.action_space = self.world.single_action_space
        self._initial_seed = seed  # seeds the first reset() that names no seed, and np_random with it

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = self._initial_seed if seed is None else seed
        self._initial_seed = None
        super().reset(seed=seed)
        if seed is None and self.world._needs_reset:
            seed = int(self.np_random.integers(2**31))
        obs = self.world.reset(seed=seed)
        return {key: value[0] for key, value in obs.items()}, {}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.world.step(np.asarray(action, dtype=float)[None])
        if "final_obs" in info:
            obs = info["final_obs"]  # the episode ended: report its last state, not the next episode's
        single = {key: value[0] for key, value in obs.items()}
        details = {key: value[0] for key, value in info.items() if isinstance(value, np.ndarray)}
        return single, float(reward[0]), bool(terminated[0]), bool(truncated[0]), details
