"""`conav evaluate`: run a robot policy for K episodes and print the paper-style metrics table.

Only the fast batched world (`--engine fast`) exists so far; the Drake diagram engine will be
added as another choice once the diagram is built.
"""

from __future__ import annotations

import argparse
from pathlib import Path

ENGINES = ("fast",)


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("evaluate", help="evaluate a policy over many episodes (paper Tables 1-2)")
    parser.add_argument("--engine", choices=ENGINES, default="fast", help="simulator (only the fast world for now)")
    parser.add_argument("--policy", required=True, help="scripted policy: straight, orca or patient_follow")
    parser.add_argument("--scenario", required=True, help="circle_crossing, hospital_corridor or a scenario .yaml file")
    parser.add_argument("--humans", type=int, default=None, help="number of moving humans (overrides the scenario)")
    parser.add_argument("--patient", choices=("paper", "coupled"), default=None, help="patient model (overrides the scenario)")
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--batch", type=int, default=64, help="episodes simulated at once")
    parser.add_argument("--json", type=Path, default=None, help="also write the summary here")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from conav_drake.config import ConfigError, check_range
    from conav_drake.evaluate import format_table, run_episodes, summarize, to_json
    from conav_drake.world.config import scenario_config
    from conav_drake.world.policies import make_policy
    from conav_drake.world.world import CoNavWorld

    check_range("episodes", args.episodes, 1, 10**7)
    check_range("batch", args.batch, 1, 4096)
    if args.humans is not None and args.humans < 0:
        raise ConfigError(f"humans: must be >= 0, got {args.humans}")
    config = scenario_config(args.scenario, humans=args.humans)
    if args.patient is not None:
        config = dataclasses.replace(config, patient=dataclasses.replace(config.patient, model=args.patient))
    world = CoNavWorld(config, min(args.batch, args.episodes), seed=args.seed)
    policy = make_policy(args.policy, world)
    summary = summarize(run_episodes(world, policy, args.episodes, progress=True))
    summary.update(engine=args.engine, policy=args.policy, scenario=args.scenario, humans=config.humans,
                   humans_min=config.humans_min, patient=config.patient.model, seed=args.seed, batch=world.num_envs)
    title = (f"{args.policy} on {args.scenario} ({config.humans} humans, {config.patient.model} patient, "
             f"seed {args.seed}, engine {args.engine})")
    print(format_table(summary, title))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(to_json(summary))
    return 0
