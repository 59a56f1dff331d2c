"""`conav simulate`: run the co-navigation plant in Drake and report what happened."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="simulate the Drake diagram (robot + patient) and report metrics",
        description=(
            "Simulates the Ridgeback + Panda + patient plant in Drake: the base follows a scripted "
            "path through its velocity-controlled joints while the patient walks behind it holding "
            "the handle. Prints metrics, writes a JSON summary and a top-down plot."
        ),
    )
    parser.add_argument("--config", type=Path, help="ScriptedWalkConfig YAML (defaults built in)")
    parser.add_argument("--json", type=Path, help="write the metrics as JSON to this path")
    parser.add_argument(
        "--plot", type=Path, default=Path("out/simulate_walk.png"), help="top-down trajectory plot (PNG)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from conav_drake.config import load_yaml
    from conav_drake.scripted_walk import ScriptedWalkConfig, run_scripted_walk
    from conav_drake.plots import plot_walk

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
    if args.plot:
        plot_walk(result, args.plot)
        print(f"wrote {args.plot}")
    return 0
