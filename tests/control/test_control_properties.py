"""Property tests (hypothesis) of the safety filter against the exact 2D solver."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from conav_drake.control.exact_qp import solve_2d_qp
from conav_drake.control.safety_filter import PASS_TOLERANCE, SafetyFilter
from conav_drake.control.state import CoNavState, check_velocity

# One filter for all examples, so the properties also hold across warm starts from unrelated problems.
FILTER = SafetyFilter()
PROPERTY_SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

coordinate = st.floats(-4.0, 4.0, allow_nan=False)
speed = st.floats(-1.5, 1.5, allow_nan=False)
point = st.tuples(coordinate, coordinate)


@st.composite
def scenes(draw):
    count = draw(st.integers(0, 6))
    humans = [draw(point) for _ in range(count)]
    patient = None
    heading = draw(st.floats(-np.pi, np.pi))
    state = CoNavState(
        robot_position=[0.0, 0.0],
        robot_heading=heading,
        robot_radius=draw(st.floats(0.3, 0.8)),
        human_positions=np.array(humans).reshape(count, 2),
        human_velocities=np.array([draw(st.tuples(speed, speed)) for _ in range(count)]).reshape(count, 2),
        human_radii=np.array([draw(st.floats(0.2, 0.4)) for _ in range(count)]),
        human_mask=np.array([draw(st.booleans()) for _ in range(count)], dtype=bool),
        obstacle_points=np.array([draw(point) for _ in range(draw(st.integers(0, 3)))]).reshape(-1, 2),
        obstacle_segments=np.array([[draw(point), draw(point)] for _ in range(draw(st.integers(0, 3)))]).reshape(-1, 2, 2),
    )
    if draw(st.booleans()):
        offset = np.array(draw(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3))))
        patient = state.handle_position() + offset
        state = CoNavState(**{**state.__dict__, "patient_position": patient,
                              "patient_velocity": np.array(draw(st.tuples(speed, speed)))})
    u_policy = np.array(draw(st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))))
    return state, u_policy


# Found by hypothesis on a fresh clone: the robot's disc inside an obstacle's margin, whose row
# asks 1.00004 m/s away from it under a 1 m/s cap. Infeasible by 4e-5, less than the filter's
# feasibility_tolerance, so "optimal" within that tolerance is the documented answer.
BARELY_INFEASIBLE = (
    CoNavState(robot_position=[0.0, 0.0], robot_heading=0.0, robot_radius=0.5000950196149172,
               human_positions=np.zeros((1, 2)), human_velocities=np.zeros((1, 2)), human_radii=np.array([0.25]),
               human_mask=np.array([False]), obstacle_points=np.array([[0.0, 0.05007798]]),
               obstacle_segments=np.zeros((0, 2, 2)), handle_in_base=np.array([-6.39990514e-01, 1.09965574e-16])),
    np.array([0.0, 0.0]),
)


@PROPERTY_SETTINGS
@given(scenes())
@example(scene=BARELY_INFEASIBLE)
def test_feasible_hard_constraints_are_met_within_1e4_and_infeasible_ones_are_flagged(scene):
    state, u_policy = scene
    result = FILTER.filter(state, u_policy)  # never raises on finite input
    assert np.all(np.isfinite(result.u))
    rows = FILTER.constraints(state, u_policy)
    exact = solve_2d_qp(u_policy, rows.a, rows.b)
    event(f"outcome {result.outcome}")
    if exact.feasible:
        assert result.outcome in ("pass", "optimal")
        assert rows.violation(result.u) <= 1e-4
        # Optimal too: no more than 1e-4 worse than the exact optimum.
        assert np.sum((result.u - u_policy) ** 2) <= np.sum((exact.u - u_policy) ** 2) + 1e-4
    elif result.outcome in ("pass", "optimal"):
        # Infeasible exactly, but not beyond the tolerance that "optimal" allows: the rows then
        # hold within it (the filter's contract); any worse and the filter must fall back.
        tolerance = FILTER.config.feasibility_tolerance
        assert solve_2d_qp(u_policy, rows.a, rows.b - tolerance).feasible
        assert rows.violation(result.u) <= tolerance
    else:
        assert result.fallback and result.outcome in ("relaxed", "brake")
    assert np.linalg.norm(result.u) <= rows.speed_cap_mps + 1e-4


@PROPERTY_SETTINGS
@given(scenes())
def test_command_is_unchanged_when_no_constraint_is_active(scene):
    state, u_policy = scene
    rows = FILTER.constraints(state, u_policy)
    result = FILTER.filter(state, u_policy)
    violation = rows.violation(u_policy)
    if violation == 0.0:
        assert result.outcome == "pass" and not result.intervened
    elif violation > PASS_TOLERANCE:
        assert result.outcome != "pass"
    # In between, u_policy is on a row's boundary up to rounding (found by hypothesis: |u| = 1 +
    # 7e-15 at a 1 m/s cap): either outcome is right, and a pass returns u_policy unchanged.
    if result.outcome == "pass":
        np.testing.assert_array_equal(result.u, u_policy)



@settings(max_examples=50, deadline=None)
@given(
    st.sampled_from(["robot_position", "patient_velocity", "patient_position", "human_positions",
                     "human_velocities", "obstacle_points", "u_policy"]),
    st.sampled_from([np.nan, np.inf, -np.inf]),
    st.integers(0, 1),
)
def test_non_finite_inputs_are_rejected_naming_the_field(field, bad, index):
    fields = dict(robot_position=np.zeros(2), robot_heading=0.0, robot_radius=0.6,
                  human_positions=np.ones((1, 2)), human_velocities=np.zeros((1, 2)), human_radii=[0.3],
                  obstacle_points=np.ones((1, 2)), patient_position=np.zeros(2), patient_velocity=np.zeros(2))
    u_policy = np.zeros(2)
    if field == "u_policy":
        u_policy[index] = bad
        with pytest.raises(ValueError, match="u_policy"):
            FILTER.filter(CoNavState(**fields), u_policy)
        with pytest.raises(ValueError, match="u_policy"):
            check_velocity("u_policy", u_policy)
        return
    value = np.array(fields[field], dtype=float)
    value.reshape(-1)[index] = bad
    fields[field] = value
    with pytest.raises(ValueError, match=field):
        CoNavState(**fields)


def test_a_command_on_the_speed_cap_up_to_rounding_passes_unchanged():
    # hypothesis's find: |u| = 1 + 7e-15 at the 1 m/s cap, on a speed row's boundary.
    state = CoNavState(robot_position=[0.0, 0.0], robot_heading=0.0, robot_radius=0.5,
                       handle_in_base=[-0.64, 0.0], patient_position=None, patient_velocity=[0.0, 0.0])
    u_policy = np.array([1.0, 1.1920929e-07])
    result = SafetyFilter().filter(state, u_policy)
    assert result.outcome == "pass" and not result.intervened
    np.testing.assert_array_equal(result.u, u_policy)
