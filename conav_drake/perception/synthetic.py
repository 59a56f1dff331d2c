"""Synthetic labelled rear-lidar data: a patient walking behind the robot among people and clutter.

One seeded, batched simulation serves training, evaluation and tests. Per episode:

- the patient's pelvis follows a smooth curved path at a speed in [0.4, 1.2] m/s; two legs (calf
  radius 0.05-0.07 m at the scan plane) alternate stance (fixed in the world) and swing at a
  cadence of 90-115 steps/min (`gait_leg_offsets`);
- the robot leads the patient, its pose set so that the pelvis sits near the handle
  (platform.HANDLE_IN_BASE less the patient's reach) with a slow jitter, so the robot's ego-motion
  is the patient's path plus a wobble;
- other people walk straight lines past the patient (some pass close, which tests identity
  keeping), with their own gait;
- leg-like clutter stands along the path: chair, walker and bed legs, IV poles, bins and carts,
  and corridor walls with door gaps.

Labels: every leg (patient's or another person's) hit by at least `min_visible_beams` beams is a
ground-truth detection; the label image marks the cells within the leg's radius of its centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from conav_drake import platform
from conav_drake.config import ConfigError, check_positive, check_range
from conav_drake.perception.frames import compose, inverse_pose, transform_points
from conav_drake.perception.grid import GridConfig
from conav_drake.perception.lidar import REAR_MOUNT, LidarModel, simulate_scans
from conav_drake.perception.raycast import boxes_to_segments

# Where the pelvis sits in {R} when the patient holds the handle with bent elbows.
NOMINAL_PELVIS_IN_ROBOT = (platform.HANDLE_IN_BASE[0] - platform.PATIENT_REACH_M, 0.0)


@dataclass(frozen=True)
class GaitConfig:
    """Ranges the patient's (and other walkers') gait parameters are drawn from."""

    speed_min_mps: float = 0.4
    speed_max_mps: float = 1.2
    cadence_min_steps_per_min: float = 90.0
    cadence_max_steps_per_min: float = 115.0
    leg_radius_min_m: float = 0.05
    leg_radius_max_m: float = 0.07
    hip_half_width_min_m: float = 0.08
    hip_half_width_max_m: float = 0.12

    def __post_init__(self):
        check_positive("speed_min_mps", self.speed_min_mps)
        check_range("speed_max_mps", self.speed_max_mps, self.speed_min_mps, 3.0)
        check_positive("cadence_min_steps_per_min", self.cadence_min_steps_per_min)
        check_range("cadence_max_steps_per_min", self.cadence_max_steps_per_min, self.cadence_min_steps_per_min, 200.0)
        check_positive("leg_radius_min_m", self.leg_radius_min_m)
        check_range("leg_radius_max_m", self.leg_radius_max_m, self.leg_radius_min_m, 0.2)
        check_positive("hip_half_width_min_m", self.hip_half_width_min_m)
        check_range("hip_half_width_max_m", self.hip_half_width_max_m, self.hip_half_width_min_m, 0.4)


@dataclass(frozen=True)
class SceneConfig:
    """Everything that shapes a synthetic episode (see the module docstring)."""

    dt_s: float = 0.1  # 10 Hz scans
    gait: GaitConfig = field(default_factory=GaitConfig)
    lidar: LidarModel = field(default_factory=LidarModel)
    grid: GridConfig = field(default_factory=GridConfig)
    max_turn_rate_radps: float = 0.3
    speed_wobble_mps: float = 0.1
    handle_jitter_m: float = 0.1  # slow wander of the pelvis about its nominal place in {R}
    max_other_people: int = 3
    close_pass_probability: float = 0.3  # another person passes 0.4-0.7 m beside or behind the patient
    max_clutter_objects: int = 6  # chairs, walkers, beds, poles, bins, carts
    wall_probability: float = 0.7  # per side of the corridor
    corridor_half_width_min_m: float = 1.0
    corridor_half_width_max_m: float = 2.0
    min_visible_beams: int = 2

    def __post_init__(self):
        check_range("dt_s", self.dt_s, 0.005, 1.0)
        check_range("max_turn_rate_radps", self.max_turn_rate_radps, 0.0, 2.0)
        check_range("speed_wobble_mps", self.speed_wobble_mps, 0.0, 1.0)
        check_range("handle_jitter_m", self.handle_jitter_m, 0.0, platform.CONTACT_DISTANCE_M)
        check_range("max_other_people", self.max_other_people, 0, 20)
        check_range("close_pass_probability", self.close_pass_probability, 0.0, 1.0)
        check_range("max_clutter_objects", self.max_clutter_objects, 0, 40)
        check_range("wall_probability", self.wall_probability, 0.0, 1.0)
        check_positive("corridor_half_width_min_m", self.corridor_half_width_min_m)
        check_range("corridor_half_width_max_m", self.corridor_half_width_max_m, self.corridor_half_width_min_m, 20.0)
        check_range("min_visible_beams", self.min_visible_beams, 1, 100)


@dataclass(frozen=True)
class Episodes:
    """B episodes of T scans. World quantities are in the world frame; *_lidar in the rear {L}."""

    config: SceneConfig
    robot_pose: np.ndarray  # (B, T, 3) world pose of {R}
    patient_position: np.ndarray  # (B, T, 2) pelvis, world
    patient_velocity: np.ndarray  # (B, T, 2) pelvis velocity, world (the gait velocity truth)
    legs_world: np.ndarray  # (B, T, P, 2) leg centres; legs 0, 1 are the patient's
    leg_person: np.ndarray  # (P,) person index of each leg (0 = patient)
    leg_exists: np.ndarray  # (B, P) the person is in this episode (a leg may still be hidden at times)
    leg_radius: np.ndarray  # (B, P)
    leg_visible: np.ndarray  # (B, T, P) hit by >= min_visible_beams beams
    legs_lidar: np.ndarray  # (B, T, P, 2) leg centres in the rear lidar frame
    ranges: np.ndarray  # (B, T, K) noisy rear scans

    @property
    def patient_velocity_in_robot(self) -> np.ndarray:
        """(B, T, 2) the gait velocity expressed in the robot's axes."""
        yaw = self.robot_pose[..., 2]
        c, s = np.cos(yaw), np.sin(yaw)
        vx, vy = self.patient_velocity[..., 0], self.patient_velocity[..., 1]
        return np.stack([c * vx + s * vy, -s * vx + c * vy], axis=-1)

    @property
    def patient_position_in_robot(self) -> np.ndarray:
        """(B, T, 2) the pelvis in {R}."""
        return transform_points(inverse_pose(self.robot_pose), self.patient_position[..., None, :])[..., 0, :]


