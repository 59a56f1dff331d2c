"""Realistic filter inputs: the closed-loop ticks bench/control.py times and the tests replay."""

from __future__ import annotations

import math

import numpy as np

from conav_drake.control.state import CoNavState
from conav_drake.platform import BASE_CIRCUMSCRIBED_RADIUS_M

HUMAN_RADIUS_M = 0.3


def closed_loop_problems(rng: np.random.Generator, ticks: int, controller, episode_ticks: int = 80):
    """Yields `ticks` (state, u_policy, goal) triples from episodes run in closed loop with `controller`.

    Each episode: a corridor 4-5 m wide along the start-goal line (8 m), 5, 10 or 17 humans
    walking at 0.5-1.2 m/s and bouncing off a box around the corridor, a coupled patient whose grip
    point follows the handle (gain 2 /s, gait noise 0.1 m/s, estimate noise 0.03 m), and a
    straight-to-goal policy at 1 m/s with 0.2 m/s noise. The robot moves by controller(state,
    u_policy, goal) each tick (dt 0.25 s), so consecutive problems are as related as in a real run,
    which is what OSQP's warm start sees.
    """
    dt = 0.25
    produced = 0
    while produced < ticks:
        heading = rng.uniform(-math.pi, math.pi)
        along = np.array([math.cos(heading), math.sin(heading)])
        across = np.array([-along[1], along[0]])
        start = rng.uniform(-1.0, 1.0, size=2)
        goal = start + 8.0 * along
        half_width = rng.uniform(2.0, 2.5)
        walls = np.array(
            [
                [start - 2 * along + half_width * across, goal + 2 * along + half_width * across],
                [start - 2 * along - half_width * across, goal + 2 * along - half_width * across],
            ]
        )
        count = int(rng.choice([5, 10, 17]))
        local = np.stack([rng.uniform(1.0, 8.0, count), rng.uniform(-half_width + 0.4, half_width - 0.4, count)], 1)
        humans = start + local[:, :1] * along + local[:, 1:] * across
        walk = rng.uniform(-math.pi, math.pi, size=count)
        velocities = rng.uniform(0.5, 1.2, size=count)[:, None] * np.stack([np.cos(walk), np.sin(walk)], 1)
        robot = start.copy()
        patient = None
        u_applied = np.zeros(2)
        for _ in range(episode_ticks):
            state = CoNavState(
                robot_position=robot,
                robot_heading=heading,
                robot_radius=BASE_CIRCUMSCRIBED_RADIUS_M,
                human_positions=humans,
                human_velocities=velocities,
                human_radii=np.full(count, HUMAN_RADIUS_M),
                obstacle_segments=walls,
                patient_position=np.zeros(2),
                patient_velocity=np.zeros(2),
            )
            handle = state.handle_position()
            if patient is None:
                patient = handle + rng.normal(0.0, 0.03, size=2)
            patient_velocity = u_applied + 2.0 * (handle - patient) + rng.normal(0.0, 0.1, size=2)
            state = CoNavState(
                **{
                    **state.__dict__,
                    "patient_position": patient + rng.normal(0.0, 0.03, size=2),
                    "patient_velocity": patient_velocity,
                    "robot_velocity": u_applied,
                }
            )
            to_goal = goal - robot
            u_policy = to_goal / max(np.linalg.norm(to_goal), 1e-9) + rng.normal(0.0, 0.2, size=2)
            yield state, u_policy, goal
            produced += 1
            if produced >= ticks:
                return
            u_applied = np.asarray(controller(state, u_policy, goal), dtype=float)
            robot = robot + u_applied * dt
            patient = patient + patient_velocity * dt
            humans = humans + velocities * dt
            # Humans bounce off the corridor walls and turn back at its ends.
            offset = humans - start
            lateral, longitudinal = offset @ across, offset @ along
            velocities = np.where(((np.abs(lateral) > half_width - 0.3) & ((velocities @ across) * lateral > 0))[:, None],
                                  velocities - 2 * (velocities @ across)[:, None] * across, velocities)
            velocities = np.where((((longitudinal < -1) & (velocities @ along < 0)) | ((longitudinal > 9) & (velocities @ along > 0)))[:, None],
                                  velocities - 2 * (velocities @ along)[:, None] * along, velocities)
            if np.linalg.norm(goal - robot) < 0.3:
                break
