"""Snapshots of plain-numpy simulator objects, for exact training resumes without pickle.

`snapshot_object_state(obj)` walks the object's attributes and keeps what changes while it runs:
numpy arrays (as torch tensors), numpy Generators (their bit-generator state as JSON), Python
scalars, and, recursively, objects holding those. Frozen dataclasses without arrays (configs) are
left out: they are rebuilt from the config; frozen containers of arrays (e.g. per-episode
obstacle polygons) are kept and restored by copying into their arrays. The result loads with
`torch.load(weights_only=True)`; `restore_object_state` writes it back in place.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import torch

_SCALARS = (bool, int, float, str, type(None))


def _is_config(value) -> bool:
    """A frozen dataclass holding no arrays: immutable configuration, not state."""
    if not (dataclasses.is_dataclass(value) and not isinstance(value, type) and value.__dataclass_params__.frozen):
        return False
    return not any(isinstance(getattr(value, f.name), np.ndarray) for f in dataclasses.fields(value))


def _snapshot(value):
    if isinstance(value, np.ndarray):
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(value).copy()), "dtype": str(value.dtype)}
    if isinstance(value, np.random.Generator):
        return {"__generator__": json.dumps(value.bit_generator.state)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, _SCALARS):
        return value
    if isinstance(value, (list, tuple)) and all(isinstance(v, _SCALARS) for v in value):
        return list(value)
    if _is_config(value) or callable(value):
        return None
    if hasattr(value, "__dict__"):
        return {"__object__": snapshot_object_state(value)}
    return None


def snapshot_object_state(obj) -> dict:
    """The mutable state of `obj` (see the module docstring)."""
    state = {}
    for name, value in vars(obj).items():
        snap = _snapshot(value)
        if snap is not None:
            state[name] = snap
    return state


def restore_object_state(obj, state: dict) -> None:
    """Writes a snapshot back into `obj` (which must be built from the same config)."""
    for name, snap in state.items():
        current = getattr(obj, name)
        if isinstance(snap, dict) and "__ndarray__" in snap:
            array = snap["__ndarray__"].numpy().astype(snap["dtype"], copy=True)
            if isinstance(current, np.ndarray) and current.shape == array.shape and current.flags.writeable:
                np.copyto(current, array)  # in place: also works inside frozen containers
            else:
                object.__setattr__(obj, name, array)
        elif isinstance(snap, dict) and "__generator__" in snap:
            current.bit_generator.state = json.loads(snap["__generator__"])
        elif isinstance(snap, dict) and "__object__" in snap:
            restore_object_state(current, snap["__object__"])
        elif isinstance(current, tuple):
            object.__setattr__(obj, name, tuple(snap))
        else:
            object.__setattr__(obj, name, snap)
