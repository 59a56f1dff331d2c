"""Shared fixtures. Tests run headless and single-threaded for repeatability."""

import os

import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# CI (HYPOTHESIS_PROFILE=ci, set by .ci/run) draws the same examples on every run, so a red run
# is a regression and not a new draw; a local `make test` draws fresh ones and may find new cases.
settings.register_profile("ci", derandomize=True, database=None)
_PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "default")
if _PROFILE not in ("default", "ci"):
    raise pytest.UsageError(f"HYPOTHESIS_PROFILE: must be 'default' or 'ci', got {_PROFILE!r}")
settings.load_profile(_PROFILE)
