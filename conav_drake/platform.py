"""Published facts of the robotic walking assistant, in one place and without pydrake.

The URDFs in models/urdf/ are the source for the Drake plant; these constants are the same
numbers for the pure-numpy code (fast world, perception, control). tests/test_robot.py and
tests/systems/test_planar_lidar.py check that the two agree, so a change to a URDF that is not
mirrored here fails the tests.

Frames: {R} is the Ridgeback base frame (x forward, y left, z up, origin at the footprint centre
on the floor); {L} is a lidar frame (x along the scanner's centre beam).

Sources:
- Clearpath Robotics, "Ridgeback Omnidirectional Development Platform" datasheet:
  960 x 793 x 296 mm, 135 kg, 1.1 m/s top speed, Hokuyo UST-10LX front and rear lidars.
- Hokuyo UST-10LX datasheet: 270 deg field, 0.25 deg resolution, 0.02-10 m, 40 Hz.
- Franka Emika Panda datasheet and the "Robot and interface specifications" page of Franka's
  documentation: DH parameters, joint limits (positions, velocities, torques).
- Kodur & Kyrarini 2023 (the seed paper), Sec. 4.2.1 and Fig. 1: the arm is locked reaching
  backwards so that the patient holds it behind the base; contact means handle-patient <= 0.25 m.
"""

from __future__ import annotations

import math

import numpy as np

# --- Ridgeback base -------------------------------------------------------------------------
BASE_LENGTH_M = 0.96
BASE_WIDTH_M = 0.793
BASE_HEIGHT_M = 0.296
BASE_MASS_KG = 135.0
BASE_MAX_SPEED_MPS = 1.1  # datasheet; the policy is capped lower, at 1 m/s (Joosse et al.)
# Radius of the circle circumscribing the footprint: the tightest disc a collision check can use.
BASE_CIRCUMSCRIBED_RADIUS_M = math.hypot(BASE_LENGTH_M / 2, BASE_WIDTH_M / 2)
# How the Drake diagram's base follows a velocity command, per axis: a first-order lag with the
# robot's mass (base and arm, 152.0 kg in our URDFs) over its velocity actuators' translation
# damping (robot.ActuationConfig, 3000 N s/m; robot.base_velocity_time_constant), the
# acceleration capped where the x / y actuators saturate at their effort limit (1000 N in
# ridgeback.urdf). The fast world's RobotConfig can model the same base; a test measures both on the plant.
BASE_VELOCITY_TIME_CONSTANT_S = 0.0507
BASE_MAX_ACCELERATION_MPS2 = 6.58

# --- Lidars (Hokuyo UST-10LX), mounted in the chassis at the front and rear bumpers -------------
LIDAR_HEIGHT_M = 0.26  # scan plane above the floor: calf height for leg detection
FRONT_LIDAR_XY_YAW = (0.393, 0.0, 0.0)  # (x, y, yaw) of {L_front} in {R}
REAR_LIDAR_XY_YAW = (-0.393, 0.0, math.pi)  # facing backwards, at the patient's legs
LIDAR_FOV_RAD = math.radians(270.0)
LIDAR_ANGULAR_STEP_RAD = math.radians(0.25)
LIDAR_NUM_BEAMS = 1081  # 270 / 0.25 + 1
LIDAR_RANGE_MIN_M = 0.02
LIDAR_RANGE_MAX_M = 10.0

# --- Panda arm, welded to the base's arm mount, facing backwards -----------------------------
ARM_MOUNT_XYZ = (-0.20, 0.0, BASE_HEIGHT_M)  # top plate, towards the rear
ARM_MOUNT_YAW = math.pi
# Franka's published (Craig / modified) DH parameters, one row per joint then the flange:
# (a [m], d [m], alpha [rad]).
PANDA_DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
)
PANDA_FLANGE_D = 0.107
PANDA_Q_LOWER = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
PANDA_Q_UPPER = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
PANDA_V_MAX = (2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100)
PANDA_TAU_MAX = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
# The handle: a grip bar 0.10 m below the flange (along the flange's z axis).
HANDLE_OFFSET_FROM_FLANGE_M = 0.10
# Support configuration: found by inverse kinematics for a handle 0.16 m behind the rear edge at
# hip height, flange pointing down, away from joint limits (docs/architecture.md says how).
PANDA_SUPPORT_Q = (0.0, -0.292, 0.0, -1.689, 0.0, 1.397, 0.785)

# --- Patient ---------------------------------------------------------------------------------
PATIENT_HIP_HEIGHT_M = 0.90
PATIENT_LEG_RADIUS_M = 0.06  # calf radius at the lidar plane (0.05-0.07 in the perception issue)
PATIENT_HIP_HALF_WIDTH_M = 0.10  # lateral leg spacing: +-0.10 m from the body axis
PATIENT_REACH_M = 0.35  # hands ahead of the pelvis when holding the handle, elbows bent
PATIENT_BODY_RADIUS_M = 0.25
# Contact (the paper's d_pr): handle-to-hands distance at most this.
CONTACT_DISTANCE_M = 0.25


def _dh_transform(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Craig's modified-DH link transform: RotX(alpha) TransX(a) RotZ(theta) TransZ(d)."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -d * sa],
            [st * sa, ct * sa, ca, d * ca],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def panda_flange_pose(q) -> np.ndarray:
    """4x4 pose of the Panda flange in the arm's base frame (link0) from the DH table."""
    pose = np.eye(4)
    for (a, d, alpha), theta in zip(PANDA_DH, q, strict=True):
        pose = pose @ _dh_transform(a, d, alpha, theta)
    return pose @ _dh_transform(0.0, PANDA_FLANGE_D, 0.0, 0.0)


def handle_position_in_base(q=PANDA_SUPPORT_Q) -> np.ndarray:
    """Position of the handle in {R} for arm configuration q (the support pose by default)."""
    flange = panda_flange_pose(q)
    handle_in_arm = flange[:3, 3] + HANDLE_OFFSET_FROM_FLANGE_M * flange[:3, 2]
    c, s = math.cos(ARM_MOUNT_YAW), math.sin(ARM_MOUNT_YAW)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(ARM_MOUNT_XYZ) + rotation @ handle_in_arm


# The handle in {R} in the support pose: about (-0.64, 0, 0.90), behind the rear edge (-0.48).
HANDLE_IN_BASE = tuple(float(v) for v in handle_position_in_base())