def gait_leg_offsets(steps: np.ndarray, step_length: np.ndarray) -> np.ndarray:
    """Along-path offsets (..., 2) of the two legs from the pelvis, given the step count walked.

    Leg j is in stance for phase u = (steps + j) mod 2 in [0, 1): fixed in the world, so it moves
    from +L/2 to -L/2 relative to the pelvis while the pelvis advances one step length L. In swing
    (u in [1, 2)) it moves from -L/2 to +L/2 with a smooth (half-cosine) profile, peaking at about
    pi/2 times the mean swing speed, as a real swing foot does.
    """
    steps = np.asarray(steps, dtype=float)[..., None] + np.array([0.0, 1.0])
    phase = np.mod(steps, 2.0)
    stance = phase < 1.0
    swing = np.clip(phase - 1.0, 0.0, 1.0)
    length = np.asarray(step_length, dtype=float)[..., None]
    return np.where(stance, length * (0.5 - phase), length * (-0.5 + 0.5 * (1.0 - np.cos(np.pi * swing))))


def gait_leg_offsets_one(steps: float, step_length: float) -> tuple[float, float]:
    """`gait_leg_offsets` of one walker in plain floats: the same operations, so the same bits
    (tests/perception/test_fast_paths.py), without numpy's per-call cost. The Drake patient's hip
    targets need it at every plant step."""
    offsets = []
    for leg in (0.0, 1.0):
        phase = (steps + leg) % 2.0  # Python's float % is numpy's mod (fmod, then the divisor's sign)
        if phase < 1.0:
            offsets.append(step_length * (0.5 - phase))
        else:
            swing = min(max(phase - 1.0, 0.0), 1.0)
            offsets.append(step_length * (-0.5 + 0.5 * (1.0 - math.cos(math.pi * swing))))
    return offsets[0], offsets[1]


