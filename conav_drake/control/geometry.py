"""Small vectorised planar geometry shared by the safety filter, the MPC and their references."""

from __future__ import annotations

import functools
import math

import numpy as np


def closest_points_on_segments(point: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(S, 2) closest point of each segment (S, 2, 2) to `point` (2,)."""
    start, end = segments[:, 0], segments[:, 1]
    direction = end - start
    length_sq = np.einsum("ij,ij->i", direction, direction)
    # A zero-length segment is a point: t = 0.
    t = np.einsum("ij,ij->i", point - start, direction) / np.where(length_sq > 0, length_sq, 1.0)
    return start + np.clip(t, 0.0, 1.0)[:, None] * direction


def regular_polygon_normals(sides: int, vertex_angle: float = np.pi) -> np.ndarray:
    """(sides, 2) outward unit normals of a regular polygon with one vertex at angle `vertex_angle`.

    Normal k points at vertex_angle + (2k + 1) pi / sides: vertices sit halfway between normals.
    """
    c, s = math.cos(vertex_angle), math.sin(vertex_angle)
    base = _base_normals(sides)  # vertex at angle 0
    return base @ np.array([[c, s], [-s, c]])


@functools.lru_cache(maxsize=16)
def _base_normals(sides: int) -> np.ndarray:
    angles = np.pi * (2.0 * np.arange(sides) + 1.0) / sides
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    normals.setflags(write=False)
    return normals
