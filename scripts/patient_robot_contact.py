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
    """{"steps", "touching", "max_force_n", "outcome", "simulated_time_s"} of one diagram episode:
    its plant steps, those with a patient-robot contact, the largest contact force (N), the
    outcome and the simulated time."""
    from conav_drake.diagram import run_episode

    seen, touched, largest = set(), set(), [0.0]  # the plant's 10 ms steps (the monitor also runs at every stage's event)

    def on_step(built, root_context):
        plant = built.plant
        results = plant.get_contact_results_output_port().Eval(plant.GetMyContextFromRoot(root_context))
        step = int(root_context.get_time() / config.plant.time_step + 1e-9)
        seen.add(step)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            names = {plant.GetModelInstanceName(plant.get_body(index).model_instance())
                     for index in (info.bodyA_index(), info.bodyB_index())}
            if "patient" in names and names & {"panda", "ridgeback"}:
                touched.add(step)
                largest[0] = max(largest[0], float(np.linalg.norm(info.contact_force())))

    metrics = run_episode(config, on_step=on_step)["metrics"]
    return {"steps": len(seen), "touching": len(touched), "max_force_n": largest[0], "outcome": metrics["outcome"],
            "simulated_time_s": metrics["simulated_time_s"]}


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