def _walker_legs(pelvis, heading, speed, steps, cadence_hz, hip_half_width):
    """World leg centres (..., 2, 2) of a walker at pelvis (..., 2) heading (...)."""
    offsets = gait_leg_offsets(steps, speed / cadence_hz)  # (..., 2)
    forward = np.stack([np.cos(heading), np.sin(heading)], -1)[..., None, :]
    left = np.stack([-np.sin(heading), np.cos(heading)], -1)[..., None, :]
    side = np.stack([hip_half_width, -hip_half_width], -1)[..., :, None]
    return pelvis[..., None, :] + offsets[..., None] * forward + side * left


def _smooth_wobble(rng, batch, times, amplitude, low_hz=0.03, high_hz=0.2):
    """(B, T) a sum of two random slow sinusoids bounded by amplitude."""
    freq = rng.uniform(low_hz, high_hz, (batch, 2, 1))
    phase = rng.uniform(0, 2 * np.pi, (batch, 2, 1))
    weight = rng.uniform(0.0, 0.5, (batch, 2, 1))
    return amplitude * np.sum(weight * np.sin(2 * np.pi * freq * times + phase), axis=1)


def _patient_path(config: SceneConfig, rng, batch: int, times: np.ndarray):
    """Pelvis position, velocity, heading, speed and step count (B, T) along a smooth curved path."""
    gait = config.gait
    substeps = 10  # integrate the path finer than the scan period
    fine = np.linspace(0.0, times[-1], (times.size - 1) * substeps + 1) if times.size > 1 else times
    base_speed = rng.uniform(gait.speed_min_mps, gait.speed_max_mps, (batch, 1))
    speed = np.clip(base_speed + _smooth_wobble(rng, batch, fine, config.speed_wobble_mps),
                    gait.speed_min_mps, gait.speed_max_mps)
    turn_rate = _smooth_wobble(rng, batch, fine, config.max_turn_rate_radps)
    dt = np.diff(fine, prepend=fine[0])
    heading = rng.uniform(-np.pi, np.pi, (batch, 1)) + np.cumsum(turn_rate * dt, axis=1)
    velocity = speed[..., None] * np.stack([np.cos(heading), np.sin(heading)], -1)
    position = rng.uniform(-5, 5, (batch, 1, 2)) + np.cumsum(velocity * dt[None, :, None], axis=1)
    cadence_hz = rng.uniform(gait.cadence_min_steps_per_min, gait.cadence_max_steps_per_min, (batch, 1)) / 60.0
    steps = rng.uniform(0, 2, (batch, 1)) + np.cumsum(cadence_hz * dt, axis=1)
    pick = slice(None, None, substeps)
    return position[:, pick], velocity[:, pick], heading[:, pick], speed[:, pick], steps[:, pick], cadence_hz


