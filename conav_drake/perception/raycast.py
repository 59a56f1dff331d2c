"""Batched 2D ray casting: K beams from B sensor origins against circles and line segments.

Everything is vectorised over episodes (B), beams (K) and primitives (M circles, S segments); there
is no Python loop over rays or episodes. Geometry in the scan plane is described by two primitive
kinds, which is enough for a hospital world seen at calf height:

- circles (B, M, 3) = (x, y, r): legs, people, poles, round table legs;
- segments (B, S, 4) = (x1, y1, x2, y2): walls, and boxes (beds, carts, square legs) as their
  four sides (`boxes_to_segments`).

A validity mask per primitive lets a batch hold a different number of objects per episode without
ragged arrays. The result is the clean range of the first intersection along each beam, clipped to
[range_min, max_range]; a beam that hits nothing reads max_range, as a real scanner's "no return".
Sensor noise, dropouts and mixed pixels are a separate layer (`conav_drake.perception.lidar`), so a
caller can use clean or noisy scans from the same geometry.

This module is plain numpy (no pydrake, no torch).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from conav_drake.config import ConfigError

# Rays (nearly) parallel to a segment never count as hitting it: a grazing hit is measure-zero.
_PARALLEL_EPS = 1e-12
# Episodes are processed in chunks so the (chunk, K, M) temporaries stay near this many elements:
# small enough to stay in cache (64 episodes x 1081 beams x 28 primitives: 156 ms with 4M, 100 ms
# with 60k elements per chunk on the dev machine, bench/perception.py raycast).
_CHUNK_ELEMENTS = 100_000


@dataclass(frozen=True)
class RayHits:
    """Ranges and, per beam, which primitive the first hit belongs to.

    hit_index indexes the concatenation [circles (M), segments (S)] of the episode: values in
    [0, M) are circles, [M, M + S) are segments, and -1 means no hit within max_range.
    """

    ranges: np.ndarray  # (B, K) float
    hit_index: np.ndarray  # (B, K) int


def beam_angles(fov_rad: float, step_rad: float) -> np.ndarray:
    """Beam angles in the sensor frame, symmetric about x: -fov/2 ... +fov/2 in `step` increments."""
    if not (np.isfinite(fov_rad) and 0 < fov_rad <= 2 * np.pi):
        raise ConfigError(f"fov_rad: must be in (0, 2*pi], got {fov_rad!r}")
    if not (np.isfinite(step_rad) and 0 < step_rad <= fov_rad):
        raise ConfigError(f"step_rad: must be in (0, fov_rad], got {step_rad!r}")
    count = int(round(fov_rad / step_rad)) + 1
    return np.linspace(-fov_rad / 2, fov_rad / 2, count)


def boxes_to_segments(boxes: np.ndarray, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The four sides of each box as segments.

    boxes: (..., N, 4) axis-aligned (cx, cy, half_x, half_y) or (..., N, 5) oriented
    (cx, cy, half_x, half_y, yaw). Returns segments (..., 4N, 4) and their mask (..., 4N); the
    sides of box n are segments 4n .. 4n+3.
    """
    boxes = np.asarray(boxes, dtype=float)
    if boxes.ndim < 2 or boxes.shape[-1] not in (4, 5):
        raise ConfigError(
            f"boxes: must have shape (..., N, 4) = (cx, cy, half_x, half_y) or (..., N, 5) with yaw, "
            f"got {boxes.shape}"
        )
    if mask is None:
        mask = np.ones(boxes.shape[:-1], dtype=bool)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != boxes.shape[:-1]:
        raise ConfigError(f"boxes mask: must have shape {boxes.shape[:-1]}, got {mask.shape}")
    yaw = boxes[..., 4] if boxes.shape[-1] == 5 else np.zeros(boxes.shape[:-1])
    centre = boxes[..., None, 0:2]  # (..., N, 1, 2)
    # Corners counter-clockwise in the box frame, then rotated and shifted into the world.
    signs = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    local = signs * boxes[..., None, 2:4]  # (..., N, 4, 2)
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    corners = centre + np.stack([c * local[..., 0] - s * local[..., 1], s * local[..., 0] + c * local[..., 1]], -1)
    ends = np.roll(corners, -1, axis=-2)
    segments = np.concatenate([corners, ends], axis=-1)  # (..., N, 4, 4)
    new_shape = boxes.shape[:-2] + (4 * boxes.shape[-2], 4)
    return segments.reshape(new_shape), np.repeat(mask, 4, axis=-1)


