"""NavigationField (shortest paths around static obstacles) and the passability redraw."""

import dataclasses

import numpy as np
import pytest

from conav_drake.config import ConfigError
from conav_drake.world.config import scenario_config
from conav_drake.world.geometry import (
    Polygons,
    box_vertices,
    distance_to_obstacles,
    edges_of,
    inside_polygons,
)
from conav_drake.world.navigation import NavigationField, passable
from conav_drake.world.observation import observation_spaces
from conav_drake.world.world import CoNavWorld


def room_with_a_wall(gap_m: float) -> Polygons:
    """A 10 x 6 m room with a wall across x = 0 that leaves a gap of gap_m at the top."""
    walls = [np.array([[-5.0, -3.0], [5.0, -3.0]]), np.array([[5.0, 3.0], [-5.0, 3.0]]),
             np.array([[-5.0, 3.0], [-5.0, -3.0]]), np.array([[5.0, -3.0], [5.0, 3.0]])]
    vertices = np.zeros((1, 5, 4, 2))
    counts = np.array([[2, 2, 2, 2, 4]])
    for i, wall in enumerate(walls):
        vertices[0, i, :2] = wall
    height = 6.0 - gap_m
    vertices[0, 4] = box_vertices(np.array([[0.0, -3.0 + height / 2]]), np.array([0.4, height]), np.zeros(1))[0]
    return Polygons(vertices, counts)


def follow(field: NavigationField, start: np.ndarray, steps: int = 400, step_m: float = 0.05) -> np.ndarray:
    points = [start]
    for _ in range(steps):
        points.append(points[-1] + step_m * field.direction(points[-1]))
    return np.stack(points, axis=1)  # (B, steps + 1, 2)


def test_the_path_goes_through_the_gap_and_keeps_its_clearance():
    polygons = room_with_a_wall(gap_m=2.0)
    field = NavigationField(polygons, clearance_m=0.6)
    start, goal = np.array([[-3.0, -2.0]]), np.array([[3.0, -2.0]])
    field.update(goal, polygons)
    path = follow(field, start)
    assert np.linalg.norm(path[0, -1] - goal[0]) < 0.1
    assert path[0, :, 1].max() > 1.0 - 0.6  # it went up to the gap (y in [1, 3])
    clearance = distance_to_obstacles(path, edges_of(polygons), inside_polygons(path, polygons))
    assert clearance.min() >= 0.6 - 0.05


def test_clearance_is_a_lower_bound_within_a_cell_diagonal():
    polygons = room_with_a_wall(gap_m=2.0)
    field = NavigationField(polygons, clearance_m=0.5)
    approx = field.clearance(polygons.vertices[0], polygons.vertex_count[0])
    centres = field.centres[None]
    exact = distance_to_obstacles(centres, edges_of(polygons), inside_polygons(centres, polygons))[0]
    assert np.all(approx <= exact + 1e-9)
    assert np.all(exact - approx <= np.sqrt(2.0) * field.resolution_m + 1e-9)


def test_preferred_clearance_keeps_the_path_off_a_wall_when_there_is_room():
    polygons = room_with_a_wall(gap_m=4.0)
    start, goal = np.array([[-3.0, 2.4]]), np.array([[3.0, 2.4]])
    tight = NavigationField(polygons, clearance_m=0.5)
    roomy = NavigationField(polygons, clearance_m=0.5, preferred_clearance_m=1.5)
    for field in (tight, roomy):
        field.update(goal, polygons)
    # Hugging the top wall is shortest; with a preferred clearance the path moves into the room.
    assert follow(roomy, start)[0, :, 1].min() < follow(tight, start)[0, :, 1].min() - 0.3


def test_replans_only_rows_whose_goal_changed():
    polygons = Polygons(np.repeat(room_with_a_wall(2.0).vertices, 2, 0), np.repeat(room_with_a_wall(2.0).vertex_count, 2, 0))
    field = NavigationField(polygons, clearance_m=0.6)
    goals = np.array([[3.0, -2.0], [3.0, -2.0]])
    field.update(goals, polygons)
    before = field.next_cell.copy()
    goals[1] = [-3.0, -2.0]
    field.update(goals, polygons)
    assert np.array_equal(field.next_cell[0], before[0])
    assert not np.array_equal(field.next_cell[1], before[1])


def test_passable_depends_on_the_gap_and_the_disc():
    start, goal = np.array([[-3.0, -2.0]]), np.array([[3.0, -2.0]])
    assert passable(room_with_a_wall(2.0), start, goal, clearance_m=0.8)
    assert not passable(room_with_a_wall(1.2), start, goal, clearance_m=0.8)