def _clutter(config: SceneConfig, rng, batch: int, path: np.ndarray, heading: np.ndarray):
    """Static circles (B, Mc, 3) and boxes (B, N, 5) standing beside the patient's path, with masks."""
    slots = config.max_clutter_objects
    legs_per_object = 4
    circles = np.zeros((batch, slots * legs_per_object, 3))
    circle_mask = np.zeros((batch, slots * legs_per_object), dtype=bool)
    boxes = np.zeros((batch, slots * legs_per_object, 5))
    box_mask = np.zeros((batch, slots * legs_per_object), dtype=bool)
    count = rng.integers(0, slots + 1, batch)
    steps = path.shape[1]
    for slot in range(slots):  # loop over object slots (a handful), vectorised over episodes
        present = slot < count
        at = rng.integers(0, steps, batch)
        kind = rng.integers(0, 6, batch)  # 0 chair, 1 walker, 2 bed, 3 IV pole, 4 bin, 5 cart
        half = np.select(
            [kind[:, None] == 0, kind[:, None] == 1, kind[:, None] == 2],
            [np.full((batch, 2), 0.21), np.tile([0.27, 0.22], (batch, 1)), np.tile([1.0, 0.45], (batch, 1))],
            np.zeros((batch, 2)),
        ) * rng.uniform(0.85, 1.15, (batch, 1))
        along = heading[np.arange(batch), at]
        # Beds and carts stand along the corridor; chairs, walkers and round things at any angle.
        aligned = (kind == 2) | (kind == 5)
        yaw = np.where(aligned, along + rng.normal(0.0, 0.1, batch), rng.uniform(-np.pi, np.pi, batch))
        # Keep the robot's and patient's swept corridor clear: the object's lateral reach plus the
        # robot's half width, its handle jitter and a margin.
        reach = np.select([kind <= 1, kind == 2, kind == 5], [np.linalg.norm(half, axis=1), half[:, 1], 0.3], 0.2)
        clearance = platform.BASE_WIDTH_M / 2 + config.handle_jitter_m + 0.1
        side = rng.choice([-1.0, 1.0], batch) * (clearance + reach + rng.uniform(0.0, 1.5, batch))
        centre = path[np.arange(batch), at] + side[:, None] * np.stack([-np.sin(along), np.cos(along)], -1)
        corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        local = corners[None] * half[:, None, :]
        legs = centre[:, None, :] + np.stack([c * local[..., 0] - s * local[..., 1], s * local[..., 0] + c * local[..., 1]], -1)
        leg_radius = np.select([kind == 0, kind == 1], [rng.uniform(0.012, 0.022, batch), np.full(batch, 0.0125)], 0.0)
        rows = slice(slot * legs_per_object, (slot + 1) * legs_per_object)
        round_legs = present & (kind <= 1)
        circles[:, rows, 0:2] = legs
        circles[:, rows, 2] = leg_radius[:, None]
        circle_mask[:, rows] = round_legs[:, None]
        # Single round objects take the first leg slot: IV pole (r 0.015-0.03) or bin (r 0.12-0.2).
        single = present & ((kind == 3) | (kind == 4))
        circles[:, rows.start, 0:2] = np.where(single[:, None], centre, circles[:, rows.start, 0:2])
        radius = np.where(kind == 3, rng.uniform(0.015, 0.03, batch), rng.uniform(0.12, 0.2, batch))
        circles[:, rows.start, 2] = np.where(single, radius, circles[:, rows.start, 2])
        circle_mask[:, rows.start] |= single
        # Beds stand on square legs; a cart is one box.
        bed = present & (kind == 2)
        boxes[:, rows, 0:2] = legs
        boxes[:, rows, 2:4] = rng.uniform(0.02, 0.035, (batch, 1, 1))
        boxes[:, rows, 4] = yaw[:, None]
        box_mask[:, rows] = bed[:, None]
        cart = present & (kind == 5)
        boxes[:, rows.start] = np.where(cart[:, None], np.concatenate(
            [centre, rng.uniform(0.25, 0.4, (batch, 1)), rng.uniform(0.18, 0.3, (batch, 1)), yaw[:, None]], -1),
            boxes[:, rows.start])
        box_mask[:, rows.start] |= cart
    return circles, circle_mask, boxes, box_mask


def _walls(config: SceneConfig, rng, batch: int, path: np.ndarray, heading: np.ndarray):
    """Corridor walls: the path offset to each side, one segment per second of path, with door gaps."""
    stride = max(1, round(1.0 / config.dt_s))
    points, along = path[:, ::stride], heading[:, ::stride]
    left = np.stack([-np.sin(along), np.cos(along)], -1)
    segments, masks = [], []
    for sign in (1.0, -1.0):
        half_width = rng.uniform(config.corridor_half_width_min_m, config.corridor_half_width_max_m, (batch, 1, 1))
        wall = points + sign * half_width * left
        segments.append(np.concatenate([wall[:, :-1], wall[:, 1:]], -1))
        present = rng.random((batch, 1)) < config.wall_probability
        doors = rng.random((batch, wall.shape[1] - 1)) < 0.15
        masks.append(present & ~doors)
    return np.concatenate(segments, 1), np.concatenate(masks, 1)


