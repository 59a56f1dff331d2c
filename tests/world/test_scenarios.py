"""Layouts: the ward hall's furniture and the corridor's lanes."""

import dataclasses

import numpy as np
import pytest

from conav_drake.config import ConfigError
from conav_drake.world.config import scenario_config
from conav_drake.world.navigation import passable
from conav_drake.world.scenarios import make_layout, sample_initial_states

WARD = scenario_config("ward_crossing")


def test_ward_furniture_keeps_its_gap_inside_the_spread_and_leaves_a_way_through():
    states = sample_initial_states(np.random.default_rng(0), make_layout(WARD), 40)
    c = WARD.ward_crossing
    pieces = states.polygons.vertices[:, 4:]  # after the four walls
    counts = states.polygons.vertex_count[:, 4:]
    assert counts.shape[1] == c.beds + c.chairs + c.carts + c.standing_people + c.sitting_people
    used = np.arange(8)[None, None, :, None] < counts[..., None, None]
    centre = np.where(used, pieces, 0.0).sum(axis=2) / counts[..., None]
    reach = np.max(np.where(used[..., 0], np.linalg.norm(pieces - centre[:, :, None], axis=-1), 0.0), axis=-1)
    assert np.all(np.abs(centre) <= c.furniture_half_spread_m + 1e-9)
    gap = np.linalg.norm(centre[:, :, None] - centre[:, None], axis=-1) - reach[:, :, None] - reach[:, None]
    gap[:, np.arange(gap.shape[1]), np.arange(gap.shape[1])] = np.inf
    assert gap.min() >= c.furniture_gap_m - 1e-9
    clearance = WARD.robot.radius_m + WARD.reward.static_distance_m + WARD.passage_margin_m
    assert passable(states.polygons, states.robot_start, states.robot_goal, clearance).all()
    assert np.linalg.norm(states.robot_goal - states.robot_start, axis=-1).min() >= WARD.circle_crossing.robot_min_travel_m


def test_ward_that_cannot_hold_its_furniture_names_the_fields():
    crowded = dataclasses.replace(WARD, ward_crossing=dataclasses.replace(WARD.ward_crossing, beds=12, furniture_half_spread_m=2.0))
    with pytest.raises(ConfigError, match="furniture_half_spread_m"):
        sample_initial_states(np.random.default_rng(0), make_layout(crowded), 4)


@pytest.mark.parametrize("keep_right", [True, False])
def test_corridor_walkers_keep_to_the_right_of_their_heading(keep_right):
    base = scenario_config("hospital_corridor", humans=7)
    config = dataclasses.replace(base, hospital_corridor=dataclasses.replace(base.hospital_corridor, keep_right=keep_right))
    layout = make_layout(config)
    start, goal = layout.human_candidates(np.random.default_rng(1), np.ones(200), 8)
    heading_positive = goal[..., 0] > 0
    right_of_heading = np.where(heading_positive, -1.0, 1.0)
    lateral = np.stack([start[..., 1], goal[..., 1]]) * right_of_heading  # > 0: on the walker's right
    if keep_right:
        assert lateral.min() >= config.hospital_corridor.lane_gap_m
        robot_start, robot_goal = layout.robot_start_goal(np.random.default_rng(2), 50)
        assert (robot_start[:, 1] < 0).all() and (robot_goal[:, 1] < 0).all()  # the robot heads +x
    else:
        assert lateral.min() < 0  # some walk on their left