def test_every_corridor_episode_leaves_the_robot_a_way_through():
    scenario = scenario_config("hospital_corridor", humans=0)
    world = CoNavWorld(scenario, 32, seed=5)
    world.reset()
    clearance = scenario.robot.radius_m + scenario.reward.static_distance_m + scenario.passage_margin_m
    assert passable(world.polygons, world.robot_position, world.robot_goal, clearance).all()
    # Without the check some corridors are blocked: beds on opposite walls closer than a slalom.
    unchecked = CoNavWorld(dataclasses.replace(scenario, passage_margin_m=None), 64, seed=5)
    unchecked.reset()
    assert not passable(unchecked.polygons, unchecked.robot_position, unchecked.robot_goal, clearance).all()


def test_an_impassable_layout_is_a_clear_error():
    scenario = scenario_config("hospital_corridor", humans=0)
    narrow = dataclasses.replace(scenario, hospital_corridor=dataclasses.replace(scenario.hospital_corridor, width_m=2.4),
                                 placement_restarts=2)
    with pytest.raises(ConfigError, match="passage_margin_m"):
        CoNavWorld(narrow, 4, seed=0).reset()


def test_the_waypoint_leads_through_the_gap_and_is_the_goal_once_in_sight():
    polygons = room_with_a_wall(gap_m=2.0)
    field = NavigationField(polygons, clearance_m=0.6, lookahead_cells=15)
    goal = np.array([[3.0, -2.0]])
    field.update(goal, polygons)
    behind_the_wall = field.waypoint(np.array([[-1.0, -2.0]]))[0]
    assert behind_the_wall[1] > -2.0 + 0.5 and behind_the_wall[0] < 0.0  # up towards the gap, not through the wall
    np.testing.assert_array_equal(field.waypoint(np.array([[2.5, -2.0]]))[0], goal[0])
    point = np.array([[-1.0, -2.0]])
    offset = behind_the_wall - point[0]
    np.testing.assert_allclose(field.direction(point)[0], offset / np.linalg.norm(offset))


def with_goal_input(scenario, goal_input: str):
    return dataclasses.replace(scenario, observation=dataclasses.replace(scenario.observation, goal_input=goal_input))


def test_the_waypoint_goal_input_replaces_g_r_with_the_plans_waypoint():
    scenario = scenario_config("ward_crossing", humans=2)
    plain = CoNavWorld(scenario, 4, seed=1)
    planned = CoNavWorld(with_goal_input(scenario, "waypoint"), 4, seed=1)
    goal_obs, waypoint_obs = plain.reset(seed=1), planned.reset(seed=1)
    np.testing.assert_array_equal(goal_obs["robot_node"][:, 4:6], plain.robot_goal.astype(np.float32))
    for key in goal_obs:  # everything else is the same episode
        if key != "robot_node":
            np.testing.assert_array_equal(goal_obs[key], waypoint_obs[key])
    waypoints = waypoint_obs["robot_node"][:, 4:6].astype(float)
    start, goal = planned.robot_position, planned.robot_goal
    ahead = np.linalg.norm(waypoints - start, axis=-1)
    assert np.all(ahead <= np.linalg.norm(goal - start, axis=-1) + 1e-6)
    assert np.all(ahead > 0.5)  # a point along the way, not the robot itself
    # Without a map the waypoint is the goal: circle crossing observes the same either way.
    circle = scenario_config("circle_crossing", humans=2)
    np.testing.assert_array_equal(CoNavWorld(circle, 2, seed=0).reset(seed=0)["robot_node"],
                                  CoNavWorld(with_goal_input(circle, "waypoint"), 2, seed=0).reset(seed=0)["robot_node"])


def test_the_goal_offset_appends_the_robot_nodes_goal_minus_its_position():
    scenario = with_goal_input(scenario_config("ward_crossing", humans=2), "waypoint")
    plain = CoNavWorld(scenario, 4, seed=1).reset(seed=1)
    offset_scenario = dataclasses.replace(scenario, observation=dataclasses.replace(scenario.observation, goal_offset=True))
    node = CoNavWorld(offset_scenario, 4, seed=1).reset(seed=1)["robot_node"]
    assert node.shape == (4, 11) == (4, *observation_spaces(offset_scenario)[0]["robot_node"].shape)
    np.testing.assert_array_equal(node[:, :9], plain["robot_node"])  # the paper's nine entries unchanged
    np.testing.assert_allclose(node[:, 9:], node[:, 4:6] - node[:, 0:2], atol=1e-5)


