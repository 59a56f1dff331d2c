"""`conav reproduce --table {1,2}`: the paper's Tables 1-2, measured beside the printed numbers."""

from __future__ import annotations

import argparse

from conav_drake.commands import output_file, seed
from conav_drake.reproduce import CELLS


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "reproduce",
        help="measure the paper's Table 1 or 2 on the fast world, beside the paper's numbers",
        description="Evaluates the shipped policies (models/policies/) in each cell of the paper's "
        "table with the coupled and the literal (Eq. 7) patient models and a crowd that reacts to "
        "the robot or ignores it, with success in our counting (contact loss is a failure) and in "
        "the paper's (100 - collisions - timeouts, from a second run whose episodes go on after a "
        "contact loss); prints and writes markdown "
        "and JSON with 95% intervals. Models without a shipped checkpoint are reported and skipped.",
    )
    parser.add_argument("--table", type=int, choices=(1, 2), required=True)
    parser.add_argument("--episodes", type=int, default=500, help="episodes per cell")
    parser.add_argument("--seed", type=seed, default=1000, help="evaluation seed (training uses others)")
    parser.add_argument("--models", nargs="+", choices=sorted({model for cells in CELLS.values() for model, _, _ in cells}),
                        help="only these models")
    parser.add_argument("--crowd", nargs="+", choices=("reacts", "ignores"), default=["reacts", "ignores"],
                        help="humans that avoid the robot and patient, that do not (DS-RNN), or both (default)")
    parser.add_argument("--markdown", type=output_file(), help="write the markdown table here")
    parser.add_argument("--json", type=output_file(), help="write {'rows': [...]} here")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from conav_drake.config import ConfigError
    from conav_drake.reproduce import markdown_table, reproduce

    torch.set_num_threads(1)
    if args.episodes < 1:
        raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
    models = tuple(args.models) if args.models else None
    rows, skipped = reproduce(args.table, args.episodes, args.seed, models, crowds=tuple(args.crowd))
    table = markdown_table(rows)
    print(f"Table {args.table} (FOV 70 deg): ours ({args.episodes} episodes per cell) and the paper's (50)")
    print(table)
    for note in skipped:
        print(f"skipped {note}")
    if args.markdown:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(table + "\n")
    if args.json:
        from conav_drake.evaluate import to_json

        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(to_json({"rows": rows, "skipped": skipped}))
    measured = [row for row in rows if not row["model"].startswith("paper_")]
    return 0 if measured else 1  # nothing measured: every model's checkpoint is missing
