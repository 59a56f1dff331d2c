"""Time-parametrised paths for scripted runs: a speed-limited polyline and a walking gait.

Pure numpy (no pydrake), so the fast world and tests can use it too.
"""

from __future__ import annotations

import math

import numpy as np


def trapezoidal_polyline(
    waypoints: np.ndarray, max_speed: float, max_acceleration: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples a polyline traversed with a trapezoidal speed profile (rest to rest).

    Returns (times (T,), positions (T, 2), velocities (T, 2)), sampled every `dt` from 0 to the
    arrival time inclusive. The speed along the path ramps up at `max_acceleration`, cruises at
    `max_speed` and ramps down; corners are passed at cruise speed (the holonomic base can turn
    its velocity vector instantly, within its PD bandwidth).
    """
    waypoints = np.asarray(waypoints, dtype=float)
    if waypoints.ndim != 2 or waypoints.shape[1] != 2 or len(waypoints) < 2:
        raise ValueError(f"waypoints: need an (N >= 2, 2) array, got shape {waypoints.shape}")
    if not (max_speed > 0 and max_acceleration > 0 and dt > 0):
        raise ValueError("max_speed, max_acceleration and dt must all be > 0")
    segments = np.diff(waypoints, axis=0)
    lengths = np.linalg.norm(segments, axis=1)
    if np.any(lengths <= 0):
        raise ValueError("waypoints: consecutive waypoints must differ")
    total = float(lengths.sum())
    # Triangle profile when the path is too short to reach cruise speed.
    peak = min(max_speed, math.sqrt(total * max_acceleration))
    ramp_time = peak / max_acceleration
    ramp_length = 0.5 * peak * ramp_time
    cruise_time = (total - 2 * ramp_length) / peak
    duration = 2 * ramp_time + cruise_time

    times = np.arange(0.0, duration, dt)
    times = times[times < duration - 1e-9]
    times = np.append(times, duration)  # the arrival itself, however duration divides by dt
    accel_phase = times < ramp_time
    decel_phase = times > ramp_time + cruise_time
    s = np.where(accel_phase, 0.5 * max_acceleration * times**2, ramp_length + peak * (times - ramp_time))
    remaining = duration - times
    s = np.where(decel_phase, total - 0.5 * max_acceleration * remaining**2, s)
    speed = np.where(accel_phase, max_acceleration * times, peak)
    speed = np.where(decel_phase, max_acceleration * remaining, speed)

    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    segment = np.clip(np.searchsorted(cumulative, s, side="right") - 1, 0, len(lengths) - 1)
    fraction = (s - cumulative[segment]) / lengths[segment]
    positions = waypoints[segment] + fraction[:, None] * segments[segment]
    directions = segments[segment] / lengths[segment, None]
    velocities = speed[:, None] * directions
    return times, positions, velocities


def hip_pitch_angles(
    times: np.ndarray,
    speeds: np.ndarray,
    leg_length: float,
    cadence_steps_per_min: float = 105.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Left/right hip pitch (rad) and rates for a walking gait at the given speed profile.

    Step length = speed / step frequency (cadence 90-115 steps/min, the range the perception data
    uses for patients), and each hip swings by +-asin(step / 2 / leg) about vertical, the legs in
    antiphase. At zero speed the amplitude is zero, so the legs stand still.
    """
    step_hz = cadence_steps_per_min / 60.0
    step_length = np.asarray(speeds) / step_hz
    amplitude = np.arcsin(np.clip(0.5 * step_length / leg_length, 0.0, 0.6))
    # One stride (left+right step) per two steps: the leg angle oscillates at step_hz / 2.
    phase = 2 * np.pi * (step_hz / 2) * np.asarray(times)
    left = amplitude * np.sin(phase)
    left_rate = np.gradient(left, times) if len(times) > 1 else np.zeros_like(left)
    return np.stack([left, -left], axis=1), np.stack([left_rate, -left_rate], axis=1)
