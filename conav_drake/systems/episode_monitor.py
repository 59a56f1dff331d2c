"""EpisodeMonitor: scores the Drake episode exactly as the fast world does and ends it.

Every control tick it computes the reward's distances with the fast world's own
`reward_distances` (robot disc to humans, handle to hands, robot to static obstacles, robot to
goal), the paper's reward (Eq. 5/6) and the outcome (`episode_outcome`), and accumulates the same
episode metrics as the fast world. Once the outcome is no longer "running" it stays fixed;
`simulator_monitor` returns a function for `Simulator.set_monitor` that stops the simulation then.

Ports
- input  `robot_state` (4,): robot x, y, vx, vy (world)
- input  `human_states` (4 N,): from the CrowdGenerator
- input  `body_poses`: the plant's body poses (handle and hands)
- output `outcome` (1,): the outcome code (conav_drake.world.reward.OUTCOME_NAMES)
- output `reward` (1,): the reward of the last tick
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import EventStatus, LeafSystem

from conav_drake.robot import PatientModel, RobotModel
from conav_drake.world.reward import OUTCOME_NAMES, RUNNING, episode_outcome, paper_reward
from conav_drake.world.world import INTIMATE_DISTANCE_M, CoNavWorld, reward_distances


class EpisodeMonitor(LeafSystem):
    def __init__(self, world: CoNavWorld, robot: RobotModel, patient: PatientModel):
        super().__init__()
        if world.num_envs != 1:
            raise ValueError(f"world: one episode at a time, got num_envs={world.num_envs}")
        config = world.config
        self._config = config
        self._dt = config.dt_s
        self._goal = world.robot_goal.copy()
        self._radius = world.human_radius.copy()
        self._present = world.human_present.copy()
        self._obstacles = (world.polygons, world.edges) if world.layout.has_obstacles else None
        self._handle = (robot.handle_frame.body().index(), robot.handle_frame.GetFixedPoseInBodyFrame())
        self._hands = (patient.hands_frame.body().index(), patient.hands_frame.GetFixedPoseInBodyFrame())
        humans = config.humans

        self._robot_state_input = self.DeclareVectorInputPort("robot_state", 4)
        self._human_states_input = self.DeclareVectorInputPort("human_states", 4 * humans)
        self._body_poses_input = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._outcome = self.DeclareDiscreteState(1)
        self._reward = self.DeclareDiscreteState(1)
        start_distance = float(np.linalg.norm(world.robot_goal[0] - world.robot_position[0]))
        self._metrics = self.DeclareDiscreteState(np.array([0.0, np.inf, 0.0, 0.0, start_distance]))
        self._last_position = self.DeclareDiscreteState(world.robot_position[0].copy())
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._dt, self._dt, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)  # ExecuteForcedEvents: tick now
        self.DeclareStateOutputPort("outcome", self._outcome)
        self.DeclareStateOutputPort("reward", self._reward)

    def distances(self, context) -> dict[str, float]:
        """The reward's distances now (d_min, d_pr, d_o, d_goal)."""
        robot = self._robot_state_input.Eval(context)
        humans = self._human_states_input.Eval(context).reshape(-1, 4)
        poses = self._body_poses_input.Eval(context)
        handle = (poses[int(self._handle[0])] @ self._handle[1]).translation()[:2]
        hands = (poses[int(self._hands[0])] @ self._hands[1]).translation()[:2]
        d = reward_distances(
            robot[None, :2], self._config.robot.radius_m, humans[None, :, :2], self._radius, self._present,
            handle[None], hands[None], self._goal, self._obstacles,
        )
        return {key: float(value[0]) for key, value in d.items()}

    def _tick(self, context, state) -> None:
        outcome = state.get_mutable_discrete_state(self._outcome)
        if int(outcome.get_value()[0]) != RUNNING:
            return  # the episode is over; its outcome and metrics stay as they ended
        config = self._config
        d = {key: np.array([value]) for key, value in self.distances(context).items()}
        metrics = state.get_mutable_discrete_state(self._metrics)
        steps, min_distance, intimate, path, previous_goal = metrics.get_value()
        steps += 1
        position = self._robot_state_input.Eval(context)[:2]
        last = state.get_mutable_discrete_state(self._last_position)
        path += float(np.linalg.norm(position - last.get_value()))
        last.set_value(position)
        tolerance = config.robot.goal_tolerance_m
        reward = paper_reward(config.reward, d["d_min"], d["d_pr"], d["d_o"], d["d_goal"], np.array([previous_goal]), tolerance)
        code = episode_outcome(config.reward, d["d_min"], d["d_pr"], d["d_o"], d["d_goal"], tolerance, np.array([steps]), config.max_steps)
        metrics.set_value([
            steps,
            min(min_distance, float(d["d_min"][0])),
            intimate + float(d["d_min"][0] < INTIMATE_DISTANCE_M),
            path,
            float(d["d_goal"][0]),
        ])
        outcome.set_value([float(code[0])])
        state.get_mutable_discrete_state(self._reward).set_value([float(reward[0])])

    def outcome_name(self, context) -> str:
        return OUTCOME_NAMES[int(context.get_discrete_state(self._outcome).get_value()[0])]

    def metrics(self, context) -> dict:
        """The episode's outcome and metrics, with the fast world's names."""
        steps, min_distance, intimate, path, _ = context.get_discrete_state(self._metrics).get_value()
        return {
            "outcome": self.outcome_name(context),
            "steps": int(steps),
            "nav_time_s": float(steps * self._dt),
            "min_human_distance_m": float(min_distance),
            "intimate_share": float(intimate / max(steps, 1.0)),
            "path_length_m": float(path),
        }

    def simulator_monitor(self):
        """A monitor for `Simulator.set_monitor`: terminates once the outcome is decided."""

        outcome = self._outcome

        def monitor(root_context):
            # Called after every simulator step: the cheap numeric check first.
            context = self.GetMyContextFromRoot(root_context)
            if context.get_discrete_state(outcome).get_value()[0] != RUNNING:
                return EventStatus.ReachedTermination(self, f"episode ended: {self.outcome_name(context)}")
            return EventStatus.Succeeded()

        return monitor

