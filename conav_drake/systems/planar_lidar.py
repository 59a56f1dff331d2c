"""PlanarLidar: a 2D scanner at a plant frame, scanning the scene's geometry at its height.

Each period it slices the SceneGraph's proximity geometry at the lidar frame's height
(`SceneSlicer`), casts the beams of its `LidarModel` with the shared ray caster (its one-sensor
form, `cast_rays_culled`) and applies the model's error layer (noise, dropouts, mixed pixels).
Ranges are held between scans (a real scanner publishes at a fixed rate), so downstream systems
see a zero-order hold.

Ports
- input  `geometry_query`: SceneGraph's query object
- input  `body_poses`: the plant's body poses (to place the lidar frame)
- output `ranges` (K,): the last scan, metres, max range where nothing returned
- output `lidar_pose` (3,): (x, y, yaw) of the lidar frame in the world at that scan
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import LeafSystem

from conav_drake.perception.lidar import LidarModel
from conav_drake.perception.raycast import cast_rays_culled
from conav_drake.robot import planar_pose
from conav_drake.systems.rng_state import load_rng, rng_to_vector
from conav_drake.systems.scene_slice import SceneSlicer, collision_geometries_of
from conav_drake.systems.timing import timed


class PlanarLidar(LeafSystem):
    def __init__(
        self,
        plant: MultibodyPlant,
        scene_graph_inspector,
        lidar_frame: Frame,
        model: LidarModel | None = None,
        period_s: float = 0.1,
        seed: int = 0,
        noisy: bool = True,
        excluded_bodies=(),
    ):
        super().__init__()
        if period_s <= 0:
            raise ValueError(f"period_s: must be > 0, got {period_s}")
        self._model = model or LidarModel()
        self._angles = self._model.angles
        self._noisy = noisy
        self._body_index = lidar_frame.body().index()
        self._X_BL = lidar_frame.GetFixedPoseInBodyFrame()
        excluded = collision_geometries_of(plant, excluded_bodies)
        self._slicer = SceneSlicer(scene_graph_inspector, excluded)
        beams = len(self._angles)

        self._geometry_query_input = self.DeclareAbstractInputPort("geometry_query", AbstractValue.Make(QueryObject()))
        self._body_poses_input = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._ranges = self.DeclareDiscreteState(np.full(beams, self._model.range_max_m))
        self._pose = self.DeclareDiscreteState(3)
        # The noise RNG's state is numeric (rng_state): Drake deep-copies abstract state per update.
        self._rng = self.DeclareDiscreteState(rng_to_vector(np.random.default_rng(seed)))
        self._scratch_rng = np.random.default_rng(seed)  # a calculator: loaded from the context each scan
        # A discrete update: at one instant Drake applies the unrestricted updates first (among
        # them the crowd's pose sample), so a scan at t sees the people and the plant at t.
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._scan)
        self.DeclareForcedDiscreteUpdateEvent(self._scan)  # ExecuteForcedEvents: scan now
        self.DeclareStateOutputPort("ranges", self._ranges)
        self.DeclareStateOutputPort("lidar_pose", self._pose)

    @property
    def angles(self) -> np.ndarray:
        """Beam angles (K,) in the lidar frame."""
        return self._angles

    @property
    def model(self) -> LidarModel:
        return self._model

    def lidar_pose_in_world(self, context) -> RigidTransform:
        body_poses = self._body_poses_input.Eval(context)
        return body_poses[int(self._body_index)] @ self._X_BL

    @timed
    def _scan(self, context, discrete_state) -> None:
        query = self._geometry_query_input.Eval(context)
        X_WL = self.lidar_pose_in_world(context)
        pose = planar_pose(X_WL)  # (x, y, yaw) in the scan plane
        section = self._slicer.slice(query, X_WL.translation()[2])
        # One sensor: the culled caster tests each circle only against the beams near it (the
        # same ranges as cast_rays, bit for bit, at a fraction of the dense K x M test).
        ranges = cast_rays_culled(
            pose[:2], pose[2], self._angles, section.circles, section.segments,
            range_min=self._model.range_min_m, max_range=self._model.range_max_m,
        )
        if self._noisy:
            stored = discrete_state.get_mutable_vector(self._rng)
            rng = load_rng(stored.get_value(), self._scratch_rng)
            ranges = self._model.corrupt(ranges, rng)
            stored.set_value(rng_to_vector(rng))
        discrete_state.get_mutable_vector(self._ranges).SetFromVector(ranges)
        discrete_state.get_mutable_vector(self._pose).SetFromVector(pose)


__all__ = ["PlanarLidar"]
