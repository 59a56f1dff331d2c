"""CrowdGenerator: the fast world's crowd, moved in the Drake scene."""

import dataclasses

import numpy as np
import pytest

from conav_drake.systems.crowd_generator import CrowdGenerator
from conav_drake.world.config import scenario_config
from conav_drake.world.world import CoNavWorld

from .conftest import build_scene


def make_world(humans=5, seed=0, random_goals=True):
    config = scenario_config("circle_crossing", humans=humans)
    if not random_goals:
        crowd = dataclasses.replace(config.crowd, goal_change_chance=0.0, end_goal_change_chance=0.0)
        config = dataclasses.replace(config, crowd=crowd)
    world = CoNavWorld(config, 1, seed)
    world.reset(seed=seed)
    return world


def make_crowd(world, geometry="legs"):
    _, plant, scene_graph, _, _ = build_scene(obstacles=False)
    crowd = CrowdGenerator(world, scene_graph, plant, geometry=geometry)
    context = crowd.CreateDefaultContext()
    crowd.get_input_port(0).FixValue(context, np.array([*world.robot_position[0], 0.0, 0.0]))
    crowd.get_input_port(1).FixValue(context, np.array([*world.patient_position[0], 0.0, 0.0]))
    return crowd, context


def test_ports_and_initial_state():
    world = make_world()
    crowd, context = make_crowd(world)
    names = [crowd.get_input_port(i).get_name() for i in range(2)] + [crowd.get_output_port(i).get_name() for i in range(2)]
    assert names == ["robot_state", "patient_state", "human_states", "human_poses"]
    states = crowd.get_output_port(0).Eval(context).reshape(-1, 4)
    np.testing.assert_allclose(states[:, :2], world.human_position[0])
    assert crowd.get_output_port(1).Eval(context).size() == 3 * 5  # torso and two legs each
    _, cylinder_context = make_crowd(world, geometry="cylinder")
    with pytest.raises(ValueError, match="geometry: must be"):
        make_crowd(world, geometry="mesh")


def test_reproduces_the_fast_worlds_crowd():
    """With a standing robot and no random goal draws, ticks match the fast world step by step."""
    world = make_world(humans=6, seed=3, random_goals=False)
    reference = make_world(humans=6, seed=3, random_goals=False)
    crowd, context = make_crowd(world)
    dt = world.config.dt_s
    for k in range(16):
        context.SetTime(k * dt)
        crowd.ExecuteForcedEvents(context)
        states = crowd.get_output_port(0).Eval(context).reshape(-1, 4)
        np.testing.assert_allclose(states[:, :2], reference.human_position[0], atol=1e-12, err_msg=f"tick {k}")
        reference.step(np.zeros((1, 2)))  # its humans move with the velocities the tick just chose
    # Between ticks the humans glide at constant velocity (paper Eq. 8).
    context.SetTime(15 * dt + 0.1)
    glide = crowd.get_output_port(0).Eval(context).reshape(-1, 4)
    np.testing.assert_allclose(glide[:, :2], states[:, :2] + 0.1 * states[:, 2:], atol=1e-12)


def test_contexts_are_independent():
    world = make_world()
    crowd, context = make_crowd(world)
    other = crowd.CreateDefaultContext()
    for port in range(2):
        crowd.get_input_port(port).FixValue(other, crowd.get_input_port(port).Eval(context))
    for k in range(4):
        context.SetTime(k * 0.25)
        crowd.ExecuteForcedEvents(context)
    np.testing.assert_allclose(crowd.get_output_port(0).Eval(other).reshape(-1, 4)[:, :2], world.human_position[0])
    assert not np.allclose(crowd.get_output_port(0).Eval(context).reshape(-1, 4)[:, :2], world.human_position[0])


def test_rejects_a_batched_world():
    world = CoNavWorld(scenario_config("circle_crossing", humans=2), 2, 0)
    world.reset(seed=0)
    _, plant, scene_graph, _, _ = build_scene(obstacles=False)
    with pytest.raises(ValueError, match="one episode at a time"):
        CrowdGenerator(world, scene_graph, plant)


def test_pedestrian_geometry_is_filtered_against_the_plant_and_each_other():
    from pydrake.geometry import Role

    _, plant, scene_graph, _, _ = build_scene(obstacles=True)
    CrowdGenerator(make_world(humans=3), scene_graph, plant)
    inspector = scene_graph.model_inspector()
    proximity = inspector.GetAllGeometryIds(Role.kProximity)
    crowd = [g for g in proximity if inspector.GetName(g).startswith("human_")]
    plant_geometry = [g for g in proximity if g not in crowd]
    assert len(crowd) == 3 * 3 and plant_geometry  # a torso and two legs each
    # The plant never sees a pedestrian (the crowd is kinematic; collisions are the monitor's).
    assert all(inspector.CollisionFiltered(a, b) for a in crowd for b in plant_geometry)
    assert all(inspector.CollisionFiltered(a, b) for a in crowd for b in crowd if a != b)
    names = {inspector.GetName(g): g for g in plant_geometry}
    wall = next(g for name, g in names.items() if "wall" in name)
    assert any(not inspector.CollisionFiltered(wall, g) for g in plant_geometry if g != wall)  # the plant's own stay
