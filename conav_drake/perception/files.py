"""Reading the small JSON files that describe shipped detectors, with errors naming the file."""

from __future__ import annotations

import json
from pathlib import Path

from conav_drake.config import ConfigError


def read_json(path: str | Path, what: str) -> dict:
    """The JSON object in `path`; ConfigError if it is missing, not JSON, or not an object."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} not found: {path}")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ConfigError(f"{path}: not valid JSON: {error}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must hold a JSON object, got {type(data).__name__}")
    return data