def _other_people(config: SceneConfig, rng, batch: int, times, path, patient_heading):
    """Legs (B, T, 2n, 2), radii (B, 2n) and presence (B, 2n) of people walking past the patient."""
    n = config.max_other_people
    gait = config.gait
    steps_t = times.size
    legs = np.zeros((batch, steps_t, 2 * n, 2))
    radius = np.zeros((batch, 2 * n))
    exists = np.zeros((batch, 2 * n), dtype=bool)
    count = rng.integers(0, n + 1, batch)
    rows = np.arange(batch)
    for person in range(n):  # a few people, vectorised over episodes and time
        at = rng.integers(0, steps_t, batch)
        close = rng.random(batch) < config.close_pass_probability
        distance = np.where(close, rng.uniform(0.4, 0.7, batch), rng.uniform(0.7, 2.5, batch))
        # Close passes go beside or behind the patient, never between the patient and the robot.
        bearing = np.where(close, patient_heading[rows, at] + rng.uniform(0.5 * np.pi, 1.5 * np.pi, batch),
                           rng.uniform(-np.pi, np.pi, batch))
        meet = path[rows, at] + distance[:, None] * np.stack([np.cos(bearing), np.sin(bearing)], -1)
        heading = rng.uniform(-np.pi, np.pi, batch)
        speed = rng.uniform(0.5, 1.4, batch)
        elapsed = times[None, :] - times[at][:, None]  # (B, T)
        pelvis = meet[:, None, :] + (speed[:, None] * elapsed)[..., None] * np.stack([np.cos(heading), np.sin(heading)], -1)[:, None, :]
        cadence_hz = rng.uniform(gait.cadence_min_steps_per_min, gait.cadence_max_steps_per_min, batch) / 60.0
        step_count = rng.uniform(0, 2, batch)[:, None] + cadence_hz[:, None] * times[None, :]
        hip = rng.uniform(gait.hip_half_width_min_m, gait.hip_half_width_max_m, batch)
        legs[:, :, 2 * person:2 * person + 2] = _walker_legs(
            pelvis, np.broadcast_to(heading[:, None], elapsed.shape), speed[:, None], step_count, cadence_hz[:, None],
            np.broadcast_to(hip[:, None], elapsed.shape))
        radius[:, 2 * person:2 * person + 2] = rng.uniform(gait.leg_radius_min_m, gait.leg_radius_max_m, (batch, 1))
        exists[:, 2 * person:2 * person + 2] = (person < count)[:, None]
    return legs, radius, exists


def simulate_episodes(config: SceneConfig, batch: int, steps: int, seed: int, patient_hidden=None) -> Episodes:
    """B episodes of T rear scans, all randomness from `seed`.

    patient_hidden (B, T) bool, optional: scans in which the patient's legs return nothing (fully
    occluded); everything else, including the random draws, is unchanged.
    """
    check_range("batch", batch, 1, None)
    check_range("steps", steps, 1, None)
    rng = np.random.default_rng(seed)
    times = np.arange(steps) * config.dt_s
    pelvis, velocity, heading, speed, step_count, cadence_hz = _patient_path(config, rng, batch, times)
    gait = config.gait
    hip = rng.uniform(gait.hip_half_width_min_m, gait.hip_half_width_max_m, (batch, 1))
    patient_legs = _walker_legs(pelvis, heading, speed, step_count, cadence_hz, np.broadcast_to(hip, speed.shape))
    patient_radius = rng.uniform(gait.leg_radius_min_m, gait.leg_radius_max_m, (batch, 1)).repeat(2, 1)

    # The robot leads: the pelvis sits at its nominal place in {R} plus a slow jitter; the robot's
    # yaw wanders a little about the walking direction.
    jitter = np.stack([_smooth_wobble(rng, batch, times, config.handle_jitter_m) for _ in range(2)], -1)
    pelvis_in_robot = np.asarray(NOMINAL_PELVIS_IN_ROBOT) + jitter
    robot_yaw = heading + _smooth_wobble(rng, batch, times, 0.15)
    robot_xy = pelvis - transform_points(np.concatenate([np.zeros_like(pelvis), robot_yaw[..., None]], -1),
                                         pelvis_in_robot[..., None, :])[..., 0, :]
    robot_pose = np.concatenate([robot_xy, robot_yaw[..., None]], -1)

    other_legs, other_radius, other_exists = _other_people(config, rng, batch, times, pelvis, heading)
    legs_world = np.concatenate([patient_legs, other_legs], axis=2)
    leg_radius = np.concatenate([patient_radius, other_radius], axis=1)
    leg_exists = np.concatenate([np.ones((batch, 2), dtype=bool), other_exists], axis=1)
    leg_person = np.repeat(np.arange(1 + config.max_other_people), 2)

    clutter, clutter_mask, boxes, box_mask = _clutter(config, rng, batch, pelvis, heading)
    box_segments, box_segment_mask = boxes_to_segments(boxes, box_mask)
    walls, wall_mask = _walls(config, rng, batch, pelvis, heading)
    segments = np.concatenate([walls, box_segments], 1)
    segment_mask = np.concatenate([wall_mask, box_segment_mask], 1)

    num_legs = legs_world.shape[2]
    # Bodies do not overlap: a passer-by's leg inside the robot's footprint (plus a margin) or
    # within a body radius of the patient's pelvis is where no leg can be; such legs are hidden.
    legs_in_robot = transform_points(inverse_pose(robot_pose)[:, :, None, :], legs_world[..., None, :])[..., 0, :]
    margin = 0.1
    in_robot = ((np.abs(legs_in_robot[..., 0]) <= platform.BASE_LENGTH_M / 2 + margin)
                & (np.abs(legs_in_robot[..., 1]) <= platform.BASE_WIDTH_M / 2 + margin))
    near_patient = np.linalg.norm(legs_world - pelvis[:, :, None, :], axis=-1) < platform.PATIENT_BODY_RADIUS_M
    leg_present = leg_exists[:, None, :] & ~((in_robot | near_patient) & (leg_person[None, None, :] > 0))
    if patient_hidden is not None:
        patient_hidden = np.asarray(patient_hidden, dtype=bool)
        if patient_hidden.shape != (batch, steps):
            raise ConfigError(f"patient_hidden: must have shape ({batch}, {steps}), got {patient_hidden.shape}")
        leg_present = leg_present & ~(patient_hidden[..., None] & (leg_person[None, None, :] == 0))
    leg_circles = np.concatenate([legs_world, np.broadcast_to(leg_radius[:, None, :, None], legs_world.shape[:3] + (1,))], -1)
    circles = np.concatenate([leg_circles, np.broadcast_to(clutter[:, None], (batch, steps) + clutter.shape[1:])], 2)
    circle_mask = np.concatenate([leg_present,
                                  np.broadcast_to(clutter_mask[:, None], (batch, steps) + clutter_mask.shape[1:])], 2)
    flat = batch * steps
    hits = simulate_scans(
        config.lidar,
        robot_pose.reshape(flat, 3),
        REAR_MOUNT,
        circles=circles.reshape(flat, -1, 3),
        circle_mask=circle_mask.reshape(flat, -1),
        segments=np.broadcast_to(segments[:, None], (batch, steps) + segments.shape[1:]).reshape(flat, -1, 4),
        segment_mask=np.broadcast_to(segment_mask[:, None], (batch, steps) + segment_mask.shape[1:]).reshape(flat, -1),
        rng=rng,
    )
    beams_on_leg = (hits.hit_index[:, :, None] == np.arange(num_legs)[None, None, :]).sum(axis=1)
    leg_visible = beams_on_leg.reshape(batch, steps, num_legs) >= config.min_visible_beams
    lidar_pose = compose(robot_pose, np.asarray(REAR_MOUNT))
    legs_lidar = transform_points(inverse_pose(lidar_pose), legs_world)
    return Episodes(
        config=config,
        robot_pose=robot_pose,
        patient_position=pelvis,
        patient_velocity=velocity,
        legs_world=legs_world,
        leg_person=leg_person,
        leg_exists=leg_exists,
        leg_radius=leg_radius,
        leg_visible=leg_visible & leg_present,
        legs_lidar=legs_lidar,
        ranges=hits.ranges.reshape(batch, steps, -1).astype(np.float32),
    )


