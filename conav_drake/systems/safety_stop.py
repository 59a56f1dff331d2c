"""SafetyStop: the paper's Fig. 8 stop, a thin wrapper over conav_drake.control.safety_stop.

Every period_s (the control tick, or a divisor of it to brake between ticks) it computes the
estimated handle-to-patient distance d_pr from the robot's pose (the handle is fixed in {R}) and
the patient estimate, and the rate at which the base (its velocity, or the command it is turning
to) makes it grow, advances the stop state machine (stop beyond 0.25 m, or before it with the
config's look-ahead; resume with hysteresis) and holds the gated command.

Ports
- input  `velocity_command` (2,)
- input  `robot_state` (4,): x, y, vx, vy
- input  `robot_yaw` (1,)
- input  `patient_estimate` (4,): hands x, y, vx, vy; NaN position when there is no estimate
- output `velocity_command` (2,): zero while stopped
- output `stopped` (1,): 1 while stopped
- output `contact_distance` (1,): the estimated d_pr at the last tick (inf without an estimate)
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from conav_drake.control.safety_stop import SafetyStop as StopLogic
from conav_drake.control.safety_stop import SafetyStopConfig, growth_rates
from conav_drake.platform import HANDLE_IN_BASE
from conav_drake.systems.patient_estimate import patient_position
from conav_drake.systems.timing import timed
from conav_drake.world.world import rotate


class SafetyStop(LeafSystem):
    def __init__(self, config: SafetyStopConfig, period_s: float, offset_s: float = 0.0):
        super().__init__()
        if period_s <= 0:
            raise ValueError(f"period_s: must be > 0, got {period_s}")
        self._velocity_command_input = self.DeclareVectorInputPort("velocity_command", 2)
        self._robot_state_input = self.DeclareVectorInputPort("robot_state", 4)
        self._robot_yaw_input = self.DeclareVectorInputPort("robot_yaw", 1)
        self._patient_estimate_input = self.DeclareVectorInputPort("patient_estimate", 4)
        # The state machine's memory is numeric context state: [stopped, ticks in contact].
        self._logic = StopLogic(config, batch_size=1)
        self._memory = self.DeclareDiscreteState(2)
        self._command = self.DeclareDiscreteState(2)
        self._stopped = self.DeclareDiscreteState(1)
        self._distance = self.DeclareDiscreteState(np.array([math.inf]))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, offset_s, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)  # ExecuteForcedEvents: decide now
        self.DeclareStateOutputPort("velocity_command", self._command)
        self.DeclareStateOutputPort("stopped", self._stopped)
        self.DeclareStateOutputPort("contact_distance", self._distance)

    def contact_distance(self, context) -> float:
        """d_pr from the robot's pose and the patient estimate (inf when there is none)."""
        return self._contact(context)[0]

    def _contact(self, context, command: np.ndarray | None = None) -> tuple[float, float]:
        """d_pr and how fast the base makes it grow with the patient standing: the larger of the rates
        at the base's measured velocity and at the incoming command, which the measured velocity lags
        by the base's time constant (0 without an estimate). The handle moves with the base's linear
        velocity (a turning base adds w x r; our policies do not turn it)."""
        robot = self._robot_state_input.Eval(context)
        yaw = float(self._robot_yaw_input.Eval(context)[0])
        if not (np.all(np.isfinite(robot)) and math.isfinite(yaw)):
            # Without the robot's pose d_pr is unknown, and "no estimate" would only stop the base.
            raise ValueError(f"SafetyStop: robot_state and robot_yaw must be finite, got {robot.tolist()}, {yaw}")
        hands = patient_position(self._patient_estimate_input.Eval(context))
        if hands is None:
            return math.inf, 0.0
        offset = robot[:2] + rotate(np.array([yaw]), np.asarray(HANDLE_IN_BASE[:2]))[0] - hands
        if command is None:
            command = self._velocity_command_input.Eval(context)
        rates = growth_rates(np.stack([offset, offset]), np.stack([robot[2:4], command]))
        return float(np.linalg.norm(offset)), float(rates.max())

    @timed
    def _tick(self, context, state) -> None:
        logic = self._logic
        memory = state.get_mutable_discrete_state(self._memory)
        logic.set_memory(memory.get_value())
        command = self._velocity_command_input.Eval(context)
        distance, growth = self._contact(context, command)
        decision = logic.step(np.array([distance]), command[None], np.array([growth]))
        state.get_mutable_discrete_state(self._command).set_value(decision.commands[0])
        state.get_mutable_discrete_state(self._stopped).set_value([float(decision.stopped[0])])
        state.get_mutable_discrete_state(self._distance).set_value([distance])
        memory.set_value(logic.memory()[0])
