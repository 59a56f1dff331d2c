"""The co-navigation plant: model facts, support pose, lidar frames and velocity control."""

import math

import numpy as np
import pytest
from pydrake.geometry import Box
from pydrake.multibody.plant import MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from conav_drake import platform
from conav_drake.robot import (
    ActuationConfig,
    add_co_navigation_plant,
    add_patient,
    add_robot,
    frame_pose,
    set_default_start_state,
)


@pytest.fixture(scope="module")
def built():
    builder = DiagramBuilder()
    plant, scene_graph, robot, patient = add_co_navigation_plant(builder)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    set_default_start_state(plant, plant_context, robot, patient)
    return plant, scene_graph, robot, patient, diagram, context, plant_context


def test_plant_dimensions(built):
    plant, _, robot, patient, *_ = built
    assert plant.is_finalized()
    assert plant.num_positions(robot.base_instance) == 3
    assert plant.num_positions(robot.arm_instance) == 7
    assert plant.num_positions(patient.instance) == 5  # x, y, yaw, two hips
    assert plant.num_positions() == plant.num_velocities() == 15
    assert plant.num_actuators() == 15
    assert plant.num_actuated_dofs(robot.base_instance) == 3
    assert plant.num_actuated_dofs(robot.arm_instance) == 7


def test_base_matches_datasheet(built):
    plant, scene_graph, robot, *_ = built
    assert robot.base_body.default_mass() == pytest.approx(platform.BASE_MASS_KG)
    inspector = scene_graph.model_inspector()
    top_plate = next(
        g
        for g in plant.GetCollisionGeometriesForBody(robot.base_body)
        if inspector.GetName(g).endswith("top_plate_collision")
    )
    box = inspector.GetShape(top_plate)
    assert isinstance(box, Box)
    assert (box.width(), box.depth()) == pytest.approx((platform.BASE_LENGTH_M, platform.BASE_WIDTH_M))
    top = inspector.GetPoseInFrame(top_plate).translation()[2] + box.height() / 2
    assert top == pytest.approx(platform.BASE_HEIGHT_M)


def test_panda_limits_match_published(built):
    plant, _, robot, *_ = built
    lower = [j.position_lower_limits()[0] for j in robot.arm_joints]
    upper = [j.position_upper_limits()[0] for j in robot.arm_joints]
    velocity = [j.velocity_upper_limits()[0] for j in robot.arm_joints]
    np.testing.assert_allclose(lower, platform.PANDA_Q_LOWER)
    np.testing.assert_allclose(upper, platform.PANDA_Q_UPPER)
    np.testing.assert_allclose(velocity, platform.PANDA_V_MAX)
    efforts = [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices(robot.arm_instance)]
    np.testing.assert_allclose(efforts, platform.PANDA_TAU_MAX)
    # The published limits of the first joint, to catch both tables drifting together.
    assert upper[0] == pytest.approx(2.8973) and velocity[4] == pytest.approx(2.61)
    # The support pose is inside the limits with margin.
    q = np.asarray(platform.PANDA_SUPPORT_Q)
    assert np.all(q > np.asarray(lower) + 0.05) and np.all(q < np.asarray(upper) - 0.05)


def test_urdf_kinematics_match_dh_table(built):
    plant, _, robot, *_ = built
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(platform.PANDA_Q_LOWER, platform.PANDA_Q_UPPER)
        plant.SetPositions(context, robot.arm_instance, q)
        drake_flange = plant.CalcRelativeTransform(
            context, plant.GetFrameByName("panda_link0"), plant.GetFrameByName("panda_link8")
        )
        np.testing.assert_allclose(drake_flange.GetAsMatrix4(), platform.panda_flange_pose(q), atol=1e-9)


def test_support_pose_puts_handle_behind_base_and_in_the_patients_hands(built):
    plant, _, robot, patient, _, _, plant_context = built
    handle = frame_pose(plant, plant_context, robot.handle_frame).translation()
    np.testing.assert_allclose(handle, platform.HANDLE_IN_BASE, atol=1e-9)
    assert handle[0] < -platform.BASE_LENGTH_M / 2  # behind the rear edge
    assert 0.8 <= handle[2] <= 1.0  # hip height
    hands = frame_pose(plant, plant_context, patient.hands_frame).translation()
    assert np.linalg.norm(hands - handle) <= 0.25
    pelvis = frame_pose(plant, plant_context, patient.pelvis_frame).translation()
    assert pelvis[0] < handle[0]  # the patient stands behind the handle


def test_lidar_frames(built):
    plant, _, robot, _, _, _, plant_context = built
    rear = frame_pose(plant, plant_context, robot.rear_lidar_frame)
    front = frame_pose(plant, plant_context, robot.front_lidar_frame)
    np.testing.assert_allclose(rear.rotation().col(0), [-1, 0, 0], atol=1e-12)  # faces backwards
    np.testing.assert_allclose(front.rotation().col(0), [1, 0, 0], atol=1e-12)
    x, y, _ = platform.REAR_LIDAR_XY_YAW
    np.testing.assert_allclose(rear.translation(), [x, y, platform.LIDAR_HEIGHT_M])
    x, y, _ = platform.FRONT_LIDAR_XY_YAW
    np.testing.assert_allclose(front.translation(), [x, y, platform.LIDAR_HEIGHT_M])  # the same scan plane
    assert rear.translation()[2] == pytest.approx(0.26)
    # Both sensors sit in the bumper slot, outside the chassis collision block.
    assert abs(rear.translation()[0]) > 0.35


