"""EpisodeMonitor: the fast world's scoring, tick by tick, and the simulator stop."""

import numpy as np
import pytest
from pydrake.systems.framework import EventStatus

from conav_drake.robot import set_default_start_state
from conav_drake.systems.episode_monitor import EpisodeMonitor
from conav_drake.world.config import scenario_config
from conav_drake.world.world import CoNavWorld

from .conftest import build_scene


@pytest.fixture
def setup():
    world = CoNavWorld(scenario_config("circle_crossing", humans=3), 1, 0)
    world.reset(seed=0)
    builder, plant, scene_graph, robot, patient = build_scene(obstacles=False)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    start = world.robot_position[0]
    set_default_start_state(plant, pc, robot, patient, (start[0], start[1], float(world.robot_heading[0])))
    monitor = EpisodeMonitor(world, robot, patient)
    mc = monitor.CreateDefaultContext()
    monitor.get_input_port(2).FixValue(mc, plant.get_body_poses_output_port().Eval(pc))
    return world, monitor, mc, plant, pc, robot, patient


def fix(monitor, mc, robot_xy, humans_xy):
    monitor.get_input_port(0).FixValue(mc, np.array([*robot_xy, 0.0, 0.0]))
    states = np.zeros((len(humans_xy), 4))
    states[:, :2] = humans_xy
    monitor.get_input_port(1).FixValue(mc, states.reshape(-1))


def tick(monitor, mc, t):
    mc.SetTime(t)
    monitor.ExecuteForcedEvents(mc)
    return monitor.outcome_name(mc), float(monitor.get_output_port(1).Eval(mc)[0])


def test_running_with_progress_reward(setup):
    world, monitor, mc, *_ = setup
    far = np.array([[20.0, 20.0]] * 3)
    fix(monitor, mc, world.robot_position[0], far)
    outcome, reward = tick(monitor, mc, 0.25)
    assert outcome == "running" and reward == pytest.approx(0.0, abs=1e-9)
    d = monitor.distances(mc)
    assert d["d_pr"] < 0.01 and d["d_o"] == np.inf
    assert d["d_goal"] == pytest.approx(np.linalg.norm(world.robot_goal[0] - world.robot_position[0]))


def test_collision_is_final(setup):
    world, monitor, mc, *_ = setup
    humans = np.array([world.robot_position[0] + [0.3, 0.0], [20, 20], [20, 20]])
    fix(monitor, mc, world.robot_position[0], humans)
    assert tick(monitor, mc, 0.25) == ("collision_dynamic", -20.0)
    fix(monitor, mc, world.robot_goal[0], np.array([[20.0, 20.0]] * 3))  # later states do not matter
    assert tick(monitor, mc, 0.5)[0] == "collision_dynamic"
    assert monitor.metrics(mc)["steps"] == 1
    status = monitor.simulator_monitor()(mc)
    assert status.severity() == EventStatus.Severity.kReachedTermination


def test_contact_loss_when_the_patient_falls_behind(setup):
    world, monitor, mc, plant, pc, robot, patient = setup
    fix(monitor, mc, world.robot_position[0], np.array([[20.0, 20.0]] * 3))
    q = plant.GetPositions(pc, patient.instance)
    q[0] -= 0.4  # the patient 0.4 m behind the handle (base heading here is not 0: still > 0.25 m)
    plant.SetPositions(pc, patient.instance, q)
    monitor.get_input_port(2).FixValue(mc, plant.get_body_poses_output_port().Eval(pc))
    assert monitor.distances(mc)["d_pr"] > 0.25
    assert tick(monitor, mc, 0.25) == ("contact_loss", -20.0)


def test_success_and_timeout(setup):
    world, monitor, mc, *_ = setup
    far = np.array([[20.0, 20.0]] * 3)
    fix(monitor, mc, world.robot_goal[0], far)
    outcome, reward = tick(monitor, mc, 0.25)
    assert outcome == "success" and reward == 10.0
    timeout_monitor = EpisodeMonitor(world, setup[5], setup[6])
    tc = timeout_monitor.CreateDefaultContext()
    timeout_monitor.get_input_port(2).FixValue(tc, monitor.get_input_port(2).Eval(mc))
    fix(timeout_monitor, tc, world.robot_position[0], far)
    for k in range(1, world.config.max_steps + 1):
        outcome, _ = tick(timeout_monitor, tc, 0.25 * k)
    assert outcome == "timeout"
    assert timeout_monitor.metrics(tc)["nav_time_s"] == pytest.approx(25.0)