def leg_label_images(legs_lidar, visible, radius, grid: GridConfig) -> np.ndarray:
    """(N, rows, cols) float32: 1 in cells whose centre is within `radius` of a visible leg centre.

    legs_lidar (N, P, 2), visible (N, P), radius (N, P) or a scalar.
    """
    centres = grid.cell_centres()  # (rows, cols, 2)
    legs = np.asarray(legs_lidar, dtype=float)
    radius = np.broadcast_to(np.asarray(radius, dtype=float), legs.shape[:2])
    distance_sq = np.sum((centres[None, None] - legs[:, :, None, None, :]) ** 2, axis=-1)  # (N, P, rows, cols)
    inside = (distance_sq <= radius[:, :, None, None] ** 2) & np.asarray(visible, dtype=bool)[:, :, None, None]
    return inside.any(axis=1).astype(np.float32)


def flatten_frames(episodes: Episodes):
    """Scans (N, K), leg centres (N, P, 2), visibility (N, P), radii (N, P) over all B*T frames."""
    batch, steps = episodes.ranges.shape[:2]
    num_legs = episodes.legs_lidar.shape[2]
    return (
        episodes.ranges.reshape(batch * steps, -1),
        episodes.legs_lidar.reshape(batch * steps, num_legs, 2),
        episodes.leg_visible.reshape(batch * steps, num_legs),
        np.broadcast_to(episodes.leg_radius[:, None], (batch, steps, num_legs)).reshape(batch * steps, num_legs),
    )
