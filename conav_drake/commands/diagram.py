"""`conav diagram`: render the co-navigation Diagram from code into diagrams/."""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
from pathlib import Path

from conav_drake.commands import output_dir

DEFAULT_DIR = Path(__file__).resolve().parent.parent.parent / "diagrams"


def file_stem(text: str) -> str:
    """argparse type of --name: a plain file name stem, so the files land in --out."""
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", text):
        raise argparse.ArgumentTypeError(f"must be a file name stem of letters, digits, '_', '.' and '-' "
                                         f"not starting with '.' or '-', got {text!r}")
    return text


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "diagram",
        help="render the Drake Diagram (Graphviz .dot, .svg, .png) into diagrams/",
        description="Builds the default co-navigation Diagram (or --config) and writes its Graphviz "
        "source and, with Graphviz's `dot` installed, SVG and PNG renderings.",
    )
    parser.add_argument("--config", type=Path, help="CoNavDiagramConfig YAML (defaults built in)")
    parser.add_argument("--out", type=output_dir, default=DEFAULT_DIR, help="output directory")
    parser.add_argument("--name", type=file_stem, default="conav_diagram", help="file name stem (letters, digits, _ . -)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from conav_drake.config import ConfigError
    from conav_drake.diagram import graphviz_string, load_diagram_config

    text = graphviz_string(load_diagram_config(args.config))
    args.out.mkdir(parents=True, exist_ok=True)
    dot_path = args.out / f"{args.name}.dot"
    dot_path.write_text(text)
    print(f"wrote {dot_path}")
    dot = shutil.which("dot")
    if dot is None:
        raise ConfigError("Graphviz's `dot` is not installed (apt-get install graphviz): wrote the .dot source only")
    for fmt in ("svg", "png"):
        target = args.out / f"{args.name}.{fmt}"
        subprocess.run([dot, f"-T{fmt}", str(dot_path), "-o", str(target)], check=True)
        print(f"wrote {target}")
    return 0
