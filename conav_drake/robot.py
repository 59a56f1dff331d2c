"""The co-navigation plant: Ridgeback base + Franka Panda (locked as a handle) + a walking patient.

`add_robot` and `add_patient` parse our own URDFs (models/urdf/) into a MultibodyPlant and return the
model instances, bodies, joints and frames the other systems need. `set_default_start_state` puts the
arm in its support configuration (locking it, on a discrete plant) and the patient behind the robot
with both hands on the handle, as in the paper's Fig. 1.

Actuation: the base's x/y/yaw joints and the patient's planar joints are velocity-controlled through
Drake's implicit PD actuators with p = 0 (a discrete plant is required); the patient's hips are
position-controlled. Each model instance's desired-state port takes [q_d, v_d] of its actuated joints
in actuator order, which is the URDF joint order below. Connect the desired-state port of every
instance with PD actuators: with drake 1.51 a disarmed PD instance (port left unconnected) next to a
locked joint makes the SAP solver abort (measured here).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, SceneGraph
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import (
    Frame,
    Joint,
    JointActuatorIndex,
    ModelInstanceIndex,
    PdControllerGains,
    RigidBody,
)
from pydrake.systems.framework import Context, DiagramBuilder

from conav_drake import platform
from conav_drake.config import check_positive

MODELS_DIR = Path(__file__).resolve().parent.parent / "models" / "urdf"

BASE_JOINTS = ("base_x", "base_y", "base_yaw")
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
PATIENT_PLANAR_JOINTS = ("patient_x", "patient_y", "patient_yaw")
PATIENT_HIP_JOINTS = ("patient_left_hip", "patient_right_hip")


@dataclasses.dataclass
class ActuationConfig:
    """Gains of the implicit PD actuators (SI units: N s/m, N m s/rad, N m/rad)."""

    # Base velocity tracking: mass / d gives the time constant, ~0.05 s for the 152 kg robot.
    base_translation_damping: float = 3000.0
    base_yaw_damping: float = 500.0
    # The patient walks by following a commanded velocity as stiffly as the robot does.
    patient_translation_damping: float = 2000.0
    patient_yaw_damping: float = 200.0
    hip_stiffness: float = 2000.0
    hip_damping: float = 100.0
    # Lock the Panda joints in the support pose (the paper's "configured and locked" arm).
    lock_arm: bool = True

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            if field.type in ("float", float):
                check_positive(f"{field.name}", getattr(self, field.name))


@dataclasses.dataclass(frozen=True)
class RobotModel:
    """Handles to the robot in a plant (valid for that plant only)."""

    base_instance: ModelInstanceIndex
    arm_instance: ModelInstanceIndex
    base_body: RigidBody
    base_joints: tuple[Joint, ...]
    arm_joints: tuple[Joint, ...]
    base_frame: Frame  # {R}
    front_lidar_frame: Frame
    rear_lidar_frame: Frame
    arm_mount_frame: Frame
    handle_frame: Frame

    @property
    def bodies(self) -> list[RigidBody]:
        plant = self.base_body.GetParentPlant()
        return [plant.get_body(i) for inst in (self.base_instance, self.arm_instance) for i in plant.GetBodyIndices(inst)]


@dataclasses.dataclass(frozen=True)
class PatientModel:
    """Handles to the patient in a plant (valid for that plant only)."""

    instance: ModelInstanceIndex
    pelvis_body: RigidBody
    planar_joints: tuple[Joint, ...]
    hip_joints: tuple[Joint, ...]
    pelvis_frame: Frame
    hands_frame: Frame
    left_leg_body: RigidBody
    right_leg_body: RigidBody


def _joints(plant: MultibodyPlant, names, instance) -> tuple[Joint, ...]:
    return tuple(plant.GetJointByName(name, instance) for name in names)


def _set_gains(plant: MultibodyPlant, joints, p: float, d: float) -> None:
    # GetJointActuatorIndices() is only usable after Finalize(), so match actuators by joint.
    wanted = {joint.index() for joint in joints}
    for i in range(plant.num_actuators()):
        actuator = plant.get_joint_actuator(JointActuatorIndex(i))
        if actuator.joint().index() in wanted:
            actuator.set_controller_gains(PdControllerGains(p=p, d=d))
            wanted.discard(actuator.joint().index())
    if wanted:
        raise ValueError(f"no actuator found for joints {sorted(int(i) for i in wanted)}")


def base_velocity_time_constant(plant: MultibodyPlant, robot: RobotModel, actuation: ActuationConfig) -> float:
    """The base's velocity-tracking time constant (s): the robot's mass over the translation
    damping of its velocity actuators (the plant must be finalized)."""
    mass = plant.CalcTotalMass(plant.CreateDefaultContext(), [robot.base_instance, robot.arm_instance])
    return mass / actuation.base_translation_damping


def add_robot(plant: MultibodyPlant, config: ActuationConfig | None = None) -> RobotModel:
    """Adds the Ridgeback and the Panda (welded to the arm mount) to an unfinalized plant."""
    config = config or ActuationConfig()
    parser = Parser(plant)
    (base_instance,) = parser.AddModels(str(MODELS_DIR / "ridgeback.urdf"))
    (arm_instance,) = parser.AddModels(str(MODELS_DIR / "panda.urdf"))
    arm_mount = plant.GetFrameByName("arm_mount", base_instance)
    plant.WeldFrames(arm_mount, plant.GetFrameByName("panda_link0", arm_instance))
    base_joints = _joints(plant, BASE_JOINTS, base_instance)
    _set_gains(plant, base_joints[:2], p=0.0, d=config.base_translation_damping)
    _set_gains(plant, base_joints[2:], p=0.0, d=config.base_yaw_damping)
    return RobotModel(
        base_instance=base_instance,
        arm_instance=arm_instance,
        base_body=plant.GetBodyByName("base_link", base_instance),
        base_joints=base_joints,
        arm_joints=_joints(plant, ARM_JOINTS, arm_instance),
        base_frame=plant.GetFrameByName("base_link", base_instance),
        front_lidar_frame=plant.GetFrameByName("front_laser", base_instance),
        rear_lidar_frame=plant.GetFrameByName("rear_laser", base_instance),
        arm_mount_frame=arm_mount,
        handle_frame=plant.GetFrameByName("panda_handle", arm_instance),
    )


def add_patient(plant: MultibodyPlant, config: ActuationConfig | None = None) -> PatientModel:
    """Adds the patient (planar body + two legs on hip joints) to an unfinalized plant."""
    config = config or ActuationConfig()
    (instance,) = Parser(plant).AddModels(str(MODELS_DIR / "patient.urdf"))
    planar = _joints(plant, PATIENT_PLANAR_JOINTS, instance)
    hips = _joints(plant, PATIENT_HIP_JOINTS, instance)
    _set_gains(plant, planar[:2], p=0.0, d=config.patient_translation_damping)
    _set_gains(plant, planar[2:], p=0.0, d=config.patient_yaw_damping)
    _set_gains(plant, hips, p=config.hip_stiffness, d=config.hip_damping)
    return PatientModel(
        instance=instance,
        pelvis_body=plant.GetBodyByName("patient_pelvis", instance),
        planar_joints=planar,
        hip_joints=hips,
        pelvis_frame=plant.GetFrameByName("patient_pelvis", instance),
        hands_frame=plant.GetFrameByName("patient_hands", instance),
        left_leg_body=plant.GetBodyByName("patient_left_leg", instance),
        right_leg_body=plant.GetBodyByName("patient_right_leg", instance),
    )


def add_co_navigation_plant(
    builder: DiagramBuilder,
    plant_config: MultibodyPlantConfig | None = None,
    actuation: ActuationConfig | None = None,
) -> tuple[MultibodyPlant, SceneGraph, RobotModel, PatientModel]:
    """Adds the finalized plant (robot + patient) and its SceneGraph to `builder`."""
    plant_config = plant_config or MultibodyPlantConfig(time_step=0.01, discrete_contact_approximation="sap")
    if plant_config.time_step <= 0:
        raise ValueError("plant_config.time_step: must be > 0 (the velocity-controlled joints need a discrete plant)")
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    robot = add_robot(plant, actuation)
    patient = add_patient(plant, actuation)
    exclude_robot_self_collisions(plant, scene_graph, robot)
    plant.Finalize()
    return plant, scene_graph, robot, patient


def exclude_robot_self_collisions(plant: MultibodyPlant, scene_graph: SceneGraph, robot: RobotModel) -> None:
    """The locked arm and the base are one rigid assembly: their primitives may touch, harmlessly."""
    geometries = plant.CollectRegisteredGeometries(robot.bodies)
    scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(geometries))


def patient_pelvis_pose_for_handle(handle_xy: np.ndarray, heading: float) -> tuple[float, float, float]:
    """(x, y, yaw) of the patient's pelvis with the hands on a handle at `handle_xy`, facing `heading`."""
    x = handle_xy[0] - platform.PATIENT_REACH_M * math.cos(heading)
    y = handle_xy[1] - platform.PATIENT_REACH_M * math.sin(heading)
    return x, y, heading


