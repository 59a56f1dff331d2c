"""`conav evaluate`: run a robot policy for K episodes and print the paper-style metrics table.

`--engine fast` runs the batched fast world (or, with `--starts drake`, each episode from the
Drake engine's start, for paired comparisons); `--engine drake` runs the same scenario's episodes
in the full Drake diagram (lidars, perception chain, filter, stop), with the same metrics and
JSON, plus the diagram's own figures (filter intervention rate, real-time factor, tick latency).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from conav_drake.commands import POLICY_HELP, humans, optional_yes, output_file, seed
from conav_drake.world.config import BASE_HELP, BASE_MODELS, SCENARIO_HELP

ENGINES = ("fast", "drake")
CONTACT_LOSS_COUNTINGS = ("ends", "continues")


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("evaluate", help="evaluate a policy over many episodes (paper Tables 1-2)")
    parser.add_argument("--engine", choices=ENGINES, default="fast", help="the fast batched world or the Drake diagram")
    parser.add_argument("--policy", required=True,
                        help=POLICY_HELP)
    parser.add_argument("--scenario", required=True, help=SCENARIO_HELP)
    parser.add_argument("--humans", type=humans, default=None, help="number of moving humans (overrides the scenario)")
    parser.add_argument("--patient", choices=("paper", "coupled"), default=None, help="patient model (overrides the scenario)")
    parser.add_argument("--crowd-reacts", choices=("yes", "no"), default=None,
                        help="whether humans avoid the robot and patient (overrides crowd.react_to_robot)")
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=seed, default=None,
                        help="the first episode's seed (default 0; the Drake engine: its --config's seed)")
    fast = parser.add_argument_group("fast engine")
    fast.add_argument("--batch", type=int, default=None, help="episodes simulated at once (default 64)")
    fast.add_argument("--starts", choices=("batch", "drake"), default="batch",
                      help="drake: episode k alone in a world seeded seed + k, the starts the Drake engine "
                           "draws, so the two engines' JSON `outcomes` pair episode by episode (no --batch; "
                           "without --crowd-reacts the crowd reacts, as the Drake engine's default)")
    fast.add_argument("--base", choices=tuple(BASE_MODELS), help=BASE_HELP)
    fast.add_argument("--contact-loss", choices=CONTACT_LOSS_COUNTINGS, default=None,
                      help="ends (the default): a contact loss ends the episode as a failure (our counting); "
                           "continues: the episode goes on, for the paper's counting of success (100 - collisions "
                           "- timeouts, printed beside ours; the rates in our counting stay, while distances, "
                           "path and jerk then include the walk after the loss); overrides "
                           "reward.contact_loss_ends_episode")
    fast.add_argument("--safety-layer", action="store_true",
                      help="the OSQP filter and the safety stop between the policy and the world "
                           "(the scenario's filter defaults and the ablation's stop at 0.20 m)")
    drake = parser.add_argument_group("drake engine")
    drake.add_argument("--config", type=Path, help="CoNavDiagramConfig YAML")
    drake.add_argument("--no-filter", action="store_true", help="without the OSQP safety filter")
    drake.add_argument("--no-stop", action="store_true", help="without the safety stop")
    drake.add_argument("--perception", choices=("ekf", "ground_truth"), default=None)
    parser.add_argument("--workers", type=int, default=1,
                        help="--engine drake and --starts drake: episodes run in this many processes (each depends "
                             "only on its seed, so the outcomes are the same for any number; the Drake engine's "
                             "real-time factor and latencies are then measured with the workers loading the machine)")
    parser.add_argument("--json", type=output_file(), default=None, help="also write the summary here")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    import torch

    from conav_drake.config import ConfigError, check_range
    from conav_drake.evaluate import (
        format_table,
        outcome_in_our_counting,
        run_drake_episodes,
        run_episodes,
        run_episodes_from_drake_starts,
        summarize,
        to_json,
    )
    from conav_drake.world.reward import OUTCOME_NAMES

    torch.set_num_threads(1)
    check_range("--episodes", args.episodes, 1, 10**7)
    if args.batch is not None and (args.engine == "drake" or args.starts == "drake"):
        raise ConfigError("--batch: the fast engine's batch; --engine drake and --starts drake run one episode at a time")
    batch = 64 if args.batch is None else args.batch
    check_range("--batch", batch, 1, 4096)
    check_range("--workers", args.workers, 1, 256)
    crowd_reacts = optional_yes(args.crowd_reacts)
    if args.engine == "drake":
        from conav_drake.diagram import episode_world, load_diagram_config

        if args.starts != "batch" or args.safety_layer or args.base is not None or args.contact_loss is not None:
            raise ConfigError("--starts, --safety-layer, --base and --contact-loss apply to --engine fast only "
                              "(the Drake engine's layer is on unless --no-filter / --no-stop; its base is the plant; "
                              "its episodes end at a contact loss)")

        config = load_diagram_config(
            args.config, policy=args.policy, scenario=args.scenario, humans=args.humans, seed=args.seed,
            patient_model=args.patient, perception=args.perception,
            crowd_reacts=crowd_reacts,
            filter=False if args.no_filter else None, stop=False if args.no_stop else None,
        )
        first_seed = config.seed
        records, figures = run_drake_episodes(config, args.episodes, progress=True, workers=args.workers)
        extra = dict(figures, filter=config.filter, stop=config.stop, perception=config.perception)
        scenario = episode_world(config).config
        batch = 1
    else:
        from conav_drake.control.world_adapter import behind_safety_layer
        from conav_drake.policy.runner import load_any_policy, scenario_for_policy
        from conav_drake.world.config import scenario_config
        from conav_drake.world.world import CoNavWorld

        if args.workers != 1 and args.starts != "drake":
            raise ConfigError("--workers: the fast engine runs its batch in one process; --workers applies to "
                              "--engine drake and to --starts drake")
        if args.config or args.no_filter or args.no_stop or args.perception:
            raise ConfigError("--config, --no-filter, --no-stop and --perception apply to --engine drake only "
                              "(the fast engine's layer is --safety-layer; more arms are in `conav ablate`)")
        if args.starts == "drake" and crowd_reacts is None:
            from conav_drake.diagram import CoNavDiagramConfig

            crowd_reacts = CoNavDiagramConfig.crowd_reacts  # the Drake engine's crowd, not the scenario's
        scenario = scenario_config(args.scenario, humans=args.humans, patient_model=args.patient, crowd_reacts=crowd_reacts,
                                   base=args.base,
                                   contact_loss_ends_episode=None if args.contact_loss is None else args.contact_loss == "ends")
        scenario = scenario_for_policy(scenario, args.policy)
        first_seed = 0 if args.seed is None else args.seed

        if args.starts == "drake":
            records = run_episodes_from_drake_starts(scenario, args.policy, args.episodes, first_seed,
                                                     args.safety_layer, args.workers, progress=True)
            batch = 1
        else:
            world = CoNavWorld(scenario, min(batch, args.episodes), seed=first_seed)
            policy = load_any_policy(args.policy, world)
            if args.safety_layer:
                policy = behind_safety_layer(policy, world, scenario)
            records = run_episodes(world, policy, args.episodes, progress=True)
            batch = world.num_envs
        extra = {"safety_layer": args.safety_layer, "starts": args.starts, "base": scenario.robot.base_model,
                 "contact_loss_counting": "ends" if scenario.reward.contact_loss_ends_episode else "continues"}
    summary = summarize(records)
    summary.update(extra)
    # Episode by episode, for paired comparisons of two runs (Drake: seeds seed, seed + 1, ...).
    summary["outcomes"] = [OUTCOME_NAMES[int(code)] for code in outcome_in_our_counting(records)]
    summary.update(engine=args.engine, policy=args.policy, scenario=args.scenario, humans=scenario.humans,
                   humans_min=scenario.humans_min, patient=scenario.patient.model,
                   crowd_reacts=scenario.crowd.react_to_robot, seed=first_seed, batch=batch)
    title = (f"{args.policy} on {args.scenario} ({scenario.humans} humans, {scenario.patient.model} patient, "
             f"seed {first_seed}, engine {args.engine})")
    print(format_table(summary, title))
    if args.engine == "drake":
        print(f"filter interventions per tick: {summary['intervention_rate']:.3f}; "
              f"real-time factor {summary['real_time_factor']:.1f}x; "
              f"control chain p99 {summary['control_chain_p99_ms']:.1f} ms")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(to_json(summary))
    return 0
