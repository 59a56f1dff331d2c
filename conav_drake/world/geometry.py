"""Planar geometry shared by the crowd models, the reward and the lidar: batched static obstacles.

Static obstacles are simple polygons given by their vertices in counter-clockwise order (the
convention of RVO2, whose ORCA obstacle lines need the orientation: the free side of an edge is on
its right), or two-vertex polylines (a wall with no thickness; RVO2 treats it as two directed edges,
one per side). A batch holds, per episode, up to P polygons of up to V vertices, padded:

    vertices (B, P, V, 2), vertex_count (B, P) with 0 for an unused polygon slot.

`edges_of` turns that into directed edges (B, E = P * V) with the neighbouring-edge directions and
vertex convexity that ORCA needs, and a mask for the padding. Everything is numpy, no loops over
episodes or obstacles.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from conav_drake.config import ConfigError


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z component of a x b for (..., 2) arrays (RVO2's det)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def normalized(v: np.ndarray) -> np.ndarray:
    """v / |v| along the last axis; zero vectors stay zero."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(norm > 0.0, norm, 1.0)


@dataclass(frozen=True)
class Polygons:
    """Per-episode static obstacles, padded (see the module docstring)."""

    vertices: np.ndarray  # (B, P, V, 2)
    vertex_count: np.ndarray  # (B, P) int, 0 = empty slot, 2 = wall segment, >= 3 = CCW polygon

    @staticmethod
    def empty(batch: int) -> "Polygons":
        return Polygons(np.zeros((batch, 0, 2, 2)), np.zeros((batch, 0), dtype=int))

    @property
    def batch(self) -> int:
        return self.vertices.shape[0]

    def select(self, rows: np.ndarray) -> "Polygons":
        return Polygons(self.vertices[rows], self.vertex_count[rows])

    def assign(self, rows: np.ndarray, other: "Polygons") -> None:
        """Writes `other` (len(rows) episodes with the same padding) into the given rows."""
        if other.vertices.shape[1:] != self.vertices.shape[1:]:
            raise ValueError(f"obstacle padding differs: {other.vertices.shape[1:]} vs {self.vertices.shape[1:]}")
        self.vertices[rows] = other.vertices
        self.vertex_count[rows] = other.vertex_count


def box_vertices(centre_xy, size_xy, yaw) -> np.ndarray:
    """Counter-clockwise corners (..., 4, 2) of boxes with centre, full size (length, width) and yaw."""
    centre_xy, size_xy, yaw = np.asarray(centre_xy, float), np.asarray(size_xy, float), np.asarray(yaw, float)
    signs = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    local = signs * (0.5 * size_xy)[..., None, :]
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    rotated = np.stack([c * local[..., 0] - s * local[..., 1], s * local[..., 0] + c * local[..., 1]], axis=-1)
    return centre_xy[..., None, :] + rotated


def regular_polygon_vertices(centre_xy, radius, sides: int = 8) -> np.ndarray:
    """Counter-clockwise vertices (..., sides, 2) of a regular polygon circumscribing a disc of `radius`."""
    centre_xy, radius = np.asarray(centre_xy, float), np.asarray(radius, float)
    # Circumscribe (not inscribe) so the polygon never lets anything closer than `radius` to the centre.
    circumradius = radius / np.cos(np.pi / sides)
    angles = 2.0 * np.pi * np.arange(sides) / sides
    unit = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    return centre_xy[..., None, :] + circumradius[..., None, None] * unit


def signed_area(vertices: np.ndarray) -> float:
    """Shoelace area of one polygon (V, 2): positive when counter-clockwise."""
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def pack_polygons(per_episode: list[list[np.ndarray]], max_polygons: int | None = None, max_vertices: int | None = None) -> Polygons:
    """Pads lists of (V_i, 2) vertex arrays (one list per episode) into a Polygons batch.

    Polygons with three or more vertices must be counter-clockwise (a clockwise one would make ORCA
    treat its inside as free space); the error names the episode and polygon.
    """
    batch = len(per_episode)
    count = max([len(p) for p in per_episode] + [0]) if max_polygons is None else max_polygons
    width = max([len(v) for p in per_episode for v in p] + [2]) if max_vertices is None else max_vertices
    vertices = np.zeros((batch, count, width, 2))
    vertex_count = np.zeros((batch, count), dtype=int)
    for b, polygons in enumerate(per_episode):
        if len(polygons) > count:
            raise ConfigError(f"obstacles: episode {b} has {len(polygons)} obstacles, more than the {count} allowed")
        for p, poly in enumerate(polygons):
            poly = np.asarray(poly, float)
            if poly.ndim != 2 or poly.shape[1] != 2 or not 2 <= len(poly) <= width:
                raise ConfigError(f"obstacles[{p}]: must be 2..{width} vertices (x, y), got shape {poly.shape}")
            if len(poly) >= 3 and signed_area(poly) <= 0.0:
                raise ConfigError(f"obstacles[{p}]: polygon vertices must be counter-clockwise with non-zero area")
            vertices[b, p, : len(poly)] = poly
            vertex_count[b, p] = len(poly)
    return Polygons(vertices, vertex_count)


