"""The `conav` subcommands (one module each) and what their options share."""

import argparse
import os
from pathlib import Path

from conav_drake.policy.shipped import SHIPPED_MODELS  # no torch: cheap

SHIPPED_HELP = ", ".join(SHIPPED_MODELS)
# The scripted policies written out rather than read from world.policies.SCRIPTED_POLICIES, whose
# import would cost every `conav` call about 0.5 s; a test keeps the list complete.
POLICY_HELP = ("a scripted policy (straight, orca, patient_follow, path_follow, guide, local_guide), "
               f"a shipped model ({SHIPPED_HELP}) or a .safetensors checkpoint")


def optional_yes(value: str | None) -> bool | None:
    """A `--flag {yes,no}` option that overrides a config only when given: True, False or None."""
    return None if value is None else value == "yes"


def _whole_number(text: str, high: int | None = None) -> int:
    """An integer in [0, high] (>= 0 without high), else argparse's error naming the range."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0 or (high is not None and value > high):
        allowed = ">= 0" if high is None else f"in [0, {high}]"
        raise argparse.ArgumentTypeError(f"must be an integer {allowed}, got {text!r}")
    return value


def seed(text: str) -> int:
    """argparse type of a --seed: numpy seeds are integers >= 0."""
    return _whole_number(text)


def humans(text: str) -> int:
    """argparse type of a --humans count: an integer in [0, MAX_HUMANS]."""
    from conav_drake.world.config import MAX_HUMANS  # only when the option is given: a 0.2 s import

    return _whole_number(text, MAX_HUMANS)


def _creatable(folder: Path, text: str) -> None:
    """Raises argparse's error unless `folder` exists or can be made: its nearest existing
    ancestor must be a writable directory (else the write fails after all the work is done)."""
    ancestor = folder.absolute()
    while not os.path.lexists(ancestor):
        ancestor = ancestor.parent
    if ancestor.is_symlink() and not ancestor.exists():
        raise argparse.ArgumentTypeError(f"{text}: {ancestor} is a broken symbolic link")
    if not ancestor.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {ancestor} is a file, not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text}: {ancestor} is not writable")


def output_file(*suffixes: str):
    """argparse type of an output file: a path that is not a directory, ending in one of
    `suffixes` when given (a plot's format is its suffix), whose folder exists or can be made:
    checked before any work is done."""
    def check(text: str) -> Path:
        path = Path(text)
        if path.is_dir():
            raise argparse.ArgumentTypeError(f"{text} is a directory, not a file")
        if suffixes and path.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(f"must end in one of {list(suffixes)}, got {text!r}")
        _creatable(path.parent, text)
        return path

    return check


# The formats matplotlib writes here (its Agg, PDF, PS and SVG backends, Pillow's rasters).
PLOT_SUFFIXES = (".png", ".svg", ".pdf", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")


def output_dir(text: str):
    """argparse type of an output directory: a path that is not an existing file and that exists
    or can be made."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a file, not a directory")
    _creatable(path, text)
    return path
