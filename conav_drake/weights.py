"""What keeps a saved state dict from loading into a torch module, in words (policy and U-Net files)."""

from __future__ import annotations


def _listed(names: list[str]) -> str:
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def state_dict_problems(module, state: dict) -> list[str]:
    """Missing, unexpected, misshapen and non-finite tensors of `state` for `module`, at most three
    of each named; empty when `module.load_state_dict(state, strict=True)` loads finite weights."""
    shapes = {name: tuple(tensor.shape) for name, tensor in module.state_dict().items()}
    missing = [name for name in shapes if name not in state]
    unexpected = [name for name in state if name not in shapes]
    misshapen = [f"{name} {tuple(state[name].shape)} (expected {shapes[name]})"
                 for name in shapes if name in state and tuple(state[name].shape) != shapes[name]]
    non_finite = [name for name, tensor in state.items()
                  if tensor.is_floating_point() and not bool(tensor.isfinite().all())]
    return [f"{label}: {_listed(names)}" for label, names in (
        ("missing", missing), ("unexpected", unexpected), ("misshapen", misshapen),
        ("non-finite (NaN or inf)", non_finite)) if names]
