"""Behaviour of the OSQP safety filter on hand-built scenes, against exact geometry."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from conav_drake.config import ConfigError, from_dict
from conav_drake.control.exact_qp import solve_2d_qp
from conav_drake.control.safety_filter import OsqpSettings, SafetyFilter, SafetyFilterConfig
from conav_drake.control.sample_problems import closed_loop_problems
from conav_drake.control.state import CoNavState

ROBOT_RADIUS = 0.62


def scene(**overrides) -> CoNavState:
    fields = dict(robot_position=[0.0, 0.0], robot_heading=0.0, robot_radius=ROBOT_RADIUS)
    fields.update(overrides)
    return CoNavState(**fields)


def test_free_space_command_passes_unchanged():
    result = SafetyFilter().filter(scene(), [0.3, -0.2])
    assert result.outcome == "pass"
    assert not result.intervened
    np.testing.assert_array_equal(result.u, [0.3, -0.2])
    assert result.deviation_mps == 0.0


def test_too_fast_command_is_scaled_back_to_the_cap_along_its_direction():
    result = SafetyFilter().filter(scene(), [3.0, 4.0])
    assert result.outcome == "optimal" and result.intervened
    np.testing.assert_allclose(result.u, [0.6, 0.8], atol=1e-6)


def test_joosse_table_lowers_the_cap_near_a_human_only():
    far = scene(human_positions=[[0.0, 5.0]], human_velocities=[[0.0, 0.0]], human_radii=[0.3])
    near = scene(human_positions=[[0.0, 2.0]], human_velocities=[[0.0, 0.0]], human_radii=[0.3])
    f = SafetyFilter()
    assert f.filter(far, [-1.0, 0.0]).speed_cap_mps == 1.0
    result = f.filter(near, [-1.0, 0.0])  # gap 2 - 0.62 - 0.3 = 1.08 m < 1.2 m
    assert result.speed_cap_mps == 0.4
    np.testing.assert_allclose(result.u, [-0.4, 0.0], atol=1e-6)
    # With no collision rows (max_humans 0) the table still reads the nearest human.
    assert SafetyFilter(SafetyFilterConfig(max_humans=0)).filter(near, [-1.0, 0.0]).speed_cap_mps == 0.4


def test_head_on_human_keeps_the_exact_barrier_condition():
    config = SafetyFilterConfig(speed_limits=[])
    human = np.array([1.5, 0.1])
    velocity = np.array([-1.0, 0.0])
    state = scene(human_positions=[human], human_velocities=[velocity], human_radii=[0.3])
    result = SafetyFilter(config).filter(state, [1.0, 0.0])
    assert result.outcome == "optimal" and result.intervened
    clearance = ROBOT_RADIUS + 0.3 + config.human_margin_m
    gap_now = np.linalg.norm(human) - clearance
    gap_next = np.linalg.norm(result.u * config.dt_s - (human + velocity * config.dt_s)) - clearance
    assert gap_next >= (1 - config.collision_decay) * gap_now - 1e-6


def test_wall_segment_stops_the_approach_at_the_barrier_rate():
    config = SafetyFilterConfig()
    wall = [[[1.0, -5.0], [1.0, 5.0]]]  # 1 m ahead, gap 1 - 0.62 - 0.05 = 0.33 m
    result = SafetyFilter(config).filter(scene(obstacle_segments=wall), [1.0, 0.0])
    gap = 1.0 - ROBOT_RADIUS - config.obstacle_margin_m
    np.testing.assert_allclose(result.u[0], config.collision_decay * gap / config.dt_s, atol=1e-6)


def test_the_scenarios_filter_keeps_the_base_outside_the_rewards_static_collision_distance():
    from conav_drake.world.config import scenario_config

    ward = scenario_config("ward_crossing")
    config = SafetyFilterConfig.for_scenario(ward)
    assert (config.dt_s, config.max_speed_mps) == (ward.dt_s, ward.robot.max_speed_mps)
    assert config.obstacle_margin_m == pytest.approx(ward.reward.static_distance_m + SafetyFilterConfig.obstacle_margin_m)
    wall = [[[1.0, -5.0], [1.0, 5.0]]]
    u = SafetyFilter(dataclasses.replace(config, speed_limits=[])).filter(scene(obstacle_segments=wall), [1.0, 0.0]).u
    edge_gap_next = 1.0 - ROBOT_RADIUS - u[0] * config.dt_s
    assert edge_gap_next > ward.reward.static_distance_m  # Eq. 6 would end the episode below it


def test_a_solved_hard_answer_that_misses_a_row_is_refined_rather_than_relaxed(monkeypatch):
    # Polishing a barely feasible problem can report success on a point that misses a row by more
    # than feasibility_tolerance (seen once in 10,000 bench ticks): a second pass settles it.
    wall = scene(obstacle_segments=[[[1.0, -5.0], [1.0, 5.0]]])
    f = SafetyFilter(SafetyFilterConfig())
    expected = f.filter(wall, [1.0, 0.0])
    real_solve = f._solve

    def polished_off_the_row(problem, q, l, Ax, refine_eps):
        x, *rest = real_solve(problem, q, l, Ax, refine_eps)
        if any(problem is tier.hard for tier in f._slots[0]):
            x = x + np.array([1e-3, 0.0])  # 1 mm/s into the wall's row
        return (x, *rest)

    monkeypatch.setattr(f, "_solve", polished_off_the_row)
    result = f.filter(wall, [1.0, 0.0])
    assert expected.outcome == result.outcome == "optimal"
    assert result.max_violation <= f.config.feasibility_tolerance
    np.testing.assert_allclose(result.u, expected.u, atol=1e-5)


def test_contact_constraint_holds_back_a_robot_that_would_leave_the_patient():
    config = SafetyFilterConfig(speed_limits=[])
    state = scene(patient_position=[-0.64 - 0.10, 0.0], patient_velocity=[0.2, 0.0])
    handle = state.handle_position()
    result = SafetyFilter(config).filter(state, [1.0, 0.0])
    assert result.intervened and result.outcome == "optimal"
    d_next = handle + result.u * config.dt_s - (state.patient_position + state.patient_velocity * config.dt_s)
    radius = config.contact_distance_m - config.contact_margin_m
    rho = config.contact_decay * radius + (1 - config.contact_decay) * 0.10
    # Rows hold to 1e-4 in velocity units, i.e. 1e-4 dt in distance.
    assert np.linalg.norm(d_next) <= rho + 1e-4 * config.dt_s
    assert result.max_violation <= 1e-4
    assert result.u[0] < 1.0


def test_pause_rows_keep_contact_even_if_the_patient_stops_for_the_tick():
    # A patient walking with the robot at 1 m/s: the gait estimate alone lets the robot go on at
    # 1 m/s, which opens 0.25 m in one tick if the patient pauses. The pause rows keep both cases.
    state = scene(patient_position=list(scene().handle_position()), patient_velocity=[1.0, 0.0], robot_velocity=[1.0, 0.0])
    handle, dt = state.handle_position(), 0.25
    radius = SafetyFilterConfig().contact_distance_m - SafetyFilterConfig().contact_margin_m
    walking_only = SafetyFilter(SafetyFilterConfig(speed_limits=[], contact_pause_decay=None, contact_led_decay=None)
                                ).filter(state, [1.0, 0.0])
    assert walking_only.outcome == "pass" and np.linalg.norm(walking_only.u * dt) > radius
    result = SafetyFilter(SafetyFilterConfig(speed_limits=[])).filter(state, [1.0, 0.0])
    assert result.outcome == "optimal" and result.max_violation <= 1e-4
    for patient_velocity in ([0.0, 0.0], [0.5, 0.0], [1.0, 0.0]):  # paused, in between, walking on
        d_next = handle + result.u * dt - (state.patient_position + np.array(patient_velocity) * dt)
        assert np.linalg.norm(d_next) <= radius + 1e-4 * dt
    assert 0.8 < result.u[0] < 1.0  # slower, not stopped
    with pytest.raises(ConfigError, match="contact_pause_decay"):
        SafetyFilterConfig(contact_pause_decay=0.0)


def test_led_rows_keep_a_sharp_turn_from_leaving_the_patient_behind():
    # The base walks north with the patient; the policy turns east at once. The gait estimate
    # (north, 1 m/s) allows it within the contact disc; a patient led by the handle feels the
    # northward base a reaction time late and walks on north, so the led rows limit the turn.
    config = SafetyFilterConfig(speed_limits=[], contact_pause_decay=None)
    hands = scene().handle_position() - [0.0, 0.05]
    state = scene(patient_position=hands, patient_velocity=[0.0, 1.0], robot_velocity=[0.0, 1.0])
    d = state.handle_position() - hands
    result = SafetyFilter(config).filter(state, [1.0, 0.0])
    assert result.outcome == "optimal" and result.max_violation <= 1e-4
    led_velocity = np.array([0.0, 1.0]) + config.patient_led_gain_per_s * d
    d_next = d + (result.u - led_velocity) * config.dt_s
    rho = config.contact_led_decay * (config.contact_distance_m - config.contact_margin_m) + (1 - config.contact_led_decay) * np.linalg.norm(d)
    assert np.linalg.norm(d_next) <= rho + 1e-4 * config.dt_s
    assert result.u[1] > 0.3  # keeps going north for now rather than turning on the spot
    unled = SafetyFilter(dataclasses.replace(config, contact_led_decay=None)).filter(state, [1.0, 0.0])
    assert unled.u[1] < result.u[1]


def test_the_base_lag_keeps_a_braking_base_from_overrunning_a_patient_who_stops():
    # The handle 0.15 m ahead of a patient who walks with the base at 0.9 m/s and then stops: a
    # base that reaches u with a lag (the Drake plant's, docs/diagram.md) still coasts v_r * lag,
    # which rows that assume an instant u leave out.
    tau, dt = 0.053, 0.25
    lag = tau * (1.0 - math.exp(-dt / tau))
    hands = scene().handle_position() - [0.15, 0.0]
    state = scene(patient_position=hands, patient_velocity=[0.9, 0.0], robot_velocity=[0.9, 0.0])
    radius = SafetyFilterConfig().contact_distance_m - SafetyFilterConfig().contact_margin_m

    def stopped_patient_gap(config):
        u = SafetyFilter(config).filter(state, [0.9, 0.0]).u
        moved = u * (dt - lag) + state.robot_velocity * lag  # the lagging base over the tick
        return np.linalg.norm(state.handle_position() + moved - hands)

    assert stopped_patient_gap(SafetyFilterConfig(speed_limits=[])) > radius + 0.02
    assert stopped_patient_gap(SafetyFilterConfig(speed_limits=[], base_lag_s=tau)) <= radius + 1e-4
    with pytest.raises(ConfigError, match=r"base_lag_s: must be in \[0.0, 0.125\]"):
        SafetyFilterConfig(base_lag_s=0.2)


def test_infeasible_scene_returns_the_flagged_relaxation_or_the_brake_and_never_raises():
    # A human overlapping the robot and walking into it faster than the 0.4 m/s cap allows to flee.
    state = scene(human_positions=[[0.8, 0.0]], human_velocities=[[-1.2, 0.0]], human_radii=[0.3])
    relaxed = SafetyFilter().filter(state, [0.5, 0.0])
    assert relaxed.outcome == "relaxed" and relaxed.fallback
    assert relaxed.max_violation > 1e-4
    assert np.linalg.norm(relaxed.u) <= relaxed.speed_cap_mps + 1e-6
    assert relaxed.u[0] < 0  # it still backs away as fast as the cap allows
    braked = SafetyFilter(SafetyFilterConfig(on_infeasible="brake")).filter(state, [0.5, 0.0])
    assert braked.outcome == "brake" and braked.fallback and braked.intervened
    np.testing.assert_array_equal(braked.u, [0.0, 0.0])


def test_solver_failure_falls_back_to_the_brake():
    config = SafetyFilterConfig(osqp=OsqpSettings(max_iter=1, polishing=False))
    state = scene(human_positions=[[1.5, 0.1]], human_velocities=[[-1.0, 0.0]], human_radii=[0.3])
    result = SafetyFilter(config).filter(state, [1.0, 0.0])
    assert result.outcome == "brake"
    assert result.solver_status != "solved"
    np.testing.assert_array_equal(result.u, [0.0, 0.0])


def test_data_osqp_refuses_brakes_instead_of_answering_the_previous_tick(capfd):
    f = SafetyFilter()
    closing = scene(human_positions=[[0.0, 0.65], [0.0, -0.65]], human_velocities=[[0.0, -1.0], [0.0, 1.0]],
                    human_radii=[0.3, 0.3], patient_position=[-0.45, 0.0])
    assert f.filter(closing, [0.6, 0.3]).outcome == "relaxed"
    # Finite, but beyond OSQP's infinity (1e30): a diverged gait-velocity estimate.
    diverged = scene(patient_position=[-0.45, 0.0], patient_velocity=[1e31, 0.0])
    result = f.filter(diverged, [-0.2, 0.9])
    assert (result.outcome, result.solver_status) == ("brake", "data rejected")
    np.testing.assert_array_equal(result.u, [0.0, 0.0])
    assert "ERROR" not in capfd.readouterr().out  # OSQP's C message is kept off the terminal
    assert f.filter(closing, [0.6, 0.3]).outcome == "relaxed"  # the next tick solves again


def test_masked_humans_are_ignored():
    human = dict(human_positions=[[1.0, 0.0]], human_velocities=[[-1.0, 0.0]], human_radii=[0.3])
    masked = SafetyFilter().filter(scene(**human, human_mask=np.array([False])), [0.3, 0.0])
    assert masked.outcome == "pass"
    unmasked = SafetyFilter().filter(scene(**human), [0.3, 0.0])
    assert unmasked.intervened


@pytest.mark.parametrize(
    "field, value",
    [
        ("robot_position", [np.nan, 0.0]),
        ("robot_heading", math.inf),
        ("human_positions", [[np.nan, 1.0]]),
        ("patient_position", [0.0, np.nan]),
        ("patient_velocity", [np.inf, 0.0]),
        ("obstacle_segments", [[[0.0, 0.0], [np.nan, 1.0]]]),
    ],
)
def test_non_finite_inputs_are_rejected_naming_the_field(field, value):
    fields = dict(human_positions=[[2.0, 0.0]], human_velocities=[[0.0, 0.0]], human_radii=[0.3])
    fields[field] = value
    with pytest.raises(ValueError, match=field):
        scene(**fields)


def test_nan_policy_command_is_rejected_naming_the_field():
    with pytest.raises(ValueError, match="u_policy"):
        SafetyFilter().filter(scene(), [np.nan, 0.0])


def test_shape_mismatch_is_rejected_naming_the_field():
    with pytest.raises(ValueError, match="human_velocities"):
        scene(human_positions=[[1.0, 0.0]], human_velocities=np.zeros((2, 2)), human_radii=[0.3])


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="collision_decay"):
        SafetyFilterConfig(collision_decay=1.5)
    with pytest.raises(ConfigError, match="on_infeasible"):
        from_dict(SafetyFilterConfig, {"on_infeasible": "explode"})
    config = from_dict(SafetyFilterConfig, {"speed_limits": [{"within_m": 2.0, "max_speed_mps": 0.5}]})
    assert config.speed_limits[0].max_speed_mps == 0.5


@pytest.mark.parametrize("pause_decay", [1.0, None])
def test_matches_the_exact_solver_on_closed_loop_problems(capfd, pause_decay):
    f = SafetyFilter(SafetyFilterConfig(contact_pause_decay=pause_decay))
    checked = []

    def controller(state, u_policy, goal):
        result = f.filter(state, u_policy)
        rows = f.constraints(state, result.u_policy)
        exact = solve_2d_qp(result.u_policy, rows.a, rows.b)
        if exact.feasible:
            checked.append((np.linalg.norm(result.u - exact.u), result.max_violation, result.outcome))
        return result.u

    for _ in closed_loop_problems(np.random.default_rng(3), 300, controller):
        pass
    errors = np.array([c[0] for c in checked])
    violations = np.array([c[1] for c in checked])
    assert len(checked) > 100
    # The sampled policies drive at v_max, beyond what the pause rows allow: then every tick is solved.
    assert ({"optimal"} if pause_decay else {"optimal", "pass"}) <= {c[2] for c in checked}
    assert errors.max() <= 1e-4
    assert violations.max() <= 1e-4
    assert capfd.readouterr().out == ""  # OSQP prints nothing


def test_exact_solver_agrees_with_a_brute_force_grid():
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.linspace(-2, 2, 401), np.linspace(-2, 2, 401)), -1).reshape(-1, 2)
    for _ in range(20):
        a = rng.normal(size=(5, 2))
        b = rng.uniform(-1.5, 0.2, size=5)
        u_ref = rng.uniform(-1.5, 1.5, size=2)
        exact = solve_2d_qp(u_ref, a, b)
        inside = grid[np.all(grid @ a.T >= b, axis=1)]
        if len(inside) == 0:
            continue
        best = inside[np.argmin(np.sum((inside - u_ref) ** 2, axis=1))]
        assert exact.feasible
        assert np.sum((exact.u - u_ref) ** 2) <= np.sum((best - u_ref) ** 2) + 1e-12
        assert np.linalg.norm(exact.u - best) < 0.04  # the grid's resolution is 0.01


def test_the_plain_float_rows_match_the_vectorised_geometry():
    # The filter builds its rows in plain floats; they are numpy's polygons to rounding.
    from conav_drake.control.geometry import closest_points_on_segments, regular_polygon_normals
    from conav_drake.control.safety_filter import _closest_point, _turned

    rng = np.random.default_rng(0)
    base = regular_polygon_normals(8, 0.0).tolist()
    for y, x in [*rng.normal(size=(200, 2)), (0.0, 0.0), (0.0, -1.0), (1e-300, 0.0)]:
        expected = regular_polygon_normals(8, np.arctan2([y], [x]))[0]
        np.testing.assert_allclose(np.transpose(_turned(base, y, x)), expected, rtol=0, atol=1e-15)
    point = rng.normal(size=2)
    segments = np.concatenate([rng.normal(size=(50, 2, 2)), [[[0.5, 0.5], [0.5, 0.5]]]])  # and a zero-length one
    for segment, expected in zip(segments, closest_points_on_segments(point, segments)):
        assert _closest_point(*point, *segment[0], *segment[1]) == tuple(expected)


def test_c_level_prints_during_solves_are_silenced(capfd):
    import ctypes

    from conav_drake.control.safety_filter import _quiet_c_stdout

    libc = ctypes.CDLL(None)
    with _quiet_c_stdout:
        libc.printf(b"Polishing not needed - no active set detected at optimal point\n")
    print("after", flush=True)
    assert capfd.readouterr().out == "after\n"


def test_a_batch_gives_the_same_commands_as_one_tick_at_a_time():
    from conav_drake.control.state import CoNavBatch

    ticks = []
    recorder = SafetyFilter()
    for state, u_policy, _goal in closed_loop_problems(np.random.default_rng(5), 40, lambda s, u, g: recorder.filter(s, u).u):
        ticks.append((state, u_policy))
    batched = SafetyFilter(batch_size=len(ticks)).filter_batch(
        CoNavBatch.stack([t[0] for t in ticks]), np.array([t[1] for t in ticks])
    )
    one_by_one = [SafetyFilter().filter(*tick) for tick in ticks]
    assert [r.outcome for r in batched] == [r.outcome for r in one_by_one]
    np.testing.assert_allclose([r.u for r in batched], [r.u for r in one_by_one], atol=1e-9)
    # `only`: those ticks alone, in order, each on its own slot (fresh slots, as above).
    chosen = [3, 17, 39]
    some = SafetyFilter(batch_size=len(ticks)).filter_batch(
        CoNavBatch.stack([t[0] for t in ticks]), np.array([t[1] for t in ticks]), only=chosen
    )
    np.testing.assert_array_equal([r.u for r in some], [batched[i].u for i in chosen])
    for bad in ([40], [-1], [3, 3], [17, 3]):
        with pytest.raises(ValueError, match=r"only: must be increasing tick indices in \[0, 40\)"):
            SafetyFilter(batch_size=len(ticks)).filter_batch(
                CoNavBatch.stack([t[0] for t in ticks]), np.array([t[1] for t in ticks]), only=bad
            )


def test_batch_arrays_are_validated_naming_the_field():
    from conav_drake.control.state import CoNavBatch

    fields = dict(robot_position=np.zeros((2, 2)), robot_heading=0.0, robot_radius=0.6,
                  human_positions=np.ones((2, 3, 2)), human_velocities=np.zeros((2, 3, 2)),
                  human_radii=np.full((2, 3), 0.3), human_mask=np.ones((2, 3), bool),
                  obstacle_segments=np.zeros((2, 1, 2, 2)), segment_mask=np.ones((2, 1), bool),
                  patient_position=np.zeros((2, 2)), patient_velocity=np.zeros((2, 2)))
    assert CoNavBatch.from_arrays(**fields).size == 2
    for name in ("human_velocities", "patient_position"):
        bad = dict(fields)
        bad[name] = np.full_like(fields[name], np.nan)
        with pytest.raises(ValueError, match=name):
            CoNavBatch.from_arrays(**bad)
    with pytest.raises(ValueError, match="human_mask"):
        CoNavBatch.from_arrays(**{**fields, "human_mask": np.ones((2, 3))})
    with pytest.raises(ValueError, match="u_policy"):
        SafetyFilter(batch_size=2).filter_batch(CoNavBatch.from_arrays(**fields), np.zeros((2, 3)))


def _soft_reference(rows, u_policy, config) -> np.ndarray:
    """The soft problem as the module docstring writes it (one slack per collision row, one for all
    contact rows, speed rows hard), built densely from scratch and solved tightly: an independent
    check of the filter's sized, screened problems and their slack coefficients."""
    import osqp
    from scipy import sparse

    used = rows.b > -1e29
    nc, kc = rows.num_collision, rows.num_contact
    slacks = nc + 1
    a = np.zeros((len(rows.b), 2 + slacks))
    a[:, :2] = rows.a
    a[np.arange(nc), 2 + np.arange(nc)] = 1.0
    a[nc:nc + kc, 2 + nc] = 1.0
    a = np.vstack([a[used], np.hstack([np.zeros((slacks, 2)), np.eye(slacks)])])
    lower = np.concatenate([rows.b[used], np.zeros(slacks)])
    q = np.concatenate([-2.0 * u_policy, np.full(nc, config.collision_slack_weight), [config.contact_slack_weight]])
    P = sparse.diags(np.concatenate([[2.0, 2.0], np.full(slacks, 2.0 * config.slack_quadratic_weight)]), format="csc")
    problem = osqp.OSQP()
    problem.setup(P, q, sparse.csc_matrix(a), lower, np.full(len(lower), np.inf), verbose=False,
                  eps_abs=1e-9, eps_rel=1e-9, max_iter=200_000, polishing=True)
    solution = problem.solve(raise_error=False)
    assert solution.info.status == "solved"
    return solution.x[:2]


