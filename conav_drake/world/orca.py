"""Batched ORCA: reciprocal velocity obstacles with static obstacles, as RVO2 2.0 computes them.

One call computes the new velocity of every agent of every episode at once. The algorithm is the
one of van den Berg, Guy, Lin and Manocha, "Reciprocal n-body collision avoidance" (ISRR 2011),
with RVO2's semantics step for step: neighbour selection, obstacle ORCA lines (nearest edge first,
skipping edges already covered), agent ORCA lines, the 2D linear program and, where it is
infeasible, the fallback that minimises the largest violation with obstacle lines kept hard.
Agents are flattened into rows; the remaining Python loops run over line slots, never over
agents or episodes. The 2D program is solved without RVO2's sequential pass (see
`_linear_program2`); its result is the same unique optimum.

Differences from RVO2, measured in tests/world/test_orca.py against pyrvo (RVO2 2.0.3):
float64 instead of float32, and no kd-tree, so obstacle edges are never split (RVO2 splits edges
that cross its tree's splitting lines, which can change which pieces are "already covered").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from conav_drake.config import check_positive, check_range
from conav_drake.world.geometry import Edges, cross, normalized

# RVO2's RVO_EPSILON: below it, two line directions count as parallel.
EPSILON = 1e-5


@dataclass(frozen=True)
class OrcaConfig:
    """ORCA parameters; defaults are DS-RNN's crowd_sim (crowd_nav/configs/config.py, orca)."""

    neighbor_dist: float = 10.0  # m, agents farther away are ignored
    max_neighbors: int = 10  # only the closest ones count
    time_horizon: float = 5.0  # s, for other agents
    time_horizon_obst: float = 5.0  # s, for static obstacles
    safety_space: float = 0.15  # m, added to every agent's radius (DS-RNN adds 0.01 on top)

    def __post_init__(self) -> None:
        check_positive("neighbor_dist", self.neighbor_dist)
        check_range("max_neighbors", self.max_neighbors, 0, 1000)
        check_positive("time_horizon", self.time_horizon)
        check_positive("time_horizon_obst", self.time_horizon_obst)
        check_range("safety_space", self.safety_space, 0.0, 2.0)


@dataclass
class _Lines:
    """ORCA half-planes per row: the permitted side is left of `direction` through `point`."""

    point: np.ndarray  # (R, L, 2)
    direction: np.ndarray  # (R, L, 2)
    valid: np.ndarray  # (R, L)


def _violation(lines: _Lines, index: int, result: np.ndarray) -> np.ndarray:
    """det(direction_i, point_i - result): > 0 where `result` is on the forbidden side of line i."""
    return cross(lines.direction[:, index], lines.point[:, index] - result)


def _initial_result(radius, opt_velocity, direction_opt: bool) -> np.ndarray:
    """RVO2's starting point: opt * radius (direction) or opt clipped to the speed circle."""
    if direction_opt:
        return opt_velocity * radius[:, None]
    speed = np.linalg.norm(opt_velocity, axis=-1)
    scale = np.where(speed > radius, radius / np.where(speed > 0.0, speed, 1.0), 1.0)
    return opt_velocity * scale[:, None]


