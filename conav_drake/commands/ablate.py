"""`conav ablate --config FILE.yaml`: the safety-layer ablation grid on the fast world.

Runs {policy} x {filter} x {stop} x {humans} x {scenario} (conav_drake.control.ablation), on a
local process pool, and writes ablation.json, ablation.md and the plots into the output folder.
`--ray ADDRESS` (or `--ray local`) runs the same cells as Ray tasks (the optional `ray` extra), with
the same results for the same seeds.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from conav_drake.commands import output_dir

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "ablation" / "default.yaml"


def ray_address(text: str) -> str:
    """argparse type of --ray: 'local', 'auto', HOST:PORT or ray://HOST:PORT (Ray's own forms)."""
    if text in ("local", "auto") or re.fullmatch(r"(ray://)?[A-Za-z0-9_.-]+:\d{1,5}", text):
        return text
    raise argparse.ArgumentTypeError(f"must be 'local', 'auto', HOST:PORT or ray://HOST:PORT, got {text!r}")


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "ablate",
        help="safety-filter / safety-stop ablation grid on the fast world (tables + plots)",
        description=(
            "Runs the grid {policy} x {filter} x {stop} x {humans} x {scenario} of a YAML config on the "
            "fast world (local process pool, or Ray with --ray) and writes ablation.json, ablation.md "
            "and plots into the config's output_dir."
        ),
    )
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                        help="AblationConfig YAML (default: configs/ablation/default.yaml)")
    parser.add_argument("--output-dir", type=output_dir, default=None, help="overrides output_dir of the config")
    parser.add_argument("--episodes", type=int, default=None,
                        help="overrides episodes (every policy; clears the config's episodes_per_policy)")
    parser.add_argument("--episodes-per-policy", nargs="+", default=None, metavar="POLICY=N",
                        help="sets these policies' episodes, e.g. mpc=20, over the config's "
                             "episodes_per_policy (after --episodes)")
    parser.add_argument("--workers", type=int, default=None, help="overrides workers (Ray local: CPUs)")
    parser.add_argument("--crowd-reacts", choices=("yes", "no"), default=None,
                        help="overrides crowd_reacts: humans who avoid the robot and patient, or DS-RNN's who do not")
    parser.add_argument("--ray", type=ray_address, default=None, metavar="ADDRESS",
                        help="run the cells as Ray tasks: 'local' starts a private Ray instance, else a cluster "
                             "address HOST:PORT (or 'auto', or ray://HOST:PORT)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from conav_drake.commands import optional_yes
    from conav_drake.config import ConfigError, load_yaml
    from conav_drake.control.ablation import AblationConfig, run_grid, write_report

    config = load_yaml(AblationConfig, args.config)
    overrides = {}
    if args.episodes is not None:
        overrides.update(episodes=args.episodes, episodes_per_policy={})
    if args.episodes_per_policy is not None:
        kept = overrides.get("episodes_per_policy", config.episodes_per_policy)
        overrides["episodes_per_policy"] = {**kept, **_per_policy(args.episodes_per_policy)}
    if args.workers is not None:
        overrides["workers"] = args.workers
    if args.crowd_reacts is not None:
        overrides["crowd_reacts"] = optional_yes(args.crowd_reacts)
    if args.output_dir is not None:
        overrides["output_dir"] = str(args.output_dir)
    config = dataclasses.replace(config, **overrides)  # __post_init__ re-validates
    try:  # the config's output_dir too, before the grid runs rather than after
        output_dir(config.output_dir)
    except argparse.ArgumentTypeError as error:
        raise ConfigError(f"output_dir: {error}") from None
    results = run_grid(config, ray_address=args.ray)
    paths = write_report(config, results, Path(config.output_dir))
    print((Path(paths["markdown"])).read_text())
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0


def _per_policy(items: list[str]) -> dict[str, int]:
    """{"mpc": 20} from ["mpc=20"]; AblationConfig then checks the names and counts."""
    from conav_drake.config import ConfigError

    counts = {}
    for item in items:
        name, _, count = item.partition("=")
        if not name or not count.strip().isdecimal():
            raise ConfigError(f"--episodes-per-policy: each item must be POLICY=N with N a whole number, got {item!r}")
        if name in counts:
            raise ConfigError(f"--episodes-per-policy: {name!r} is given twice")
        counts[name] = int(count)
    return counts
