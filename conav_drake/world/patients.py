"""Patient models: how the patient's hands (the contact point) move each step.

`paper` is Eq. 7 of Kodur & Kyrarini 2023 taken literally: v_p = v_r + N(0, sigma^2) on each axis,
independent of where the patient is. The hands-handle offset then performs a random walk with
steps of sigma * dt per axis, which no robot action can undo within the step (docs/world.md
measures the consequence).

`coupled` is a patient who holds the handle and walks with the robot: they follow the robot's
velocity as they felt it `reaction_lag_steps` ago, correct the offset of their hands from the
handle proportionally, cannot exceed their own top speed, fluctuate from stride to stride
(speed CV and lateral sway) and now and then pause (exponentially distributed pauses at a fixed
rate). Sources for the defaults are in docs/world.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from conav_drake.world.config import PatientConfig


@dataclass
class PatientState:
    """Batched internal state of the patient models (the positions live in the world state)."""

    lagged_robot_velocity: np.ndarray  # (B, lag + 1, 2), oldest first
    stop_remaining_s: np.ndarray  # (B,)

    @staticmethod
    def zeros(batch: int, config: PatientConfig) -> "PatientState":
        return PatientState(np.zeros((batch, config.reaction_lag_steps + 1, 2)), np.zeros(batch))

    def reset_rows(self, rows: np.ndarray) -> None:
        self.lagged_robot_velocity[rows] = 0.0
        self.stop_remaining_s[rows] = 0.0


def patient_velocity(
    config: PatientConfig,
    state: PatientState,
    rng: np.random.Generator,
    robot_velocity: np.ndarray,
    hands: np.ndarray,
    handle: np.ndarray,
    dt: float,
) -> np.ndarray:
    """The patient's velocity (B, 2) over the coming step.

    robot_velocity: the robot's command for this step (with the instant base, its velocity over the
    step; the patient feels the command, as the Drake diagram's PatientGait does); hands and
    handle: where both are now.
    The offset then evolves as e' = (1 - k dt) e + dt (v_r - v_r,felt): it decays while the robot
    keeps its velocity and grows by dt times any velocity change the patient has not felt yet.
    """
    batch = len(robot_velocity)
    if config.model == "paper":
        return robot_velocity + rng.normal(0.0, config.paper_sigma_mps, (batch, 2))

    # Shift the felt robot velocity through the reaction-lag buffer.
    state.lagged_robot_velocity[:, :-1] = state.lagged_robot_velocity[:, 1:]
    state.lagged_robot_velocity[:, -1] = robot_velocity
    felt = state.lagged_robot_velocity[:, 0]
    desired = felt + config.tracking_gain_per_s * (handle - hands)
    speed = np.linalg.norm(desired, axis=-1, keepdims=True)
    along = desired / np.where(speed > 0.0, speed, 1.0)
    lateral = np.stack([-along[:, 1], along[:, 0]], axis=-1)
    speed = np.minimum(speed, config.max_speed_mps)
    gait = speed * (1.0 + config.speed_variability * rng.standard_normal((batch, 1)))
    sway = config.lateral_sway_mps * rng.standard_normal((batch, 1)) * (speed > 0.0)
    velocity = np.maximum(gait, 0.0) * along + sway * lateral

    # Pauses: start at a constant rate, last an exponential time.
    starting = (state.stop_remaining_s <= 0.0) & (rng.random(batch) < config.stop_rate_per_s * dt)
    durations = rng.exponential(config.mean_stop_duration_s, batch)
    state.stop_remaining_s = np.where(starting, durations, state.stop_remaining_s)
    stopped = state.stop_remaining_s > 0.0
    state.stop_remaining_s = np.maximum(state.stop_remaining_s - dt, 0.0)
    return np.where(stopped[:, None], 0.0, velocity)
