"""Is {u in R^2 : a_j . u >= b_j for all j} empty? Seidel's incremental LP on plain floats.

The safety filter asks this before its hard OSQP problem: when a human walks into the robot the
hard rows often cannot all hold, and ADMM needs about a hundred iterations (as long as a whole
solve) to certify that. In two dimensions the question has an exact answer in a few
microseconds. Keep a point that satisfies the rows seen so far; when a new row cuts it off, the
rows so far and the new one have a common point iff they have one on the new row's line (the
segment from the old point to any common point crosses that line), which is an interval
problem in one variable over the earlier rows. An empty interval proves the rows infeasible
(Seidel, "Small-dimensional linear programming and convex hulls made easy", 1991). On the line
the new point is the end furthest along an objective: any point of the interval would be
correct, and pushing one way keeps later rows from cutting it off as often.

Plain Python floats because one call sees a few dozen 2-D rows: numpy's per-call overhead would
cost more than the arithmetic (the filter builds its rows the same way).
"""

from __future__ import annotations

import math

# Relative slack for rounding: rows that meet in a single point count as feasible.
_ROUNDING = 1e-12


def rows_feasible(ax: list, ay: list, b: list, start: tuple[float, float] = (0.0, 0.0), held: int = 0,
                  objective: tuple[float, float] = (1.0, 0.5)) -> bool:
    """True iff some u has a_j . u >= b_j for every row j (within rounding).

    ax, ay, b: the rows, at unit scale (|a_j| about 1, as the filter's: the rounding tolerances are
    absolute, and |a_j|^2 must not underflow); a row with a_j = 0 holds iff b_j <= 0.
    `start`: the first point; the caller promises that it satisfies the first `held` rows (they
    are not checked, only used to bound later lines). The answer depends on neither `start` nor
    `objective`, but the time does: each row that cuts off the point costs a pass over the
    earlier rows. The filter starts at its speed polygon's vertex along u_policy (the polygon's
    rows come first, `held` = their number) and pushes along u_policy.
    """
    ux, uy = start
    cx, cy = objective
    for j in range(held, len(b)):
        ajx, ajy, bj = ax[j], ay[j], b[j]
        if ajx * ux + ajy * uy >= bj - _ROUNDING * (1.0 + abs(bj)):
            continue
        if ajx == 0.0 and ajy == 0.0:
            return False  # 0 >= b_j fails
        norm_sq = ajx * ajx + ajy * ajy
        if norm_sq == 0.0:
            raise ValueError(f"rows: row {j} has |a|^2 below the smallest float ({ajx!r}, {ajy!r}); scale the rows")
        # The line a_j . u = b_j as u = p + t d; each earlier row leaves coefficient * t >= rhs.
        px, py = ajx * bj / norm_sq, ajy * bj / norm_sq
        dx, dy = -ajy, ajx
        low, high = -math.inf, math.inf
        length = abs(dx) + abs(dy)
        for rx, ry, rb in zip(ax[:j], ay[:j], b[:j]):
            coefficient = rx * dx + ry * dy
            rhs = rb - (rx * px + ry * py)
            if abs(coefficient) <= _ROUNDING * (abs(rx) + abs(ry)) * length:
                if rhs > _ROUNDING * (1.0 + abs(rb)):
                    return False  # a parallel row that the whole line misses
            elif coefficient > 0.0:
                low = max(low, rhs / coefficient)
            else:
                high = min(high, rhs / coefficient)
        if _empty(low, high):
            return False
        t = high if cx * dx + cy * dy > 0.0 else low
        if not math.isfinite(t):  # unbounded that way: any finite point of the interval will do
            t = low if math.isfinite(low) else high if math.isfinite(high) else 0.0
        ux, uy = px + t * dx, py + t * dy
    return True


def _empty(low: float, high: float) -> bool:
    """[low, high] is empty beyond rounding; an infinite gap (a ratio that overflowed) is empty."""
    if not low > high:
        return False
    gap = low - high
    return gap > _ROUNDING * (1.0 + max(abs(low), abs(high))) if math.isfinite(gap) else True