def _linear_program2(lines: _Lines, radius, opt_velocity, direction_opt: bool):
    """The optimum RVO2's linearProgram2 finds, without its sequential pass: (result, feasible).

    RVO2 adds the lines one by one, re-solving on a line whenever the current result violates it.
    Its result is the unique optimum of a convex problem (the closest point to opt_velocity, or
    the farthest along it, within the speed circle and all half-planes). That optimum is either
    RVO2's start point or lies on a line the start point violates, where it is the 1D optimum on
    that line subject to every other line. Solving those 1D problems at once, as (R, violated, L)
    array operations, and keeping the best feasible one gives the same velocity. `feasible` is
    False where the lines admit no velocity (RVO2's failure, handled by linearProgram3).
    """
    px, py = lines.point[..., 0], lines.point[..., 1]
    dx, dy = lines.direction[..., 0], lines.direction[..., 1]
    start = _initial_result(radius, opt_velocity, direction_opt)
    violated = lines.valid & (dx * (py - start[:, 1:2]) - dy * (px - start[:, 0:1]) > 0.0)
    start_ok = ~violated.any(axis=1)
    if start_ok.all():
        return start, start_ok
    # Only rows whose start point violates a line need the line candidates, and the optimum lies
    # on one of the lines the start violates (were it only on satisfied lines, the start, optimal
    # without them, would be optimal with them). Candidates are the (row, violated line) pairs,
    # flat, so rows with few violated lines cost little.
    pair_row, pair_line = np.nonzero(violated)
    ci_x, ci_y = px[pair_row, pair_line], py[pair_row, pair_line]
    di_x, di_y = dx[pair_row, pair_line], dy[pair_row, pair_line]
    # 1D problem on each candidate line: the chord inside the speed circle ...
    dot = ci_x * di_x + ci_y * di_y
    discriminant = dot * dot + radius[pair_row] ** 2 - (ci_x * ci_x + ci_y * ci_y)
    feasible = discriminant >= 0.0
    root = np.sqrt(np.maximum(discriminant, 0.0))
    t_left, t_right = -dot - root, -dot + root
    # ... cut by every other line j: det(d_i, d_j) t >= det(d_j, p_i - p_j) bounds t on one side
    # (j = i is parallel with a zero numerator, so it never bounds nor fails).
    b_x, b_y, r_x, r_y, valid_j = dx[pair_row], dy[pair_row], px[pair_row], py[pair_row], lines.valid[pair_row]
    denominator = di_x[:, None] * b_y - di_y[:, None] * b_x  # (pairs, L)
    numerator = b_x * (ci_y[:, None] - r_y) - b_y * (ci_x[:, None] - r_x)
    parallel = np.abs(denominator) <= EPSILON
    feasible &= ~np.any(valid_j & parallel & (numerator < 0.0), axis=1)
    t = numerator / np.where(parallel, 1.0, denominator)
    t_right = np.minimum(t_right, np.where(valid_j & (denominator > EPSILON), t, np.inf).min(axis=1))
    t_left = np.maximum(t_left, np.where(valid_j & (denominator < -EPSILON), t, -np.inf).max(axis=1))
    feasible &= t_left <= t_right
    ox, oy = opt_velocity[pair_row, 0], opt_velocity[pair_row, 1]
    if direction_opt:
        t_best = np.where(ox * di_x + oy * di_y > 0.0, t_right, t_left)
    else:
        t_best = np.clip(di_x * (ox - ci_x) + di_y * (oy - ci_y), t_left, np.maximum(t_left, t_right))
    cx, cy = ci_x + t_best * di_x, ci_y + t_best * di_y
    score = -(cx * ox + cy * oy) if direction_opt else (cx - ox) ** 2 + (cy - oy) ** 2
    # Best feasible candidate per row: sort the pairs by (row, score), take each row's first.
    order = np.lexsort((np.where(feasible, score, np.inf), pair_row))
    first = order[np.r_[True, pair_row[order][1:] != pair_row[order][:-1]]]
    rows, chosen = pair_row[first], feasible[first]
    result, ok = start.copy(), start_ok.copy()
    result[rows[chosen]] = np.stack([cx[first], cy[first]], axis=-1)[chosen]
    ok[rows] = chosen
    return result, ok


def _linear_program3(lines: _Lines, num_obstacle_slots: int, begin, radius, result):
    """RVO2's linearProgram3: where the lines are infeasible, minimise the largest violation.

    Obstacle lines (slots < num_obstacle_slots) stay hard constraints, as in RVO2.
    """
    rows = np.flatnonzero(begin < lines.point.shape[1])
    sub = _Lines(lines.point[rows], lines.direction[rows], lines.valid[rows])
    res, start, rad = result[rows].copy(), begin[rows], radius[rows]
    distance = np.zeros(len(rows))
    for i in range(int(start.min()), lines.point.shape[1]):
        active = np.flatnonzero(sub.valid[:, i] & (i >= start) & (_violation(sub, i, res) > distance))
        if len(active) == 0:
            continue
        points, directions, valid = sub.point[active], sub.direction[active], sub.valid[active]
        point_i, dir_i = points[:, i], directions[:, i]
        # Projected lines: the obstacle lines, then the bisectors between line i and each agent line j < i.
        dir_j, point_j = directions[:, num_obstacle_slots:i], points[:, num_obstacle_slots:i]
        determinant = cross(dir_i[:, None], dir_j)
        parallel = np.abs(determinant) <= EPSILON
        same_way = parallel & (np.sum(dir_i[:, None] * dir_j, axis=-1) > 0.0)
        along = cross(dir_j, point_i[:, None] - point_j) / np.where(parallel, 1.0, determinant)
        crossing = point_i[:, None] + along[..., None] * dir_i[:, None]
        projected_point = np.where(parallel[..., None], 0.5 * (point_i[:, None] + point_j), crossing)
        projected = _Lines(
            np.concatenate([points[:, :num_obstacle_slots], projected_point], axis=1),
            np.concatenate([directions[:, :num_obstacle_slots], normalized(dir_j - dir_i[:, None])], axis=1),
            np.concatenate([valid[:, :num_obstacle_slots], valid[:, num_obstacle_slots:i] & ~same_way], axis=1),
        )
        perpendicular = np.stack([-dir_i[:, 1], dir_i[:, 0]], axis=-1)
        candidate, feasible = _linear_program2(projected, rad[active], perpendicular, direction_opt=True)
        # A failure here is floating-point noise (RVO2's comment): keep the previous result.
        res[active[feasible]] = candidate[feasible]
        distance[active] = cross(dir_i, point_i - res[active])
    out = result.copy()
    out[rows] = res
    return out


