"""The synthetic labelled data: seeded, physically plausible gait, labels that match the scan."""

import numpy as np
import pytest

from conav_drake import platform
from conav_drake.config import ConfigError, from_dict
from conav_drake.perception.grid import scans_to_grid
from conav_drake.perception.synthetic import (
    GaitConfig,
    SceneConfig,
    flatten_frames,
    gait_leg_offsets,
    leg_label_images,
    simulate_episodes,
)


@pytest.fixture(scope="module")
def episodes():
    return simulate_episodes(SceneConfig(), batch=6, steps=40, seed=7)


def test_same_seed_same_data_other_seed_other_data(episodes):
    again = simulate_episodes(SceneConfig(), batch=6, steps=40, seed=7)
    assert np.array_equal(episodes.ranges, again.ranges)
    other = simulate_episodes(SceneConfig(), batch=2, steps=40, seed=8)
    assert not np.array_equal(episodes.ranges[:2], other.ranges)


def test_patient_speed_and_place_behind_the_robot(episodes):
    speed = np.linalg.norm(episodes.patient_velocity, axis=-1)
    assert np.all((speed >= 0.4 - 1e-9) & (speed <= 1.2 + 1e-9))
    pelvis = episodes.patient_position_in_robot
    nominal_x = platform.HANDLE_IN_BASE[0] - platform.PATIENT_REACH_M
    assert np.all(np.abs(pelvis[..., 0] - nominal_x) <= 0.1 + 1e-9)
    assert np.all(np.abs(pelvis[..., 1]) <= 0.1 + 1e-9)
    # The truth velocity is the derivative of the truth position.
    finite_difference = np.diff(episodes.patient_position, axis=1) / episodes.config.dt_s
    middle = (episodes.patient_velocity[:, 1:] + episodes.patient_velocity[:, :-1]) / 2
    assert np.max(np.abs(finite_difference - middle)) < 0.02


def test_gait_alternates_stance_and_swing():
    steps = np.linspace(0, 4, 401)
    offsets = gait_leg_offsets(steps, np.full_like(steps, 0.5))
    assert np.all(np.abs(offsets) <= 0.25 + 1e-12)
    # Stance: leg 0 moves backwards relative to the pelvis at one step length per step.
    stance = (np.mod(steps, 2) > 0.05) & (np.mod(steps, 2) < 0.95)
    slope = np.gradient(offsets[:, 0], steps)
    assert np.allclose(slope[stance], -0.5)
    # At any time exactly one leg is in stance; the legs are half a stride out of phase.
    assert np.allclose(gait_leg_offsets(steps + 1.0, np.full_like(steps, 0.5))[:, 0], offsets[:, 1])


def test_patient_legs_are_seen_and_labelled(episodes):
    ranges, legs, visible, radius = flatten_frames(episodes)
    assert visible[:, :2].mean() > 0.8  # the patient is rarely hidden
    grid = episodes.config.grid
    images = scans_to_grid(ranges, episodes.config.lidar.angles, grid, episodes.config.lidar.range_max_m)
    labels = leg_label_images(legs, visible, radius, grid)
    assert images.shape == labels.shape
    # Leg cells hold returns: the lidar sees the near side of every labelled leg.
    assert np.mean(images[labels > 0]) > 0.15
    # Each visible patient leg is labelled around its centre.
    row, col, inside = grid.cell_of(legs[:, 0])
    seen = visible[:, 0] & inside
    assert np.all(labels[np.nonzero(seen)[0], row[seen], col[seen]] == 1)


def test_legs_inside_the_grid_have_returns_near_them(episodes):
    ranges, legs, visible, radius = flatten_frames(episodes)
    angles = episodes.config.lidar.angles
    valid = ranges < episodes.config.lidar.range_max_m
    points = np.stack([ranges * np.cos(angles), ranges * np.sin(angles)], -1)
    for frame in range(0, ranges.shape[0], 37):
        for leg in np.nonzero(visible[frame])[0]:
            distance = np.linalg.norm(points[frame][valid[frame]] - legs[frame, leg], axis=1)
            assert np.sum(np.abs(distance - radius[frame, leg]) < 0.08) >= 1


def test_configs_reject_bad_values():
    with pytest.raises(ConfigError, match="speed_max_mps"):
        GaitConfig(speed_min_mps=1.0, speed_max_mps=0.5)
    with pytest.raises(ConfigError, match="gait.leg_radius_min_m"):
        from_dict(SceneConfig, {"gait": {"leg_radius_min_m": -0.1}})
    with pytest.raises(ConfigError, match="handle_jitter_m"):
        SceneConfig(handle_jitter_m=1.0)