@dataclass(frozen=True)
class Edges:
    """Directed obstacle edges per episode, with what ORCA needs about their neighbours."""

    start: np.ndarray  # (B, E, 2)
    end: np.ndarray  # (B, E, 2)
    direction: np.ndarray  # (B, E, 2) unit, start -> end
    previous_direction: np.ndarray  # (B, E, 2) unit direction of the edge ending at `start`
    next_direction: np.ndarray  # (B, E, 2) unit direction of the edge starting at `end`
    start_convex: np.ndarray  # (B, E) bool
    end_convex: np.ndarray  # (B, E) bool
    mask: np.ndarray  # (B, E) bool, False for padding

    @property
    def count(self) -> int:
        return self.start.shape[1]

    def select(self, rows: np.ndarray) -> "Edges":
        """The edges of the given episodes only."""
        return Edges(*(getattr(self, f.name)[rows] for f in dataclasses.fields(self)))

    def assign(self, rows: np.ndarray, other: "Edges") -> None:
        """Writes `other` (len(rows) episodes with the same padding) into the given rows."""
        for f in dataclasses.fields(self):
            getattr(self, f.name)[rows] = getattr(other, f.name)


def _vertex(polygons: Polygons, offset: int) -> np.ndarray:
    """(B, P, V, 2) the vertex `offset` places after each one, cyclically within its polygon."""
    vertices, count = polygons.vertices, polygons.vertex_count
    idx = (np.arange(vertices.shape[2]) + offset) % np.maximum(count, 1)[..., None]  # (B, P, V)
    return np.take_along_axis(vertices, idx[..., None].repeat(2, axis=-1), axis=2)


def edges_of(polygons: Polygons) -> Edges:
    """Directed edges of every polygon (RVO2's obstacle vertex list, without its kd-tree splits)."""
    vertices, count = polygons.vertices, polygons.vertex_count
    batch, num_polygons, width, _ = vertices.shape
    index = np.arange(width)
    previous, current, following, after = (_vertex(polygons, offset) for offset in (-1, 0, 1, 2))
    # (index - 1) % count wraps correctly only for index < count; padded slots are masked anyway.
    mask = index < count[..., None]
    direction = normalized(following - current)
    previous_direction = normalized(current - previous)
    next_direction = normalized(after - following)
    two_vertex = (count == 2)[..., None]

    def convex(before: np.ndarray, at: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        # RVO2's leftOf(prev, this, next) >= 0; a two-vertex obstacle's ends are both convex.
        return two_vertex | (cross(before - nxt, at - before) >= 0.0)

    start_convex = convex(previous, current, following)
    end_convex = convex(current, following, after)
    shape = (batch, num_polygons * width)
    return Edges(
        start=current.reshape(shape + (2,)),
        end=following.reshape(shape + (2,)),
        direction=direction.reshape(shape + (2,)),
        previous_direction=previous_direction.reshape(shape + (2,)),
        next_direction=next_direction.reshape(shape + (2,)),
        start_convex=start_convex.reshape(shape),
        end_convex=end_convex.reshape(shape),
        mask=mask.reshape(shape),
    )


def point_segment_distance(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Distance from points (..., 2) to segments (..., 2)-(..., 2), broadcast."""
    # Component-wise: reductions over a trailing axis of 2 cost more than the arithmetic.
    ex, ey = end[..., 0] - start[..., 0], end[..., 1] - start[..., 1]
    wx, wy = points[..., 0] - start[..., 0], points[..., 1] - start[..., 1]
    length_sq = ex * ex + ey * ey
    t = np.clip((wx * ex + wy * ey) / np.where(length_sq > 0.0, length_sq, 1.0), 0.0, 1.0)
    dx, dy = wx - t * ex, wy - t * ey
    return np.sqrt(dx * dx + dy * dy)


def inside_polygons(points: np.ndarray, polygons: Polygons) -> np.ndarray:
    """(B, Q) bool: whether each of Q points per episode lies inside any closed polygon (>= 3 vertices)."""
    # Even-odd rule per polygon: count crossings of a ray towards +x. Only the edges' ends are
    # needed (edges_of's neighbour data would cost more than the test): each vertex to the next.
    count = polygons.vertex_count
    num_polygons, width = polygons.vertices.shape[1:3]
    shape = (polygons.batch, 1, num_polygons * width, 2)
    p = points[:, :, None, :]  # (B, Q, 1, 2)
    a, b = polygons.vertices.reshape(shape), _vertex(polygons, 1).reshape(shape)  # (B, 1, E, 2)
    closed_edge = ((np.arange(width) < count[..., None]) & (count >= 3)[..., None]).reshape(polygons.batch, 1, -1)
    straddles = (a[..., 1] > p[..., 1]) != (b[..., 1] > p[..., 1])
    dy = np.where(b[..., 1] != a[..., 1], b[..., 1] - a[..., 1], 1.0)
    x_cross = a[..., 0] + (p[..., 1] - a[..., 1]) * (b[..., 0] - a[..., 0]) / dy
    crossing = straddles & (p[..., 0] < x_cross) & closed_edge
    per_polygon = crossing.reshape(crossing.shape[:2] + (num_polygons, width)).sum(axis=-1)
    return np.any(per_polygon % 2 == 1, axis=-1)


def distance_to_obstacles(points: np.ndarray, edges: Edges, inside: np.ndarray | None = None) -> np.ndarray:
    """(B, Q) distance from each point to the nearest obstacle surface; 0 inside; inf without obstacles."""
    if edges.count == 0:
        return np.full(points.shape[:2], np.inf)
    dist = point_segment_distance(points[:, :, None, :], edges.start[:, None], edges.end[:, None])
    dist = np.where(edges.mask[:, None, :], dist, np.inf).min(axis=-1)
    if inside is not None:
        dist = np.where(inside, 0.0, dist)
    return dist


def segments_for_raycast(edges: Edges) -> tuple[np.ndarray, np.ndarray]:
    """(B, E, 4) segments and their mask in conav_drake.perception.raycast's layout."""
    return np.concatenate([edges.start, edges.end], axis=-1), edges.mask
