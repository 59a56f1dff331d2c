"""Shared fixtures. Tests run headless and single-threaded for repeatability."""

import os

import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# CI (HYPOTHESIS_PROFILE=ci, set by .ci/run) draws the same examples on every run (hypothesis is
# pinned in pyproject.toml, since a release may draw differently), so a red run is a regression
# and not a new draw; a local `make test` draws fresh ones and may find new cases.
settings.register_profile("ci", derandomize=True, database=None)


def pytest_configure(config):
    profile = os.environ.get("HYPOTHESIS_PROFILE", "default")
    if profile not in ("default", "ci"):  # a UsageError here is pytest's one-line "ERROR:"
        raise pytest.UsageError(f"HYPOTHESIS_PROFILE: must be 'default' or 'ci', got {profile!r}")
    settings.load_profile(profile)
