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
