"""GaitEkf: the patient's position and gait velocity from leg detections (paper Sec. 4.1).

A thin wrapper over `conav_drake.perception.patient.PatientTracker` (leg pairing, patient
selection, identity-keeping association) and its gait EKF. Each scan it takes the detections, the
robot's odometry since the last scan (from the base state) and steps the tracker, whose state lives
in the context. The estimate is reported in the world frame for the policy, the safety filter and
the stop:

- position: the patient's hands, estimated as the tracked leg midpoint (the pelvis) plus the
  patient's reach (platform.PATIENT_REACH_M) towards the handle, along the robot's heading;
- velocity: the EKF's gait velocity, rotated from {R} into the world.

Ports
- input  `detections` (3 M,): from the LegDetector
- input  `base_state` (6,): the base's [x, y, yaw, vx, vy, w]
- output `patient_estimate` (4,): hands x, y and gait velocity vx, vy (world); NaN position and
  zero velocity while there is no patient track ("no patient", never an invented one)
- output `status` (2,): [track status (0 none, 1 tracking, 2 coasting), trace of the velocity covariance]
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from conav_drake import platform
from conav_drake.perception.patient import PatientTracker, PatientTrackerConfig
from conav_drake.systems.timing import timed
from conav_drake.world.world import rotate

STATUS_CODES = {"no patient": 0.0, "tracking": 1.0, "coasting": 2.0}


class GaitEkf(LeafSystem):
    def __init__(self, period_s: float, offset_s: float = 0.0, config: PatientTrackerConfig | None = None, max_legs: int = 16):
        super().__init__()
        if period_s <= 0:
            raise ValueError(f"period_s: must be > 0, got {period_s}")
        self._period = period_s
        self.DeclareVectorInputPort("detections", 3 * max_legs)
        self.DeclareVectorInputPort("base_state", 6)
        self._tracker = self.DeclareAbstractState(AbstractValue.Make(PatientTracker(config or PatientTrackerConfig())))
        self._estimate = self.DeclareDiscreteState(np.array([np.nan, np.nan, 0.0, 0.0]))
        self._status = self.DeclareDiscreteState(np.array([0.0, np.inf]))
        # The base pose at the last scan, for the odometry increment (NaN: no scan yet).
        self._last_pose = self.DeclareDiscreteState(np.full(3, np.nan))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, offset_s, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)  # ExecuteForcedEvents: update now
        self.DeclareStateOutputPort("patient_estimate", self._estimate)
        self.DeclareStateOutputPort("status", self._status)

    @timed
    def _tick(self, context, state) -> None:
        tracker: PatientTracker = state.get_mutable_abstract_state(int(self._tracker)).get_value()
        slots = self.get_input_port(0).Eval(context).reshape(-1, 3)
        valid = np.all(np.isfinite(slots), axis=1)
        base = self.get_input_port(1).Eval(context)
        pose = base[:3]
        last = state.get_mutable_discrete_state(self._last_pose)
        if np.all(np.isfinite(last.get_value())):
            previous = last.get_value()
            delta = rotate(np.array([-previous[2]]), pose[:2] - previous[:2])[0]
            odometry = (delta[0], delta[1], math.remainder(pose[2] - previous[2], 2 * math.pi))
        else:
            odometry = (0.0, 0.0, 0.0)
        last.set_value(pose)
        estimate = tracker.step(slots[valid, :2], slots[valid, 2], self._period, odometry)
        if estimate.has_patient:
            hands_in_robot = estimate.position + np.array([platform.PATIENT_REACH_M, 0.0])
            hands = pose[:2] + rotate(np.array([pose[2]]), hands_in_robot)[0]
            velocity = rotate(np.array([pose[2]]), estimate.velocity)[0]
            spread = float(np.trace(estimate.covariance[2:, 2:]))
        else:
            hands, velocity, spread = np.full(2, np.nan), np.zeros(2), math.inf
        state.get_mutable_discrete_state(self._estimate).set_value([*hands, *velocity])
        state.get_mutable_discrete_state(self._status).set_value([STATUS_CODES[estimate.status], spread])