def set_support_configuration(plant: MultibodyPlant, context: Context, robot: RobotModel, lock: bool = True) -> None:
    """Puts the Panda in its support pose (platform.PANDA_SUPPORT_Q) and, if asked, locks it there."""
    plant.SetPositions(context, robot.arm_instance, np.asarray(platform.PANDA_SUPPORT_Q))
    plant.SetVelocities(context, robot.arm_instance, np.zeros(len(robot.arm_joints)))
    for joint in robot.arm_joints:
        if lock:
            joint.Lock(context)
        else:
            joint.Unlock(context)


def set_default_start_state(
    plant: MultibodyPlant,
    context: Context,
    robot: RobotModel,
    patient: PatientModel,
    base_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    config: ActuationConfig | None = None,
) -> None:
    """Base at `base_pose`, arm in the support pose, patient standing with its hands on the handle."""
    config = config or ActuationConfig()
    plant.SetPositions(context, robot.base_instance, np.asarray(base_pose, dtype=float))
    set_support_configuration(plant, context, robot, lock=config.lock_arm)
    handle = plant.CalcRelativeTransform(context, plant.world_frame(), robot.handle_frame).translation()
    pelvis = patient_pelvis_pose_for_handle(handle[:2], base_pose[2])
    plant.SetPositions(context, patient.instance, np.array([*pelvis, 0.0, 0.0]))


def frame_pose(plant: MultibodyPlant, context: Context, frame: Frame) -> RigidTransform:
    """Pose of `frame` in the world."""
    return plant.CalcRelativeTransform(context, plant.world_frame(), frame)


def planar_pose(transform: RigidTransform) -> np.ndarray:
    """(x, y, yaw) of a pose whose z axis is (near) vertical."""
    rotation: RotationMatrix = transform.rotation()
    x_axis = rotation.matrix()[:, 0]
    return np.array([*transform.translation()[:2], math.atan2(x_axis[1], x_axis[0])])
