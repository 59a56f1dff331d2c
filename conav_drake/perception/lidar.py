"""Lidar simulation: Hokuyo UST-10LX-class scans from the ray caster plus a sensor-error layer.

`LidarModel` is the sensor's typed config: beam layout, range limits and the error model
(Gaussian range noise, dropouts that read max range, mixed pixels at depth edges). Defaults are the
datasheet values in conav_drake.platform. `LidarModel.corrupt` turns clean ranges into noisy ones,
so the world can use clean or noisy scans of the same geometry; `simulate_scans` casts from a
lidar mounted on the robot (front or rear mount pose in {R}).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from conav_drake import platform
from conav_drake.config import check_positive, check_range
from conav_drake.perception.frames import compose
from conav_drake.perception.raycast import RayHits, beam_angles, cast_rays

FRONT_MOUNT = platform.FRONT_LIDAR_XY_YAW
REAR_MOUNT = platform.REAR_LIDAR_XY_YAW


@dataclass(frozen=True)
class LidarModel:
    """A planar scanner: beam layout, range limits and error model."""

    fov_deg: float = math.degrees(platform.LIDAR_FOV_RAD)
    step_deg: float = math.degrees(platform.LIDAR_ANGULAR_STEP_RAD)
    range_min_m: float = platform.LIDAR_RANGE_MIN_M
    range_max_m: float = platform.LIDAR_RANGE_MAX_M
    # 1-sigma range noise; the UST-10LX datasheet states +-40 mm accuracy, typical repeatability ~10-20 mm.
    range_noise_std_m: float = 0.015
    # Probability that a beam returns nothing (reads range_max_m), e.g. on dark or glossy surfaces.
    dropout_probability: float = 0.01
    # At a depth edge (neighbouring beams differ by more than mixed_pixel_jump_m) the spot straddles
    # both surfaces; with this probability the reading lands between them (a "veil" point).
    mixed_pixel_probability: float = 0.3
    mixed_pixel_jump_m: float = 0.15

    def __post_init__(self):
        check_range("fov_deg", self.fov_deg, 1.0, 360.0)
        check_range("step_deg", self.step_deg, 0.01, self.fov_deg)
        check_range("range_min_m", self.range_min_m, 0.0, None)
        check_positive("range_max_m", self.range_max_m)
        check_range("range_max_m", self.range_max_m, self.range_min_m + 1e-6, None)
        check_range("range_noise_std_m", self.range_noise_std_m, 0.0, 1.0)
        check_range("dropout_probability", self.dropout_probability, 0.0, 1.0)
        check_range("mixed_pixel_probability", self.mixed_pixel_probability, 0.0, 1.0)
        check_positive("mixed_pixel_jump_m", self.mixed_pixel_jump_m)

    @property
    def angles(self) -> np.ndarray:
        """Beam angles (K,) in the lidar frame {L}."""
        return beam_angles(math.radians(self.fov_deg), math.radians(self.step_deg))

    def corrupt(self, ranges: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Noisy copy of clean ranges (..., K): mixed pixels, then Gaussian noise, then dropouts."""
        clean = np.asarray(ranges, dtype=float)
        noisy = clean.copy()
        if self.mixed_pixel_probability > 0 and clean.shape[-1] > 1:
            # Each beam may mix with its next neighbour when the two see different depths.
            neighbour = np.concatenate([clean[..., 1:], clean[..., -1:]], axis=-1)
            edge = np.abs(neighbour - clean) > self.mixed_pixel_jump_m
            mixed = edge & (rng.random(clean.shape) < self.mixed_pixel_probability)
            fraction = rng.random(clean.shape)
            noisy = np.where(mixed, clean + fraction * (neighbour - clean), noisy)
        returned = noisy < self.range_max_m
        noisy = noisy + returned * rng.normal(0.0, self.range_noise_std_m, clean.shape)
        dropped = rng.random(clean.shape) < self.dropout_probability
        noisy = np.where(dropped | ~returned, self.range_max_m, noisy)
        return np.clip(noisy, self.range_min_m, self.range_max_m)


def simulate_scans(
    model: LidarModel,
    robot_poses: np.ndarray,
    mount,
    *,
    circles=None,
    circle_mask=None,
    segments=None,
    segment_mask=None,
    rng: np.random.Generator | None = None,
) -> RayHits:
    """Scans (B, K) of a lidar at `mount` (x, y, yaw in {R}) on robots at world poses (B, 3).

    With an rng the ranges carry the model's errors; without one they are clean. hit_index always
    refers to the clean geometry (which primitive each beam would see).
    """
    sensor = compose(np.asarray(robot_poses, dtype=float), np.asarray(mount, dtype=float))
    hits = cast_rays(
        sensor[:, 0:2],
        sensor[:, 2],
        model.angles,
        circles=circles,
        circle_mask=circle_mask,
        segments=segments,
        segment_mask=segment_mask,
        range_min=model.range_min_m,
        max_range=model.range_max_m,
        return_hits=True,
    )
    if rng is None:
        return hits
    return RayHits(ranges=model.corrupt(hits.ranges, rng), hit_index=hits.hit_index)