def test_relaxed_answers_solve_the_soft_problem_as_written():
    # Closed-loop ticks where the hard rows cannot all hold: the filter's answer is the soft
    # problem's optimum (within its tolerances), so collisions outrank contact as the weights say.
    f = SafetyFilter()
    recorded = []

    def controller(state, u_policy, goal):
        result = f.filter(state, u_policy)
        if result.outcome == "relaxed":
            recorded.append((result.u, _soft_reference(f.constraints(state, u_policy), u_policy, f.config)))
        return result.u

    for _ in closed_loop_problems(np.random.default_rng(11), 400, controller):
        pass
    assert len(recorded) > 50
    errors = np.array([np.linalg.norm(u - reference) for u, reference in recorded])
    assert np.max(errors) < 5e-3 and np.median(errors) < 1e-6


def test_the_feasibility_test_decides_at_the_tolerance():
    # The exact test before the hard problem skips it only when no u is within
    # feasibility_tolerance of every row: for rows whose exact threshold t* (the least relaxation
    # that makes them feasible) is known, it must answer "feasible" just above t* and not below.
    f = SafetyFilter()
    checked = 0
    for state, u_policy, _ in closed_loop_problems(np.random.default_rng(12), 300,
                                                    lambda state, u_policy, goal: f.filter(state, u_policy).u):
        rows = f.constraints(state, u_policy)
        if solve_2d_qp(u_policy, rows.a, rows.b).feasible:
            continue
        low, high = 0.0, 2.0  # bisection on the exact solver's answer for the rows relaxed by t
        for _ in range(40):
            middle = 0.5 * (low + high)
            low, high = (low, middle) if solve_2d_qp(u_policy, rows.a, rows.b - middle).feasible else (middle, high)
        ux, uy = u_policy.tolist()
        ax, ay, b = rows.a[:, 0].tolist(), rows.a[:, 1].tolist(), rows.b.tolist()
        for tolerance, expected in ((high * (1 + 1e-6) + 1e-9, True), (low * (1 - 1e-6) - 1e-9, False)):
            if tolerance <= 0.0:
                continue
            f.config.feasibility_tolerance = tolerance
            order = list(range(f._speed_start, len(b))) + f._kept_rows(b, rows.speed_cap_mps)
            assert f._hard_rows_feasible([ax[j] for j in order], [ay[j] for j in order], [b[j] for j in order],
                                         rows.speed_cap_mps, ux, uy) is expected
            checked += 1
        f.config.feasibility_tolerance = SafetyFilterConfig.feasibility_tolerance
    assert checked > 50


