"""Running trained networks as policies of the fast world's protocol (conav_drake.world.policies).

`LearnedPolicy` wraps a `CoNavNetwork`: it keeps the recurrent state of B episodes, returns the
deterministic mean action (as DS-RNN's test does) and keeps the critic's value and the attention
weights of the last call for logging. `load_any_policy` resolves what a user types after
`--policy`: a scripted policy's name, a shipped model name (policy.shipped.SHIPPED_MODELS:
models/policies/) or a checkpoint path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from conav_drake.config import ConfigError
from conav_drake.policy.checkpoint import load_policy
from conav_drake.policy.network import CoNavNetwork, reset_hidden
from conav_drake.policy.shipped import SHIPPED_MODELS, shipped_checkpoint, unknown_policy_error


class LearnedPolicy:
    """A recurrent network as a `Policy`: __call__(observation) -> (B, 2), reset(done).

    For evaluation only: it puts the network in eval mode, and after a call `hidden` holds
    inference-mode tensors (no autograd, no in-place updates; `reset` returns ordinary ones).
    """

    def __init__(self, network: CoNavNetwork, num_envs: int, max_humans: int, deterministic: bool = True, seed: int = 0):
        self.network = network.eval()
        self.keys = network.config.observation_keys
        self.deterministic = deterministic
        self.generator = torch.Generator().manual_seed(seed)
        self.hidden = network.initial_hidden(num_envs, max_humans)
        self.last_value = np.zeros(num_envs)
        self.last_attention = np.zeros((num_envs, 0))

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        missing = [key for key in self.keys if key not in observation]
        if missing:
            raise ConfigError(
                f"observation: the {self.network.config.variant} policy needs {missing}; "
                "for v2 enable the scenario's observation.lidar"
            )
        obs = {key: torch.as_tensor(observation[key]) for key in self.keys}
        with torch.inference_mode():  # ~15 % faster than no_grad for one episode's small tensors
            out = self.network(obs, self.hidden)
            action = out.mean
            if not self.deterministic:
                action = action + out.log_std.exp() * torch.randn(action.shape, generator=self.generator)
        self.hidden = out.hidden
        self.last_value = out.value.numpy().astype(float)
        self.last_attention = out.attention.numpy().astype(float)
        return action.numpy().astype(float)

    def reset(self, done: np.ndarray) -> None:
        self.hidden = reset_hidden(self.hidden, torch.as_tensor(np.asarray(done, dtype=bool)))


def policy_variant(name_or_path: str) -> str | None:
    """The network variant a `--policy` value names (None for scripted policies)."""
    from conav_drake.world.policies import SCRIPTED_POLICIES

    if name_or_path in SCRIPTED_POLICIES:
        return None
    from conav_drake.policy.checkpoint import read_metadata

    return read_metadata(checkpoint_path(name_or_path))["network"].get("variant")


# What a network was trained to read, so the evaluated scenario must give the same (a checkpoint
# without a key predates it and used its default).
_READ_OBSERVATION_FIELDS = ("lidar_beams", "lidar_format", "goal_input", "goal_offset", "patient_offset")


def scenario_for_variant(scenario, variant: str | None):
    """The scenario with what a network variant reads switched on: V2 reads the front-lidar vector."""
    import dataclasses

    if variant == "v2" and not scenario.observation.lidar:
        observation = dataclasses.replace(scenario.observation, lidar=True)
        scenario = dataclasses.replace(scenario, observation=observation)
    return scenario


def scenario_for_policy(scenario, name_or_path: str):
    """The scenario a `--policy` value can run in: scenario_for_variant, and a learned policy gets
    the lidar format and goal input it was trained with."""
    import dataclasses

    variant = policy_variant(name_or_path)
    if variant is None:
        return scenario
    changes = trained_observation(checkpoint_path(name_or_path))
    scenario = dataclasses.replace(scenario, observation=dataclasses.replace(scenario.observation, **changes))
    return scenario_for_variant(scenario, variant)


def trained_observation(path) -> dict:
    """The observation fields a checkpoint's network was trained to read (those it records)."""
    from conav_drake.policy.checkpoint import read_metadata

    trained = read_metadata(path).get("observation", {}).get("observation", {})
    return {key: trained[key] for key in _READ_OBSERVATION_FIELDS if key in trained}


def checkpoint_path(name_or_path: str) -> Path:
    """The checkpoint a `--policy` value names: a shipped model or a file path."""
    if name_or_path in SHIPPED_MODELS:
        path = shipped_checkpoint(name_or_path)
        if not path.is_file():
            raise ConfigError(f"policy: no shipped {name_or_path} checkpoint at {path} (train one with `conav train`)")
        return path
    path = Path(name_or_path)
    if path.suffix != ".safetensors":
        raise unknown_policy_error(name_or_path)
    return path


def load_any_policy(name_or_path: str, world, deterministic: bool = True):
    """A scripted policy by name, or a learned one from a shipped name or checkpoint path."""
    from conav_drake.world.policies import SCRIPTED_POLICIES, make_policy

    if name_or_path in SCRIPTED_POLICIES:
        return make_policy(name_or_path, world)
    path = checkpoint_path(name_or_path)
    network, _ = load_policy(path)
    check_compatible(network, world.single_observation_space, str(path))
    return LearnedPolicy(network, world.num_envs, world.config.humans, deterministic=deterministic)


def check_compatible(network: CoNavNetwork, observation_space, source: str) -> None:
    """Raises ConfigError if the world's observations do not fit the network's inputs."""
    config = network.config
    spaces = observation_space.spaces
    sizes = {"robot_node": config.robot_node_size, "robot_temporal_edge": config.robot_temporal_edge_size}
    if config.uses_lidar:
        if "lidar" not in spaces:
            raise ConfigError(f"{source}: a v2 policy needs the lidar observation (scenario observation.lidar: true)")
        sizes["lidar"] = config.lidar_beams
    if config.patient_offset and "patient_offset" not in spaces:
        raise ConfigError(f"{source}: the policy reads the patient offset (scenario observation.patient_offset: true)")
    for key, size in sizes.items():
        got = spaces[key].shape[0]
        if got != size:
            raise ConfigError(f"{source}: the policy expects {key} of size {size}, the scenario gives {got}")
