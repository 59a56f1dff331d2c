"""Shared fixtures. Tests run headless and single-threaded for repeatability."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