def test_the_patient_offset_is_the_hands_minus_the_handle_with_the_ekfs_noise():
    scenario = scenario_config("circle_crossing", humans=2)
    plain = CoNavWorld(scenario, 4, seed=1).reset(seed=1)
    assert "patient_offset" not in plain
    exact = dataclasses.replace(scenario.observation, patient_offset=True, patient_offset_noise_m=0.0)
    world = CoNavWorld(dataclasses.replace(scenario, observation=exact), 4, seed=1)
    world.reset(seed=1)
    obs, _, _, _, _ = world.step(np.tile([0.8, 0.1], (4, 1)))  # the patient trails the handle now
    assert obs["patient_offset"].shape == (4, 2) == (4, *observation_spaces(world.config)[0]["patient_offset"].shape)
    np.testing.assert_allclose(obs["patient_offset"], world.patient_position - world.handle_position(), atol=1e-6)
    assert np.all(np.linalg.norm(obs["patient_offset"], axis=1) > 0.01)
    noisy = dataclasses.replace(scenario.observation, patient_offset=True)  # 0.03 m per axis
    first = CoNavWorld(dataclasses.replace(scenario, observation=noisy), 4, seed=1).reset(seed=1)
    np.testing.assert_array_equal(first["patient_velocity"], plain["patient_velocity"])  # the velocity's draws unchanged
    error = first["patient_offset"] - (world.reset(seed=1)["patient_offset"])
    assert 0.005 < np.abs(error).max() < 0.15
    with pytest.raises(ConfigError, match="patient_offset_noise_m"):
        dataclasses.replace(scenario.observation, patient_offset_noise_m=-0.1)


def test_the_observed_gait_velocity_carries_the_ekfs_noise_by_default():
    scenario = scenario_config("circle_crossing", humans=2)
    assert scenario.observation.patient_velocity_noise_mps == 0.05  # the EKF's offline RMSE (docs/perception.md)
    world = CoNavWorld(scenario, 2000, seed=1)
    error = world.reset(seed=1)["patient_velocity"] - world.patient_velocity
    assert abs(error.mean()) < 0.005
    np.testing.assert_allclose(error.std(axis=0), [0.05, 0.05], rtol=0.06)


def test_the_lagged_gait_velocity_moves_by_its_gain_per_tick_and_restarts_each_episode():
    scenario = scenario_config("circle_crossing", humans=2)
    exact = dataclasses.replace(scenario.observation, patient_velocity_noise_mps=0.0)
    lagged = dataclasses.replace(exact, patient_velocity_lag_gain=0.5)
    world = CoNavWorld(dataclasses.replace(scenario, observation=lagged), 4, seed=1)
    first = world.reset(seed=1)["patient_velocity"]
    np.testing.assert_allclose(first, world.patient_velocity, atol=1e-6)  # an episode starts at the velocity itself
    estimate, walking = first.astype(float), np.ones(4, dtype=bool)
    for _ in range(6):  # the patient starts walking after its reaction lag
        obs, _, terminated, truncated, _ = world.step(np.tile([0.4, 0.05], (4, 1)))
        walking &= ~(terminated | truncated)  # an episode that ended restarts its estimate (below)
        estimate += 0.5 * (world.patient_velocity - estimate)
        np.testing.assert_allclose(obs["patient_velocity"][walking], estimate[walking], atol=1e-5)
    assert walking.sum() >= 2
    assert np.abs(obs["patient_velocity"] - world.patient_velocity)[walking].max() > 0.05  # it lags the walking patient
    unlagged = CoNavWorld(dataclasses.replace(scenario, observation=exact), 4, seed=1)
    unlagged.reset(seed=1)
    for _ in range(6):
        obs, *_ = unlagged.step(np.tile([0.4, 0.05], (4, 1)))
    np.testing.assert_allclose(obs["patient_velocity"], unlagged.patient_velocity, atol=1e-6)  # gain 1: no lag
    np.testing.assert_allclose(world.reset(seed=1)["patient_velocity"], first)  # a reset restarts the estimate
    with pytest.raises(ConfigError, match="patient_velocity_lag_gain"):
        dataclasses.replace(scenario.observation, patient_velocity_lag_gain=0.0)


def test_a_bad_goal_input_names_the_field_and_the_choices():
    with pytest.raises(ConfigError, match=r"goal_input: must be one of \['goal', 'waypoint'\]"):
        with_goal_input(scenario_config("ward_crossing"), "subgoal")
