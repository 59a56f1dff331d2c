"""Static obstacles of a fast-world episode as Drake plant geometry.

The fast world stores obstacles as polygons (conav_drake.world.geometry.Polygons): 2 vertices
are a wall segment, 4 a box, more a regular polygon circumscribing a disc (people standing or
sitting). In the plant they become world-welded geometry with collision and visual roles: walls
as 2 m high, 4 cm thick boxes centred on the segment, boxes as 1 m high boxes, discs as 1.2 m
cylinders of the disc's radius (the polygon circumscribes it, so the fast world's obstacle is at
most r (1/cos(pi/n) - 1), 8 % of r for octagons, larger than the one the lidars see).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant

WALL_HEIGHT_M = 2.0
WALL_THICKNESS_M = 0.04
FURNITURE_HEIGHT_M = 1.0
PERSON_HEIGHT_M = 1.2
_GREY = np.array([0.75, 0.75, 0.72, 1.0])
_TAN = np.array([0.7, 0.6, 0.45, 1.0])


def obstacle_shapes(vertices: np.ndarray, vertex_count: np.ndarray) -> list[tuple[str, object, RigidTransform]]:
    """(kind, shape, pose) for one episode's polygons (P, V, 2) with counts (P,)."""
    shapes = []
    for polygon, count in zip(vertices, vertex_count):
        if count == 0:
            continue
        points = polygon[:count]
        if count == 2:
            start, end = points
            length = float(np.linalg.norm(end - start))
            yaw = math.atan2(*(end - start)[::-1])
            pose = RigidTransform(RotationMatrix.MakeZRotation(yaw), [*(start + end) / 2, WALL_HEIGHT_M / 2])
            shapes.append(("wall", Box(length, WALL_THICKNESS_M, WALL_HEIGHT_M), pose))
        elif count == 4:
            centre = points.mean(axis=0)
            first, second = points[1] - points[0], points[2] - points[1]
            yaw = math.atan2(first[1], first[0])
            box = Box(float(np.linalg.norm(first)), float(np.linalg.norm(second)), FURNITURE_HEIGHT_M)
            shapes.append(("furniture", box, RigidTransform(RotationMatrix.MakeZRotation(yaw), [*centre, FURNITURE_HEIGHT_M / 2])))
        else:
            centre = points.mean(axis=0)
            radius = float(np.linalg.norm(points[0] - centre)) * math.cos(math.pi / count)
            shapes.append(("person", Cylinder(radius, PERSON_HEIGHT_M), RigidTransform([*centre, PERSON_HEIGHT_M / 2])))
    return shapes


def add_static_obstacles(plant: MultibodyPlant, vertices: np.ndarray, vertex_count: np.ndarray) -> int:
    """Welds one episode's obstacles to the world of an unfinalized plant; returns how many."""
    shapes = obstacle_shapes(vertices, vertex_count)
    for i, (kind, shape, pose) in enumerate(shapes):
        name = f"obstacle_{i}_{kind}"
        plant.RegisterCollisionGeometry(plant.world_body(), pose, shape, name + "_collision", CoulombFriction())
        plant.RegisterVisualGeometry(plant.world_body(), pose, shape, name + "_visual", _TAN if kind != "wall" else _GREY)
    return len(shapes)
