"""bench/control.py: one JSON object with the issue's keys, and the filter exact on its problems."""

import json
import os
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "bench" / "control.py"


def test_the_control_bench_prints_the_issues_json():
    out = subprocess.run([sys.executable, str(BENCH), "--filter-solves", "200", "--mpc-solves", "4", "--seed", "1"],
                         capture_output=True, text=True, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"}).stdout
    report = json.loads(out)  # one object, nothing else on stdout (progress goes to stderr)
    filter_keys = {"median_us", "p99_us", "max_violation", "max_error_vs_exact"}
    assert filter_keys <= set(report["filter"]) and {"median_ms", "p95_ms"} <= set(report["mpc"])
    assert report["filter"]["calls"] == 200 and report["filter"]["hard_feasible_calls"] > 50
    assert report["filter"]["max_violation"] <= 1e-4 and report["filter"]["max_error_vs_exact"] <= 1e-4
    assert 0 < report["filter"]["median_us"] <= report["filter"]["p99_us"]
    assert 0 < report["mpc"]["median_ms"] <= report["mpc"]["p95_ms"]
    assert 1 <= report["mpc"]["ipopt_iterations"]["median"] <= report["mpc"]["ipopt_iterations"]["p95"]
