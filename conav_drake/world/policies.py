"""Robot policies for the fast world and the protocol they share.

A policy is any object with

    __call__(observation: dict[str, np.ndarray]) -> np.ndarray   # (B, 2) velocity commands
    reset(done: np.ndarray) -> None                               # (B,) bool: episodes that ended

`reset` is called after each step with the episodes that ended (and were auto-reset), so a
recurrent or stateful policy can clear those rows. A safety filter sits between a policy and the
world with `Filtered(policy, filter)`, where `filter(observation, actions) -> actions`; the filter
may read the world's state (e.g. `world.human_position`) for its constraints.

The scripted policies are patient-unaware, so evaluation works before learning exists:
`straight` drives at v_max to the goal, `orca` treats the robot as an ORCA agent (DS-RNN's ORCA
baseline: it knows the humans it sees, their velocities and radii, and the static map).
`patient_follow` is privileged (it reads the true patient position) and exists to measure the
patient models under a robot that does the best it can to keep contact (docs/world.md). `guide`
(privileged too) is ORCA around patient_follow's command: the teacher for imitation learning.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Protocol

import numpy as np

from conav_drake.config import ConfigError
from conav_drake.world.navigation import ROBOT_PLAN_MARGIN_M, robot_navigation_field
from conav_drake.world.orca import OrcaConfig, orca_velocities
from conav_drake.world.world import command_for_displacement


class Policy(Protocol):
    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray: ...

    def reset(self, done: np.ndarray) -> None: ...


def _goal_velocity(observation, speed: float, dt: float, direction: np.ndarray | None = None, goal: np.ndarray | None = None) -> np.ndarray:
    """Towards the observed goal (or `goal` (B, 2), if given) at `speed` (along `direction`, unit
    (B, 2), if given, else straight), slowing so as to stop on it rather than overshoot."""
    node = observation["robot_node"].astype(float)
    to_goal = (node[:, 4:6] if goal is None else goal) - node[:, 0:2]
    distance = np.linalg.norm(to_goal, axis=-1, keepdims=True)
    step_speed = np.minimum(speed, distance / dt)
    if direction is None:
        direction = to_goal / np.where(distance > 0, distance, 1.0)
    return direction * step_speed


class StraightPolicy:
    """Straight to the goal at v_max."""

    def __init__(self, world):
        self.speed = world.config.robot.max_speed_mps
        self.dt = world.config.dt_s

    def __call__(self, observation):
        return _goal_velocity(observation, self.speed, self.dt)

    def reset(self, done):
        pass


class OrcaPolicy:
    """The robot as an ORCA agent heading for its goal, avoiding the humans in its field of view."""

    avoids_map = True  # ORCA's static-obstacle constraints (RVO2's obstacles)
    map_margin_m = 0.01  # kept beyond the reward's static distance from the map
    # The plain ORCA robot also keeps the static margin from people (as measured in docs/world.md
    # and docs/control.md); the guide keeps only DS-RNN's safety space from them.
    static_margin_from_people = True

    def __init__(self, world, orca: OrcaConfig | None = None):
        self.world = world
        self.orca = world.config.crowd.orca if orca is None else orca

    def preferred_velocity(self, observation) -> np.ndarray:
        """The velocity ORCA would take without anyone around: straight to the goal at v_max."""
        return _goal_velocity(observation, self.world.config.robot.max_speed_mps, self.world.config.dt_s)

    def __call__(self, observation):
        w = self.world
        config = w.config
        crowd = self.orca
        b, n = w.human_present.shape
        visible = observation["visible_mask"].astype(bool)
        position = np.concatenate([w.robot_position[:, None], w.human_position], axis=1)
        velocity = np.concatenate([w.robot_velocity[:, None], w.human_velocity], axis=1)
        # The robot keeps the reward's static margin from the map (a d_o < 0.3 m ends the episode)
        # and, from people, that margin or DS-RNN's safety space (static_margin_from_people).
        static_pad = max(crowd.safety_space, config.reward.static_distance_m)
        people_pad = static_pad if self.static_margin_from_people else crowd.safety_space
        body = np.full((b, 1), config.robot.radius_m)
        radius = np.concatenate([body + people_pad, w.human_radius + crowd.safety_space], axis=1) + 0.01
        obstacle_radius = radius.copy()
        obstacle_radius[:, 0] = config.robot.radius_m + static_pad + self.map_margin_m
        max_speed = np.concatenate([np.full((b, 1), config.robot.max_speed_mps), w.human_speed], axis=1)
        pref = np.zeros_like(position)
        pref[:, 0] = self.preferred_velocity(observation)
        sees = np.zeros((b, n + 1, n + 1), dtype=bool)
        sees[:, 0, 1:] = visible
        edges = w.edges if w.layout.has_obstacles and self.avoids_map else None
        velocities = orca_velocities(position, velocity, radius, max_speed, pref, sees, crowd, config.dt_s, edges, obstacle_radius)
        return velocities[:, 0]

    def reset(self, done):
        pass


class PatientFollowPolicy:
    """Privileged: heads for the goal but moves the handle onto the patient's hands first.

    The command is the goal velocity, limited in acceleration, plus the correction that would put
    the handle on the hands within one step; it measures how much contact any robot can keep. A
    base that lags or is acceleration-limited (RobotConfig.velocity_time_constant_s,
    max_acceleration_mps2) gets the command whose displacement over the step is that one's (per
    axis, before the world caps the command's speed, as it caps the instant base's).
    """

    def __init__(self, world, acceleration_mps2: float = 1.0, use_map: bool = False, map_margin_m: float = 0.02):
        self.world = world
        self.max_step = acceleration_mps2 * world.config.dt_s
        self.planner = None
        if use_map and world.layout.has_obstacles:
            self.planner = robot_navigation_field(world.config, world.polygons, map_margin_m)

    def __call__(self, observation):
        w = self.world
        dt = w.config.dt_s
        direction = None
        if self.planner is not None:
            self.planner.update(w.robot_goal, w.polygons)
            direction = self.planner.direction(w.robot_position)
        # The true goal, whatever the observation's goal input (ObservationConfig.goal_input) says.
        goal = _goal_velocity(observation, w.config.robot.max_speed_mps, dt, direction, w.robot_goal)
        change = goal - w.robot_velocity
        size = np.linalg.norm(change, axis=-1, keepdims=True)
        goal = w.robot_velocity + change * np.minimum(1.0, self.max_step / np.where(size > 0, size, 1.0))
        robot = w.config.robot
        if robot.instant_base:
            return goal + w.hands_offset() / dt
        return command_for_displacement(w.robot_velocity, goal * dt + w.hands_offset(), dt, robot.velocity_time_constant_s,
                                        robot.max_acceleration_mps2, 2.0 * robot.max_speed_mps)

    def reset(self, done):
        pass


class GuidePolicy(OrcaPolicy):
    """Privileged teacher for imitation: ORCA avoidance around PatientFollowPolicy's command.

    PatientFollowPolicy keeps contact but walks into people; OrcaPolicy avoids people but outruns
    the patient. Giving ORCA the patient-following command (capped at v_max) as its preferred
    velocity keeps both (measured in docs/policy.md). With static obstacles it heads along the
    shortest path around them (NavigationField) rather than straight at the goal, so a concave
    obstacle between it and the goal does not trap it; ORCA still keeps it off the obstacles.
    It reads the true patient, human and map states.
    """

    static_margin_from_people = False
    # Shorter horizons than the crowd's 5 s: with 5 s against the map the robot crawls beside
    # furniture, and against people it backs away from walkers it could pass (docs/world.md).
    time_horizon_s = 2.0
    time_horizon_obst_s = 0.5
    # 15 cm beyond the 0.3 m that counts as a static collision, rather than ORCA's 1 cm: room for
    # an imitating student's error (docs/policy.md, session 3); the same as its plan's.
    map_margin_m = ROBOT_PLAN_MARGIN_M
    global_plan = True  # head along the navigation field's shortest path (else straight at the goal)

    def __init__(self, world):
        orca = dataclasses.replace(
            world.config.crowd.orca, time_horizon=self.time_horizon_s, time_horizon_obst=self.time_horizon_obst_s
        )
        super().__init__(world, orca)
        self.follow = PatientFollowPolicy(world, use_map=self.global_plan, map_margin_m=self.map_margin_m)

    def preferred_velocity(self, observation) -> np.ndarray:
        velocity = self.follow(observation)
        speed = np.linalg.norm(velocity, axis=-1, keepdims=True)
        cap = self.world.config.robot.max_speed_mps
        return velocity * np.minimum(1.0, cap / np.where(speed > 0, speed, 1.0))


class LocalGuidePolicy(GuidePolicy):
    """The guide without the global plan: straight at the goal, ORCA around people and furniture.

    Its choice of side around a piece of furniture depends only on what is near, which a student
    that sees the map only through its lidar can imitate; the global plan's choice depends on
    geometry out of sight, and a student fitted by squared error averages "left" and "right" into
    "straight on". It gets stuck behind furniture more often (docs/policy.md, session 3).
    """

    global_plan = False


class Filtered:
    """A policy whose actions pass through `filter(observation, actions) -> actions`."""

    def __init__(self, policy: Policy, action_filter: Callable[[dict, np.ndarray], np.ndarray]):
        self.policy, self.action_filter = policy, action_filter

    def __call__(self, observation):
        return self.action_filter(observation, self.policy(observation))

    def reset(self, done):
        self.policy.reset(done)


class PathFollowPolicy(PatientFollowPolicy):
    """Privileged: PatientFollowPolicy along the static map's shortest path (the guide's plan and
    the `waypoint` observation's) without ORCA: what following that waypoint alone is worth."""

    def __init__(self, world):
        super().__init__(world, use_map=True, map_margin_m=ROBOT_PLAN_MARGIN_M)


SCRIPTED_POLICIES = {
    "straight": StraightPolicy,
    "orca": OrcaPolicy,
    "patient_follow": PatientFollowPolicy,
    "path_follow": PathFollowPolicy,
    "guide": GuidePolicy,
    "local_guide": LocalGuidePolicy,
}


def make_policy(name: str, world) -> Policy:
    if name not in SCRIPTED_POLICIES:
        raise ConfigError(f"policy: must be one of {sorted(SCRIPTED_POLICIES)}, got {name!r}")
    return SCRIPTED_POLICIES[name](world)