def _agent_lines(position, velocity, radius, neighbors, neighbor_valid, inv_time_horizon, dt) -> _Lines:
    """ORCA half-planes induced by the selected neighbours (R, K) of each row.

    Written with separate x and y arrays: this runs on every agent pair, and numpy reductions
    over a trailing axis of length 2 cost more than the arithmetic itself.
    """
    x, y = position[:, 0], position[:, 1]
    vx, vy = velocity[:, 0], velocity[:, 1]
    rx, ry = x[neighbors] - x[:, None], y[neighbors] - y[:, None]  # relative position (R, K)
    ux, uy = vx[:, None] - vx[neighbors], vy[:, None] - vy[neighbors]  # relative velocity
    dist_sq = rx * rx + ry * ry
    r = radius[:, None] + radius[neighbors]
    r_sq = r * r
    # No collision: project on the cut-off circle or on a leg of the truncated cone.
    wx, wy = ux - inv_time_horizon * rx, uy - inv_time_horizon * ry
    w_sq = wx * wx + wy * wy
    dot = wx * rx + wy * ry
    on_cutoff = (dot < 0.0) & (dot * dot > r_sq * w_sq)
    w_len = np.sqrt(w_sq)
    safe_w = np.where(w_len > 0.0, w_len, 1.0)
    cut_x, cut_y = wx / safe_w, wy / safe_w  # unit w
    cut_scale = r * inv_time_horizon - w_len
    leg = np.sqrt(np.maximum(dist_sq - r_sq, 0.0))
    inv_d = 1.0 / np.where(dist_sq > 0.0, dist_sq, 1.0)
    left = rx * wy - ry * wx > 0.0
    leg_x = np.where(left, rx * leg - ry * r, -(rx * leg + ry * r)) * inv_d
    leg_y = np.where(left, rx * r + ry * leg, -(-rx * r + ry * leg)) * inv_d
    leg_dot = ux * leg_x + uy * leg_y
    # Collision now: project on the cut-off circle of one time step.
    nx, ny = ux - rx / dt, uy - ry / dt
    n_len = np.sqrt(nx * nx + ny * ny)
    safe_n = np.where(n_len > 0.0, n_len, 1.0)
    now_x, now_y = nx / safe_n, ny / safe_n
    now_scale = r / dt - n_len
    colliding = dist_sq <= r_sq
    # Line direction and u (the smallest change of relative velocity out of the obstacle).
    dir_x = np.where(colliding, now_y, np.where(on_cutoff, cut_y, leg_x))
    dir_y = np.where(colliding, -now_x, np.where(on_cutoff, -cut_x, leg_y))
    u_x = np.where(colliding, now_scale * now_x, np.where(on_cutoff, cut_scale * cut_x, leg_dot * leg_x - ux))
    u_y = np.where(colliding, now_scale * now_y, np.where(on_cutoff, cut_scale * cut_y, leg_dot * leg_y - uy))
    point = np.stack([vx[:, None] + 0.5 * u_x, vy[:, None] + 0.5 * u_y], axis=-1)
    return _Lines(point, np.stack([dir_x, dir_y], axis=-1), neighbor_valid)


