"""Benchmark of the safety filter and the MPC; prints one JSON object.

    .venv/bin/python bench/control.py [--filter-solves 10000] [--mpc-solves 300] [--seed 0]

Problems come from closed-loop episodes (conav_drake.control.sample_problems.closed_loop_problems:
corridor, 5/10/17 humans, coupled patient, noisy straight-to-goal policy) run under the
controller being timed, so OSQP's warm start sees consecutive, related problems as in a run.

filter: wall-clock time of SafetyFilter.filter per call that reached OSQP ("solves": median_us,
p99_us), the same over every call including the pass-through ones, and OSQP's own reported
update + solve + polish time. Each tick is also solved by the exact 2D enumeration solver
(conav_drake.control.exact_qp); on the ticks where the hard problem is feasible it reports the
largest |u - u_exact| (max_error_vs_exact) and the largest hard-row violation of the returned u
(max_violation). Exact solves are outside the timed region.

filter_batch64: the batched filter as the fast world uses it: 64 closed-loop streams (one per
episode slot, each warm-starting its own OSQP pair) replayed 64 ticks at a time through
SafetyFilter.filter_batch; per_tick_us is the call's wall time / 64 (median, p99 over calls),
with the same exact-reference checks.

mpc: wall-clock time of the nlpsol call per tick (median_ms, p95_ms), the success rate and IPOPT's iterations.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from conav_drake.control.exact_qp import solve_2d_qp  # noqa: E402
from conav_drake.control.mpc import MpcController  # noqa: E402
from conav_drake.control.safety_filter import SafetyFilter  # noqa: E402
from conav_drake.control.sample_problems import closed_loop_problems  # noqa: E402
from conav_drake.control.state import CoNavBatch  # noqa: E402


def _percentiles(seconds: list[float], scale: float, keys=("median", 50), tail=("p99", 99)) -> dict:
    values = np.asarray(seconds) * scale
    return {keys[0]: float(np.percentile(values, keys[1])), tail[0]: float(np.percentile(values, tail[1]))}


def bench_filter(solves: int, seed: int) -> dict:
    safety_filter = SafetyFilter()
    all_calls, osqp_calls, osqp_internal, errors, violations = [], [], [], [], []
    outcomes = collections.Counter()
    progress = tqdm(total=solves, desc="filter", file=sys.stderr)

    def controller(state, u_policy, goal):
        start = time.perf_counter()
        result = safety_filter.filter(state, u_policy)
        elapsed = time.perf_counter() - start
        all_calls.append(elapsed)
        outcomes[result.outcome] += 1
        if result.outcome != "pass":
            osqp_calls.append(elapsed)
            osqp_internal.append(result.solve_time_s)
        rows = safety_filter.constraints(state, result.u_policy)
        exact = solve_2d_qp(result.u_policy, rows.a, rows.b)
        if exact.feasible:
            errors.append(float(np.linalg.norm(result.u - exact.u)))
            violations.append(result.max_violation)
        progress.update()
        return result.u

    # closed_loop_problems yields one more problem than it asks the controller about.
    for _ in closed_loop_problems(np.random.default_rng(seed), solves + 1, controller):
        pass
    progress.close()
    solved = _percentiles(osqp_calls, 1e6, ("median_us", 50), ("p99_us", 99))
    return {
        **solved,
        "max_violation": float(max(violations)),
        "max_error_vs_exact": float(max(errors)),
        "calls": len(all_calls),
        "osqp_solves": len(osqp_calls),
        "hard_feasible_calls": len(errors),
        "outcomes": dict(outcomes),
        "all_calls": _percentiles(all_calls, 1e6, ("median_us", 50), ("p99_us", 99)),
        "osqp_internal": _percentiles(osqp_internal, 1e6, ("median_us", 50), ("p99_us", 99)),
        "config": "SafetyFilterConfig() defaults",
    }


def bench_filter_batch(solves: int, seed: int, size: int = 64) -> dict:
    recorder = SafetyFilter()
    streams = []
    for stream in range(size):
        ticks = []
        problems = closed_loop_problems(np.random.default_rng(seed + 1 + stream), max(solves // size, 1) + 1,
                                        lambda state, u_policy, goal: recorder.filter(state, u_policy).u)
        for state, u_policy, _goal in problems:
            ticks.append((state, u_policy))
        streams.append(ticks[:-1])
    safety_filter = SafetyFilter(batch_size=size)
    per_tick, errors, violations, outcomes = [], [], [], collections.Counter()
    for k in tqdm(range(len(streams[0])), desc="filter batch", file=sys.stderr):
        batch = CoNavBatch.stack([stream[k][0] for stream in streams])
        u_policies = np.array([stream[k][1] for stream in streams])
        start = time.perf_counter()
        results = safety_filter.filter_batch(batch, u_policies)
        per_tick.append((time.perf_counter() - start) / size)
        rows = safety_filter.batch_constraints(batch, u_policies)
        for i, result in enumerate(results):
            outcomes[result.outcome] += 1
            exact = solve_2d_qp(u_policies[i], rows.a[i], rows.b[i])
            if exact.feasible:
                errors.append(float(np.linalg.norm(result.u - exact.u)))
                violations.append(result.max_violation)
    return {
        "per_tick_us": _percentiles(per_tick, 1e6, ("median_us", 50), ("p99_us", 99)),
        "max_violation": float(max(violations)),
        "max_error_vs_exact": float(max(errors)),
        "ticks": size * len(streams[0]),
        "hard_feasible_ticks": len(errors),
        "outcomes": dict(outcomes),
    }


def bench_mpc(solves: int, seed: int) -> dict:
    mpc = MpcController()
    times, iterations, statuses = [], [], collections.Counter()
    progress = tqdm(total=solves, desc="mpc", file=sys.stderr)

    def controller(state, u_policy, goal):
        result = mpc.solve(state, goal)
        times.append(result.solve_time_s)
        iterations.append(result.iterations)
        statuses[result.status] += 1
        progress.update()
        return result.u

    for _ in closed_loop_problems(np.random.default_rng(seed), solves + 1, controller):
        pass
    progress.close()
    ok = statuses["Solve_Succeeded"] + statuses["Solved_To_Acceptable_Level"]
    return {
        **_percentiles(times, 1e3, ("median_ms", 50), ("p95_ms", 95)),
        "solves": len(times),
        "success_rate": ok / len(times),
        "statuses": dict(statuses),
        "ipopt_iterations": {"median": float(np.median(iterations)), "p95": float(np.percentile(iterations, 95))},
        "horizon": mpc.config.horizon,
        "dt_s": mpc.config.dt_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--filter-solves", type=int, default=10_000)
    parser.add_argument("--mpc-solves", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    report = {
        "filter": bench_filter(args.filter_solves, args.seed),
        "filter_batch64": bench_filter_batch(args.filter_solves, args.seed),
        "mpc": bench_mpc(args.mpc_solves, args.seed),
        "load_average_1min": os.getloadavg()[0],  # the machine is shared: read timings with it
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
