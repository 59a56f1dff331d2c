"""`conav perception-eval`: detection AP, CPU time, EKF accuracy and consistency on the held-out test set."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from conav_drake.commands import PLOT_SUFFIXES, output_file
from conav_drake.commands.perception_train import DEFAULT_CLASSICAL, DEFAULT_WEIGHTS, display_path


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "perception-eval",
        help="evaluate the leg detectors and the gait EKF on the fixed synthetic test set",
        description=__doc__,
    )
    parser.add_argument("--json", type=output_file(), required=True, help="write the figures here as JSON")
    parser.add_argument("--plot", type=output_file(*PLOT_SUFFIXES), help="PNG: scan, grid, detections, EKF track (default: next to --json)")
    parser.add_argument("--table", type=output_file(), help="Markdown table (default: next to --json)")
    parser.add_argument("--config", type=Path, help="EvalConfig YAML (conav_drake.perception.evaluation.EvalConfig)")
    parser.add_argument("--unet", type=Path, default=DEFAULT_WEIGHTS,
                        help=f"U-Net safetensors, JSON next to it (default {display_path(DEFAULT_WEIGHTS)})")
    parser.add_argument("--classical", type=Path, default=DEFAULT_CLASSICAL,
                        help=f"classical detector JSON (default {display_path(DEFAULT_CLASSICAL)})")
    parser.add_argument("--episodes", type=int, help="test episodes (overrides the config)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import dataclasses

    import torch
    from tqdm import tqdm

    from conav_drake.config import ConfigError, load_yaml
    from conav_drake.perception.detectors import ClassicalLegDetector, UNetLegDetector
    from conav_drake.perception.evaluation import EvalConfig, evaluate, plot_evaluation, results_table

    torch.set_num_threads(1)  # the per-scan CPU times are for one core
    config = load_yaml(EvalConfig, args.config) if args.config else EvalConfig()
    if args.episodes is not None:
        if args.episodes < 1:
            raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
        config = dataclasses.replace(config, episodes=args.episodes)
    lidar = config.scene.lidar
    unet = UNetLegDetector.from_file(args.unet, lidar)
    classical = ClassicalLegDetector.from_file(args.classical, lidar)
    for name, detector in (("U-Net", unet), ("classical", classical)):
        if detector.grid != config.scene.grid:
            raise ConfigError(f"{name} detector was made for grid {detector.grid}, the test set uses {config.scene.grid}")
    with tqdm(total=7, desc="simulating test set", disable=args.no_progress) as bar:
        results, plot_data = evaluate(config, unet, classical, progress=bar)
    results["weights"] = {"unet": display_path(args.unet), "classical": display_path(args.classical)}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    table = results_table(results)
    table_path = args.table or args.json.with_suffix(".md")
    table_path.parent.mkdir(parents=True, exist_ok=True)
    table_path.write_text(table + "\n")
    plot_path = args.plot or args.json.with_suffix(".png")
    plot_path.parent.mkdir(parents=True, exist_ok=True)
    plot_evaluation(plot_data, unet, plot_path)
    print(table)
    print(f"wrote {args.json}, {table_path}, {plot_path}")
    return 0
