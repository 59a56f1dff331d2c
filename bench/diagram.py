"""Speed of the full closed-loop Drake diagram (issue #7); prints one JSON object.

    OMP_NUM_THREADS=1 .venv/bin/python bench/diagram.py --policy v1_ppo --humans 10 --episodes 3 --seed 0

Runs seeded episodes with `run_episode` (plant, crowd, lidars, U-Net + EKF, policy, OSQP filter,
stop) and reports the real-time factor over all of them (simulated seconds / wall seconds spent in
`AdvanceTo`), the per-stage tick times (p50/p99 in ms, pooled over the episodes), a bound on the
sensing-to-command chain (the sum of the stages' p99s: lidar -> detector -> EKF -> policy ->
filter) and each episode's outcome, nav time and minimum human distance at full precision, so two
versions of the code can be compared for identical results as well as speed. It also times the
plant alone (robot and patient, constant commands, no other system) for the same simulated time:
`plant_only_real_time_factor` is the ceiling the diagram's own systems bring down. `--config`
times a CoNavDiagramConfig YAML (e.g. a coarser `plant.time_step`). Timings depend on the
machine's load: compare runs made back to back.
"""

from __future__ import annotations

import argparse
import json
import os


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", default="v1_ppo")  # the V1 every session's timing used (docs/diagram.md)
    parser.add_argument("--scenario", default="circle_crossing")
    parser.add_argument("--humans", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--detector", default="unet", choices=("unet", "classical"))
    parser.add_argument("--config", default=None, help="a CoNavDiagramConfig YAML (default: the built-in config)")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    import dataclasses

    import numpy as np
    import torch

    from conav_drake.diagram import CONTROL_CHAIN, load_diagram_config, run_episode

    torch.set_num_threads(1)
    config = load_diagram_config(args.config, policy=args.policy, scenario=args.scenario, humans=args.humans,
                                 detector=args.detector)
    sim = wall = 0.0
    stages: dict[str, list[float]] = {}
    chain: list[float] = []
    episodes = []
    for k in range(args.episodes):
        result = run_episode(dataclasses.replace(config, seed=args.seed + k))
        m = result["metrics"]
        sim += m["simulated_time_s"]
        wall += m["wall_time_s"]
        systems = result["built"].systems
        for name, system in systems.items():
            stages.setdefault(name, []).extend(getattr(system, "tick_seconds", ()))
        chain.extend(np.asarray(m["control_chain_ms"]) / 1e3)
        episodes.append({"seed": args.seed + k, "outcome": m["outcome"], "nav_time_s": m["nav_time_s"],
                         "min_human_distance_m": m["min_human_distance_m"], "path_length_m": m["path_length_m"],
                         "filter_interventions": m["filter_interventions"],
                         "real_time_factor": round(m["real_time_factor"], 2)})
    latency = {
        name: {"p50_ms": round(float(np.percentile(values, 50)) * 1e3, 3),
               "p99_ms": round(float(np.percentile(values, 99)) * 1e3, 3), "ticks": len(values)}
        for name, values in stages.items() if values
    }
    print(json.dumps({
        "policy": args.policy, "scenario": args.scenario, "humans": args.humans, "detector": args.detector,
        "simulated_s": round(sim, 3), "wall_s": round(wall, 3),
        "real_time_factor": round(sim / wall, 2) if wall > 0 else None,
        "plant_only_real_time_factor": round(_plant_only_real_time_factor(config, sim), 2),
        "latency_ms": latency,
        # Per control tick: the scan it uses (rear lidar, detector, EKF) plus its policy and filter.
        "chain_ms": {"p50_ms": round(float(np.percentile(chain, 50)) * 1e3, 3),
                     "p99_ms": round(float(np.percentile(chain, 99)) * 1e3, 3), "ticks": len(chain)} if chain else None,
        "chain_p99_sum_ms": round(sum(latency[n]["p99_ms"] for n in CONTROL_CHAIN if n in latency), 3),
        "episodes": episodes,
    }, indent=2))


def _plant_only_real_time_factor(config, simulated_s: float) -> float:
    """Real-time factor of the diagram's plant alone: the robot driving at 0.5 m/s and the patient
    walking with it (constant desired states, its legs apart), over `simulated_s`."""
    import time

    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from conav_drake.robot import add_co_navigation_plant, set_default_start_state

    builder = DiagramBuilder()
    plant, _, robot, patient = add_co_navigation_plant(builder, config.plant)
    commands = ((robot.base_instance, [0, 0, 0, 0.5, 0, 0]), (patient.instance, [0, 0, 0, 0.2, -0.2, 0.5, 0, 0, 0, 0]))
    for instance, desired in commands:
        source = builder.AddSystem(ConstantVectorSource(np.array(desired, dtype=float)))
        builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(instance))
    simulator = Simulator(builder.Build())
    set_default_start_state(plant, plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), robot, patient)
    simulator.Initialize()
    wall = time.perf_counter()
    simulator.AdvanceTo(simulated_s)
    return simulated_s / (time.perf_counter() - wall)


if __name__ == "__main__":
    main()
