"""Batched social force crowd (Helbing & Molnar, "Social force model for pedestrian dynamics",
Phys. Rev. E 51, 1995), with repulsion from static obstacles.

Per pedestrian a: a driving term (v0 e_a - v_a) / tau towards the goal; a repulsion from every
other pedestrian b derived from the elliptical potential V(b) = V0 exp(-b / sigma), whose
semi-minor axis b grows with b's step v_b dt_step along its heading (so people keep more room in
front of a walker than beside); a repulsion U0 / R exp(-d / R) from the nearest point of each
obstacle edge; and the field-of-view weight c for forces from behind. Published parameters are the
defaults. The speed is capped at 1.3 v0 (Helbing & Molnar's v_max). Distances are measured between
body surfaces (centre distance minus radii), so a larger person keeps the same gap.

Explicit Euler at the world's dt, as the rest of the world. Everything vectorised over episodes and
pedestrians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from conav_drake.config import check_positive, check_range
from conav_drake.world.geometry import Edges, cross, normalized


@dataclass(frozen=True)
class SocialForceConfig:
    """Helbing & Molnar 1995 parameters (their Sec. III)."""

    relaxation_time_s: float = 0.5  # tau
    agent_strength: float = 2.1  # V0, m^2/s^2
    agent_range_m: float = 0.3  # sigma
    step_time_s: float = 2.0  # dt_step in the ellipse
    obstacle_strength: float = 10.0  # U0, m^2/s^2
    obstacle_range_m: float = 0.2  # R
    sight_angle_deg: float = 100.0  # half-angle of the field of view (phi)
    behind_weight: float = 0.5  # c, weight of forces from outside the view
    max_speed_factor: float = 1.3  # speed cap relative to the preferred speed

    def __post_init__(self) -> None:
        check_positive("relaxation_time_s", self.relaxation_time_s)
        check_range("agent_strength", self.agent_strength, 0.0, 100.0)
        check_positive("agent_range_m", self.agent_range_m)
        check_positive("step_time_s", self.step_time_s)
        check_range("obstacle_strength", self.obstacle_strength, 0.0, 1000.0)
        check_positive("obstacle_range_m", self.obstacle_range_m)
        check_range("sight_angle_deg", self.sight_angle_deg, 0.0, 180.0)
        check_range("behind_weight", self.behind_weight, 0.0, 1.0)
        check_range("max_speed_factor", self.max_speed_factor, 1.0, 3.0)


def _view_weight(heading: np.ndarray, force: np.ndarray, config: SocialForceConfig) -> np.ndarray:
    """1 for a force whose source lies within the view, c otherwise (the source is along -force)."""
    cos_limit = np.cos(np.radians(config.sight_angle_deg))
    norm = np.linalg.norm(force, axis=-1)
    ahead = np.sum(heading * -force, axis=-1) >= norm * cos_limit
    return np.where(ahead, 1.0, config.behind_weight)


def social_force_velocities(
    position: np.ndarray,
    velocity: np.ndarray,
    radius: np.ndarray,
    preferred_speed: np.ndarray,
    goal: np.ndarray,
    sees: np.ndarray,
    config: SocialForceConfig,
    dt: float,
    edges: Edges | None = None,
) -> np.ndarray:
    """New velocities (B, A, 2) after one Euler step of the social force model.

    sees[b, a, c]: pedestrian a is repelled by c (diagonal and absent agents False).
    """
    to_goal = goal - position
    heading = normalized(to_goal)
    desired = preferred_speed[..., None] * heading
    # Arriving: do not overshoot the goal within one step.
    distance = np.linalg.norm(to_goal, axis=-1, keepdims=True)
    desired = np.where(distance < preferred_speed[..., None] * dt, to_goal / dt, desired)
    force = (desired - velocity) / config.relaxation_time_s

    # Pedestrian repulsion: f_ab = -grad_r V(b(r)), r = x_a - x_b, step s = v_b dt_step e_b.
    r = position[:, :, None] - position[:, None]  # (B, A, A, 2)
    step = config.step_time_s * velocity[:, None]  # b's step, (B, 1, A, 2)
    r_norm = np.linalg.norm(r, axis=-1)
    rs = r - step
    rs_norm = np.linalg.norm(rs, axis=-1)
    step_norm = np.linalg.norm(step, axis=-1)
    total = r_norm + rs_norm
    semi_minor = 0.5 * np.sqrt(np.maximum(total**2 - step_norm**2, 1e-12))
    gap = semi_minor - (radius[:, :, None] + radius[:, None])
    safe_r = np.where(r_norm > 0.0, r_norm, 1.0)[..., None]
    safe_rs = np.where(rs_norm > 0.0, rs_norm, 1.0)[..., None]
    grad_b = (total / (4.0 * semi_minor))[..., None] * (r / safe_r + rs / safe_rs)
    magnitude = config.agent_strength / config.agent_range_m * np.exp(-np.maximum(gap, 0.0) / config.agent_range_m)
    pair_force = np.where(sees[..., None], magnitude[..., None] * grad_b, 0.0)
    pair_force *= _view_weight(heading[:, :, None], pair_force, config)[..., None]
    force = force + pair_force.sum(axis=2)

    if edges is not None and edges.count:
        start, end = edges.start[:, None], edges.end[:, None]  # (B, 1, E, 2)
        seg = end - start
        length_sq = np.sum(seg * seg, axis=-1)
        t = np.clip(np.sum((position[:, :, None] - start) * seg, -1) / np.where(length_sq > 0, length_sq, 1.0), 0, 1)
        away = position[:, :, None] - (start + t[..., None] * seg)
        dist = np.linalg.norm(away, axis=-1)
        gap = np.maximum(dist - radius[..., None], 0.0)
        magnitude = config.obstacle_strength / config.obstacle_range_m * np.exp(-gap / config.obstacle_range_m)
        # Only edges the pedestrian is outside of (right of, for CCW polygons): a wall segment is stored
        # as two directed edges and must push once.
        outside = cross(seg, position[:, :, None] - start) < 0.0
        obstacle_force = np.where((edges.mask[:, None, :] & outside)[..., None], magnitude[..., None] * normalized(away), 0.0)
        obstacle_force *= _view_weight(heading[:, :, None], obstacle_force, config)[..., None]
        force = force + obstacle_force.sum(axis=2)

    new_velocity = velocity + dt * force
    speed = np.linalg.norm(new_velocity, axis=-1, keepdims=True)
    cap = config.max_speed_factor * preferred_speed[..., None]
    return np.where(speed > cap, new_velocity * cap / np.where(speed > 0, speed, 1.0), new_velocity)
