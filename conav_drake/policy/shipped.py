"""The trained policies shipped in models/policies/ (no torch import: configs check names cheaply)."""

from __future__ import annotations

from pathlib import Path

from conav_drake.config import ConfigError

SHIPPED_POLICIES_DIR = Path(__file__).resolve().parent.parent.parent / "models" / "policies"
# v1: the paper's V1 inputs plus the goal offset, contact-weighted imitation (docs/policy.md, session 15);
# v1_ppo: the V1 of sessions 3-14 (imitation, then PPO), which v1_deploy was fine-tuned from;
# v1_deploy: v1_ppo fine-tuned to run behind the safety layer (session 9); v1_offset: V1's network also
# reading the hands-handle offset, trained as v1 is (session 11); v1_layer: v1 fine-tuned by PPO with a
# time cost, half its environments behind the OSQP filter (session 18).
SHIPPED_MODELS = ("v1", "v2", "dsrnn", "v1_deploy", "v1_offset", "v1_ppo", "v1_layer")


def shipped_checkpoint(name: str) -> Path:
    """Where the shipped model `name` (one of SHIPPED_MODELS) lies, whatever the working directory."""
    return SHIPPED_POLICIES_DIR / f"{name}.safetensors"


def unknown_policy_error(name: str) -> ConfigError:
    """The error for a `--policy` / `policy:` value that names no policy, listing what it may be."""
    from conav_drake.world.policies import SCRIPTED_POLICIES

    return ConfigError(f"policy: must be a scripted policy {list(SCRIPTED_POLICIES)}, a shipped model "
                       f"{list(SHIPPED_MODELS)} or an existing .safetensors checkpoint, got {name!r}")
