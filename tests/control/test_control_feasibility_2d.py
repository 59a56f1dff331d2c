"""The 2-D feasibility test that spares the filter's hard OSQP solve on infeasible ticks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conav_drake.control.exact_qp import solve_2d_qp
from conav_drake.control.feasibility_2d import rows_feasible

BOX = 3.0
# |u_x|, |u_y| <= BOX as a u >= b; its corner (BOX, BOX) satisfies them.
BOX_ROWS = [(1.0, 0.0, -BOX), (-1.0, 0.0, -BOX), (0.0, 1.0, -BOX), (0.0, -1.0, -BOX)]


def in_box(rows, shift=0.0):
    """rows_feasible on the box plus `rows` (b shifted by `shift`), starting at the box's corner."""
    ax, ay, b = zip(*(BOX_ROWS + [(x, y, rb + shift) for x, y, rb in rows]))
    return rows_feasible(list(ax), list(ay), list(b), start=(BOX, BOX), held=len(BOX_ROWS),
                         objective=(0.3, -1.0))


def exact_feasible(rows, shift=0.0):
    a = np.array([(x, y) for x, y, _ in BOX_ROWS + rows])
    b = np.array([rb for *_, rb in BOX_ROWS] + [rb + shift for *_, rb in rows])
    return solve_2d_qp(np.zeros(2), a, b).feasible


row = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-3.0, 3.0))


@settings(max_examples=400, deadline=None)
@given(st.lists(row, max_size=12))
def test_agrees_with_the_exact_enumeration(rows):
    # Beyond rounding both ways: feasible means the rows loosened by 1e-6 (b - 1e-6) are feasible
    # to the exact solver's vertex enumeration, infeasible that the rows tightened by 1e-6 are not.
    rows = [r for r in rows if r[0] ** 2 + r[1] ** 2 > 1e-6]  # enumeration skips degenerate rows
    if in_box(rows):
        assert exact_feasible(rows, shift=-1e-6)
    else:
        assert not exact_feasible(rows, shift=+1e-6)


def test_the_answer_does_not_depend_on_start_or_objective():
    rng = np.random.default_rng(3)
    for _ in range(200):
        rows = [tuple(r) for r in rng.uniform(-2.0, 2.0, size=(rng.integers(1, 10), 3))]
        ax, ay, b = map(list, zip(*(BOX_ROWS + rows)))
        answers = {rows_feasible(ax, ay, b, start=(BOX * sx, BOX * sy), held=4, objective=tuple(objective))
                   for sx in (-1, 1) for sy in (-1, 1) for objective in rng.normal(size=(3, 2))}
        assert answers == {exact_feasible(rows)}


def test_degenerate_rows():
    # A zero row holds iff b <= 0.
    assert rows_feasible([0.0], [0.0], [0.0])
    assert not rows_feasible([0.0], [0.0], [1e-3])
    # Opposite half-planes: a gap is infeasible, touching is feasible, overlap is feasible.
    assert not rows_feasible([1.0, -1.0], [0.0, 0.0], [1.0, -0.5])
    assert rows_feasible([1.0, -1.0], [0.0, 0.0], [1.0, -1.0])
    assert rows_feasible([1.0, -1.0], [0.0, 0.0], [0.5, -1.0])
    # Unbounded in every direction but still decided: a wedge, and three lines around an empty triangle.
    assert rows_feasible([1.0, 0.0], [0.0, 1.0], [5.0, 7.0])
    normals = [(np.cos(t), np.sin(t)) for t in (0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0)]
    ax, ay = map(list, zip(*normals))
    assert rows_feasible(ax, ay, [-0.1] * 3)  # n_k . u >= -0.1: a triangle around 0
    assert not rows_feasible(ax, ay, [0.1] * 3)  # n_k . u >= 0.1 for normals summing to 0
    assert rows_feasible([], [], [])


def test_near_copies_and_near_parallel_rows():
    rng = np.random.default_rng(5)
    for _ in range(300):
        rows = [tuple(r) for r in rng.uniform(-2.0, 2.0, size=(rng.integers(1, 6), 3))]
        # Each row again, turned and shifted by about an ulp: the same feasible set to rounding.
        copies = [(x * (1 + 1e-16 * rng.normal()), y + 1e-16 * rng.normal(), rb + 1e-15 * rng.normal())
                  for x, y, rb in rows]
        assert in_box(rows + copies) == in_box(rows) == exact_feasible(rows)
    # A strip between two near-parallel rows, 1e-9 wide or missing by 1e-9 (a 1e-13 tilt).
    tilt = 1e-13
    assert in_box([(1.0, 0.0, 0.5), (-1.0, tilt, -0.5 - 1e-9)])
    assert not in_box([(1.0, 0.0, 0.5), (-1.0, tilt, -0.5 + 1e-9)])


def test_rows_at_other_scales():
    # Large rows are fine; rows whose square underflows are refused with the row named.
    assert rows_feasible([1e6, -1e6], [0.0, 0.0], [1e6, -2e6])
    assert not rows_feasible([1e6, -1e6], [0.0, 0.0], [2e6, -1e6])
    with pytest.raises(ValueError, match="row 0"):
        rows_feasible([1e-200], [0.0], [1.0])
