import numpy as np
import pytest

from conav_drake.trajectory import hip_pitch_angles, trapezoidal_polyline


def test_trapezoid_reaches_goal_within_limits():
    waypoints = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0]])
    times, positions, velocities = trapezoidal_polyline(waypoints, 0.8, 0.5, 0.01)
    np.testing.assert_allclose(positions[0], [0, 0])
    np.testing.assert_allclose(positions[-1], [3, 2], atol=1e-9)
    speeds = np.linalg.norm(velocities, axis=1)
    assert speeds.max() <= 0.8 + 1e-12
    assert speeds[0] == pytest.approx(0.0) and speeds[-1] == pytest.approx(0.0, abs=1e-9)
    assert np.max(np.abs(np.diff(speeds)) / 0.01) <= 0.5 + 1e-6
    # Integrating the velocity gives the positions (first-order consistency of the samples).
    travelled = np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=1))
    assert travelled == pytest.approx(5.0, rel=1e-3)
    # Cruise time + ramps: 5 m at 0.8 m/s with 1.6 s ramps.
    assert times[-1] == pytest.approx(5.0 / 0.8 + 0.8 / 0.5, rel=1e-6)


def test_short_path_gives_triangle_profile():
    _, _, velocities = trapezoidal_polyline(np.array([[0, 0], [0.1, 0]]), 1.0, 0.5, 0.01)
    assert np.linalg.norm(velocities, axis=1).max() == pytest.approx(np.sqrt(0.1 * 0.5), rel=0.05)


@pytest.mark.parametrize("bad", [np.zeros((1, 2)), np.zeros((3, 3)), np.array([[0, 0], [0, 0]])])
def test_bad_waypoints_raise(bad):
    with pytest.raises(ValueError, match="waypoints"):
        trapezoidal_polyline(bad, 1.0, 1.0, 0.1)


def test_gait_antiphase_and_still_at_rest():
    times = np.linspace(0, 4, 401)
    hips, rates = hip_pitch_angles(times, np.full_like(times, 1.0), leg_length=0.9, cadence_steps_per_min=105)
    np.testing.assert_allclose(hips[:, 0], -hips[:, 1])
    # Step length 1.0 / 1.75 = 0.571 m -> amplitude asin(0.286 / 0.9).
    assert np.abs(hips[:, 0]).max() == pytest.approx(np.arcsin(0.5 * (1.0 / 1.75) / 0.9), rel=1e-3)
    still, _ = hip_pitch_angles(times, np.zeros_like(times), 0.9)
    assert np.all(still == 0)


@pytest.mark.parametrize("length, speed", [(1.02, 0.5), (2.3, 0.6), (2.0, 0.5)])
def test_the_samples_end_at_the_arrival_at_rest(length, speed):
    times, positions, velocities = trapezoidal_polyline(np.array([[0.0, 0.0], [length, 0.0]]), speed, 0.5, 0.1)
    peak = min(speed, np.sqrt(length * 0.5))
    assert times[-1] == pytest.approx(2 * peak / 0.5 + (length - peak**2 / 0.5) / peak)
    assert np.all(np.diff(times) > 0) and np.all(np.diff(times) <= 0.1 + 1e-12)
    np.testing.assert_allclose(positions[-1], [length, 0.0], atol=1e-12)
    np.testing.assert_allclose(velocities[-1], [0.0, 0.0], atol=1e-12)