def _batch_array(name: str, value, batch: int, width: int) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim != 3 or array.shape[0] != batch or array.shape[2] != width:
        raise ConfigError(f"{name}: must have shape ({batch}, N, {width}), got {array.shape}")
    return array


def _batch_mask(name: str, value, shape: tuple[int, int]) -> np.ndarray:
    if value is None:
        return np.ones(shape, dtype=bool)
    mask = np.asarray(value, dtype=bool)
    if mask.shape != shape:
        raise ConfigError(f"{name}: must have shape {shape}, got {mask.shape}")
    return mask


def _circle_distances(origin, direction, circles, mask) -> np.ndarray:
    """(b, K, M) distance to the first intersection with each circle, inf where none."""
    # |o + t d - c|^2 = r^2 with |d| = 1:  t^2 + 2 t d.(o - c) + |o - c|^2 - r^2 = 0.
    offset = origin[:, None, :] - circles[:, :, 0:2]  # (b, M, 2)
    half_b = np.einsum("bkd,bmd->bkm", direction, offset)
    c_term = np.sum(offset**2, axis=-1) - circles[:, :, 2] ** 2  # (b, M)
    discriminant = half_b**2 - c_term[:, None, :]
    root = np.sqrt(np.maximum(discriminant, 0.0))
    near, far = -half_b - root, -half_b + root
    # The first intersection ahead of the sensor; from inside a circle that is its far wall.
    t = np.where(near >= 0.0, near, far)
    valid = (discriminant >= 0.0) & (t >= 0.0) & mask[:, None, :]
    return np.where(valid, t, np.inf)


def _segment_distances(origin, direction, segments, mask) -> np.ndarray:
    """(b, K, S) distance along each beam to each segment, inf where the beam misses it."""
    # o + t d = p + u e  =>  t = (w x e) / (d x e),  u = (w x d) / (d x e),  w = p - o.
    start = segments[:, :, 0:2]
    edge = segments[:, :, 2:4] - start  # (b, S, 2)
    w = start - origin[:, None, :]  # (b, S, 2)
    dx, dy = direction[..., 0][:, :, None], direction[..., 1][:, :, None]  # (b, K, 1)
    ex, ey = edge[..., 0][:, None, :], edge[..., 1][:, None, :]  # (b, 1, S)
    wx, wy = w[..., 0][:, None, :], w[..., 1][:, None, :]
    denominator = dx * ey - dy * ex  # (b, K, S)
    parallel = np.abs(denominator) < _PARALLEL_EPS
    safe = np.where(parallel, 1.0, denominator)
    t = (wx * ey - wy * ex) / safe
    u = (wx * dy - wy * dx) / safe
    valid = ~parallel & (t >= 0.0) & (u >= 0.0) & (u <= 1.0) & mask[:, None, :]
    return np.where(valid, t, np.inf)


