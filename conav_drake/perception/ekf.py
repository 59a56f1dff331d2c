"""Gait-velocity EKF on the patient (paper Sec. 4.1, its ref. [50]), in the moving robot frame.

State x = (p_x, p_y, v_x, v_y): the patient's position in the current robot frame {R} and the
patient's ground velocity expressed in {R}'s axes (the gait velocity the policy reads). The robot
moves between scans; its odometry increment u = (dx, dy, dtheta), the pose of {R_k+1} in {R_k},
re-expresses the state in the new frame:

    p' = R(-dtheta) (p + v dt - (dx, dy)),    v' = R(-dtheta) v.

This is nonlinear in u, so the filter linearises it to propagate odometry noise (the "extended"
part); the patient's own motion is constant velocity driven by white acceleration noise. The
measurement is the patient's leg midpoint (or one leg when the other is hidden) in {R}.

Gating: a measurement whose NIS exceeds the chi-square gate is rejected (prediction only), as is a
missed detection. After `max_coast_s` without an accepted update the track is dropped; the next
measurement re-initialises it with the velocity unknown.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from conav_drake.config import ConfigError, check_positive, check_range


@dataclass(frozen=True)
class GaitEkfConfig:
    """Noise levels and track management of the gait EKF."""

    # The two noise levels below were tuned for NEES consistency on the validation split
    # (bench/perception_ekf_tuning.py); a patient who starts and stops abruptly needs more.
    acceleration_std_mps2: float = 0.05  # white-acceleration process noise of the patient
    midpoint_std_m: float = 0.015  # leg midpoint vs pelvis: detector error + gait sway
    single_leg_std_m: float = 0.2  # one leg alone: the other may be half a step away
    odometry_translation_std_m: float = 0.005  # per scan
    odometry_rotation_std_rad: float = 0.005  # per scan
    initial_velocity_std_mps: float = 0.8
    gate_probability: float = 0.999
    max_coast_s: float = 3.0

    def __post_init__(self):
        check_positive("acceleration_std_mps2", self.acceleration_std_mps2)
        check_positive("midpoint_std_m", self.midpoint_std_m)
        check_positive("single_leg_std_m", self.single_leg_std_m)
        check_range("odometry_translation_std_m", self.odometry_translation_std_m, 0.0, 1.0)
        check_range("odometry_rotation_std_rad", self.odometry_rotation_std_rad, 0.0, 1.0)
        check_positive("initial_velocity_std_mps", self.initial_velocity_std_mps)
        check_range("gate_probability", self.gate_probability, 0.5, 0.999999)
        check_positive("max_coast_s", self.max_coast_s)

    @property
    def gate(self) -> float:
        """NIS threshold of a 2-D measurement."""
        return _chi2_gate(self.gate_probability)


@functools.lru_cache(maxsize=64)
def _chi2_gate(probability: float) -> float:
    # scipy's ppf costs ~40 us and the tracker asks for the gate every scan.
    return float(chi2.ppf(probability, 2))


# The noise matrices depend only on the config and dt: built once (read-only), not every scan.
@functools.lru_cache(maxsize=64)
def _constant_velocity(dt: float) -> np.ndarray:
    matrix = np.block([[np.eye(2), dt * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
    matrix.setflags(write=False)
    return matrix


@functools.lru_cache(maxsize=64)
def _odometry_noise(translation_std_m: float, rotation_std_rad: float) -> np.ndarray:
    matrix = np.diag([translation_std_m**2] * 2 + [rotation_std_rad**2])
    matrix.setflags(write=False)
    return matrix


@functools.lru_cache(maxsize=64)
def _process_noise(acceleration_std_mps2: float, dt: float) -> np.ndarray:
    # Continuous white-noise acceleration per axis (Bar-Shalom et al., Sec. 6.2); it is isotropic,
    # so the frame rotation leaves it unchanged.
    q = acceleration_std_mps2**2
    matrix = np.kron(q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]), np.eye(2))
    matrix.setflags(write=False)
    return matrix


def _rotation(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def propagate(state: np.ndarray, dt: float, odometry: np.ndarray):
    """The motion model and its Jacobians: (new state, d new / d state, d new / d odometry)."""
    rotate = _rotation(-odometry[2])
    p, v = state[:2], state[2:]
    moved = p + v * dt - odometry[:2]
    new_state = np.concatenate([rotate @ moved, rotate @ v])
    # kron(I2, R) written out: the same products (1 * R, 0 * R), so the same bits, at a tenth of the cost.
    block_rotate = np.empty((4, 4))
    block_rotate[:2, :2] = block_rotate[2:, 2:] = rotate
    block_rotate[:2, 2:] = block_rotate[2:, :2] = 0.0 * rotate
    state_jacobian = block_rotate @ _constant_velocity(dt)
    # d/dtheta R(-theta) = -R'(-theta).
    a = -odometry[2]
    d_rotate = -np.array([[-np.sin(a), -np.cos(a)], [np.cos(a), -np.sin(a)]])
    odometry_jacobian = np.zeros((4, 3))
    odometry_jacobian[:2, :2] = -rotate
    odometry_jacobian[:2, 2] = d_rotate @ moved
    odometry_jacobian[2:, 2] = d_rotate @ v
    return new_state, state_jacobian, odometry_jacobian


class GaitEkf:
    """One patient track. `predict` every scan, then `update` when a measurement is available."""

    def __init__(self, config: GaitEkfConfig | None = None):
        self.config = config or GaitEkfConfig()
        self.state: np.ndarray | None = None
        self.covariance: np.ndarray | None = None
        self.time_since_update_s = 0.0
        self.last_nis: float | None = None
        self.tracks_started = 0  # initialise() calls: a new track, also one that replaces a dropped one within a scan

    @property
    def initialised(self) -> bool:
        return self.state is not None

    @property
    def velocity(self) -> np.ndarray | None:
        return None if self.state is None else self.state[2:].copy()

    def reset(self) -> None:
        self.state = self.covariance = None
        self.time_since_update_s = 0.0

    def initialise(self, position, std_m: float) -> None:
        self.state = np.array([position[0], position[1], 0.0, 0.0], dtype=float)
        self.covariance = np.diag([std_m**2, std_m**2, self.config.initial_velocity_std_mps**2,
                                   self.config.initial_velocity_std_mps**2])
        self.time_since_update_s = 0.0
        self.tracks_started += 1

    def predict(self, dt: float, odometry=(0.0, 0.0, 0.0)) -> None:
        """Advance by dt and re-express in the robot frame moved by `odometry` (dx, dy, dtheta)."""
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt: must be > 0, got {dt!r}")
        odometry = np.asarray(odometry, dtype=float)
        if odometry.shape != (3,) or not np.all(np.isfinite(odometry)):
            raise ConfigError(f"odometry: must be 3 finite numbers (dx, dy, dtheta), got {odometry!r}")
        self.time_since_update_s += dt
        if self.state is None:
            return
        if self.time_since_update_s > self.config.max_coast_s:
            self.reset()  # lost for too long: the next measurement starts a new track
            return
        c = self.config
        self.state, jacobian, odometry_jacobian = propagate(self.state, dt, odometry)
        odometry_noise = _odometry_noise(c.odometry_translation_std_m, c.odometry_rotation_std_rad)
        process = _process_noise(c.acceleration_std_mps2, dt)
        self.covariance = (jacobian @ self.covariance @ jacobian.T + process
                           + odometry_jacobian @ odometry_noise @ odometry_jacobian.T)

    def innovation(self, measurement, std_m: float):
        """Innovation y, its covariance S and NIS of a position measurement in {R}."""
        z = np.asarray(measurement, dtype=float)
        y = z - self.state[:2]
        s = self.covariance[:2, :2] + std_m**2 * np.eye(2)
        return y, s, float(y @ np.linalg.solve(s, y))

    def update(self, measurement, std_m: float | None = None, gated: bool = True) -> bool:
        """Fuses a position measurement; False (and no change) if it fails the gate or is not finite.

        An uninitialised (or dropped) track is initialised at the measurement.
        """
        std_m = self.config.midpoint_std_m if std_m is None else std_m
        z = np.asarray(measurement, dtype=float)
        if z.shape != (2,) or not np.all(np.isfinite(z)):
            return False
        if self.state is None:
            self.initialise(z, std_m)
            self.last_nis = None
            return True
        y, s, nis = self.innovation(z, std_m)
        self.last_nis = nis
        if gated and nis > self.config.gate:
            return False
        gain = self.covariance[:, :2] @ np.linalg.inv(s)
        self.state = self.state + gain @ y
        # Joseph form keeps the covariance symmetric positive definite.
        h = np.hstack([np.eye(2), np.zeros((2, 2))])
        keep = np.eye(4) - gain @ h
        self.covariance = keep @ self.covariance @ keep.T + gain @ (std_m**2 * np.eye(2)) @ gain.T
        self.time_since_update_s = 0.0
        return True
