"""Eq. 2 transform, occupancy grid and the lidar error layer."""

import math

import numpy as np
import pytest

from conav_drake import platform
from conav_drake.config import ConfigError, from_dict
from conav_drake.perception.frames import compose, homogeneous, inverse_pose, scan_points, transform_points
from conav_drake.perception.grid import GridConfig, scans_to_grid
from conav_drake.perception.lidar import REAR_MOUNT, LidarModel, simulate_scans
from conav_drake.perception.patient import legs_in_robot_frame


def test_rear_lidar_point_straight_ahead_is_behind_the_robot():
    # 0.6 m along the rear lidar's centre beam is 0.393 + 0.6 m behind the base origin.
    points = legs_in_robot_frame(np.array([[0.6, 0.0], [0.6, 0.2]]))
    assert np.allclose(points[0], [-0.993, 0.0])
    assert np.allclose(points[1], [-0.993, -0.2])  # {L} y (left of the rear lidar) is {R} -y


def test_eq2_matches_the_homogeneous_matrix():
    rng = np.random.default_rng(1)
    pose = np.array([0.3, -0.2, 0.7])
    points = rng.normal(size=(5, 2))
    by_matrix = (homogeneous(pose) @ np.c_[points, np.ones(5)].T).T[:, :2]
    assert np.allclose(transform_points(pose, points), by_matrix)


def test_inverse_and_compose_round_trip():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    identity = compose(a, inverse_pose(a))
    assert np.allclose(identity, 0.0, atol=1e-12)
    points = rng.normal(size=(4, 3, 2))
    assert np.allclose(transform_points(compose(a, b), points), transform_points(a, transform_points(b, points)))


def test_scan_points_drop_non_returns_and_nan():
    points, valid = scan_points(np.array([1.0, np.nan, 10.0, np.inf, 2.0]), np.zeros(5), 10.0)
    assert valid.tolist() == [True, False, False, False, True]
    assert np.all(np.isfinite(points))


def test_grid_marks_the_cell_of_each_return():
    grid = GridConfig(x_extent_m=2.0, y_extent_m=2.0, cell_m=0.1)
    angles = np.array([0.0, math.pi / 2, -math.pi / 4])
    ranges = np.array([[1.05, 0.55, math.sqrt(2) * 0.55]])
    image = scans_to_grid(ranges, angles, grid, 10.0)
    assert image.shape == (1, 20, 20) and image.sum() == 3
    assert image[0, 10, 10] == 1  # x = 1.05, y = 0 -> row 10, column (0 + 1.0) / 0.1 = 10
    assert image[0, 0, 15] == 1  # x = 0, y = 0.55
    assert image[0, 5, 4] == 1  # x = 0.55, y = -0.55


def test_grid_ignores_points_outside_and_faulty_beams():
    grid = GridConfig()
    angles = np.array([0.0, math.pi, 0.0, 0.0])
    image = scans_to_grid(np.array([[5.0, 1.0, np.nan, np.inf]]), angles, grid, 10.0)
    assert image.sum() == 0
    assert scans_to_grid(np.zeros((2, 0)), np.zeros(0), grid, 10.0).shape == (2,) + grid.shape


def test_grid_config_rejects_fractional_cells():
    with pytest.raises(ConfigError, match="x_extent_m"):
        GridConfig(x_extent_m=1.05, cell_m=0.1)
    with pytest.raises(ConfigError, match="cell_m"):
        from_dict(GridConfig, {"cell_m": -1.0})


def test_lidar_defaults_are_the_hokuyo_datasheet():
    model = LidarModel()
    assert model.angles.size == platform.LIDAR_NUM_BEAMS
    assert model.range_min_m == platform.LIDAR_RANGE_MIN_M and model.range_max_m == platform.LIDAR_RANGE_MAX_M
    with pytest.raises(ConfigError, match="dropout_probability"):
        from_dict(LidarModel, {"dropout_probability": 1.5})


def test_noise_dropout_and_mixed_pixels():
    model = LidarModel(range_noise_std_m=0.02, dropout_probability=0.1, mixed_pixel_probability=1.0)
    rng = np.random.default_rng(0)
    clean = np.full((200, 1081), 3.0)
    noisy = model.corrupt(clean, rng)
    dropped = noisy == model.range_max_m
    assert 0.08 < dropped.mean() < 0.12
    assert np.std(noisy[~dropped] - 3.0) == pytest.approx(0.02, rel=0.05)
    # A depth edge: beams 0-9 at 1 m, 10-19 at 4 m; beam 9 always mixes with beam 10.
    edge = np.r_[np.full(10, 1.0), np.full(10, 4.0)][None].repeat(500, 0)
    mixed = LidarModel(range_noise_std_m=0.0, dropout_probability=0.0, mixed_pixel_probability=1.0).corrupt(edge, rng)
    assert np.all((mixed[:, 9] > 1.0) & (mixed[:, 9] < 4.0))
    assert np.all(mixed[:, :9] == 1.0) and np.all(mixed[:, 10:] == 4.0)


def test_no_return_stays_max_range_under_noise():
    model = LidarModel()
    noisy = model.corrupt(np.full((3, 1081), model.range_max_m), np.random.default_rng(0))
    assert np.all(noisy == model.range_max_m)


def test_rear_lidar_sees_a_leg_behind_the_robot():
    model = LidarModel()
    robot = np.array([[1.0, 2.0, math.pi / 2]])  # facing +y: the rear lidar looks towards -y
    leg_world = np.array([1.0, 2.0 - 0.393 - 0.7])
    hits = simulate_scans(model, robot, REAR_MOUNT, circles=np.r_[leg_world, 0.06][None, None])
    centre_beam = model.angles.size // 2
    assert hits.ranges[0, centre_beam] == pytest.approx(0.7 - 0.06)
    assert hits.hit_index[0, centre_beam] == 0
