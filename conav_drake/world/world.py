"""The batched co-navigation world: B independent episodes advanced together by `step(actions)`.

State per episode (all numpy, float64 inside, float32 in observations): the holonomic robot
(position, velocity, fixed heading facing the goal at reset, goal), the patient's hands, N humans
(padded: `human_present` masks episodes with fewer), static obstacles, step counters and running
metrics. One step (dt = 0.25 s, paper Eq. 8):

1. clip the commanded robot velocity to |v| <= v_max;
2. the crowd model gives every human its velocity from the current state;
3. the patient model gives the hands' velocity;
4. everything moves by v dt;
5. reward (Eq. 5/6) and outcome from the new distances (conav_drake.world.reward);
6. humans that reached their goal, or drew a random goal change, get a new goal;
7. the observation; episodes that ended are reset in place (gymnasium's same-step autoreset) and
   their final observation and metrics are returned in `info`.

Randomness comes from one numpy Generator seeded at construction or by `reset(seed=...)`: the same
seed and batch size give bit-identical episodes.
"""

from __future__ import annotations

import math

import numpy as np

from conav_drake.config import ConfigError
from conav_drake.platform import FRONT_LIDAR_XY_YAW, HANDLE_IN_BASE, PATIENT_BODY_RADIUS_M, PATIENT_REACH_M
from conav_drake.world.config import ScenarioConfig
from conav_drake.world.geometry import (
    Edges,
    Polygons,
    distance_to_obstacles,
    edges_of,
    inside_polygons,
    segments_for_raycast,
)
from conav_drake.world.navigation import robot_navigation_field
from conav_drake.world.observation import lidar_beam_angles, lidar_features, observation_spaces
from conav_drake.world.orca import orca_velocities
from conav_drake.world.patients import PatientState, patient_velocity
from conav_drake.world.reward import OUTCOME_NAMES, RUNNING, episode_outcome, loses_contact, paper_reward
from conav_drake.world.scenarios import (
    PARKED_POSITION_M,
    InitialStatePool,
    clear_of_obstacles,
    make_layout,
    valid_candidates,
)
from conav_drake.world.social_force import social_force_velocities

# DS-RNN's ORCA adds this to every radius on top of the safety space (crowd_nav/policy/orca.py).
_ORCA_RADIUS_PAD_M = 0.01
# Edge-to-edge distance that counts as inside a human's intimate zone (Joosse et al.: 0-0.45 m).
INTIMATE_DISTANCE_M = 0.45
_HANDLE_XY = np.array(HANDLE_IN_BASE[:2])


def rotate(heading: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """R(heading) @ xy for a batch of headings (B,) and one or a batch of vectors."""
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], axis=-1)


def _norm(xy: np.ndarray) -> np.ndarray:
    """|xy| over a last axis of 2: np.hypot of the components costs a fraction of np.linalg.norm."""
    return np.hypot(xy[..., 0], xy[..., 1])


def limit_speed(velocities: np.ndarray, max_speed_mps) -> np.ndarray:
    """(B, 2) velocities scaled down to |v| <= max_speed_mps (a float or (B, 1)), as the robot takes a command."""
    speed = _norm(velocities)[:, None]
    return np.where(speed > max_speed_mps, velocities * (max_speed_mps / np.where(speed > 0, speed, 1.0)), velocities)


