"""GaitEkf: the patient's position and gait velocity from leg detections (paper Sec. 4.1).

A thin wrapper over `conav_drake.perception.patient.PatientTracker` (leg pairing, patient
selection, identity-keeping association) and its gait EKF. Each scan it takes the detections, the
robot's odometry since the last scan (from the base state) and steps the tracker, whose state lives
in the context. The estimate is reported in the world frame for the policy, the safety filter and
the stop:

- position: the patient's hands, estimated as the tracked leg midpoint (the pelvis) plus the
  patient's reach (platform.PATIENT_REACH_M) towards the handle, along the robot's heading;
- velocity: the EKF's gait velocity, rotated from {R} into the world;
- with `conservative_position` (default off), for the contact constraints: of that position and
  this scan's measured one (the two legs it fused: their midpoint plus the reach), the one farther
  from the handle. At a pause onset the EKF's constant-velocity model carries the estimate on
  towards the handle for a few scans, while the measurement stops with the patient (the one
  output also feeds the policy, whose gait velocity this leaves as it is);
- with `predict_to_output_time` (default on), at the output's time: the position is carried
  forward from the last scan with the estimated velocity. Held at the scan instead, the estimate the
  4 Hz control tick reads is on average 0.07 s old and lags a walking patient by 0.03 m; the
  diagram keeps it held by default, the side of that lag being the safe one for its contact
  constraint (CoNavDiagramConfig.ekf_predict_to_output_time, docs/diagram.md).

Ports
- input  `detections` (3 M,): from the LegDetector
- input  `base_state` (6,): the base's [x, y, yaw, vx, vy, w]
- output `patient_estimate` (4,): hands x, y and gait velocity vx, vy (world) at the output's time;
  NaN position and zero velocity while there is no patient track ("no patient", never an invented one)
- output `status` (2,): [track status (0 none, 1 tracking, 2 coasting), trace of the velocity covariance]
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from conav_drake import platform
from conav_drake.perception.patient import PatientTracker, PatientTrackerConfig
from conav_drake.systems.timing import timed
from conav_drake.world.world import rotate

STATUS_CODES = {"no patient": 0.0, "tracking": 1.0, "coasting": 2.0}


_TRACK_SIZE = 22  # EKF state (4), covariance (16), time since update, last NIS; NaN for None


def _track_vector(tracker: PatientTracker) -> np.ndarray:
    ekf = tracker.ekf
    vector = np.full(_TRACK_SIZE, np.nan)
    if ekf.state is not None:
        vector[:4] = ekf.state
        vector[4:20] = ekf.covariance.ravel()
    vector[20] = ekf.time_since_update_s
    if ekf.last_nis is not None:
        vector[21] = ekf.last_nis
    return vector


def _load_track(vector: np.ndarray, tracker: PatientTracker) -> PatientTracker:
    ekf = tracker.ekf
    tracked = not math.isnan(vector[0])
    ekf.state = vector[:4].copy() if tracked else None
    ekf.covariance = vector[4:20].reshape(4, 4).copy() if tracked else None
    ekf.time_since_update_s = float(vector[20])
    ekf.last_nis = None if math.isnan(vector[21]) else float(vector[21])
    return tracker


class GaitEkf(LeafSystem):
    def __init__(self, period_s: float, offset_s: float = 0.0, config: PatientTrackerConfig | None = None, max_legs: int = 16,
                 predict_to_output_time: bool = True, conservative_position: bool = False):
        super().__init__()
        if period_s <= 0:
            raise ValueError(f"period_s: must be > 0, got {period_s}")
        self._period = period_s
        self._predict = bool(predict_to_output_time)
        self._conservative = bool(conservative_position)
        self._handle = np.asarray(platform.HANDLE_IN_BASE[:2])  # in {R}, as the tracker's positions
        self._reach = np.array([platform.PATIENT_REACH_M, 0.0])  # pelvis to hands, in {R}
        self._detections_input = self.DeclareVectorInputPort("detections", 3 * max_legs)
        self._base_state_input = self.DeclareVectorInputPort("base_state", 6)
        # The tracker is a calculator; its memory (the EKF's state, covariance, time since the last
        # update, last NIS) is numeric context state: Drake deep-copies abstract state per update.
        self._tracker = PatientTracker(config or PatientTrackerConfig())
        self._track = self.DeclareDiscreteState(_track_vector(self._tracker))
        self._estimate = self.DeclareDiscreteState(np.array([np.nan, np.nan, 0.0, 0.0]))
        self._scan_time = self.DeclareDiscreteState(1)
        self._status = self.DeclareDiscreteState(np.array([0.0, np.inf]))
        # The base pose at the last scan, for the odometry increment (NaN: no scan yet).
        self._last_pose = self.DeclareDiscreteState(np.full(3, np.nan))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, offset_s, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)  # ExecuteForcedEvents: update now
        if self._predict:
            self.DeclareVectorOutputPort("patient_estimate", 4, self._calc_estimate,
                                         prerequisites_of_calc={self.time_ticket(), self.all_state_ticket()})
        else:
            self.DeclareStateOutputPort("patient_estimate", self._estimate)
        self.DeclareStateOutputPort("status", self._status)

    @timed
    def _tick(self, context, state) -> None:
        track = state.get_mutable_discrete_state(self._track)
        tracker = _load_track(track.get_value(), self._tracker)
        slots = self._detections_input.Eval(context).reshape(-1, 3)
        valid = np.all(np.isfinite(slots), axis=1)
        base = self._base_state_input.Eval(context)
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
        track.set_value(_track_vector(tracker))
        if estimate.has_patient:
            hands_in_robot = estimate.position + self._reach
            if self._conservative and len(estimate.legs_used) == 2:
                measured = estimate.legs_used.mean(axis=0) + self._reach
                if np.linalg.norm(measured - self._handle) > np.linalg.norm(hands_in_robot - self._handle):
                    hands_in_robot = measured
            hands = pose[:2] + rotate(np.array([pose[2]]), hands_in_robot)[0]
            velocity = rotate(np.array([pose[2]]), estimate.velocity)[0]
            spread = float(np.trace(estimate.covariance[2:, 2:]))
        else:
            hands, velocity, spread = np.full(2, np.nan), np.zeros(2), math.inf
        state.get_mutable_discrete_state(self._estimate).set_value([*hands, *velocity])
        state.get_mutable_discrete_state(self._scan_time).set_value([context.get_time()])
        state.get_mutable_discrete_state(self._status).set_value([STATUS_CODES[estimate.status], spread])

    def _calc_estimate(self, context, output) -> None:
        estimate = context.get_discrete_state(self._estimate).get_value()
        elapsed = context.get_time() - context.get_discrete_state(self._scan_time).get_value()[0]
        # Constant gait velocity since the scan (NaN positions stay NaN: no patient).
        output.SetFromVector([*(estimate[:2] + elapsed * estimate[2:]), *estimate[2:]])