def cast_rays(
    origins: np.ndarray,
    headings,
    angles: np.ndarray,
    *,
    circles: np.ndarray | None = None,
    circle_mask: np.ndarray | None = None,
    segments: np.ndarray | None = None,
    segment_mask: np.ndarray | None = None,
    range_min: float = 0.0,
    max_range: float = 10.0,
    return_hits: bool = False,
) -> np.ndarray | RayHits:
    """Ranges (B, K) of K beams cast from B origins against circles and segments.

    origins (B, 2): sensor positions in the world; headings (B,) or a scalar: world yaw of each
    sensor's x axis; angles (K,): beam angles in the sensor frame. circles (B, M, 3) = (x, y, r)
    with circle_mask (B, M); segments (B, S, 4) = (x1, y1, x2, y2) with segment_mask (B, S); a
    missing mask means all valid. Returns ranges clipped to [range_min, max_range] (no hit reads
    max_range), or a RayHits with the hit primitive of each beam when return_hits is True.
    """
    origins = np.asarray(origins, dtype=float)
    if origins.ndim != 2 or origins.shape[1] != 2:
        raise ConfigError(f"origins: must have shape (B, 2), got {origins.shape}")
    batch = origins.shape[0]
    headings = np.broadcast_to(np.asarray(headings, dtype=float), (batch,))
    angles = np.asarray(angles, dtype=float)
    if angles.ndim != 1:
        raise ConfigError(f"angles: must have shape (K,), got {angles.shape}")
    if not (0.0 <= range_min < max_range and np.isfinite(max_range)):
        raise ConfigError(f"range_min, max_range: need 0 <= range_min < max_range < inf, got {range_min}, {max_range}")
    circles = np.zeros((batch, 0, 3)) if circles is None else _batch_array("circles", circles, batch, 3)
    segments = np.zeros((batch, 0, 4)) if segments is None else _batch_array("segments", segments, batch, 4)
    circle_mask = _batch_mask("circle_mask", circle_mask, circles.shape[:2])
    segment_mask = _batch_mask("segment_mask", segment_mask, segments.shape[:2])
    if np.any(circles[:, :, 2][circle_mask] < 0.0):
        raise ConfigError("circles: radius (column 2) must be >= 0 for valid circles")

    num_beams, num_circles = angles.size, circles.shape[1]
    world_angles = headings[:, None] + angles[None, :]
    directions = np.stack([np.cos(world_angles), np.sin(world_angles)], axis=-1)  # (B, K, 2)
    ranges = np.full((batch, num_beams), float(max_range))
    hit_index = np.full((batch, num_beams), -1, dtype=np.int64)
    per_episode = max(1, num_beams * (num_circles + segments.shape[1]))
    chunk = max(1, _CHUNK_ELEMENTS // per_episode)
    for start in range(0, batch, chunk):  # bounds memory; each chunk is fully vectorised
        rows = slice(start, start + chunk)
        distances = np.concatenate(
            [
                _circle_distances(origins[rows], directions[rows], circles[rows], circle_mask[rows]),
                _segment_distances(origins[rows], directions[rows], segments[rows], segment_mask[rows]),
            ],
            axis=-1,
        )
        if distances.shape[-1] == 0:
            continue
        first = np.argmin(distances, axis=-1)
        nearest = np.take_along_axis(distances, first[..., None], axis=-1)[..., 0]
        hit = nearest <= max_range
        ranges[rows] = np.where(hit, np.maximum(nearest, range_min), max_range)
        hit_index[rows] = np.where(hit, first, -1)
    if return_hits:
        return RayHits(ranges=ranges, hit_index=hit_index)
    return ranges


# Beams within this many beam spacings of a circle's angular extent are tested exactly; farther
# ones provably miss it (the margin dwarfs the rounding of the tangent test).
_CULL_MARGIN_BEAMS = 2.0


def cast_rays_culled(
    origin,
    heading: float,
    angles: np.ndarray,
    circles: np.ndarray,
    segments: np.ndarray,
    range_min: float = 0.0,
    max_range: float = 10.0,
) -> np.ndarray:
    """`cast_rays` for one sensor, ranges (K,), testing each circle only against the beams near it.

    A circle at distance D subtends +-asin(r / D) and one beyond max_range + r is never reached, so
    the dense (K, M) intersection test is done only for those (beam, circle) pairs, with the same
    floating-point operations as `cast_rays`: the ranges are bit-identical (tested). Segments (few:
    boxes and walls) are tested densely as there. `angles` must be ascending (a scanner's beams).
    """
    origin = np.asarray(origin, dtype=float).reshape(1, 2)
    angles = np.asarray(angles, dtype=float)
    circles = np.asarray(circles, dtype=float).reshape(-1, 3)
    segments = np.asarray(segments, dtype=float).reshape(-1, 4)
    if not (0.0 <= range_min < max_range and np.isfinite(max_range)):
        raise ConfigError(f"range_min, max_range: need 0 <= range_min < max_range < inf, got {range_min}, {max_range}")
    if np.any(circles[:, 2] < 0.0):
        raise ConfigError("circles: radius (column 2) must be >= 0 for valid circles")
    world_angles = np.asarray(heading, dtype=float).reshape(1)[:, None] + angles[None, :]
    directions = np.stack([np.cos(world_angles), np.sin(world_angles)], axis=-1)  # (1, K, 2)
    nearest = np.full(angles.size, np.inf)

    offset = origin - circles[:, 0:2]  # (M, 2), as in _circle_distances
    distance = np.hypot(offset[:, 0], offset[:, 1])
    # Conservative reach test: a hit is at t >= D - r (the 1e-6 m slack covers rounding).
    reachable = distance - circles[:, 2] <= max_range + 1e-6
    if np.any(reachable):
        spacing = float(np.max(np.diff(angles))) if angles.size > 1 else np.pi
        index = np.flatnonzero(reachable)
        radius = circles[index, 2]
        inside = distance[index] <= radius * (1.0 + 1e-9) + 1e-12
        half_width = np.arcsin(np.minimum(radius / np.maximum(distance[index], 1e-300), 1.0))
        half_width = half_width + _CULL_MARGIN_BEAMS * spacing
        everywhere = inside | (half_width >= np.pi / 2)  # a near circle: test every beam
        # Bearing relative to the sensor's x axis, wrapped to [-pi, pi); its beam window is also
        # looked up shifted by +-2 pi (disjoint copies, since the window is narrower than pi).
        bearing = np.arctan2(-offset[index, 1], -offset[index, 0]) - float(heading)
        bearing = np.mod(bearing + np.pi, 2 * np.pi) - np.pi
        centres = bearing[:, None] + np.array([-2 * np.pi, 0.0, 2 * np.pi])  # (M', 3)
        low = np.searchsorted(angles, centres - half_width[:, None], side="left")
        high = np.searchsorted(angles, centres + half_width[:, None], side="right")
        low[everywhere] = [0, 0, 0]
        high[everywhere] = [0, angles.size, 0]
        counts = np.maximum(high - low, 0).ravel()
        owner = index[np.repeat(np.arange(index.size), 3)]
        owner = np.repeat(owner, counts)
        starts = np.cumsum(counts) - counts
        beam = np.arange(counts.sum()) + np.repeat(low.ravel() - starts, counts)
        if beam.size:
            # The same operations as _circle_distances, on the (beam, circle) pairs only.
            picked = circles[None, owner]  # (1, P, 3)
            pair_offset = offset[None, owner]  # (1, P, 2)
            half_b = np.einsum("bpd,bpd->bp", directions[:, beam], pair_offset)
            c_term = np.sum(pair_offset**2, axis=-1) - picked[:, :, 2] ** 2
            discriminant = half_b**2 - c_term
            root = np.sqrt(np.maximum(discriminant, 0.0))
            near, far = -half_b - root, -half_b + root
            t = np.where(near >= 0.0, near, far)
            valid = (discriminant >= 0.0) & (t >= 0.0)
            np.minimum.at(nearest, beam, np.where(valid, t, np.inf)[0])
    if segments.shape[0]:
        per_segment = _segment_distances(origin, directions, segments[None], np.ones((1, segments.shape[0]), dtype=bool))
        nearest = np.minimum(nearest, per_segment[0].min(axis=-1))
    hit = nearest <= max_range
    return np.where(hit, np.maximum(nearest, range_min), max_range)
