"""CrowdGenerator: the fast world's crowd moving pedestrians through the Drake scene.

The crowd model is the fast world's own (`CoNavWorld.crowd_velocities`, ORCA or social force,
with its goal changes), run on a one-episode world loaded from this system's (numeric) state. Every
control tick (dt, 0.25 s) it integrates the last velocities (paper Eq. 8), draws new goals where
the world would, reads the robot and the patient from the input ports (they matter when humans
react to the robot) and picks the next velocities. Between ticks a pedestrian moves at its
constant velocity, so its geometry glides instead of jumping.

Each pedestrian is SceneGraph geometry (not plant bodies): a torso cylinder of the human's radius
above the legs and, by default, two legs (r = 0.06 m) that swing with the perception gait model, so
the lidars see legs at calf height as they would see real people. The geometry has the proximity
role for the lidars' scene slice but is filtered out of contact: outcomes are decided by the
EpisodeMonitor from distances, as in the fast world.

Ports
- input  `robot_state` (4,): robot x, y, vx, vy in the world
- input  `patient_state` (4,): the patient's hands x, y, vx, vy
- output `human_states` (4 N,): per human x, y, vx, vy at the current time (absent humans: 0)
- output `human_poses`: FramePoseVector for SceneGraph's pose port of this system's source
"""

from __future__ import annotations

import copy
from typing import Literal

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    CollisionFilterDeclaration,
    Cylinder,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    GeometrySet,
    IllustrationProperties,
    MakePhongIllustrationProperties,
    PerceptionProperties,
    ProximityProperties,
    Rgba,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import LeafSystem

from conav_drake import platform
from conav_drake.perception.synthetic import gait_leg_offsets
from conav_drake.systems.rng_state import load_rng, rng_to_vector
from conav_drake.world.world import CoNavWorld

HUMAN_HEIGHT_M = 1.75
LEG_TOP_M = 0.80
STEP_LENGTH_M = 0.65  # a typical adult step; sets the legs' phase from the distance walked
_HIDDEN = RigidTransform([0.0, 0.0, -50.0])  # where absent humans' geometry waits


