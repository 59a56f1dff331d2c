"""How a policy answers a patient's pause: its command on the steps with the hands away from the handle.

Usage: .venv/bin/python scripts/pause_response.py POLICY [POLICY ...] [--scenario circle_crossing]
       [--humans 10] [--steps 1500] [--envs 64] [--seed 500] [--json PATH]

A paused patient stops within the step while the base goes on, so the hands-handle distance d_pr
opens by up to v dt (0.25 m at 1 m/s, the contact limit); the next command decides whether
contact survives. For each policy this runs `--envs` episodes of the reacting crowd for `--steps`
steps and, on every step that starts with d_pr in a band, compares the policy's command with the
imitation teacher's (`guide`) in the same state: the command's component along the handle ->
hands direction (negative: moving away from the patient) and the distance between the two.
A teacher that holds the handle still has about 0 there (docs/policy.md, session 11).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from conav_drake.commands import output_file
from conav_drake.policy.runner import load_any_policy, scenario_for_policy
from conav_drake.world.config import scenario_config
from conav_drake.world.policies import make_policy
from conav_drake.world.world import CoNavWorld

BANDS_M = ((0.0, 0.12), (0.12, 0.16), (0.16, 0.20), (0.20, 0.25))


def pause_response(policy_name: str, scenario_name: str, humans: int, steps: int, envs: int, seed: int) -> list[dict]:
    scenario = scenario_for_policy(scenario_config(scenario_name, humans=humans, crowd_reacts=True), policy_name)
    world = CoNavWorld(scenario, envs, seed=seed)
    policy = load_any_policy(policy_name, world)
    teacher = make_policy("guide", world)
    observation = world.reset(seed=seed)
    distance, toward, gap = [], [], []
    for _ in range(steps):
        action, label = policy(observation), teacher(observation)
        offset = world.hands_offset()
        d = np.linalg.norm(offset, axis=-1)
        direction = offset / np.maximum(d, 1e-9)[:, None]
        distance.append(d)
        toward.append(np.stack([np.sum(action * direction, -1), np.sum(label * direction, -1)], -1))
        gap.append(np.linalg.norm(action - label, axis=-1))
        observation, _reward, terminated, truncated, _info = world.step(action)
        ended = terminated | truncated
        policy.reset(ended)
        teacher.reset(ended)
    distance, toward, gap = np.concatenate(distance), np.concatenate(toward), np.concatenate(gap)
    rows = []
    for low, high in BANDS_M:
        band = (distance >= low) & (distance < high)
        rows.append({
            "policy": policy_name, "d_pr_m": [low, high], "steps": int(band.sum()),
            "toward_patient_mps": float(toward[band, 0].mean()) if band.any() else None,
            "teacher_toward_patient_mps": float(toward[band, 1].mean()) if band.any() else None,
            "distance_to_teacher_mps": float(gap[band].mean()) if band.any() else None,
        })
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="+", help="shipped names, checkpoints or scripted policies")
    parser.add_argument("--scenario", default="circle_crossing")
    parser.add_argument("--humans", type=int, default=10)
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--seed", type=int, default=500)
    parser.add_argument("--json", type=output_file())
    args = parser.parse_args()
    rows = [row for name in args.policies
            for row in pause_response(name, args.scenario, args.humans, args.steps, args.envs, args.seed)]
    print("| policy | d_pr (m) | steps | toward the patient (m/s) | teacher's (m/s) | |command - teacher's| (m/s) |")
    print("|---|---|---|---|---|---|")
    for row in rows:
        cells = [row[key] for key in ("toward_patient_mps", "teacher_toward_patient_mps", "distance_to_teacher_mps")]
        print(f"| {row['policy']} | {row['d_pr_m'][0]:.2f}-{row['d_pr_m'][1]:.2f} | {row['steps']} | "
              + " | ".join("-" if value is None else f"{value:+.2f}" for value in cells) + " |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"rows": rows}, indent=1))


if __name__ == "__main__":
    from conav_drake.config import ConfigError

    try:
        main()
    except ConfigError as error:  # a bad option value: one line, not a traceback
        raise SystemExit(f"pause_response: {error}") from None
