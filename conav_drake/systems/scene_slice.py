"""The scene's proximity geometry cut by a horizontal plane: circles and segments for ray casting.

A planar lidar only sees what crosses its scan plane. `SceneSlicer` reads the shapes once from the
SceneGraph inspector and, given a QueryObject (current poses) and the plane's height, returns the
cross-section in the primitives of `conav_drake.perception.raycast`:

- Cylinder and Capsule (legs, people, table legs): a circle where the axis meets the plane, of the
  radius at that height (a capsule's caps shrink it). A tilted axis (a swinging leg) cuts an
  ellipse whose long axis is r / cos(tilt); we keep the circle of radius r, which is within 3 mm
  for the gait's < 0.3 rad swing (checked against a rendered depth camera in the tests).
- Sphere: a circle of radius sqrt(r^2 - dz^2).
- Box with a vertical z axis (walls, beds, the robot's chassis): its rectangle as four segments.
- HalfSpace (the floor) is parallel to the plane and ignored.
Any other shape, or a box that is not upright, is reported with a clear error, never skipped.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.geometry import (
    Box,
    Capsule,
    Cylinder,
    GeometryId,
    HalfSpace,
    QueryObject,
    Role,
    SceneGraphInspector,
    Sphere,
)

_UPRIGHT_TOLERANCE = 1e-6


def collision_geometries_of(plant, bodies) -> set[GeometryId]:
    """The proximity geometry ids registered for `bodies` of `plant`."""
    return {g for body in bodies for g in plant.GetCollisionGeometriesForBody(body)}


@dataclasses.dataclass(frozen=True)
class PlaneSlice:
    circles: np.ndarray  # (M, 3) x, y, r
    segments: np.ndarray  # (S, 4) x1, y1, x2, y2


class SceneSlicer:
    """Cuts the proximity geometry of a SceneGraph (minus `excluded`) at a height."""

    def __init__(self, inspector: SceneGraphInspector, excluded: set[GeometryId] | None = None):
        excluded = excluded or set()
        self._round: list[tuple[GeometryId, float, float, str]] = []  # id, radius, half length, kind
        self._boxes: list[tuple[GeometryId, np.ndarray]] = []  # id, half extents
        for geometry_id in inspector.GetAllGeometryIds(Role.kProximity):
            if geometry_id in excluded:
                continue
            shape = inspector.GetShape(geometry_id)
            name = inspector.GetName(geometry_id)
            if isinstance(shape, Cylinder):
                self._round.append((geometry_id, shape.radius(), shape.length() / 2, "cylinder"))
            elif isinstance(shape, Capsule):
                self._round.append((geometry_id, shape.radius(), shape.length() / 2, "capsule"))
            elif isinstance(shape, Sphere):
                self._round.append((geometry_id, shape.radius(), 0.0, "sphere"))
            elif isinstance(shape, Box):
                self._boxes.append((geometry_id, np.array([shape.width(), shape.depth(), shape.height()]) / 2))
            elif isinstance(shape, HalfSpace):
                continue
            else:
                raise ValueError(
                    f"geometry {name!r}: a planar lidar can slice Cylinder, Capsule, Sphere, Box and "
                    f"HalfSpace shapes, not {type(shape).__name__}"
                )
        # The round shapes as arrays, for the vectorised slice.
        codes = {"cylinder": 0, "capsule": 1, "sphere": 2}
        self._round_ids = [geometry_id for geometry_id, *_ in self._round]
        self._round_radius = np.array([radius for _, radius, _, _ in self._round], dtype=float)
        self._round_half_length = np.array([half for _, _, half, _ in self._round], dtype=float)
        self._round_kind = np.array([codes[kind] for *_, kind in self._round], dtype=int)

    def slice(self, query: QueryObject, height: float) -> PlaneSlice:
        # All round shapes at once: the same per-shape arithmetic as one at a time (so the same
        # bits), without a Python branch per shape per scan.
        ids, radius, half_length, kind = self._round_ids, self._round_radius, self._round_half_length, self._round_kind
        if ids:
            poses = np.array([query.GetPoseInWorld(geometry_id).GetAsMatrix34() for geometry_id in ids])  # (G, 3, 4)
            centre, axis = poses[:, :, 3], poses[:, :, 2]
        else:
            centre = axis = np.zeros((0, 3))
        sphere = kind == 2
        dz = height - centre[:, 2]
        tilted = np.abs(axis[:, 2]) < 1e-9  # a lying cylinder is parallel to the plane: not sliced
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (height - centre[:, 2]) / axis[:, 2]  # where the axis meets the plane
        point = centre + s[:, None] * axis
        distance = np.abs(s)
        beyond = distance - half_length
        in_body = ~sphere & ~tilted & (distance <= half_length)
        # In a cap: the section of the cap's sphere, measured along the axis.
        in_cap = (kind == 1) & ~tilted & ~in_body & (distance < half_length + radius)
        in_sphere = sphere & (np.abs(dz) < radius)
        section = np.zeros_like(radius)
        section[in_body] = radius[in_body]
        section[in_cap] = np.sqrt(np.maximum(radius[in_cap] ** 2 - beyond[in_cap] ** 2, 0.0))
        section[in_sphere] = np.sqrt(radius[in_sphere] ** 2 - dz[in_sphere] ** 2)
        xy = np.where(sphere[:, None], centre[:, :2], point[:, :2])
        cut = in_body | in_cap | in_sphere
        circles = np.concatenate([xy[cut], section[cut, None]], axis=1)
        segments = []
        for geometry_id, half in self._boxes:
            pose = query.GetPoseInWorld(geometry_id)
            rotation = pose.rotation().matrix()
            centre = pose.translation()
            if abs(height - centre[2]) >= half[2]:
                continue
            if abs(rotation[2, 2] - 1.0) > _UPRIGHT_TOLERANCE:
                name = query.inspector().GetName(geometry_id)
                raise ValueError(f"geometry {name!r}: only upright boxes can be sliced by a planar lidar")
            corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * half[:2]
            world = centre[:2] + corners @ rotation[:2, :2].T
            segments.extend(np.hstack([world, np.roll(world, -1, axis=0)]))
        return PlaneSlice(
            circles=circles.reshape(-1, 3),
            segments=np.asarray(segments, dtype=float).reshape(-1, 4),
        )
