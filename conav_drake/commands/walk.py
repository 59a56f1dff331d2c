"""`conav walk`: an open-loop scripted walk of the plant (robot + patient), a plant check."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from conav_drake.commands import PLOT_SUFFIXES, output_file


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "walk",
        help="drive the plant along a scripted path with the patient walking behind (plant check)",
        description=(
            "Simulates the Ridgeback + Panda + patient plant open loop: the base follows a scripted "
            "path through its velocity-controlled joints while the patient walks the same velocity "
            "profile holding the handle. Prints tracking and contact metrics and writes a plot."
        ),
    )
    parser.add_argument("--config", type=Path, help="ScriptedWalkConfig YAML (defaults built in)")
    parser.add_argument("--json", type=output_file(), help="write the metrics as JSON to this path")
    parser.add_argument("--plot", type=output_file(*PLOT_SUFFIXES), default=Path("out/walk.png"), help="top-down trajectory plot (PNG)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from conav_drake.config import load_yaml
    from conav_drake.plots import plot_walk
    from conav_drake.scripted_walk import ScriptedWalkConfig, run_scripted_walk

    config = load_yaml(ScriptedWalkConfig, args.config) if args.config else ScriptedWalkConfig()
    result = run_scripted_walk(config)
    metrics = result["metrics"]
    width = max(len(k) for k in metrics)
    print("Scripted co-navigation walk (Drake, discrete SAP plant)")
    for key, value in metrics.items():
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {key:<{width}}  {shown}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"metrics": metrics}, indent=2))
        print(f"wrote {args.json}")
    plot_walk(result, args.plot)
    print(f"wrote {args.plot}")
    return 0
