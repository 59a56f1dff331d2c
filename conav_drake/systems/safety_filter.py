"""SafetyFilter: projects the policy's velocity onto the collision and contact constraints (OSQP).

A thin wrapper over `conav_drake.control.safety_filter.SafetyFilter`: each control tick it builds
the filter's `CoNavState` from its ports (robot, crowd, the patient estimate) and the episode's
static map, solves, and holds the result. The OSQP problems are set up once and kept on the
system, as a solver cache: warm starts carry from tick to tick, also across contexts (each
tick's answer depends only on the ports, up to OSQP's tolerance).

Ports
- input  `policy_command` (2,): the policy's velocity
- input  `robot_state` (4,): x, y, vx, vy
- input  `robot_yaw` (1,)
- input  `human_states` (4 N,): the crowd
- input  `patient_estimate` (4,): hands x, y, vx, vy; NaN position when there is no estimate
- output `velocity_command` (2,): the filtered velocity
- output `intervened` (1,): 1 when the filter changed the command at the last tick
- output `deviation` (1,): |u - u_policy| at the last tick, m/s
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from conav_drake.control.safety_filter import SafetyFilter as OsqpSafetyFilter
from conav_drake.control.safety_filter import SafetyFilterConfig
from conav_drake.control.state import CoNavState
from conav_drake.systems.patient_estimate import patient_position
from conav_drake.systems.timing import timed


class SafetyFilter(LeafSystem):
    def __init__(
        self,
        config: SafetyFilterConfig,
        robot_radius: float,
        human_radii: np.ndarray,
        human_present: np.ndarray,
        obstacle_segments: np.ndarray,
        offset_s: float = 0.0,
    ):
        super().__init__()
        self._config = config
        self._robot_radius = float(robot_radius)
        self._radii = np.asarray(human_radii, dtype=float)
        self._present = np.asarray(human_present, dtype=bool)
        self._segments = np.asarray(obstacle_segments, dtype=float).reshape(-1, 2, 2)
        humans = len(self._radii)
        self._policy_command_input = self.DeclareVectorInputPort("policy_command", 2)
        self._robot_state_input = self.DeclareVectorInputPort("robot_state", 4)
        self._robot_yaw_input = self.DeclareVectorInputPort("robot_yaw", 1)
        self._human_states_input = self.DeclareVectorInputPort("human_states", 4 * humans)
        self._patient_estimate_input = self.DeclareVectorInputPort("patient_estimate", 4)
        # The OSQP workspace is set up once and kept on the system: it is a solver cache (warm
        # start), not state; every tick's result depends only on the ports (up to OSQP's tolerance).
        self._solver = OsqpSafetyFilter(config)
        self._command = self.DeclareDiscreteState(2)
        self._intervened = self.DeclareDiscreteState(1)
        self._deviation = self.DeclareDiscreteState(1)
        self._solve_time = self.DeclareDiscreteState(1)
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.dt_s, offset_s, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)  # ExecuteForcedEvents: filter now
        self.DeclareStateOutputPort("velocity_command", self._command)
        self.DeclareStateOutputPort("intervened", self._intervened)
        self.DeclareStateOutputPort("deviation", self._deviation)

    def solve_time_s(self, context) -> float:
        return float(context.get_discrete_state(self._solve_time).get_value()[0])

    def state_from_ports(self, context) -> CoNavState:
        robot = self._robot_state_input.Eval(context)
        humans = self._human_states_input.Eval(context).reshape(-1, 4)
        patient = self._patient_estimate_input.Eval(context)
        position = patient_position(patient)
        return CoNavState(
            robot_position=robot[:2],
            robot_heading=float(self._robot_yaw_input.Eval(context)[0]),
            robot_radius=self._robot_radius,
            human_positions=humans[:, :2],
            human_velocities=humans[:, 2:],
            human_radii=self._radii,
            human_mask=self._present,
            obstacle_segments=self._segments,
            patient_position=position,
            patient_velocity=patient[2:] if position is not None else np.zeros(2),
            robot_velocity=robot[2:],
        )

    @timed
    def _tick(self, context, state) -> None:
        result = self._solver.filter(self.state_from_ports(context), self._policy_command_input.Eval(context))
        state.get_mutable_discrete_state(self._command).set_value(result.u)
        state.get_mutable_discrete_state(self._intervened).set_value([float(result.intervened)])
        state.get_mutable_discrete_state(self._deviation).set_value([result.deviation_mps])
        state.get_mutable_discrete_state(self._solve_time).set_value([result.solve_time_s])
