"""CasADi/IPOPT MPC baseline: goal reaching, constraints, warm start, quiet console."""

from __future__ import annotations

import numpy as np
import pytest

from conav_drake.config import ConfigError
from conav_drake.control.mpc import MpcConfig, MpcController
from conav_drake.control.state import CoNavState


@pytest.fixture(scope="module")
def controller():
    return MpcController(MpcConfig(horizon=12))


def scene(**overrides):
    fields = dict(robot_position=[0.0, 0.0], robot_heading=0.0, robot_radius=0.62,
                  patient_position=[-0.64, 0.0], patient_velocity=[0.0, 0.0])
    fields.update(overrides)
    return CoNavState(**fields)


def test_free_space_heads_for_the_goal_at_the_cap(controller, capfd):
    controller.reset()
    result = controller.solve(scene(), [6.0, 0.0])
    assert result.success
    assert result.u[0] > 0.5 and abs(result.u[1]) < 0.05
    assert np.linalg.norm(result.u) <= 1.0 + 1e-9
    assert capfd.readouterr().out == ""  # IPOPT prints nothing


def test_plan_respects_the_speed_cap_and_the_joosse_table(controller):
    controller.reset()
    near = scene(human_positions=[[0.0, 2.0]], human_velocities=[[0.0, 0.0]], human_radii=[0.3])
    result = controller.solve(near, [6.0, 0.0])
    assert result.speed_cap_mps == 0.4
    assert np.all(np.linalg.norm(result.plan, axis=1) <= 0.4 + 1e-4)
    assert np.linalg.norm(result.u) <= 0.4 + 1e-9


def test_plan_goes_around_a_standing_human(controller):
    controller.reset()
    human = np.array([2.5, 0.05])
    state = scene(human_positions=[human], human_velocities=[[0.0, 0.0]], human_radii=[0.3])
    result = controller.solve(state, [6.0, 0.0])
    assert result.success
    clearance = 0.62 + 0.3 + controller.config.human_margin_m
    distances = np.linalg.norm(result.predicted_positions - human, axis=1)
    assert distances.min() >= clearance - 1e-3


def test_a_lagging_patient_slows_the_robot(controller):
    controller.reset()
    free = controller.solve(scene(patient_position=None), [6.0, 0.0], last_u=[0.0, 0.0])
    controller.reset()
    behind = controller.solve(scene(patient_position=[-0.64 - 0.2, 0.0]), [6.0, 0.0], last_u=[0.0, 0.0])
    assert behind.u[0] < free.u[0] - 0.1


def test_each_tick_starts_from_the_previous_plan_shifted_by_one_step(controller, monkeypatch):
    calls, solver = [], controller._solver

    def recording_solver(**arguments):
        solution = solver(**arguments)
        calls.append((np.asarray(arguments["x0"]).ravel().copy(), np.asarray(solution["x"]).ravel().copy()))
        return solution

    monkeypatch.setattr(controller, "_solver", recording_solver)
    monkeypatch.setattr(recording_solver, "stats", solver.stats, raising=False)
    controller.reset()
    state = scene(human_positions=[[2.5, 0.3]], human_velocities=[[-0.5, 0.0]], human_radii=[0.3])
    cold = controller.solve(state, [6.0, 0.0])
    moved = scene(robot_position=cold.u * 0.25, human_positions=[[2.5 - 0.125, 0.3]],
                  human_velocities=[[-0.5, 0.0]], human_radii=[0.3], patient_position=[-0.64 + cold.u[0] * 0.25, 0.0])
    warm = controller.solve(moved, [6.0, 0.0])
    assert cold.success and warm.success
    (_, first), (x0, _) = calls
    n = controller.config.horizon
    plan, start = first[: 2 * n].reshape(n, 2), x0[: 2 * n].reshape(n, 2)
    np.testing.assert_array_equal(start[:-1], plan[1:])  # u_1.. become u_0..
    np.testing.assert_array_equal(start[-1], plan[-1])  # the last step repeats
    for block in (slice(2 * n, 3 * n), slice(3 * n, 4 * n)):  # the slack rows likewise
        np.testing.assert_array_equal(x0[block][:-1], first[block][1:])
        assert x0[block][-1] == first[block][-1]
    assert warm.iterations < cold.iterations
    # The robot positions (the block after the slacks) follow the holonomic model p_k+1 = p_k + u_k dt:
    # in the solution to IPOPT's tolerance, and exactly in the warm start (rolled out from the state).
    # The patient block after it follows q_k+1 = q_k + (u_k-1 + g (p_k + handle offset - q_k)) dt.
    gain = controller.config.patient_gain_per_s
    for solution, start, last_u, tolerance in ((first, state, np.zeros(2), 1e-6), (x0, moved, cold.u, 1e-12)):
        controls, positions = solution[: 2 * n].reshape(n, 2), solution[4 * n: 6 * n].reshape(n, 2)
        np.testing.assert_allclose(positions, start.robot_position + np.cumsum(controls * 0.25, axis=0), atol=tolerance)
        offset = start.handle_position() - start.robot_position
        p, q, previous, patients = start.robot_position, start.patient_position, last_u, []
        for u in controls:
            q = q + (previous + gain * (p + offset - q)) * 0.25
            p, previous = p + u * 0.25, u
            patients.append(q)
        np.testing.assert_allclose(solution[6 * n: 8 * n].reshape(n, 2), patients, atol=tolerance)


def test_bad_inputs_name_the_field(controller):
    with pytest.raises(ValueError, match="goal"):
        controller.solve(scene(), [np.nan, 0.0])
    with pytest.raises(ConfigError, match="horizon"):
        MpcConfig(horizon=1)
