"""`conav simulate`: co-navigation episodes in the full Drake diagram."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from conav_drake.commands import PLOT_SUFFIXES, POLICY_HELP, humans, output_file, seed
from conav_drake.world.config import SCENARIO_HELP


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="run co-navigation episodes in the Drake diagram",
        description=(
            "Runs episodes of the full Drake diagram (plant, crowd, lidars, leg detector and gait "
            "EKF, policy, OSQP safety filter, safety stop) and prints each outcome. Writes a JSON "
            "summary, a top-down plot with the robot-patient distance and the critic's value, and "
            "an offline Meshcat replay of the first episode."
        ),
    )
    parser.add_argument("--config", type=Path, help="CoNavDiagramConfig YAML (built-in defaults otherwise)")
    parser.add_argument("--policy", help=POLICY_HELP)
    parser.add_argument("--scenario", help=SCENARIO_HELP)
    parser.add_argument("--humans", type=humans)
    parser.add_argument("--seed", type=seed, help="first episode's seed")
    parser.add_argument("--episodes", type=int, default=1)
    # Each on/off pair excludes itself, so a command line cannot say both (argparse names the clash).
    filter_switch = parser.add_mutually_exclusive_group()
    filter_switch.add_argument("--filter", dest="filter", action="store_true", default=None, help="OSQP safety filter on")
    filter_switch.add_argument("--no-filter", dest="filter", action="store_false", help="OSQP safety filter off")
    stop_switch = parser.add_mutually_exclusive_group()
    stop_switch.add_argument("--stop", dest="stop", action="store_true", default=None, help="safety stop on")
    stop_switch.add_argument("--no-stop", dest="stop", action="store_false", help="safety stop off")
    parser.add_argument("--perception", choices=("ekf", "ground_truth"))
    replay = parser.add_mutually_exclusive_group()
    replay.add_argument("--html", type=output_file(".html"), default=Path("out/simulate.html"),
                        help="Meshcat replay (first episode)")
    replay.add_argument("--no-html", action="store_true", help="skip the Meshcat replay")
    parser.add_argument("--plot", type=output_file(*PLOT_SUFFIXES), default=Path("out/simulate.png"), help="top-down plot (first episode)")
    parser.add_argument("--json", type=output_file(), help="write the episodes and metrics as JSON")
    parser.set_defaults(func=run)


def critic_values(result: dict) -> list[float | None] | None:
    """The critic's value at each control tick of an episode (the `value` port's log, from the
    first tick on: before it the port holds NaN), or None for a scripted policy, which has no
    critic. A non-finite value after the first tick stays in its place, as None."""
    import numpy as np

    values = result["logs"]["value"].data()[0]
    finite = np.isfinite(values)
    if not finite.any():
        return None
    first = int(np.argmax(finite))
    return [round(float(v), 4) if ok else None for v, ok in zip(values[first:], finite[first:])]


def run(args: argparse.Namespace) -> int:
    import dataclasses

    import torch

    from conav_drake.config import ConfigError
    from conav_drake.diagram import load_diagram_config, run_episode
    from conav_drake.plots import plot_episode

    torch.set_num_threads(1)  # small networks: one thread is fastest and leaves the other core free
    if args.episodes < 1:
        raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
    config = load_diagram_config(
        args.config, policy=args.policy, scenario=args.scenario, humans=args.humans, seed=args.seed,
        filter=args.filter, stop=args.stop, perception=args.perception,
    )
    episodes = []
    sim_time = wall_time = 0.0
    print(f"policy {config.policy}, scenario {config.scenario}, filter {'on' if config.filter else 'off'}, "
          f"stop {'on' if config.stop else 'off'}, perception {config.perception}")
    print(f"{'seed':>6} {'outcome':<18} {'nav time s':>10} {'min human m':>11} {'interventions':>13} {'RTF':>6}")
    for k in range(args.episodes):
        episode_config = dataclasses.replace(config, seed=config.seed + k)
        meshcat = None
        if k == 0 and not args.no_html:
            from pydrake.geometry import Meshcat

            meshcat = Meshcat()
        result = run_episode(episode_config, meshcat)
        m = result["metrics"]
        sim_time += m["simulated_time_s"]
        wall_time += m["wall_time_s"]
        episodes.append({"seed": episode_config.seed, **{key: m[key] for key in (
            "outcome", "nav_time_s", "min_human_distance_m", "filter_interventions", "steps",
            "path_length_m", "intimate_share", "real_time_factor", "tick_latency_ms", "control_chain_p99_ms")}})
        values = critic_values(result)
        episodes[-1]["critic_value"] = values
        print(f"{episode_config.seed:>6} {m['outcome']:<18} {m['nav_time_s']:>10.2f} {m['min_human_distance_m']:>11.2f} "
              f"{m['filter_interventions']:>13d} {m['real_time_factor']:>6.1f}")
        if values:  # the paper's "action value" printout (Sec. 5.4)
            known = [v for v in values if v is not None]
            print(f"{'':>6} critic value V(s): {known[0]:.2f} at the start, {min(known):.2f} at its lowest, "
                  f"{known[-1]:.2f} at the end ({len(values)} ticks)")
        if k == 0:
            plot_episode(result, args.plot, f"{config.policy}, seed {episode_config.seed}: {m['outcome']}")
            print(f"wrote {args.plot}")
            if meshcat is not None:
                args.html.parent.mkdir(parents=True, exist_ok=True)
                args.html.write_text(meshcat.StaticHtml())
                print(f"wrote {args.html} (open it in a browser; works offline)")
    outcomes = [e["outcome"] for e in episodes]
    summary = {name: outcomes.count(name) / len(outcomes) for name in sorted(set(outcomes))}
    print("outcomes: " + ", ".join(f"{name} {share:.0%}" for name, share in summary.items()))
    real_time_factor = sim_time / wall_time if wall_time > 0 else float("inf")
    print(f"real-time factor {real_time_factor:.1f}x over {sim_time:.1f} simulated seconds")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        payload = {"config": _plain(config), "episodes": episodes, "outcomes": summary, "real_time_factor": real_time_factor}
        args.json.write_text(json.dumps(payload, indent=2, default=float))
        print(f"wrote {args.json}")
    return 0


def _plain(config) -> dict:
    """The config's own fields as plain data (Drake's nested configs by their YAML form)."""
    import yaml
    from pydrake.common.yaml import yaml_dump_typed

    return yaml.safe_load(yaml_dump_typed(config))
