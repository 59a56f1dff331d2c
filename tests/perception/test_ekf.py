"""The gait EKF on constant-velocity truth seen from a moving, turning robot."""

import numpy as np
import pytest

from conav_drake.config import ConfigError, from_dict
from conav_drake.perception.ekf import GaitEkf, GaitEkfConfig
from conav_drake.perception.frames import compose, inverse_pose, transform_points
from conav_drake.perception.metrics import chi_square_bounds, normalised_error_squared


def run_constant_velocity(seed, steps=150, dt=0.1, std=0.05):
    """A patient at constant world velocity; the robot drives and turns; measurements in {R}.

    The truth has no acceleration; the filter assumes almost none (1e-3 m/s^2).
    """
    rng = np.random.default_rng(seed)
    velocity = rng.uniform(-1.0, 1.0, 2)
    patient = rng.uniform(-1, 1, 2)
    robot = np.array([patient[0] + 1.0, patient[1], rng.uniform(-np.pi, np.pi)])
    config = GaitEkfConfig(midpoint_std_m=std, acceleration_std_mps2=1e-3, odometry_translation_std_m=0.01,
                           odometry_rotation_std_rad=0.01)
    ekf = GaitEkf(config)
    errors, covariances = [], []
    for step in range(steps):
        previous = robot.copy()
        robot = robot + dt * np.array([0.8 * np.cos(robot[2]), 0.8 * np.sin(robot[2]), 0.3 * np.sin(step / 20)])
        patient = patient + dt * velocity
        # Odometry is noisy exactly as the filter assumes.
        odometry = compose(inverse_pose(previous), robot) + rng.normal(0, [0.01, 0.01, 0.01])
        ekf.predict(dt, odometry)
        truth_r = transform_points(inverse_pose(robot), patient[None])[0]
        c, s = np.cos(robot[2]), np.sin(robot[2])
        velocity_r = np.array([c * velocity[0] + s * velocity[1], -s * velocity[0] + c * velocity[1]])
        assert ekf.update(truth_r + rng.normal(0, std, 2), std, gated=False)
        errors.append(ekf.state - np.r_[truth_r, velocity_r])
        covariances.append(ekf.covariance.copy())
    return np.array(errors), np.array(covariances)


def test_converges_to_the_constant_velocity():
    errors, covariances = run_constant_velocity(0)
    assert np.sqrt(np.mean(errors[-50:, 2:] ** 2)) < 0.05
    assert np.sqrt(np.mean(errors[-50:, :2] ** 2)) < 0.05


def test_average_nees_lies_inside_its_95_percent_bounds():
    runs = 30
    nees = np.array([normalised_error_squared(*run_constant_velocity(seed, steps=100)) for seed in range(runs)])
    low, high = chi_square_bounds(4, runs)
    average = nees[:, 20:].mean(axis=0)  # after the initial transient
    inside = np.mean((average >= low) & (average <= high))
    assert inside >= 0.85, f"average NEES inside [{low:.2f}, {high:.2f}] only {inside:.0%} of the time"
    assert low < nees[:, 20:].mean() < high * 1.1


def test_coasting_grows_the_covariance_and_then_drops_the_track():
    ekf = GaitEkf(GaitEkfConfig(max_coast_s=3.0))
    ekf.update(np.array([-1.0, 0.0]))
    traces = []
    for _ in range(20):  # 2 s of occlusion at 10 Hz
        ekf.predict(0.1)
        traces.append(np.trace(ekf.covariance))
    assert np.all(np.diff(traces) > 0)
    assert ekf.initialised
    for _ in range(11):
        ekf.predict(0.1)
    assert not ekf.initialised  # more than 3 s without an update: track dropped
    assert ekf.update(np.array([-0.8, 0.1]))  # re-initialised at the next measurement
    assert np.allclose(ekf.state, [-0.8, 0.1, 0.0, 0.0])


def test_gate_rejects_an_outlier_and_keeps_the_state():
    ekf = GaitEkf()
    ekf.update(np.array([-1.0, 0.0]))
    for _ in range(10):
        ekf.predict(0.1)
        ekf.update(np.array([-1.0, 0.0]))
    before = ekf.state.copy()
    ekf.predict(0.1)
    predicted = ekf.state.copy()
    assert not ekf.update(np.array([-1.0, 1.0]))
    assert np.allclose(ekf.state, predicted) and np.allclose(before, predicted, atol=1e-3)


def test_non_finite_measurement_is_ignored():
    ekf = GaitEkf()
    assert not ekf.update(np.array([np.nan, 0.0]))
    assert not ekf.initialised


def test_bad_inputs_are_named():
    with pytest.raises(ConfigError, match="dt"):
        GaitEkf().predict(0.0)
    with pytest.raises(ConfigError, match="odometry"):
        GaitEkf().predict(0.1, (np.inf, 0.0, 0.0))
    with pytest.raises(ConfigError, match="gate_probability"):
        from_dict(GaitEkfConfig, {"gate_probability": 0.1})


def test_odometry_rotation_re_expresses_a_static_patient():
    # A static patient 1 m behind; the robot turns 90 deg left on the spot: the patient is now on its left.
    ekf = GaitEkf(GaitEkfConfig(initial_velocity_std_mps=1e-3))
    ekf.update(np.array([-1.0, 0.0]))
    ekf.predict(0.1, (0.0, 0.0, np.pi / 2))
    assert np.allclose(ekf.state[:2], [0.0, 1.0], atol=1e-9)


def test_motion_model_jacobians_match_finite_differences():
    from conav_drake.perception.ekf import propagate

    rng = np.random.default_rng(3)
    state, odometry, dt = rng.normal(size=4), rng.normal(scale=0.2, size=3), 0.1
    _, state_jacobian, odometry_jacobian = propagate(state, dt, odometry)
    eps = 1e-6
    for i in range(4):
        step = np.eye(4)[i] * eps
        numeric = (propagate(state + step, dt, odometry)[0] - propagate(state - step, dt, odometry)[0]) / (2 * eps)
        assert np.allclose(state_jacobian[:, i], numeric, atol=1e-6)
    for i in range(3):
        step = np.eye(3)[i] * eps
        numeric = (propagate(state, dt, odometry + step)[0] - propagate(state, dt, odometry - step)[0]) / (2 * eps)
        assert np.allclose(odometry_jacobian[:, i], numeric, atol=1e-6)
