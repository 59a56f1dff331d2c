"""Copies a training run's policy into models/policies/ with its log and a provenance note.

Usage: .venv/bin/python scripts/ship_policy.py MODEL RUN_DIR [CHECKPOINT]
CHECKPOINT (default RUN_DIR/policy.safetensors) may be one of RUN_DIR/checkpoints/*.safetensors,
the one an evaluation picked. Writes models/policies/MODEL.safetensors, MODEL_log.csv (the run's
log up to that checkpoint) and MODEL.md (command, steps, wall time, machine, and the stage it
started from, all read from the checkpoint's metadata).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from conav_drake.config import ConfigError
from conav_drake.policy.checkpoint import load_policy, read_metadata
from conav_drake.policy.network import parameter_breakdown
from conav_drake.policy.ppo import PPOTrainer
from conav_drake.policy.shipped import SHIPPED_MODELS

DESTINATION = Path(__file__).resolve().parent.parent / "models" / "policies"


def describe(training: dict) -> str:
    return (f"- command: `{training.get('command')}`\n- environment steps: {training.get('env_steps'):,}\n"
            f"- updates: {training.get('updates')}\n- wall time: {training.get('wall_time_s', 0) / 60:.1f} min\n"
            f"- machine: {training.get('machine')}\n")


def ship(model: str, run_dir: str, checkpoint: str | None = None) -> None:
    if model not in SHIPPED_MODELS:
        raise ConfigError(f"MODEL: must be one of {list(SHIPPED_MODELS)}, got {model!r}")
    run = Path(run_dir)
    checkpoint = Path(checkpoint) if checkpoint else run / "policy.safetensors"
    for path in (checkpoint, run / "log.csv"):
        if not path.is_file():
            raise ConfigError(f"{path}: not found (RUN_DIR must be a conav train output directory)")
    network, _ = load_policy(checkpoint)  # refuses a corrupt or foreign file
    # A shipped name's network is its prefix (v1_layer is a V1): --policy MODEL and the tables
    # would otherwise run one network under another's label.
    expected = model.split("_")[0]
    if network.config.variant != expected:
        raise ConfigError(f"CHECKPOINT: {checkpoint} is a {network.config.variant} network, not the {expected} "
                          f"that {model!r} is")
    metadata = read_metadata(checkpoint)
    training = metadata["training"]
    DESTINATION.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(checkpoint, DESTINATION / f"{model}.safetensors")
    shutil.copyfile(run / "log.csv", DESTINATION / f"{model}_log.csv")
    # Rows logged after the last checkpoint describe updates this file does not contain.
    PPOTrainer.truncate_log(DESTINATION / f"{model}_log.csv", int(training["updates"]))
    summary = (f"Shipped from `{checkpoint}`. {network.config.variant} network, "
               f"{parameter_breakdown(network)['total']:,} trainable parameters. Trained with `conav train`:\n")
    note = [f"# `{model}.safetensors`\n", summary, describe(training)]
    stage = training.get("initialised_from")
    if stage:
        imitation = stage.get("training", {}).get("imitation")
        how = f"imitation of the `{imitation['teacher']}` teacher (DAgger)" if imitation else "an earlier stage"
        note += [f"\nInitialised from `{stage['path']}` ({how}), which was trained with:\n",
                 describe(stage.get("training", {}))]
    note.append(f"\nTraining log: `{model}_log.csv` (one row per PPO update). Continue it with "
                f"`scripts/train_curriculum.sh {model}`: it resumes from `models/training/` "
                "(saved there by `scripts/save_training.sh`).\n")
    (DESTINATION / f"{model}.md").write_text("".join(note))
    print(f"shipped {model} from {run}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", metavar="MODEL", help=f"the shipped name: one of {', '.join(SHIPPED_MODELS)}")
    parser.add_argument("run_dir", metavar="RUN_DIR", help="the conav train output directory")
    parser.add_argument("checkpoint", metavar="CHECKPOINT", nargs="?", help="default RUN_DIR/policy.safetensors")
    args = parser.parse_args(argv)
    try:
        ship(args.model, args.run_dir, args.checkpoint)
    except ConfigError as error:
        print(f"ship_policy: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
