"""How often the patient's body touches the robot (arm or base) in Drake diagram episodes.

    OMP_NUM_THREADS=1 .venv/bin/python scripts/patient_robot_contact.py [--policy v1_layer]
        [--humans 10] [--episodes 30] [--seed 1000]

Runs the diagram's default episode (circle crossing, filter, stop, U-Net and EKF) with a monitor
that reads the plant's contact results at every step, and prints per episode the steps with a
point contact between the patient and the robot and the largest contact force, then the totals.
The fast world has no such contact (docs/diagram.md, session 20).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

from conav_drake.commands import humans, seed


def contact_counts(config) -> dict:
    """{"steps", "touching", "max_force_n", "outcome"} of one diagram episode: its plant steps, those
    with a patient-robot contact, the largest contact force (N) and the outcome."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from conav_drake.diagram import initialize_context, make_conav_diagram

    built = make_conav_diagram(config, log=False)
    plant = built.plant
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(config.simulator, simulator)
    context = simulator.get_mutable_context()
    initialize_context(built, context)
    episode_monitor = built.systems["episode_monitor"].simulator_monitor()
    counts = {"steps": 0, "touching": 0, "max_force_n": 0.0}
    seen, touched = set(), set()  # the plant's 10 ms steps (the monitor also runs at every stage's event)

    def monitor(root):
        results = plant.get_contact_results_output_port().Eval(plant.GetMyContextFromRoot(root))
        forces = [0.0]
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            names = {plant.GetModelInstanceName(plant.get_body(index).model_instance())
                     for index in (info.bodyA_index(), info.bodyB_index())}
            if "patient" in names and names & {"panda", "ridgeback"}:
                forces.append(float(np.linalg.norm(info.contact_force())))
        step = int(root.get_time() / config.plant.time_step + 1e-9)
        seen.add(step)
        if len(forces) > 1:
            touched.add(step)
        counts["steps"], counts["touching"] = len(seen), len(touched)
        counts["max_force_n"] = max(counts["max_force_n"], *forces)
        return episode_monitor(root)

    simulator.set_monitor(monitor)
    simulator.Initialize()
    simulator.AdvanceTo((built.world.config.max_steps + 1) * built.world.config.dt_s)
    episode = built.systems["episode_monitor"]
    counts["outcome"] = episode.metrics(episode.GetMyContextFromRoot(context))["outcome"]
    return counts


def main(argv: list[str] | None = None) -> int:
    from conav_drake.config import ConfigError
    from conav_drake.diagram import load_diagram_config

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="v1_layer")
    parser.add_argument("--humans", type=humans, default=10)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed", type=seed, default=1000)
    args = parser.parse_args(argv)
    try:
        config = load_diagram_config(None, policy=args.policy, humans=args.humans)
    except ConfigError as error:
        print(f"patient_robot_contact: {error}", file=sys.stderr)
        return 2
    touched = 0
    for k in range(args.episodes):
        counts = contact_counts(dataclasses.replace(config, seed=args.seed + k))
        touched += counts["touching"] > 0
        print(f"seed {args.seed + k}: {counts}", flush=True)
    print(f"episodes with patient-robot contact: {touched} of {args.episodes}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