def test_the_problems_are_set_up_once_then_updated_in_place_with_warm_start_and_polishing(monkeypatch):
    import osqp

    setups = []

    class CountingOsqp(osqp.OSQP):
        def setup(self, *args, **kwargs):
            setups.append(kwargs)
            return super().setup(*args, **kwargs)

    monkeypatch.setattr(osqp, "OSQP", CountingOsqp)
    f = SafetyFilter()
    at_construction = len(setups)
    assert at_construction >= 2  # a hard and a soft problem per size class
    assert all(kw["polishing"] and kw["warm_starting"] for kw in setups)
    outcomes = []

    def controller(state, u_policy, goal):
        result = f.filter(state, u_policy)
        outcomes.append(result.outcome)
        return result.u

    for _ in closed_loop_problems(np.random.default_rng(4), 200, controller):
        pass
    assert sum(outcome != "pass" for outcome in outcomes) > 100  # ticks that reached OSQP
    assert len(setups) == at_construction  # each tick changed the data in place


@pytest.mark.parametrize("max_iter", [4000, 150])
def test_without_warm_starting_each_answer_depends_on_its_tick_alone(max_iter):
    """warm_starting false (the training layer's filter): a filter that has run a stream gives, on
    every tick, the bits and iterations a new filter gives on that tick alone. OSQP's warm_start()
    after a failed solve switches its own flag back on (max_iter 150 makes some fail), and rho
    adapts, so the filter resets both before each solve. At the default max_iter it brakes no more
    than the deployed filter, which never brakes on these ticks."""
    config = SafetyFilterConfig()
    fresh = dataclasses.replace(config, osqp=dataclasses.replace(config.osqp, warm_starting=False, max_iter=max_iter))
    deployed = SafetyFilter()
    ticks = [(state, u) for state, u, _ in closed_loop_problems(np.random.default_rng(0), 600,
                                                                lambda s, u, g: deployed.filter(s, u).u)]
    streamed = SafetyFilter(fresh)
    stream = [streamed.filter(state, u) for state, u in ticks]
    brakes = sum(r.outcome == "brake" for r in stream)
    assert sum(r.outcome == "relaxed" for r in stream) > 100
    assert brakes == 0 if max_iter == 4000 else brakes > 10  # failed solves: each ends in a warm_start()
    for k in range(0, len(ticks), 7):
        alone = SafetyFilter(fresh).filter(*ticks[k])
        assert np.array_equal(alone.u, stream[k].u) and alone.outcome == stream[k].outcome, k
        assert alone.iterations == stream[k].iterations, k  # the same start, not only the same answer


def test_filters_in_threads_leave_the_output_as_they_found_it():
    import os
    import sys
    import threading

    ticks = [(state, u) for state, u, _ in closed_loop_problems(np.random.default_rng(1), 120, lambda s, u, g: u)]
    stdout, fd1 = sys.stdout, os.readlink("/proc/self/fd/1") if os.path.exists("/proc/self/fd/1") else None
    results = {}

    def work(name):
        f = SafetyFilter()
        results[name] = [f.filter(state, u).u for state, u in ticks]

    threads = [threading.Thread(target=work, args=(n,)) for n in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sys.stdout is stdout
    if fd1 is not None:
        assert os.readlink("/proc/self/fd/1") == fd1
    for name in range(1, 4):  # each thread's own filter: the same commands
        np.testing.assert_array_equal(results[name], results[0])
