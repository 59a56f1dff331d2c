"""Exact reference for the filter's hard problem: min |u - u_ref|^2 s.t. a u >= b, u in R^2.

In two dimensions the optimum of a convex QP over a polygon is u_ref itself, the projection of
u_ref onto one constraint line, or a vertex where two lines cross. Enumerating all of them and
keeping the cheapest feasible candidate is exact (up to float rounding), needs no tolerances
from an iterative solver, and is what bench/control.py and the tests compare OSQP against.
"""

from __future__ import annotations

import dataclasses

import numpy as np

# Rows with b below this are unused (the filter writes -1e30 there).
_UNUSED = -1e29


@dataclasses.dataclass(frozen=True)
class ExactSolution:
    u: np.ndarray | None  # None when the constraints are infeasible
    feasible: bool


def solve_2d_qp(u_ref: np.ndarray, a: np.ndarray, b: np.ndarray, tolerance: float = 1e-9) -> ExactSolution:
    """Exact minimiser of |u - u_ref|^2 over {u : a u >= b} by candidate enumeration."""
    used = b > _UNUSED
    a, b = a[used], b[used]
    if len(b) == 0 or np.all(a @ u_ref >= b - tolerance):
        return ExactSolution(np.array(u_ref, dtype=float), True)
    norms_sq = np.einsum("ij,ij->i", a, a)
    lines = norms_sq > 1e-18
    candidates = [u_ref + ((b[lines] - a[lines] @ u_ref) / norms_sq[lines])[:, None] * a[lines]]
    i, j = np.triu_indices(len(b), k=1)
    det = a[i, 0] * a[j, 1] - a[i, 1] * a[j, 0]
    crossing = np.abs(det) > 1e-12
    i, j, det = i[crossing], j[crossing], det[crossing]
    # Cramer's rule for [a_i; a_j] u = [b_i; b_j].
    vertices = np.stack([(b[i] * a[j, 1] - b[j] * a[i, 1]) / det, (a[i, 0] * b[j] - a[j, 0] * b[i]) / det], axis=1)
    candidates.append(vertices)
    points = np.concatenate(candidates)
    scale = 1.0 + np.abs(b)
    feasible = np.all(points @ a.T >= b - tolerance * scale, axis=1)
    if not np.any(feasible):
        return ExactSolution(None, False)
    points = points[feasible]
    costs = np.einsum("ij,ij->i", points - u_ref, points - u_ref)
    return ExactSolution(points[np.argmin(costs)], True)