def test_patient_legs_cut_the_scan_plane_at_calf_height(built):
    plant, scene_graph, _, patient, *_ = built
    inspector = scene_graph.model_inspector()
    for body in (patient.left_leg_body, patient.right_leg_body):
        (geometry,) = plant.GetCollisionGeometriesForBody(body)
        capsule = inspector.GetShape(geometry)
        assert capsule.radius() == pytest.approx(platform.PATIENT_LEG_RADIUS_M)
        centre_z = platform.PATIENT_HIP_HEIGHT_M + inspector.GetPoseInFrame(geometry).translation()[2]
        bottom = centre_z - capsule.length() / 2 - capsule.radius()
        top = centre_z + capsule.length() / 2
        assert bottom <= 0.0 + 1e-9 and bottom < platform.LIDAR_HEIGHT_M < top


def test_models_load_into_a_bare_plant():
    plant = MultibodyPlant(0.01)
    add_robot(plant)
    add_patient(plant)
    plant.Finalize()
    assert plant.num_model_instances() == 5  # world, default, base, arm, patient


def _driven_plant(speed: float):
    """The robot and patient plant (SAP, 10 ms) with both driven at `speed` m/s along x by
    constant sources: (simulator, plant, robot, plant_context, the two sources)."""
    builder = DiagramBuilder()
    plant, _, robot, patient = add_co_navigation_plant(
        builder, MultibodyPlantConfig(time_step=0.01, discrete_contact_approximation="sap")
    )
    command = builder.AddSystem(ConstantVectorSource([0, 0, 0, speed, 0, 0]))
    builder.Connect(command.get_output_port(), plant.get_desired_state_input_port(robot.base_instance))
    walker = builder.AddSystem(ConstantVectorSource([0] * 5 + [speed, 0, 0, 0, 0]))
    builder.Connect(walker.get_output_port(), plant.get_desired_state_input_port(patient.instance))
    simulator = Simulator(builder.Build())
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    set_default_start_state(plant, plant_context, robot, patient)
    return simulator, plant, robot, plant_context, (command, walker)


@pytest.mark.parametrize("speed", [0.5, 1.0])
def test_base_velocity_control_moves_base_and_arm_stays_locked(speed):
    simulator, plant, robot, plant_context, _ = _driven_plant(speed)
    simulator.AdvanceTo(1.0)
    x, y, yaw = plant.GetPositions(plant_context, robot.base_instance)
    # The PD velocity loop lags by its time constant (~0.05 s): x = v (t - tau).
    assert x == pytest.approx(speed * 1.0, abs=0.1 * speed)
    assert abs(y) < 1e-3 and abs(yaw) < 5e-3
    arm = plant.GetPositions(plant_context, robot.arm_instance)
    assert np.max(np.abs(arm - np.asarray(platform.PANDA_SUPPORT_Q))) < 1e-3
    v = plant.GetVelocities(plant_context, robot.base_instance)
    assert v[0] == pytest.approx(speed, rel=0.01)


def test_the_fast_worlds_plant_base_is_the_plants():
    # platform's BASE_VELOCITY_TIME_CONSTANT_S and BASE_MAX_ACCELERATION_MPS2 (the fast world's
    # base "plant") are the plant's mass / damping and its effort-limited acceleration; stopping
    # from 1 m/s, the plant's base runs on as world.base_response predicts.
    from conav_drake.robot import base_velocity_time_constant
    from conav_drake.world.world import base_response

    simulator, plant, robot, plant_context, sources = _driven_plant(1.0)
    tau = base_velocity_time_constant(plant, robot, ActuationConfig())
    assert tau == pytest.approx(platform.BASE_VELOCITY_TIME_CONSTANT_S, abs=1e-4)
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(0.05)  # starting, the actuators saturate: a ramp at the limit
    ramp = plant.GetVelocities(plant_context, robot.base_instance)[0] / 0.05
    assert ramp == pytest.approx(platform.BASE_MAX_ACCELERATION_MPS2, rel=0.01)
    simulator.AdvanceTo(1.0)
    before = plant.GetPositions(plant_context, robot.base_instance)[0]
    for source in sources:  # both stop
        source.get_mutable_source_value(source.GetMyMutableContextFromRoot(context)).set_value(np.zeros(source.get_output_port().size()))
    simulator.AdvanceTo(1.25)
    moved = plant.GetPositions(plant_context, robot.base_instance)[0] - before
    predicted = base_response(np.array([[1.0, 0.0]]), np.zeros((1, 2)), 0.25, platform.BASE_VELOCITY_TIME_CONSTANT_S,
                              platform.BASE_MAX_ACCELERATION_MPS2)[0][0, 0]
    assert moved == pytest.approx(predicted, abs=0.005)  # 0.080 m against 0.084; an instant base: 0


def test_actuation_config_rejects_bad_gains():
    from conav_drake.config import ConfigError

    with pytest.raises(ConfigError, match="base_translation_damping"):
        ActuationConfig(base_translation_damping=-1.0)
    assert math.isfinite(ActuationConfig().hip_stiffness)


def test_arm_mount_matches_platform(built):
    plant, _, robot, _, _, _, plant_context = built
    mount = frame_pose(plant, plant_context, robot.arm_mount_frame)
    np.testing.assert_allclose(mount.translation(), platform.ARM_MOUNT_XYZ, atol=1e-12)
    yaw = platform.ARM_MOUNT_YAW
    np.testing.assert_allclose(mount.rotation().col(0), [math.cos(yaw), math.sin(yaw), 0], atol=1e-12)