def _perp_left(v):
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def _obstacle_line(pos, vel, radius, inv_tho, e: dict, previous: _Lines):
    """RVO2's obstacle ORCA line for one edge per row: (added, point, direction)."""
    p1, p2 = e["start"], e["end"]
    convex1, convex2 = e["start_convex"], e["end_convex"]
    dir1, dir_prev, dir2 = e["direction"], e["previous_direction"], e["next_direction"]
    rel1, rel2 = p1 - pos, p2 - pos
    # Already covered by an earlier obstacle line: both cut-off vertices beyond it.
    if previous.point.shape[1]:
        r_th = (inv_tho * radius)[:, None]
        c1 = cross(inv_tho * rel1[:, None] - previous.point, previous.direction) - r_th >= -EPSILON
        c2 = cross(inv_tho * rel2[:, None] - previous.point, previous.direction) - r_th >= -EPSILON
        covered = np.any(previous.valid & c1 & c2, axis=1)
    else:
        covered = np.zeros(len(pos), dtype=bool)
    dist_sq1, dist_sq2 = np.sum(rel1 * rel1, -1), np.sum(rel2 * rel2, -1)
    radius_sq = radius * radius
    obstacle_vector = p2 - p1
    length_sq = np.sum(obstacle_vector**2, -1)
    s = np.sum(-rel1 * obstacle_vector, -1) / np.where(length_sq > 0.0, length_sq, 1.0)
    dist_sq_line = np.sum((-rel1 - s[:, None] * obstacle_vector) ** 2, -1)
    zero = np.zeros_like(pos)

    # Collisions now: with the left vertex, the right vertex, or the segment.
    hit_left = (s < 0.0) & (dist_sq1 <= radius_sq)
    hit_right = ~hit_left & (s > 1.0) & (dist_sq2 <= radius_sq)
    hit_segment = ~hit_left & ~hit_right & (s >= 0.0) & (s <= 1.0) & (dist_sq_line <= radius_sq)
    add_left = hit_left & convex1
    add_right = hit_right & convex2 & (cross(rel2, dir2) >= 0.0)
    collision_direction = np.where(
        hit_left[:, None], normalized(_perp_left(rel1)), np.where(hit_right[:, None], normalized(_perp_left(rel2)), -dir1)
    )
    collided = hit_left | hit_right | hit_segment
    collision_added = add_left | add_right | hit_segment

    # No collision: the legs, possibly both from one vertex when seen obliquely.
    oblique_left = (s < 0.0) & (dist_sq_line <= radius_sq)
    oblique_right = ~oblique_left & (s > 1.0) & (dist_sq_line <= radius_sq)
    skip = (oblique_left & ~convex1) | (oblique_right & ~convex2)

    def legs(rel, dist_sq):
        leg = np.sqrt(np.maximum(dist_sq - radius_sq, 0.0))
        x, y = rel[:, 0], rel[:, 1]
        d = np.where(dist_sq > 0.0, dist_sq, 1.0)[:, None]
        left = np.stack([x * leg - y * radius, x * radius + y * leg], -1) / d
        right = np.stack([x * leg + y * radius, -x * radius + y * leg], -1) / d
        return left, right

    left1, right1 = legs(rel1, dist_sq1)
    left2, right2 = legs(rel2, dist_sq2)
    # In the oblique cases both vertices are the same one (obstacle2 = obstacle1 or vice versa).
    same_vertex = oblique_left | oblique_right
    v1_convex = np.where(oblique_right, convex2, convex1)
    v2_convex = np.where(oblique_left, convex1, convex2)
    v1_point = np.where(oblique_right[:, None], p2, p1)
    v2_point = np.where(oblique_left[:, None], p1, p2)
    left_prev_dir = np.where(oblique_right[:, None], dir1, dir_prev)  # obstacle1.previous.direction
    v2_dir = np.where(oblique_left[:, None], dir1, dir2)  # obstacle2.direction
    left_leg = np.where(oblique_left[:, None], left1, np.where(oblique_right[:, None], left2, np.where(convex1[:, None], left1, -dir1)))
    right_leg = np.where(oblique_left[:, None], right1, np.where(oblique_right[:, None], right2, np.where(convex2[:, None], right2, dir1)))
    left_foreign = v1_convex & (cross(left_leg, -left_prev_dir) >= 0.0)
    left_leg = np.where(left_foreign[:, None], -left_prev_dir, left_leg)
    right_foreign = v2_convex & (cross(right_leg, v2_dir) <= 0.0)
    right_leg = np.where(right_foreign[:, None], v2_dir, right_leg)

    left_cutoff = inv_tho * (v1_point - pos)
    right_cutoff = inv_tho * (v2_point - pos)
    cutoff_vector = right_cutoff - left_cutoff
    cutoff_len_sq = np.sum(cutoff_vector**2, -1)
    t = np.where(
        same_vertex, 0.5, np.sum((vel - left_cutoff) * cutoff_vector, -1) / np.where(cutoff_len_sq > 0.0, cutoff_len_sq, 1.0)
    )
    t_left = np.sum((vel - left_cutoff) * left_leg, -1)
    t_right = np.sum((vel - right_cutoff) * right_leg, -1)
    r_th = (radius * inv_tho)[:, None]

    on_left_circle = ((t < 0.0) & (t_left < 0.0)) | (same_vertex & (t_left < 0.0) & (t_right < 0.0))
    on_right_circle = ~on_left_circle & (t > 1.0) & (t_right < 0.0)
    unit_left = normalized(vel - left_cutoff)
    unit_right = normalized(vel - right_cutoff)
    circle_dir = np.where(on_left_circle[:, None], np.stack([unit_left[:, 1], -unit_left[:, 0]], -1), np.stack([unit_right[:, 1], -unit_right[:, 0]], -1))
    circle_point = np.where(on_left_circle[:, None], left_cutoff + r_th * unit_left, right_cutoff + r_th * unit_right)

    inf = np.inf
    dist_cutoff = np.where((t < 0.0) | (t > 1.0) | same_vertex, inf, np.sum((vel - (left_cutoff + t[:, None] * cutoff_vector)) ** 2, -1))
    dist_left = np.where(t_left < 0.0, inf, np.sum((vel - (left_cutoff + t_left[:, None] * left_leg)) ** 2, -1))
    dist_right = np.where(t_right < 0.0, inf, np.sum((vel - (right_cutoff + t_right[:, None] * right_leg)) ** 2, -1))
    use_cutoff = (dist_cutoff <= dist_left) & (dist_cutoff <= dist_right)
    use_left = ~use_cutoff & (dist_left <= dist_right)
    use_right = ~use_cutoff & ~use_left
    # The cut-off line's direction is -obstacle1.direction (obstacle1 after the oblique swap).
    cutoff_dir = -np.where(oblique_right[:, None], dir2, dir1)
    leg_dir = np.where(use_cutoff[:, None], cutoff_dir, np.where(use_left[:, None], left_leg, -right_leg))
    leg_point = np.where(use_right[:, None], right_cutoff, left_cutoff) + r_th * _perp_left(leg_dir)
    leg_added = ~(use_left & left_foreign) & ~(use_right & right_foreign)

    on_circle = on_left_circle | on_right_circle
    direction = np.where(collided[:, None], collision_direction, np.where(on_circle[:, None], circle_dir, leg_dir))
    point = np.where(collided[:, None], zero, np.where(on_circle[:, None], circle_point, leg_point))
    added = ~covered & np.where(collided, collision_added, ~skip & (on_circle | leg_added))
    return added, point, direction


