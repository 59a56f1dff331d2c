"""PatientGait: the fast world's patient model walking the plant's patient."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from conav_drake.robot import frame_pose, set_default_start_state
from conav_drake.systems.patient_gait import PatientGait
from conav_drake.world.config import PatientConfig
from conav_drake.world.patients import PatientState, patient_velocity


def make_gait_diagram(speed=0.0, config=PatientConfig(), connect=True):
    from pydrake.systems.framework import DiagramBuilder

    from conav_drake.robot import add_co_navigation_plant

    builder = DiagramBuilder()
    plant, scene_graph, robot, patient = add_co_navigation_plant(builder)
    command = builder.AddSystem(ConstantVectorSource([0, 0, 0, speed, 0, 0]))
    builder.Connect(command.get_output_port(), plant.get_desired_state_input_port(robot.base_instance))
    gait = builder.AddSystem(PatientGait(plant, robot, patient, config, dt=0.25, seed=4))
    velocity = builder.AddSystem(MatrixGain(np.hstack([np.zeros((2, 3)), np.eye(3)[:2]])))
    builder.Connect(plant.get_state_output_port(robot.base_instance), velocity.get_input_port())
    builder.Connect(velocity.get_output_port(), gait.get_input_port(0))
    builder.Connect(plant.get_body_poses_output_port(), gait.get_input_port(1))
    builder.Connect(gait.get_output_port(0), plant.get_desired_state_input_port(patient.instance))
    diagram = builder.Build()
    return diagram, plant, robot, patient, gait


def test_ports():
    _, _, _, _, gait = make_gait_diagram()
    assert [gait.get_input_port(i).get_name() for i in range(2)] == ["robot_velocity", "body_poses"]
    assert [gait.get_output_port(i).get_name() for i in range(2)] == ["desired_state", "patient_state"]
    with pytest.raises(ValueError, match="dt"):
        diagram, plant, robot, patient, _ = make_gait_diagram()
        PatientGait(plant, robot, patient, PatientConfig(), dt=0.0)


def test_outputs_do_not_feed_through_the_commanded_velocity():
    # The diagram feeds the final base command back in; a feedthrough would be an algebraic loop.
    _, _, _, _, gait = make_gait_diagram()
    for output in range(2):
        assert not gait.HasDirectFeedthrough(0, output)
        assert gait.HasDirectFeedthrough(1, output)


def test_tick_uses_the_world_patient_model():
    diagram, plant, robot, patient, gait = make_gait_diagram()
    context = diagram.CreateDefaultContext()
    set_default_start_state(plant, plant.GetMyMutableContextFromRoot(context), robot, patient)
    gait_context = gait.GetMyMutableContextFromRoot(context)
    robot_velocity = np.array([0.4, 0.1])
    gait.get_input_port(0).FixValue(gait_context, robot_velocity)
    gait.ExecuteForcedEvents(gait_context)
    pc = plant.GetMyContextFromRoot(context)
    handle = frame_pose(plant, pc, robot.handle_frame).translation()[:2]
    hands = frame_pose(plant, pc, patient.hands_frame).translation()[:2]
    config = PatientConfig()
    expected = patient_velocity(config, PatientState.zeros(1, config), np.random.default_rng(4),
                                robot_velocity[None], hands[None], handle[None], 0.25)[0]
    desired = gait.get_output_port(0).Eval(gait_context)
    np.testing.assert_allclose(desired[5:7], expected)
    np.testing.assert_allclose(gait.get_output_port(1).Eval(gait_context), [*hands, *expected])


def test_patient_walks_behind_the_robot_and_keeps_contact():
    diagram, plant, robot, patient, gait = make_gait_diagram(speed=0.5)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(context)
    set_default_start_state(plant, pc, robot, patient)
    hips = []
    distances = []
    for t in np.arange(0.25, 6.01, 0.25):
        simulator.AdvanceTo(t)
        handle = frame_pose(plant, pc, robot.handle_frame).translation()[:2]
        hands = frame_pose(plant, pc, patient.hands_frame).translation()[:2]
        distances.append(np.linalg.norm(handle - hands))
        hips.append([j.get_angle(pc) for j in patient.hip_joints])
    base_x = plant.GetPositions(pc, robot.base_instance)[0]
    assert base_x == pytest.approx(3.0, abs=0.1)
    assert max(distances) < 0.25  # contact kept (coupled patient, constant robot speed)
    hips = np.array(hips)
    assert hips.std(axis=0).min() > 0.05  # both legs swing
    assert np.corrcoef(hips[:, 0], hips[:, 1])[0, 1] < -0.5  # in antiphase
