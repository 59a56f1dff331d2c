"""The `conav` command. Each subcommand lives in its own module under conav_drake/commands/.

A command module defines `add_parser(subparsers)`, which adds its parser and sets
`func=run` (a function taking the parsed args and returning an exit code). Heavy imports
(pydrake, torch) happen inside `run`, so `conav --help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from conav_drake.config import ConfigError

# One entry per subcommand module; add new commands here.
COMMAND_MODULES = (
    "conav_drake.commands.simulate",
    "conav_drake.commands.walk",
    "conav_drake.commands.diagram",
    "conav_drake.commands.reproduce",
    "conav_drake.commands.evaluate",
    "conav_drake.commands.perception_train",
    "conav_drake.commands.perception_eval",
    "conav_drake.commands.train",
    "conav_drake.commands.ablate",
)


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="conav", description="Patient-robot co-navigation in a Drake systems diagram."
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as error:
        # Bad input is reported in one line naming the field, never as a traceback.
        print(f"conav {args.command}: configuration error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
