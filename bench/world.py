"""Benchmark of the fast world: env-steps per second, one env-step = one episode advancing one dt.

Single thread, scripted `straight` robot, circle crossing with ORCA humans (DS-RNN's setting). Prints
one JSON object. 50 humans do not fit DS-RNN's 6 m circle (placement reports the density as
impossible), so N = 50 runs on a 25 m circle; the other counts use the default 6 m.

    OMP_NUM_THREADS=1 .venv/bin/python bench/world.py [--steps 200] [--scenario circle_crossing]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from conav_drake.config import ConfigError, from_dict  # noqa: E402
from conav_drake.world.config import ScenarioConfig, scenario_config  # noqa: E402
from conav_drake.world.policies import make_policy  # noqa: E402
from conav_drake.world.world import CoNavWorld  # noqa: E402

BATCHES = (1, 64)
HUMANS = (5, 10, 17, 50)


def _config(scenario: str, humans: int) -> ScenarioConfig:
    if scenario == "circle_crossing" and humans > 17:
        return from_dict(ScenarioConfig, {"humans": humans, "circle_crossing": {"circle_radius_m": 25.0}})
    return scenario_config(scenario, humans=humans)


def measure(scenario: str, batch: int, humans: int, steps: int, seed: int = 0) -> tuple[float, float]:
    """(env-steps per wall-clock second, env-steps per CPU second of this process)."""
    world = CoNavWorld(_config(scenario, humans), batch, seed=seed)
    policy = make_policy("straight", world)
    obs = world.reset()
    for _ in range(5):  # warm-up
        obs, *_ = world.step(policy(obs))
    start, cpu_start = time.perf_counter(), time.process_time()
    for _ in range(steps):
        obs, _r, terminated, truncated, _info = world.step(policy(obs))
        policy.reset(terminated | truncated)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return batch * steps / wall, batch * steps / cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--scenario", default="circle_crossing")
    args = parser.parse_args()
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    wall, cpu = {}, {}
    for batch in BATCHES:
        for humans in HUMANS:
            key = f"B{batch}_N{humans}"
            try:
                wall[key], cpu[key] = (round(v, 1) for v in measure(args.scenario, batch, humans, args.steps))
            except ConfigError as error:  # e.g. 50 humans do not fit the corridor
                wall[key] = cpu[key] = None
                print(f"{key}: {error}", file=sys.stderr)
    # On a shared machine wall-clock rates drop when other processes compete for the core; the
    # CPU-time rate is what one core delivers to this process.
    print(json.dumps({"env_steps_per_s": wall, "env_steps_per_cpu_s": cpu, "scenario": args.scenario, "steps": args.steps,
                      "numpy": np.__version__, "omp_num_threads": os.environ["OMP_NUM_THREADS"]}))


if __name__ == "__main__":
    main()