def _obstacle_lines(position, velocity, radius, max_speed, episode, edges: Edges, time_horizon_obst: float) -> _Lines:
    """Obstacle ORCA lines per row, nearest edge first, as RVO2 (agent right of the edge, in range)."""
    rows = len(position)
    if edges.count == 0:
        return _Lines(np.zeros((rows, 0, 2)), np.zeros((rows, 0, 2)), np.zeros((rows, 0), dtype=bool))
    start, end = edges.start[episode], edges.end[episode]  # (R, E, 2)
    rel = position[:, None] - start
    edge = end - start
    length_sq = np.sum(edge * edge, -1)
    r = np.sum(rel * edge, -1) / np.where(length_sq > 0.0, length_sq, 1.0)
    closest = start + np.clip(r, 0.0, 1.0)[..., None] * edge
    dist_sq = np.sum((position[:, None] - closest) ** 2, -1)
    agent_right_of_line = cross(start - position[:, None], end - start) < 0.0  # RVO2's leftOf < 0
    obstacle_range = time_horizon_obst * max_speed + radius
    candidate = edges.mask[episode] & agent_right_of_line & (dist_sq < (obstacle_range**2)[:, None])
    count = int(candidate.sum(axis=1).max(initial=0))
    order = np.argsort(np.where(candidate, dist_sq, np.inf), axis=1, kind="stable")[:, :count]
    inv_tho = 1.0 / time_horizon_obst
    fields = ("start", "end", "direction", "previous_direction", "next_direction", "start_convex", "end_convex")
    gathered = {}
    for name in fields:
        values = getattr(edges, name)[episode]
        idx = order if values.ndim == 2 else order[..., None].repeat(2, axis=-1)
        gathered[name] = np.take_along_axis(values, idx, axis=1)
    in_range = np.take_along_axis(candidate, order, axis=1)
    lines = _Lines(np.zeros((rows, count, 2)), np.zeros((rows, count, 2)), np.zeros((rows, count), dtype=bool))
    for k in range(count):
        # Only the rows that still have a k-th edge in range (nearer agents have more).
        r = np.flatnonzero(in_range[:, k])
        e = {name: gathered[name][r, k] for name in fields}
        previous = _Lines(lines.point[r, :k], lines.direction[r, :k], lines.valid[r, :k])
        added, point, direction = _obstacle_line(position[r], velocity[r], radius[r], inv_tho, e, previous)
        lines.point[r, k], lines.direction[r, k], lines.valid[r, k] = point, direction, added
    return lines


