"""Policy checkpoints: weights in safetensors, architecture and observation config beside them.

A checkpoint is one `.safetensors` file. Its tensors are the network's state dict; its metadata
(string-valued, part of the safetensors header) holds JSON for the network config, the observation
config the policy was trained on, and how it was trained. Loading never unpickles anything, and a
corrupt file, a file of another kind or a mismatched architecture raises `CheckpointError` saying
which.
"""

from __future__ import annotations

import json
from pathlib import Path

from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from conav_drake.config import ConfigError, from_dict, to_dict
from conav_drake.policy.network import CoNavNetwork, NetworkConfig

FORMAT = "conav-drake-policy/1"


class CheckpointError(ConfigError):
    """A policy checkpoint cannot be used: corrupt, not ours, or not matching the architecture."""


def save_policy(path: str | Path, network: CoNavNetwork, observation: dict | None = None, training: dict | None = None) -> None:
    """Writes weights + configs atomically (a partial file never replaces a good one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = {
        "format": FORMAT,
        "network": json.dumps(to_dict(network.config)),
        "observation": json.dumps(observation or {}),
        "training": json.dumps(training or {}),
    }
    tensors = {name: t.detach().contiguous().cpu() for name, t in network.state_dict().items()}
    tmp = path.with_suffix(path.suffix + ".tmp")
    save_file(tensors, str(tmp), metadata=metadata)
    tmp.replace(path)


def read_metadata(path: str | Path) -> dict:
    """The checkpoint's metadata, JSON fields decoded."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        with safe_open(str(path), framework="pt") as handle:
            metadata = handle.metadata() or {}
    except (SafetensorError, OSError, ValueError) as error:
        raise CheckpointError(f"{path}: not a readable safetensors file ({error})") from None
    if metadata.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a conav-drake policy checkpoint (format {metadata.get('format')!r}, expected {FORMAT!r})")
    try:
        return {k: json.loads(v) if k != "format" else v for k, v in metadata.items()}
    except json.JSONDecodeError as error:
        raise CheckpointError(f"{path}: corrupt metadata ({error})") from None


def load_policy(path: str | Path, expected: NetworkConfig | None = None) -> tuple[CoNavNetwork, dict]:
    """Builds the network a checkpoint describes and loads its weights.

    If `expected` is given, the checkpoint's architecture must equal it. Returns (network in eval
    mode, metadata).
    """
    metadata = read_metadata(path)
    try:
        config = from_dict(NetworkConfig, metadata["network"])
    except (ConfigError, KeyError) as error:
        raise CheckpointError(f"{path}: network config unusable: {error}") from None
    if expected is not None and config != expected:
        differing = {k: (v, getattr(config, k)) for k, v in to_dict(expected).items() if to_dict(config)[k] != v}
        raise CheckpointError(f"{path}: architecture mismatch (expected, found): {differing}")
    network = CoNavNetwork(config)
    try:
        state = load_file(str(path))
    except (SafetensorError, OSError) as error:
        raise CheckpointError(f"{path}: corrupt tensors ({error})") from None
    try:
        network.load_state_dict(state, strict=True)
    except RuntimeError as error:
        first = str(error).splitlines()[0]
        raise CheckpointError(f"{path}: weights do not fit the {config.variant} architecture: {first}") from None
    network.eval()
    return network, metadata


def load_weights_into(network: CoNavNetwork, path: str | Path) -> dict:
    """Loads a checkpoint into an existing network, requiring the same architecture."""
    loaded, metadata = load_policy(path, expected=network.config)
    network.load_state_dict(loaded.state_dict())
    return metadata


__all__ = ["CheckpointError", "save_policy", "load_policy", "load_weights_into", "read_metadata"]
