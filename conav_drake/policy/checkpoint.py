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

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from conav_drake.config import ConfigError, from_dict, to_dict
from conav_drake.policy.network import CoNavNetwork, NetworkConfig
from conav_drake.weights import state_dict_problems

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
    tmp.chmod(0o644)  # safetensors creates its files owner-only; a policy is meant to be shared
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
    problems = state_dict_problems(network, state)
    if problems:
        raise CheckpointError(f"{path}: weights do not fit the {config.variant} architecture: {'; '.join(problems)}")
    try:
        network.load_state_dict(state, strict=True)
    except RuntimeError as error:  # anything the check above does not foresee
        raise CheckpointError(f"{path}: weights do not load: {str(error).splitlines()[0]}") from None
    network.eval()
    return network, metadata


def load_weights_into(network: CoNavNetwork, path: str | Path) -> dict:
    """Loads a checkpoint into an existing network, requiring the same architecture."""
    loaded, metadata = load_policy(path, expected=network.config)
    network.load_state_dict(loaded.state_dict())
    return metadata


# The input weights that may grow between architectures, with the named input blocks they read.
_GROWABLE_INPUTS = {
    "node.weight_ih": lambda config: config.node_inputs,
    "patient_edge.embed.0.weight": lambda config: config.patient_inputs,
}


def _is_prefix(short: tuple, long: tuple) -> bool:
    return len(short) < len(long) and long[: len(short)] == short


def warm_start(network: CoNavNetwork, path: str | Path) -> dict:
    """Copies a checkpoint of another architecture into `network` wherever the two agree.

    A parameter of the same name and shape is copied. An input weight whose inputs grew at the end
    (RNN_p's hands-handle offset after v_p; RNN_n's lidar or patient block after [att, x], in
    NetworkConfig.node_inputs' order) keeps the checkpoint's columns and gets zeros for the new
    ones, so the new inputs start out ignored. Parameters the checkpoint lacks (V2's
    lidar edge when starting from V1) keep their fresh initialisation; the checkpoint's extra ones
    are dropped. Any other difference raises CheckpointError naming the parameter.

    Returns {"path", "copied", "widened", "new", "dropped", "training"} (parameter names; the
    checkpoint's training record).
    """
    source, metadata = load_policy(path)
    theirs = source.state_dict()
    ours = network.state_dict()
    report = {"path": str(path), "copied": [], "widened": [], "new": [], "dropped": sorted(set(theirs) - set(ours))}
    merged = {}
    for name, target in ours.items():
        if name not in theirs:
            report["new"].append(name)
            merged[name] = target
            continue
        weights = theirs[name]
        layouts = (_GROWABLE_INPUTS[name](source.config), _GROWABLE_INPUTS[name](network.config)) \
            if name in _GROWABLE_INPUTS else None
        if weights.shape == target.shape and (layouts is None or layouts[0] == layouts[1]):
            report["copied"].append(name)
            merged[name] = weights
        elif layouts is not None and _is_prefix(*layouts) and weights.shape[0] == target.shape[0] \
                and weights.shape[1] < target.shape[1]:
            report["widened"].append(name)
            merged[name] = torch.cat([weights, weights.new_zeros(target.shape[0], target.shape[1] - weights.shape[1])], dim=1)
        else:
            found = f"inputs {list(layouts[0])}, " if layouts else ""
            wanted = f"inputs {list(layouts[1])}, " if layouts else ""
            ours_config, theirs_config = to_dict(network.config), to_dict(source.config)
            differing = {k: (theirs_config[k], v) for k, v in ours_config.items() if theirs_config.get(k) != v}
            raise CheckpointError(f"{path}: parameter {name} ({found}shape {tuple(weights.shape)}) does not fit "
                                  f"the {network.config.variant} network's ({wanted}shape {tuple(target.shape)}); "
                                  f"only {sorted(_GROWABLE_INPUTS)} may differ, by inputs appended at the end. "
                                  f"Network settings (checkpoint, this network): {differing}")
    network.load_state_dict(merged, strict=True)
    report["training"] = metadata.get("training", {})
    return report


__all__ = ["CheckpointError", "load_policy", "load_weights_into", "read_metadata", "save_policy", "warm_start"]
