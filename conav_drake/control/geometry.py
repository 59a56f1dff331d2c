"""Small vectorised planar geometry shared by the safety filter, the MPC and their references."""

from __future__ import annotations

import functools

import numpy as np


def closest_points_on_segments(point: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Closest point of each segment to `point`: point (..., 2), segments (..., S, 2, 2) -> (..., S, 2)."""
    start, end = segments[..., 0, :], segments[..., 1, :]
    direction = end - start
    length_sq = np.sum(direction * direction, axis=-1)
    # A zero-length segment is a point: t = 0.
    t = np.sum((point[..., None, :] - start) * direction, axis=-1) / np.where(length_sq > 0, length_sq, 1.0)
    return start + np.clip(t, 0.0, 1.0)[..., None] * direction


def regular_polygon_normals(sides: int, vertex_angle) -> np.ndarray:
    """Outward unit normals of a regular polygon with one vertex at angle `vertex_angle` (rad).

    Normal k points at vertex_angle + (2k + 1) pi / sides: vertices sit halfway between normals.
    A scalar angle gives (sides, 2); angles (B,) give (B, sides, 2).
    """
    angle = np.asarray(vertex_angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    # Row-vector rotation: n R with R = [[c, s], [-s, c]] turns the base polygon by `angle`.
    rotation = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)
    return _base_normals(sides) @ rotation


@functools.lru_cache(maxsize=16)
def _base_normals(sides: int) -> np.ndarray:
    angles = np.pi * (2.0 * np.arange(sides) + 1.0) / sides
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    normals.setflags(write=False)
    return normals