def orca_velocities(
    position: np.ndarray,
    velocity: np.ndarray,
    radius: np.ndarray,
    max_speed: np.ndarray,
    pref_velocity: np.ndarray,
    sees: np.ndarray,
    config: OrcaConfig,
    dt: float,
    edges: Edges | None = None,
) -> np.ndarray:
    """New velocities (B, A, 2) of A agents in each of B episodes, as one RVO2 doStep computes them.

    position, velocity, pref_velocity: (B, A, 2); radius (already including any safety space) and
    max_speed: (B, A); sees: (B, A, A) bool, sees[b, i, j] = agent i takes agent j into account
    (the diagonal and absent agents must be False; a one-way True models a robot that the crowd
    ignores). edges: static obstacles of each episode, or None.
    """
    batch, agents, _ = position.shape
    rows = batch * agents
    if rows == 0:
        return np.zeros((batch, agents, 2))
    pos = position.reshape(rows, 2)
    vel = velocity.reshape(rows, 2)
    rad = radius.reshape(rows)
    speed = max_speed.reshape(rows)
    pref = pref_velocity.reshape(rows, 2)
    episode = np.repeat(np.arange(batch), agents)

    # Neighbours: the max_neighbors closest seen agents strictly within neighbor_dist, nearest first.
    dist_sq = np.sum((position[:, :, None] - position[:, None]) ** 2, axis=-1)
    candidate = sees & (dist_sq < config.neighbor_dist**2)
    keyed = np.where(candidate, dist_sq, np.inf).reshape(rows, agents)
    k = min(config.max_neighbors, agents - 1)  # an agent never neighbours itself
    order = np.argsort(keyed, axis=1, kind="stable")[:, :k]
    neighbor_valid = np.take_along_axis(candidate.reshape(rows, agents), order, axis=1)
    neighbors = order + (episode * agents)[:, None]

    obstacle = _obstacle_lines(pos, vel, rad, speed, episode, edges, config.time_horizon_obst) if edges is not None else None
    agent = _agent_lines(pos, vel, rad, neighbors, neighbor_valid, 1.0 / config.time_horizon, dt)
    if obstacle is None or obstacle.point.shape[1] == 0:
        lines, num_obstacle_slots = agent, 0
    else:
        num_obstacle_slots = obstacle.point.shape[1]
        lines = _Lines(
            np.concatenate([obstacle.point, agent.point], axis=1),
            np.concatenate([obstacle.direction, agent.direction], axis=1),
            np.concatenate([obstacle.valid, agent.valid], axis=1),
        )
    result, feasible = _linear_program2(lines, speed, pref, direction_opt=False)
    if not feasible.all():
        # RVO2 enters linearProgram3 at its first failing line with its partial result; the
        # minimax optimum it converges to is the same when started from the first line with the
        # start point (tests/world/test_orca.py compares against RVO2).
        begin = np.where(feasible, lines.point.shape[1], 0)
        result = _linear_program3(lines, num_obstacle_slots, begin, speed, result)
    return result.reshape(batch, agents, 2)
