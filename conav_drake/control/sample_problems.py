"""Random but realistic filter inputs: the distribution bench/control.py times and the tests sample.

A tick of hospital co-navigation, drawn around a robot at a random pose: a crowd of 5, 10 or 17
humans (radius 0.3 m, walking at 0.5-1.2 m/s in random directions, as in DS-RNN's crowd_sim),
some of them close enough to matter; corridor walls as two segments plus a piece of furniture;
the patient's grip point near the handle (estimate noise 0.08 m) walking at about the robot's
velocity (gait noise 0.3 m/s); and a policy command towards a goal at up to 1.2 m/s, so that it
sometimes breaks the speed cap, the contact disc or a collision row and sometimes breaks none.
"""

from __future__ import annotations

import math

import numpy as np

from conav_drake.control.state import CoNavState
from conav_drake.platform import BASE_CIRCUMSCRIBED_RADIUS_M

HUMAN_RADIUS_M = 0.3


def sample_state_and_command(rng: np.random.Generator) -> tuple[CoNavState, np.ndarray]:
    """One (state, u_policy) pair."""
    robot = rng.uniform(-2.0, 2.0, size=2)
    heading = rng.uniform(-math.pi, math.pi)
    count = int(rng.choice([5, 10, 17]))
    humans = robot + rng.uniform(-4.0, 4.0, size=(count, 2))
    # Bring one or two humans near the robot so the collision rows are often active.
    close = rng.integers(1, 3)
    angles = rng.uniform(-math.pi, math.pi, size=close)
    ranges = BASE_CIRCUMSCRIBED_RADIUS_M + HUMAN_RADIUS_M + rng.uniform(0.05, 1.0, size=close)
    humans[:close] = robot + ranges[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    walk = rng.uniform(-math.pi, math.pi, size=count)
    speeds = rng.uniform(0.5, 1.2, size=count)
    velocities = speeds[:, None] * np.stack([np.cos(walk), np.sin(walk)], axis=1)
    mask = rng.random(count) > 0.1  # some rows are padding, as in a batched world

    half_width = rng.uniform(1.3, 2.5)
    c, s = math.cos(heading), math.sin(heading)
    along, across = np.array([c, s]), np.array([-s, c])
    walls = np.array(
        [
            [robot - 6 * along + half_width * across, robot + 6 * along + half_width * across],
            [robot - 6 * along - half_width * across, robot + 6 * along - half_width * across],
        ]
    )
    furniture_centre = robot + rng.uniform(-3.0, 3.0, size=2)
    furniture_dir = rng.normal(size=2)
    furniture_dir /= np.linalg.norm(furniture_dir)
    furniture = np.array([[furniture_centre - 0.4 * furniture_dir, furniture_centre + 0.4 * furniture_dir]])

    velocity_robot = rng.uniform(0.2, 1.0) * along
    state = CoNavState(
        robot_position=robot,
        robot_heading=heading,
        robot_radius=BASE_CIRCUMSCRIBED_RADIUS_M,
        human_positions=humans,
        human_velocities=velocities,
        human_radii=np.full(count, HUMAN_RADIUS_M),
        human_mask=mask,
        obstacle_points=rng.uniform(-3.0, 3.0, size=(3, 2)) + robot,
        obstacle_segments=np.concatenate([walls, furniture]),
        patient_position=np.zeros(2),  # replaced below, once the handle is known
        patient_velocity=velocity_robot + rng.normal(0.0, 0.3, size=2),
    )
    patient = state.handle_position() + rng.normal(0.0, 0.08, size=2)
    state = CoNavState(**{**state.__dict__, "patient_position": patient})
    goal_direction = rng.normal(size=2)
    goal_direction /= np.linalg.norm(goal_direction)
    u_policy = rng.uniform(0.0, 1.2) * goal_direction + rng.normal(0.0, 0.1, size=2)
    return state, u_policy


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
