"""Planar frame transforms: poses (x, y, yaw), the lidar mount ^R_L T and Eq. 2 of the paper.

A pose (x, y, yaw) of frame {B} in frame {A} maps a point p_B to p_A = R(yaw) p_B + (x, y). Poses and
points are batched over leading axes; everything is plain numpy.
"""

from __future__ import annotations

import numpy as np

from conav_drake.config import ConfigError


def rotation(yaw) -> np.ndarray:
    """(..., 2, 2) rotation matrices for yaw angles of any shape."""
    yaw = np.asarray(yaw, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def homogeneous(pose) -> np.ndarray:
    """The 3x3 homogeneous matrix of a planar pose (x, y, yaw): e.g. ^R_L T for a lidar mount."""
    x, y, yaw = (float(v) for v in pose)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def transform_points(pose, points) -> np.ndarray:
    """Points (..., N, 2) given in frame {B} expressed in {A}, for the pose (..., 3) of {B} in {A}.

    This is Eq. 2, ^R p = ^R_L T ^L p, when pose is the lidar mount pose in {R}.
    """
    pose = np.asarray(pose, dtype=float)
    points = np.asarray(points, dtype=float)
    if pose.shape[-1] != 3 or points.shape[-1] != 2:
        raise ConfigError(f"transform_points: need pose (..., 3) and points (..., N, 2), got {pose.shape}, {points.shape}")
    rot = rotation(pose[..., 2])  # (..., 2, 2)
    return np.einsum("...ij,...nj->...ni", rot, points) + pose[..., None, 0:2]


def inverse_pose(pose) -> np.ndarray:
    """The pose of {A} in {B} from the pose of {B} in {A}."""
    pose = np.asarray(pose, dtype=float)
    rot_t = np.swapaxes(rotation(pose[..., 2]), -1, -2)
    xy = -np.einsum("...ij,...j->...i", rot_t, pose[..., 0:2])
    return np.concatenate([xy, -pose[..., 2:3]], axis=-1)


def compose(pose_ab, pose_bc) -> np.ndarray:
    """The pose of {C} in {A} from {B} in {A} and {C} in {B}."""
    pose_ab = np.asarray(pose_ab, dtype=float)
    pose_bc = np.asarray(pose_bc, dtype=float)
    xy = np.einsum("...ij,...j->...i", rotation(pose_ab[..., 2]), pose_bc[..., 0:2]) + pose_ab[..., 0:2]
    yaw = np.arctan2(np.sin(pose_ab[..., 2] + pose_bc[..., 2]), np.cos(pose_ab[..., 2] + pose_bc[..., 2]))
    return np.concatenate([xy, yaw[..., None]], axis=-1)


def scan_points(ranges, angles, max_range: float) -> tuple[np.ndarray, np.ndarray]:
    """Cartesian points (..., K, 2) of a scan in its lidar frame and a mask of real returns.

    A return is real when it is finite and shorter than max_range (max_range means "no return").
    Points of non-returns are set to 0 so that downstream arithmetic never sees NaN.
    """
    ranges = np.asarray(ranges, dtype=float)
    angles = np.asarray(angles, dtype=float)
    valid = np.isfinite(ranges) & (ranges < max_range) & (ranges > 0.0)
    r = np.where(valid, ranges, 0.0)
    points = np.stack([r * np.cos(angles), r * np.sin(angles)], axis=-1)
    return points, valid
