"""`conav perception-train`: train the U-Net leg detector on synthetic rear scans (resumable)."""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import sys
from pathlib import Path

from conav_drake.commands import output_file

# The shipped detectors live in the repository's models/perception/ and a run's checkpoint and log
# in its out/perception/, wherever conav is run from: a --resume from another directory finds the
# run it continues instead of starting afresh over the shipped weights.
REPOSITORY = Path(__file__).resolve().parents[2]
DEFAULT_WEIGHTS = REPOSITORY / "models" / "perception" / "unet_legs.safetensors"
DEFAULT_CLASSICAL = REPOSITORY / "models" / "perception" / "classical_legs.json"
DEFAULT_CHECKPOINT = REPOSITORY / "out" / "perception" / "unet_checkpoint.pt"
DEFAULT_LOG = REPOSITORY / "out" / "perception" / "unet_train_log.csv"


def display_path(path: Path) -> str:
    """`path` relative to the repository when inside it (stable in committed outputs)."""
    try:
        return str(Path(path).resolve().relative_to(REPOSITORY))
    except ValueError:
        return str(path)


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "perception-train",
        help="train the U-Net leg segmenter (synthetic rear-lidar scans); resumes from its checkpoint",
        description=__doc__,
    )
    parser.add_argument("--detector", choices=["unet", "classical"], default="unet",
                        help="train the U-Net (default) or fit the classical baseline's classifier")
    parser.add_argument("--config", type=Path, help="TrainConfig YAML (fields of conav_drake.perception.training.TrainConfig)")
    parser.add_argument("--steps", type=int, help="total optimizer steps (overrides the config)")
    parser.add_argument("--weights", type=output_file(), help=f"output: U-Net safetensors (+ .json next to it), default "
                        f"{display_path(DEFAULT_WEIGHTS)}; classical JSON, default {display_path(DEFAULT_CLASSICAL)}")
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT,
                        help=f"the resumable training state, default {display_path(DEFAULT_CHECKPOINT)}")
    parser.add_argument("--log", type=Path, default=DEFAULT_LOG,
                        help=f"CSV training log, default {display_path(DEFAULT_LOG)}")
    parser.add_argument("--resume", action="store_true", help="continue from --checkpoint if it exists")
    parser.add_argument("--stop-after", type=int, help="run at most this many steps now (resume later with --resume)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--no-progress", action="store_true", help="hide the tqdm bars")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from conav_drake.config import ConfigError, load_yaml

    if args.threads < 1:
        raise ConfigError(f"--threads: must be >= 1, got {args.threads}")
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    import torch

    from conav_drake.perception.training import TrainConfig, fit_classical, train_unet

    torch.set_num_threads(args.threads)
    config = load_yaml(TrainConfig, args.config) if args.config else TrainConfig()
    if args.steps is not None:
        if args.steps < 0:
            raise ConfigError(f"--steps: must be >= 0, got {args.steps}")
        config = dataclasses.replace(config, steps=args.steps)
    if args.stop_after is not None and args.stop_after < 1:
        raise ConfigError(f"--stop-after: must be >= 1 (steps to run now), got {args.stop_after}")
    command = "conav " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    if args.detector == "classical":
        path = args.weights or DEFAULT_CLASSICAL
        metadata = fit_classical(config, path=path, command=command)
        print(f"wrote {path} (fitted on {metadata['training']['scans']} scans in {metadata['training']['wall_time_s']} s)")
        return 0
    args.weights = args.weights or DEFAULT_WEIGHTS
    metadata = train_unet(
        config,
        weights_path=args.weights,
        checkpoint_path=args.checkpoint,
        log_path=args.log,
        resume=args.resume,
        command=command,
        stop_after=args.stop_after,
        show_progress=not args.no_progress,
    )
    info = metadata["training"]
    if info["steps"] < info["planned_steps"]:
        print(f"checkpointed {args.checkpoint} at step {info['steps']} of {info['planned_steps']} "
              f"(validation loss {info['final_validation_loss']}); --resume finishes it and writes {args.weights}")
        return 0
    print(f"wrote {args.weights} ({metadata['parameters']} parameters, {info['steps']} steps, "
          f"validation loss {info['final_validation_loss']}, {info['wall_time_s']} s)")
    return 0