def base_response(velocity: np.ndarray, command: np.ndarray, dt: float, time_constant_s: float,
                  max_acceleration_mps2: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(displacement, end velocity), each (B, 2), of a base at `velocity` given `command` for dt.

    Each axis tracks the command as a first-order system, dv/dt = (u - v) / tau, its acceleration
    clipped to max_acceleration_mps2 (None: unlimited): the Drake plant's velocity-controlled x and
    y joints, whose actuators saturate at their effort limit. While |u - v| > a_max tau the axis
    accelerates at a_max, then closes the rest exponentially. tau = 0 and no limit is the
    instantaneous base (u dt, ending at u); no limit alone, u dt + (v0 - u) lag with lag = tau (1 -
    exp(-dt / tau)), the safety filter's `base_lag_s` model."""
    if max_acceleration_mps2 is None:
        if time_constant_s <= 0.0:
            return dt * command, command
        decay = np.exp(-dt / time_constant_s)
        lag = base_lag_s(dt, time_constant_s)
        return dt * command + lag * (velocity - command), command + decay * (velocity - command)
    error = command - velocity
    direction = np.sign(error)
    saturated = np.clip((np.abs(error) - max_acceleration_mps2 * time_constant_s) / max_acceleration_mps2, 0.0, dt)
    ramped = velocity + direction * max_acceleration_mps2 * saturated
    displacement = velocity * saturated + direction * max_acceleration_mps2 * saturated**2 / 2
    rest = dt - saturated
    if time_constant_s <= 0.0:
        return displacement + command * rest, np.where(rest > 0.0, command, ramped)
    remaining = command - ramped
    displacement = displacement + command * rest - remaining * time_constant_s * -np.expm1(-rest / time_constant_s)
    return displacement, command - remaining * np.exp(-rest / time_constant_s)


def command_for_displacement(velocity: np.ndarray, displacement: np.ndarray, dt: float, time_constant_s: float,
                             max_acceleration_mps2: float | None, bound_mps: float) -> np.ndarray:
    """(B, 2) the command per axis, within +-bound_mps, whose base_response moves the base by
    `displacement` over dt from `velocity`. Where the first-order answer u = (d - v lag) /
    (dt - lag) stays within the unsaturated band |u - v| <= a_max tau, that is the answer; elsewhere
    bisection, each axis's displacement growing with its command. Where no command in the bound
    reaches it, the bound nearest to it."""
    displacement = np.asarray(displacement, dtype=float)
    if not np.all(np.isfinite(displacement)):
        raise ValueError(f"displacement: must be finite, got {displacement.tolist()}")
    lag = base_lag_s(dt, time_constant_s)
    linear = (displacement - lag * velocity) / (dt - lag)
    band = np.inf if max_acceleration_mps2 is None else max_acceleration_mps2 * time_constant_s
    solved = (np.abs(linear - velocity) <= band) & (np.abs(linear) <= bound_mps)
    if solved.all():
        return linear
    low = np.full_like(displacement, -bound_mps)
    high = np.full_like(displacement, bound_mps)
    for _ in range(60):  # 2 bound / 2^60: below float resolution
        middle = 0.5 * (low + high)
        short = base_response(velocity, middle, dt, time_constant_s, max_acceleration_mps2)[0] < displacement
        low, high = np.where(short, middle, low), np.where(short, high, middle)
    return np.where(solved, linear, 0.5 * (low + high))


def base_lag_s(dt: float, time_constant_s: float) -> float:
    """How much of a step (s) a first-order base spends at its old velocity: tau (1 - exp(-dt / tau))."""
    return time_constant_s * -math.expm1(-dt / time_constant_s) if time_constant_s > 0.0 else 0.0


def reward_distances(
    robot_position: np.ndarray,
    robot_radius: float,
    human_position: np.ndarray,
    human_radius: np.ndarray,
    human_present: np.ndarray,
    handle: np.ndarray,
    hands: np.ndarray,
    goal: np.ndarray,
    obstacles: tuple[Polygons, Edges] | None,
) -> dict[str, np.ndarray]:
    """The reward's distances (B,): d_min, d_pr, d_o, d_goal (see conav_drake.world.reward).

    Shared by the fast world and the Drake diagram's episode monitor, so both score alike.
    """
    gaps = _norm(human_position - robot_position[:, None]) - human_radius - robot_radius
    d_min = np.where(human_present, gaps, np.inf).min(axis=1, initial=np.inf)
    d_pr = _norm(handle - hands)
    if obstacles is None:
        d_o = np.full(len(robot_position), np.inf)
    else:
        polygons, edges = obstacles
        centre = robot_position[:, None]
        d_o = distance_to_obstacles(centre, edges, inside_polygons(centre, polygons))[:, 0] - robot_radius
    d_goal = _norm(goal - robot_position)
    return {"d_min": d_min, "d_pr": d_pr, "d_o": d_o, "d_goal": d_goal}


class CoNavWorld:
    """B co-navigation episodes of one scenario (see the module docstring)."""

    def __init__(self, config: ScenarioConfig, num_envs: int, seed: int | None = None):
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigError(f"num_envs: must be a positive integer, got {num_envs!r}")
        self.config = config
        self.num_envs = num_envs
        self.layout = make_layout(config)
        self.initial_states = InitialStatePool(self.layout)
        self.single_observation_space, self.single_action_space = observation_spaces(config)
        self.rng = np.random.default_rng(seed)
        b, n = num_envs, config.humans
        self.robot_position = np.zeros((b, 2))
        self.robot_velocity = np.zeros((b, 2))
        self.robot_max_speed = np.full(b, config.robot.max_speed_mps)  # per episode (RobotConfig)
        self.robot_heading = np.zeros(b)
        self.robot_goal = np.zeros((b, 2))
        self.patient_position = np.zeros((b, 2))  # the hands
        self.patient_velocity = np.zeros((b, 2))
        self.patient_state = PatientState.zeros(b, config.patient)
        self.human_position = np.full((b, n, 2), PARKED_POSITION_M)
        self.human_velocity = np.zeros((b, n, 2))
        self.human_goal = np.full((b, n, 2), PARKED_POSITION_M)
        self.human_radius = np.full((b, n), config.crowd.radius_m)
        self.human_speed = np.full((b, n), config.crowd.preferred_speed_mps)
        self.human_present = np.zeros((b, n), dtype=bool)
        self.polygons = self.layout.obstacles(self.rng, b) if self.layout.has_obstacles else Polygons.empty(b)
        self.edges = edges_of(self.polygons)
        # The robot node's waypoint source (ObservationConfig.goal_input), re-planned on reset.
        uses_waypoint = config.observation.goal_input == "waypoint" and self.layout.has_obstacles
        self.planner = robot_navigation_field(config, self.polygons) if uses_waypoint else None
        self.last_seen = np.zeros((b, n, 4))  # DS-RNN's belief: position and velocity of each human
        self.observed_patient_velocity = np.zeros((b, 2))  # the lagged observation (patient_velocity_lag_gain)
        self.steps = np.zeros(b, dtype=int)
        self.episode_id = np.zeros(b, dtype=int)
        self._next_episode_id = 0
        self.previous_goal_distance = np.zeros(b)
        self.path_length = np.zeros(b)
        self.min_human_distance = np.full(b, np.inf)
        self.intimate_steps = np.zeros(b, dtype=int)
        self.contact_lost = np.zeros(b, dtype=bool)  # a step of this episode was a contact loss (loses_contact)
        self.previous_acceleration = np.zeros((b, 2))
        self.jerk_sum = np.zeros(b)
        self._needs_reset = True

    # ----------------------------------------------------------------------------------------- reset
    def reset(self, seed: int | None = None) -> dict[str, np.ndarray]:
        """Resets all episodes (re-seeding when `seed` is given) and returns the observation."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
            self._next_episode_id = 0
            self.initial_states.clear()
        self._reset_rows(np.arange(self.num_envs))
        self._needs_reset = False
        return self.observe(np.arange(self.num_envs), reset=True)

    def _reset_rows(self, rows: np.ndarray) -> None:
        config = self.config
        n_rows = len(rows)
        initial = self.initial_states.take(self.rng, n_rows)
        if self.layout.has_obstacles:
            self.polygons.assign(rows, initial.polygons)
        self.robot_position[rows] = initial.robot_start
        self.robot_goal[rows] = initial.robot_goal
        self.human_position[rows] = initial.human_start
        self.human_goal[rows] = initial.human_goal
        self.human_radius[rows] = initial.human_radius
        self.human_speed[rows] = initial.human_speed
        self.human_present[rows] = initial.human_present
        if self.layout.has_obstacles:
            self.edges.assign(rows, edges_of(self.polygons.select(rows)))
        to_goal = self.robot_goal[rows] - self.robot_position[rows]
        self.robot_heading[rows] = np.arctan2(to_goal[:, 1], to_goal[:, 0])
        self.robot_velocity[rows] = 0.0
        if config.robot.slow_episode_probability > 0.0:  # draws only then: default streams unchanged
            slow = self.rng.random(n_rows) < config.robot.slow_episode_probability
            capped = self.rng.uniform(*config.robot.slow_speed_mps, size=n_rows)
            self.robot_max_speed[rows] = np.where(slow, capped, config.robot.max_speed_mps)
        self.patient_position[rows] = self.handle_position()[rows]  # the patient holds the handle
        self.patient_velocity[rows] = 0.0
        self.patient_state.reset_rows(rows)
        self.human_velocity[rows] = 0.0
        self.steps[rows] = 0
        self.episode_id[rows] = self._next_episode_id + np.arange(n_rows)
        self._next_episode_id += n_rows
        self.previous_goal_distance[rows] = _norm(to_goal)
        self.path_length[rows] = 0.0
        self.min_human_distance[rows] = np.inf
        self.intimate_steps[rows] = 0
        self.contact_lost[rows] = False
        self.previous_acceleration[rows] = 0.0
        self.jerk_sum[rows] = 0.0
        self.last_seen[rows, :, :2] = np.asarray(config.observation.unseen_position_m)
        self.last_seen[rows, :, 2:] = 0.0

    # ------------------------------------------------------------------------------------ geometry
    def handle_position(self) -> np.ndarray:
        """(B, 2) the handle point: robot position + R(heading) @ HANDLE_IN_BASE[:2]."""
        return self.robot_position + rotate(self.robot_heading, _HANDLE_XY)

    def hands_offset(self) -> np.ndarray:
        """(B, 2) the patient's hands minus the handle point, world axes: d_pr's vector, and the
        `patient_offset` observation before its noise."""
        return self.patient_position - self.handle_position()

    def patient_body_position(self) -> np.ndarray:
        """(B, 2) the patient's body centre: PATIENT_REACH_M behind the hands, facing the robot."""
        return self.patient_position + rotate(self.robot_heading, np.array([-PATIENT_REACH_M, 0.0]))

    def distances(self) -> dict[str, np.ndarray]:
        """The reward's distances (B,) for the current state: d_min, d_pr, d_o, d_goal."""
        return reward_distances(
            self.robot_position,
            self.config.robot.radius_m,
            self.human_position,
            self.human_radius,
            self.human_present,
            self.handle_position(),
            self.patient_position,
            self.robot_goal,
            (self.polygons, self.edges) if self.layout.has_obstacles else None,
        )

    # ------------------------------------------------------------------------------------- crowd
    def crowd_velocities(self) -> np.ndarray:
        config = self.config
        crowd = config.crowd
        b, n = self.human_present.shape
        present = self.human_present
        position, velocity = self.human_position, self.human_velocity
        radius, goal = self.human_radius, self.human_goal
        sees = present[:, :, None] & present[:, None, :] & ~np.eye(n, dtype=bool)
        if crowd.react_to_robot:
            # The robot and the patient's body join as agents that every human sees (they see no one).
            extra_pos = np.stack([self.robot_position, self.patient_body_position()], axis=1)
            extra_vel = np.stack([self.robot_velocity, self.patient_velocity], axis=1)
            extra_rad = np.tile([config.robot.radius_m, PATIENT_BODY_RADIUS_M], (b, 1))
            position = np.concatenate([position, extra_pos], axis=1)
            velocity = np.concatenate([velocity, extra_vel], axis=1)
            radius = np.concatenate([radius, extra_rad], axis=1)
            goal = np.concatenate([goal, extra_pos], axis=1)
            full = np.zeros((b, n + 2, n + 2), dtype=bool)
            full[:, :n, :n] = sees
            full[:, :n, n:] = present[:, :, None]
            sees = full
        speed = np.concatenate([self.human_speed, np.zeros((b, position.shape[1] - n))], axis=1)
        edges = self.edges if self.layout.has_obstacles else None
        if crowd.model == "orca":
            # DS-RNN's ORCA: preferred velocity towards the goal, unit length when farther than 1 m.
            to_goal = goal - position
            length = _norm(to_goal)[..., None]
            pref = np.where(length > 1.0, to_goal / np.where(length > 0, length, 1.0), to_goal)
            padded = radius + _ORCA_RADIUS_PAD_M + crowd.orca.safety_space
            new = orca_velocities(position, velocity, padded, speed, pref, sees, crowd.orca, config.dt_s, edges)
        else:
            new = social_force_velocities(position, velocity, radius, speed, goal, sees, crowd.social_force, config.dt_s, edges)
        return np.where(present[..., None], new[:, :n], 0.0)

    def update_human_goals(self) -> None:
        crowd = self.config.crowd
        rng = self.rng
        arrived = self.human_present & (
            _norm(self.human_goal - self.human_position) < self.human_radius
        )
        change = arrived & (rng.random(arrived.shape) <= crowd.end_goal_change_chance)
        periodic = (self.steps % crowd.goal_change_interval_steps == 0)[:, None]
        change |= self.human_present & periodic & (rng.random(arrived.shape) <= crowd.goal_change_chance)
        rows, cols = np.nonzero(change)
        if len(rows) == 0:
            return
        k = self.config.placement_candidates
        candidates = self.layout.goal_candidates(rng, self.human_position[rows, cols], self.human_speed[rows, cols], k)
        # As DS-RNN: the new goal keeps clear of the robot and of the other humans' positions and goals.
        others = np.concatenate([self.robot_position[rows, None], self.human_position[rows], self.human_goal[rows]], axis=1)
        n = self.config.humans
        other_radius = np.concatenate([np.full((len(rows), 1), self.config.robot.radius_m), self.human_radius[rows], self.human_radius[rows]], axis=1)
        mask = np.concatenate([np.ones((len(rows), 1), bool), self.human_present[rows], self.human_present[rows]], axis=1)
        mask[np.arange(len(rows)), 1 + cols] = False
        mask[np.arange(len(rows)), 1 + n + cols] = False
        ok = valid_candidates(candidates, self.human_radius[rows, cols], others, other_radius, mask, self.config.reward.discomfort_distance_m)
        if self.layout.has_obstacles:
            ok &= clear_of_obstacles(candidates, self.human_radius[rows, cols], self.polygons.select(rows), self.edges.select(rows))
        found = ok.any(axis=1)
        # A human with no valid candidate keeps its goal and tries again next step (bounded work).
        first = np.argmax(ok, axis=1)
        self.human_goal[rows[found], cols[found]] = candidates[found, first[found]]

    # -------------------------------------------------------------------------------------- step
    def executed_velocity(self, actions: np.ndarray) -> np.ndarray:
        """(B, 2) the base's velocity for commands `actions`: each scaled down to its episode's top
        speed (RobotConfig.max_speed_mps, or a slow episode's cap)."""
        return limit_speed(np.asarray(actions, dtype=float), self.robot_max_speed[:, None])

    def step(self, actions: np.ndarray):
        """Advances every episode by dt; returns (obs, reward, terminated, truncated, info)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        config = self.config
        dt = config.dt_s
        actions = np.asarray(actions, dtype=float)
        if actions.shape != (self.num_envs, 2) or not np.all(np.isfinite(actions)):
            raise ValueError(f"actions: must be finite with shape ({self.num_envs}, 2), got shape {actions.shape}")
        robot_velocity = self.executed_velocity(actions)

        human_velocity = self.crowd_velocities()
        hands_velocity = patient_velocity(
            config.patient, self.patient_state, self.rng, robot_velocity, self.patient_position, self.handle_position(), dt
        )
        displacement, end_velocity = base_response(self.robot_velocity, robot_velocity, dt,
                                                   config.robot.velocity_time_constant_s, config.robot.max_acceleration_mps2)
        acceleration = (end_velocity - self.robot_velocity) / dt
        jerk = _norm(acceleration - self.previous_acceleration) / dt
        self.jerk_sum += np.where(self.steps >= 1, jerk, 0.0)
        self.previous_acceleration = acceleration
        self.robot_velocity = end_velocity
        self.robot_position = self.robot_position + displacement
        self.patient_velocity = hands_velocity
        self.patient_position = self.patient_position + dt * hands_velocity
        self.human_velocity = human_velocity
        self.human_position = self.human_position + dt * human_velocity
        self.steps += 1
        # |v| dt for the instant base, as before the base models: the same bits at any dt.
        self.path_length += _norm(robot_velocity) * dt if config.robot.instant_base else _norm(displacement)

        d = self.distances()
        tolerance = config.robot.goal_tolerance_m
        reward = paper_reward(config.reward, d["d_min"], d["d_pr"], d["d_o"], d["d_goal"], self.previous_goal_distance, tolerance)
        outcome = episode_outcome(config.reward, d["d_min"], d["d_pr"], d["d_o"], d["d_goal"], tolerance, self.steps, config.max_steps)
        self.previous_goal_distance = d["d_goal"]
        self.min_human_distance = np.minimum(self.min_human_distance, d["d_min"])
        self.intimate_steps += d["d_min"] < INTIMATE_DISTANCE_M
        self.contact_lost |= loses_contact(config.reward, d["d_min"], d["d_pr"])
        self.update_human_goals()

        all_rows = np.arange(self.num_envs)
        obs = self.observe(all_rows, reset=False)
        ended = outcome != RUNNING
        info = {"outcome": outcome, "episode_id": self.episode_id.copy()}
        if ended.any():
            rows = np.flatnonzero(ended)
            steps = self.steps.astype(float)
            info.update(
                steps=self.steps.copy(),
                nav_time_s=steps * dt,
                path_length_m=self.path_length.copy(),
                min_human_distance_m=self.min_human_distance.copy(),
                intimate_share=self.intimate_steps / np.maximum(steps, 1.0),
                # A one-step episode has no jerk term: undefined (as the Drake engine's record), not 0.
                mean_jerk_mps3=np.where(steps >= 2, self.jerk_sum / np.maximum(steps - 1.0, 1.0), np.nan),
                contact_lost=self.contact_lost.astype(float),
                final_obs={key: value.copy() for key, value in obs.items()},
                _final_obs=ended.copy(),
            )
            self._reset_rows(rows)
            fresh = self.observe(rows, reset=True)
            for key in obs:
                obs[key][rows] = fresh[key]
        terminated = ended & (outcome != OUTCOME_NAMES.index("timeout"))
        truncated = ended & ~terminated
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------------------- observation
    def visible(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows), N): present humans inside the robot's field of view."""
        obs_config = self.config.observation
        if obs_config.fov_center == "heading":
            centre = self.robot_heading[rows]
        else:
            # DS-RNN: a holonomic robot looks along its velocity (atan2(0, 0) = 0 when standing).
            v = self.robot_velocity[rows]
            centre = np.arctan2(v[:, 1], v[:, 0])
        offset = self.human_position[rows] - self.robot_position[rows, None]
        norm = _norm(offset)
        along = offset[..., 0] * np.cos(centre)[:, None] + offset[..., 1] * np.sin(centre)[:, None]
        cos_angle = np.clip(along / np.where(norm > 0, norm, 1.0), -1.0, 1.0)
        # The angle is within fov / 2 (<= 180 deg) exactly when its cosine is at least cos(fov / 2).
        inside = cos_angle >= np.cos(np.radians(obs_config.fov_deg) / 2)
        return inside & self.human_present[rows]

    def observe(self, rows: np.ndarray, reset: bool) -> dict[str, np.ndarray]:
        """The observation of episodes `rows`; `reset` marks their first step (no belief coasting)."""
        config = self.config
        obs_config = config.observation
        visible = self.visible(rows)
        seen = self.last_seen[rows]
        if not reset:
            # DS-RNN's belief for humans out of view: straight on at the last observed velocity.
            seen[..., :2] += config.dt_s * seen[..., 2:]
        truth = np.concatenate([self.human_position[rows], self.human_velocity[rows]], axis=-1)
        seen = np.where(visible[..., None], truth, seen)
        self.last_seen[rows] = seen
        position, velocity = self.robot_position[rows], self.robot_velocity[rows]
        m = len(rows)
        goal = self.robot_goal[rows]
        if self.planner is not None:
            self.planner.update(self.robot_goal, self.polygons)
            goal = self.planner.waypoint(position, rows)
        node = [
            position,
            velocity,
            goal,
            np.full((m, 1), config.robot.max_speed_mps),
            self.robot_heading[rows, None],
            np.full((m, 1), config.robot.radius_m),
        ]
        if obs_config.goal_offset:
            node.append(goal - position)
        robot_node = np.concatenate(node, axis=1)
        noise = self.rng.normal(0.0, obs_config.patient_velocity_noise_mps, (m, 2))
        patient_velocity = self.patient_velocity[rows] + noise
        gain = obs_config.patient_velocity_lag_gain
        if gain < 1.0 and not reset:
            previous = self.observed_patient_velocity[rows]
            patient_velocity = previous + gain * (patient_velocity - previous)
        self.observed_patient_velocity[rows] = patient_velocity
        obs = {
            "robot_node": robot_node.astype(np.float32),
            "robot_temporal_edge": np.concatenate([position, velocity], axis=1).astype(np.float32),
            "spatial_edges": (seen[..., :2] - position[:, None]).astype(np.float32),
            "visible_mask": visible,
            "patient_velocity": patient_velocity.astype(np.float32),
        }
        if obs_config.patient_offset:  # drawn after the velocity noise: runs without it keep their draws
            offset = self.hands_offset()[rows]
            offset += self.rng.normal(0.0, obs_config.patient_offset_noise_m, (m, 2))
            obs["patient_offset"] = offset.astype(np.float32)
        if obs_config.lidar:
            obs["lidar"] = lidar_features(self._lidar(rows), self.robot_heading[rows], obs_config).astype(np.float32)
        return obs

    def _lidar(self, rows: np.ndarray) -> np.ndarray:
        from conav_drake.perception.raycast import cast_rays

        obs_config = self.config.observation
        heading = self.robot_heading[rows]
        origin = self.robot_position[rows] + rotate(heading, np.array(FRONT_LIDAR_XY_YAW[:2]))
        angles = lidar_beam_angles(obs_config)
        circles = np.concatenate([self.human_position[rows], self.human_radius[rows, :, None]], axis=-1)
        segments, segment_mask = segments_for_raycast(self.edges)
        return cast_rays(
            origin,
            heading + FRONT_LIDAR_XY_YAW[2],
            angles,
            circles=circles,
            circle_mask=self.human_present[rows],
            segments=segments[rows],
            segment_mask=segment_mask[rows],
            max_range=obs_config.lidar_max_range_m,
        )