class CrowdGenerator(LeafSystem):
    def __init__(
        self,
        world: CoNavWorld,
        scene_graph: SceneGraph,
        plant=None,
        geometry: Literal["legs", "cylinder"] = "legs",
        pose_period_s: float = 0.05,
    ):
        super().__init__()
        if world.num_envs != 1:
            raise ValueError(f"world: the Drake diagram runs one episode at a time, got num_envs={world.num_envs}")
        if not pose_period_s > 0:
            raise ValueError(f"pose_period_s: must be > 0, got {pose_period_s}")
        if geometry not in ("legs", "cylinder"):
            raise ValueError(f"geometry: must be 'legs' or 'cylinder', got {geometry!r}")
        self._dt = world.config.dt_s
        self._legs = geometry == "legs"
        self._humans = world.config.humans
        self._present = world.human_present[0].copy()
        self._radius = world.human_radius[0].copy()
        self._source_id = scene_graph.RegisterSource("crowd")
        self._frames = self._register_geometry(scene_graph, plant)
        self._scratch_pose = RigidTransform()

        self._robot_state_input = self.DeclareVectorInputPort("robot_state", 4)
        self._patient_state_input = self.DeclareVectorInputPort("patient_state", 4)
        # The crowd's mutable state is numeric context state; the world object is only the
        # calculator it is loaded into (so context copies stay cheap and independent).
        self._scratch = copy.deepcopy(world)
        n = self._humans
        initial = np.concatenate([world.human_position[0].ravel(), world.human_velocity[0].ravel(),
                                  world.human_goal[0].ravel(), world.steps[:1].astype(float)])
        self._crowd = self.DeclareDiscreteState(initial)
        # The goal-draw RNG's state is numeric (rng_state): Drake deep-copies abstract state per update.
        self._rng = self.DeclareDiscreteState(rng_to_vector(world.rng))
        self._scratch_rng = copy.deepcopy(world.rng)  # a calculator: loaded from the context each tick
        # Last tick: time, and per human the distance walked (sets the gait phase).
        self._tick_time = self.DeclareDiscreteState(1)
        self._walked = self.DeclareDiscreteState(n)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._dt, 0.0, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)  # ExecuteForcedEvents: tick now
        self.DeclareVectorOutputPort("human_states", 4 * n, self._calc_states)
        # SceneGraph pulls poses at every plant step; sampling them at pose_period_s (20 Hz, faster
        # than the lidars) keeps that cached instead of recomputing 3 N transforms every 10 ms.
        self._pose_time = self.DeclareDiscreteState(1)
        # Unrestricted, so at a scan's instant it comes before the lidars' discrete updates.
        self.DeclarePeriodicUnrestrictedUpdateEvent(pose_period_s, 0.0, self._sample_pose_time)
        self.DeclareAbstractOutputPort(
            "human_poses",
            lambda: AbstractValue.Make(FramePoseVector()),
            self._calc_poses,
            prerequisites_of_calc={self.xd_ticket()},
        )

    def _unpack(self, vector: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        n = self._humans
        return (vector[: 2 * n].reshape(n, 2), vector[2 * n : 4 * n].reshape(n, 2),
                vector[4 * n : 6 * n].reshape(n, 2), int(vector[6 * n]))

    def _load(self, crowd: np.ndarray, rng) -> CoNavWorld:
        world = self._scratch
        position, velocity, goal, steps = self._unpack(crowd)
        world.human_position[0], world.human_velocity[0], world.human_goal[0] = position, velocity, goal
        world.steps[0] = steps
        world.rng = rng
        return world

    @property
    def source_id(self):
        return self._source_id

    @property
    def human_radii(self) -> np.ndarray:
        return self._radius.copy()

    @property
    def human_present(self) -> np.ndarray:
        return self._present.copy()

    def world(self, context) -> CoNavWorld:
        """The fast world loaded with this context's crowd (a scratch object: read it at once)."""
        rng = load_rng(context.get_discrete_state(self._rng).get_value())
        return self._load(context.get_discrete_state(self._crowd).get_value(), rng)

    # --------------------------------------------------------------------------- geometry
    def _register_geometry(self, scene_graph: SceneGraph, plant) -> list[tuple]:
        frames = []
        illustration = MakePhongIllustrationProperties(np.array([0.35, 0.55, 0.35, 1.0]))
        for i in range(self._humans):
            body = scene_graph.RegisterFrame(self._source_id, GeometryFrame(f"human_{i}"))
            torso_length = HUMAN_HEIGHT_M - (LEG_TOP_M if self._legs else 0.0)
            torso = Cylinder(float(self._radius[i]), torso_length)
            self._add(scene_graph, body, torso, f"human_{i}_torso", RigidTransform([0, 0, HUMAN_HEIGHT_M - torso_length / 2]), illustration)
            legs = []
            if self._legs:
                for side in ("left", "right"):
                    leg = scene_graph.RegisterFrame(self._source_id, GeometryFrame(f"human_{i}_{side}_leg"))
                    shape = Cylinder(platform.PATIENT_LEG_RADIUS_M, LEG_TOP_M)
                    self._add(scene_graph, leg, shape, f"human_{i}_{side}_leg", RigidTransform([0, 0, LEG_TOP_M / 2]), illustration)
                    legs.append(leg)
            frames.append((body, *legs))
        crowd = GeometrySet([frame for group in frames for frame in group])
        declaration = CollisionFilterDeclaration().ExcludeWithin(crowd)
        if plant is not None:
            bodies = [plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies())]
            declaration.ExcludeBetween(crowd, plant.CollectRegisteredGeometries(bodies))
        scene_graph.collision_filter_manager().Apply(declaration)
        return frames

    def _add(self, scene_graph, frame, shape, name, pose, illustration: IllustrationProperties) -> None:
        geometry = scene_graph.RegisterGeometry(self._source_id, frame, GeometryInstance(pose, shape, name))
        scene_graph.AssignRole(self._source_id, geometry, ProximityProperties())
        scene_graph.AssignRole(self._source_id, geometry, illustration)
        perception = PerceptionProperties()
        perception.AddProperty("phong", "diffuse", Rgba(0.35, 0.55, 0.35, 1.0))
        scene_graph.AssignRole(self._source_id, geometry, perception)

    # ------------------------------------------------------------------------------ update
    def _tick(self, context, state) -> None:
        stored_rng = state.get_mutable_discrete_state(self._rng)
        rng = load_rng(stored_rng.get_value(), self._scratch_rng)
        crowd = state.get_mutable_discrete_state(self._crowd)
        world = self._load(crowd.get_value(), rng)
        dt = self._dt
        walked = state.get_mutable_discrete_state(self._walked)
        if context.get_time() > 0.5 * dt:  # not on the first tick: nothing has moved yet
            walked.set_value(walked.get_value() + np.linalg.norm(world.human_velocity[0], axis=-1) * dt)
            world.human_position = world.human_position + dt * world.human_velocity
            world.steps += 1
            world.update_human_goals()
        robot = self._robot_state_input.Eval(context)
        patient = self._patient_state_input.Eval(context)
        world.robot_position[0], world.robot_velocity[0] = robot[:2], robot[2:]
        world.patient_position[0], world.patient_velocity[0] = patient[:2], patient[2:]
        world.human_velocity = world.crowd_velocities()
        crowd.set_value(np.concatenate([world.human_position[0].ravel(), world.human_velocity[0].ravel(),
                                        world.human_goal[0].ravel(), world.steps[:1].astype(float)]))
        state.get_mutable_discrete_state(self._tick_time).set_value([context.get_time()])
        stored_rng.set_value(rng_to_vector(world.rng))

    def _sample_pose_time(self, context, state) -> None:
        state.get_mutable_discrete_state(self._pose_time).SetFromVector([context.get_time()])

    def _now(self, context, time: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (N, 2), velocities (N, 2) and walked distances (N,) at `time` (default: now)."""
        position, velocity, _, _ = self._unpack(context.get_discrete_state(self._crowd).get_value())
        time = context.get_time() if time is None else time
        elapsed = time - context.get_discrete_state(self._tick_time).get_value()[0]
        walked = context.get_discrete_state(self._walked).get_value() + elapsed * np.linalg.norm(velocity, axis=-1)
        return position + elapsed * velocity, velocity, walked

    def _calc_states(self, context, output) -> None:
        position, velocity, _ = self._now(context)
        states = np.where(self._present[:, None], np.hstack([position, velocity]), 0.0)
        output.SetFromVector(states.reshape(-1))

    def _calc_poses(self, context, output) -> None:
        position, velocity, walked = self._now(context, context.get_discrete_state(self._pose_time).get_value()[0])
        poses = output.get_mutable_value()
        poses.clear()
        speed = np.linalg.norm(velocity, axis=-1)
        heading = np.arctan2(velocity[:, 1], velocity[:, 0])
        offsets = gait_leg_offsets(walked / STEP_LENGTH_M, np.where(speed > 0.05, STEP_LENGTH_M, 0.0))
        # All humans' legs at once (the same elementwise operations as one human at a time, so the
        # same bits); SceneGraph pulls this at every pose sample.
        forward = np.stack([np.cos(heading), np.sin(heading)], axis=-1)  # (N, 2)
        left = np.stack([-forward[:, 1], forward[:, 0]], axis=-1)
        # The leg offset at the hip scales down to where the lidar cuts the leg.
        along = offsets * (1.0 - platform.LIDAR_HEIGHT_M / platform.PATIENT_HIP_HEIGHT_M)  # (N, 2)
        xyz = np.zeros((len(self._frames), 3, 3))
        xyz[:, 0, :2] = position
        for j, sign in enumerate((1.0, -1.0)):
            side = platform.PATIENT_HIP_HALF_WIDTH_M * sign
            xyz[:, 1 + j, :2] = position + along[:, j, None] * forward + side * left
        for i, frames in enumerate(self._frames):
            if not self._present[i]:
                for frame in frames:
                    poses.set_value(frame, _HIDDEN)
                continue
            for k, frame in enumerate(frames):
                # set_value copies the pose: one scratch transform, moved, is 4x cheaper than a new one.
                self._scratch_pose.set_translation(xyz[i, k])
                poses.set_value(frame, self._scratch_pose)
