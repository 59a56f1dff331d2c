"""Gymnasium spaces of the fast world's observation and action (one episode; batch them for B).

Keys (float32 unless noted):
- "robot_node" (9,): [p_rx, p_ry, v_rx, v_ry, g_rx, g_ry, v_max, theta, rho_robot], the paper's
  x^t; positions and goal absolute (world frame), as DS-RNN's robot_node (px, py, r, gx, gy, v_pref, theta).
  With `goal_input: waypoint` g_r is the static map's shortest path's waypoint instead of the goal.
  With `goal_offset` (11,): [..., g_rx - p_rx, g_ry - p_ry] appended (world axes).
- "robot_temporal_edge" (4,): [p_rx, p_ry, v_rx, v_ry], absolute; DS-RNN's temporal edge is the
  velocity, the paper adds the position.
- "spatial_edges" (N, 2): each human's believed position minus the robot's. A human in view is
  seen exactly; one out of view keeps moving at its last seen velocity; a human never seen sits at
  DS-RNN's dummy point (15, 15) (ObservationConfig.unseen_position_m). Absent humans likewise.
- "visible_mask" (N,) bool: in the field of view (70 deg about the base heading) and present.
- "patient_velocity" (2,): the hands' velocity plus N(0, noise^2) per axis (a gait EKF's error).
- "patient_offset" (2,): only with ObservationConfig.patient_offset; the hands minus the handle
  (world axes) plus N(0, patient_offset_noise_m^2) per axis (the EKF's position error).
- "lidar": only with ObservationConfig.lidar; the front lidar's n_beams beams over 270 deg against
  humans and static obstacles, clipped to the max range (conav_drake.perception.raycast), as
  `lidar_format` says: "ranges" (n_beams,) in the base frame, or "points" (2 n_beams,), each beam's
  end point minus the robot's position in world axes, flattened [x_0, y_0, x_1, y_1, ...].
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from conav_drake.platform import FRONT_LIDAR_XY_YAW, LIDAR_FOV_RAD
from conav_drake.world.config import ObservationConfig, ScenarioConfig

ROBOT_NODE_SIZE = 9  # the paper's x^t; ObservationConfig.goal_offset appends 2


def lidar_beam_angles(config: ObservationConfig) -> np.ndarray:
    """(n_beams,) the observed beams' angles in the front lidar's frame."""
    return np.linspace(-LIDAR_FOV_RAD / 2, LIDAR_FOV_RAD / 2, config.lidar_beams)


def lidar_features(ranges: np.ndarray, heading: np.ndarray, config: ObservationConfig) -> np.ndarray:
    """The "lidar" observation (m, features) from ranges (m, n_beams) at lidar_beam_angles and the
    base headings (m,): the ranges themselves, or the beams' end points (module docstring)."""
    if config.lidar_format == "ranges":
        return ranges
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    mount_x, mount_y, mount_yaw = FRONT_LIDAR_XY_YAW
    bearing = heading[:, None] + mount_yaw + lidar_beam_angles(config)[None]
    x = c * mount_x - s * mount_y + ranges * np.cos(bearing)
    y = s * mount_x + c * mount_y + ranges * np.sin(bearing)
    return np.stack([x, y], axis=-1).reshape(len(ranges), -1)


def observation_spaces(config: ScenarioConfig) -> tuple[spaces.Dict, spaces.Box]:
    """(observation space, action space) of one episode."""
    n = config.humans
    unbounded = dict(low=-np.inf, high=np.inf, dtype=np.float32)
    items = {
        "robot_node": spaces.Box(shape=(ROBOT_NODE_SIZE + 2 * config.observation.goal_offset,), **unbounded),
        "robot_temporal_edge": spaces.Box(shape=(4,), **unbounded),
        "spatial_edges": spaces.Box(shape=(n, 2), **unbounded),
        "visible_mask": spaces.Box(low=0, high=1, shape=(n,), dtype=np.bool_),
        "patient_velocity": spaces.Box(shape=(2,), **unbounded),
    }
    obs = config.observation
    if obs.patient_offset:
        items["patient_offset"] = spaces.Box(shape=(2,), **unbounded)
    if obs.lidar and obs.lidar_format == "ranges":
        items["lidar"] = spaces.Box(low=0.0, high=obs.lidar_max_range_m, shape=(obs.lidar_beams,), dtype=np.float32)
    elif obs.lidar:
        items["lidar"] = spaces.Box(shape=(2 * obs.lidar_beams,), **unbounded)
    v_max = config.robot.max_speed_mps
    # Commands beyond v_max are accepted and scaled down to |v| = v_max by the world.
    action = spaces.Box(low=-v_max, high=v_max, shape=(2,), dtype=np.float32)
    return spaces.Dict(items), action
