"""Evaluates every kept checkpoint of a training run and names the best one.

Usage: .venv/bin/python scripts/select_checkpoint.py RUN_DIR [--scenario circle_crossing] [--humans 5 10 17]
       [--episodes 200] [--seed 500] [--crowd-reacts yes|no] [--last K] [--filter] [--stop] [--base instant|plant]
Reads RUN_DIR/checkpoints/policy_*.safetensors (written by `conav train --keep-checkpoints`),
evaluates each on the scenario (default circle crossing) at each human count with a validation seed (not the Table 1
seed, 1000, so the selection does not tune on the test episodes), prints one row per checkpoint
and writes RUN_DIR/selection.json; the best mean success (ties: fewer contact losses) is printed
last, ready for `scripts/ship_policy.py MODEL RUN_DIR CHECKPOINT`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from conav_drake.control.world_adapter import behind_safety_layer
from conav_drake.evaluate import run_episodes, summarize
from conav_drake.policy.runner import load_any_policy, scenario_for_policy
from conav_drake.world.config import BASE_HELP, BASE_MODELS, scenario_config
from conav_drake.world.world import CoNavWorld


def evaluate(checkpoint: Path, scenario_name: str, humans: int, episodes: int, seed: int, reacts: bool,
             safety_filter: bool = False, stop: bool = False, base: str | None = None) -> dict:
    scenario = scenario_config(scenario_name, humans=humans, crowd_reacts=reacts, base=base)
    world = CoNavWorld(scenario_for_policy(scenario, str(checkpoint)), min(64, episodes), seed=seed)
    policy = load_any_policy(str(checkpoint), world)
    if safety_filter or stop:
        # As deployed (and as `conav train --filter --stop` trains): the ablation's filter and stop.
        policy = behind_safety_layer(policy, world, scenario, safety_filter, stop)
    return summarize(run_episodes(world, policy, episodes))["metrics"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--scenario", default="circle_crossing")
    parser.add_argument("--humans", type=int, nargs="+", default=[5, 10, 17])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=500)
    parser.add_argument("--crowd-reacts", choices=("yes", "no"), default="yes")
    parser.add_argument("--last", type=int, default=None, help="only the last K checkpoints")
    parser.add_argument("--filter", action="store_true", help="evaluate with the OSQP safety filter")
    parser.add_argument("--stop", action="store_true", help="evaluate with the safety stop")
    parser.add_argument("--base", choices=tuple(BASE_MODELS), help=BASE_HELP)
    args = parser.parse_args()
    torch.set_num_threads(1)
    checkpoints = sorted((args.run_dir / "checkpoints").glob("policy_*.safetensors"))
    if not checkpoints:
        raise SystemExit(f"{args.run_dir}/checkpoints holds no policy_*.safetensors (train with --keep-checkpoints)")
    if args.last:
        checkpoints = checkpoints[-args.last:]
    rows = []
    for checkpoint in tqdm(checkpoints, desc="checkpoints"):
        cells = {h: evaluate(checkpoint, args.scenario, h, args.episodes, args.seed, args.crowd_reacts == "yes",
                          args.filter, args.stop, args.base) for h in args.humans}
        row = {"checkpoint": str(checkpoint),
               "success": float(np.mean([c["success"] for c in cells.values()])),
               "contact_loss": float(np.mean([c["contact_loss"] for c in cells.values()])),
               "cells": {str(h): {k: c[k] for k in ("success", "collision_dynamic", "contact_loss", "timeout")}
                         for h, c in cells.items()}}
        rows.append(row)
        per_count = " ".join(f"{h}: {100 * c['success']:.1f}" for h, c in cells.items())
        tqdm.write(f"{checkpoint.name}  success % {per_count}  mean {100 * row['success']:.1f}  "
                   f"contact loss {100 * row['contact_loss']:.1f}")
    best = max(rows, key=lambda r: (r["success"], -r["contact_loss"]))
    (args.run_dir / "selection.json").write_text(json.dumps({"settings": vars(args) | {"run_dir": str(args.run_dir)},
                                                              "rows": rows, "best": best["checkpoint"]}, indent=1))
    print(f"best: {best['checkpoint']} (mean success {100 * best['success']:.1f} %)")


if __name__ == "__main__":
    from conav_drake.config import ConfigError

    try:
        main()
    except ConfigError as error:  # a bad option value: one line, not a traceback
        raise SystemExit(f"select_checkpoint: {error}") from None
