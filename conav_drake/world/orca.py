"""Batched ORCA: reciprocal velocity obstacles with static obstacles, as RVO2 2.0 computes them.

One call computes the new velocity of every agent of every episode at once. The algorithm is the
one of van den Berg, Guy, Lin and Manocha, "Reciprocal n-body collision avoidance" (ISRR 2011),
with RVO2's semantics step for step: neighbour selection, obstacle ORCA lines (nearest edge first,
skipping edges already covered), agent ORCA lines, the 2D linear program and, where it is
infeasible, the fallback that minimises the largest violation with obstacle lines kept hard.
Agents are flattened into rows, and the lines of all rows are stored slot-major, (L, R) arrays
with the rows last: numpy's inner loops then run over the many rows, and reductions over the few
line slots are elementwise minima (a row-major (R, L) layout makes both several times slower).
The remaining Python loops run over line slots, never over agents or episodes. The 2D program is
solved without RVO2's sequential pass (see `_linear_program2`), and its infeasible case, for rows
without obstacle lines, without RVO2's sequential 3D pass (see `_minimax`); both give the same
unique optimum.

Differences from RVO2, measured in tests/world/test_orca.py against pyrvo (RVO2 2.0.3):
float64 instead of float32, and no kd-tree, so obstacle edges are never split (RVO2 splits edges
that cross its tree's splitting lines, which can change which pieces are "already covered").
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
from dataclasses import dataclass

import numpy as np

from conav_drake.config import check_positive, check_range
from conav_drake.world.geometry import Edges, cross, normalized

# RVO2's RVO_EPSILON: below it, two line directions count as parallel.
EPSILON = 1e-5
# Added to a value to take it out of a min (no velocity or 1D parameter comes near it).
_FAR = 1e300
# Slack (m/s) within which a minimax vertex counts as violating no line more than its level.
_MINIMAX_TOLERANCE = 1e-9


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
    """ORCA half-planes, slot-major (L, R): line l of row r runs through (px, py)[l, r] along the
    unit (dx, dy)[l, r], and the permitted side is left of the direction.

    An unused slot (valid False) has zero point and direction, so the programs need no mask: its
    violation det(0, .) is 0 and, parallel to every line with a zero numerator, it never bounds
    nor fails a 1D problem.
    """

    px: np.ndarray
    py: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    valid: np.ndarray

    @staticmethod
    def masked(px, py, dx, dy, valid) -> _Lines:
        """Lines with the unused slots zeroed, in place (the arrays are the caller's own)."""
        unused = ~valid
        for a in (px, py, dx, dy):
            a[unused] = 0.0
        return _Lines(px, py, dx, dy, valid)

    @staticmethod
    def concatenate(first: _Lines, second: _Lines) -> _Lines:
        """first's slots, then second's."""
        return _Lines(*(np.concatenate([getattr(first, f.name), getattr(second, f.name)]) for f in dataclasses.fields(_Lines)))

    def columns(self, rows: np.ndarray) -> _Lines:
        return _Lines(*(getattr(self, f.name).take(rows, axis=1) for f in dataclasses.fields(_Lines)))

    def slots(self, part: slice) -> _Lines:
        return _Lines(*(getattr(self, f.name)[part] for f in dataclasses.fields(_Lines)))

    def offsets(self) -> np.ndarray:
        """k = det(d, p) per slot: a line's violation det(d, p - v) at v is k - det(d, v)."""
        return self.dx * self.py - self.dy * self.px


def _initial_result(radius, opt_x, opt_y, direction_opt: bool):
    """RVO2's starting point: opt * radius (direction) or opt clipped to the speed circle."""
    if direction_opt:
        return opt_x * radius, opt_y * radius
    speed = np.sqrt(opt_x * opt_x + opt_y * opt_y)
    scale = np.where(speed > radius, radius / np.where(speed > 0.0, speed, 1.0), 1.0)
    return opt_x * scale, opt_y * scale


def _linear_program2(lines: _Lines, radius, opt_x, opt_y, direction_opt: bool):
    """The optimum RVO2's linearProgram2 finds, without its sequential pass: (x, y, feasible).

    RVO2 adds the lines one by one, re-solving on a line whenever the current result violates it.
    Its result is the unique optimum of a convex problem (the closest point to opt_velocity, or
    the farthest along it, within the speed circle and all half-planes). That optimum is either
    RVO2's start point or lies on a line the start point violates, where it is the 1D optimum on
    that line subject to every other line. Solving those 1D problems at once, as (L, violated)
    array operations, and keeping the best feasible one gives the same velocity. `feasible` is
    False where the lines admit no velocity (RVO2's failure, handled by linearProgram3).
    """
    px, py, dx, dy = lines.px, lines.py, lines.dx, lines.dy
    start_x, start_y = _initial_result(radius, opt_x, opt_y, direction_opt)
    offset = lines.offsets()
    violated = offset - (dx * start_y - dy * start_x) > 0.0
    start_ok = ~violated.any(axis=0)
    if start_ok.all():
        return start_x, start_y, start_ok
    # Only rows whose start point violates a line need the line candidates, and the optimum lies
    # on one of the lines the start violates (were it only on satisfied lines, the start, optimal
    # without them, would be optimal with them). Candidates are the (violated line, row) pairs,
    # flat, so rows with few violated lines cost little.
    pair_line, pair_row = np.nonzero(violated)
    ci_x, ci_y = px[pair_line, pair_row], py[pair_line, pair_row]
    di_x, di_y = dx[pair_line, pair_row], dy[pair_line, pair_row]
    # 1D problem on each candidate line: the chord inside the speed circle ...
    dot = ci_x * di_x + ci_y * di_y
    discriminant = dot * dot + radius[pair_row] ** 2 - (ci_x * ci_x + ci_y * ci_y)
    root = np.sqrt(np.maximum(discriminant, 0.0))
    # ... cut by every other line j: det(d_i, d_j) t <= det(d_j, p_i - p_j) = det(d_j, p_i) - k_j
    # bounds t on one side (j = i cancels exactly, so it never bounds nor fails). These (L, pairs)
    # arrays are the largest of the step: computed in place where that saves a temporary.
    b_x, b_y, b_offset = dx.take(pair_row, axis=1), dy.take(pair_row, axis=1), offset.take(pair_row, axis=1)
    denominator = di_x * b_y
    denominator -= di_y * b_x
    numerator = np.multiply(b_x, ci_y, out=b_x)
    numerator -= np.multiply(b_y, ci_x, out=b_y)
    numerator -= b_offset
    parallel = np.abs(denominator) <= EPSILON
    t = np.divide(numerator, np.where(parallel, 1.0, denominator), out=b_offset)
    # Lines bounding t from the right (denominator > EPSILON) or the left; the others are pushed
    # out of the min and max by _FAR, which is cheaper than np.where on these mixed masks.
    t_right = np.minimum(-dot + root, (t + (denominator <= EPSILON) * _FAR).min(axis=0))
    t_left = np.maximum(-dot - root, (t - (denominator >= -EPSILON) * _FAR).max(axis=0))
    feasible = (discriminant >= 0.0) & (t_left <= t_right) & ~(parallel & (numerator < 0.0)).any(axis=0)
    ox, oy = opt_x[pair_row], opt_y[pair_row]
    if direction_opt:
        t_best = np.where(ox * di_x + oy * di_y > 0.0, t_right, t_left)
    else:
        t_best = np.clip(di_x * (ox - ci_x) + di_y * (oy - ci_y), t_left, np.maximum(t_left, t_right))
    cx, cy = ci_x + t_best * di_x, ci_y + t_best * di_y
    score = -(cx * ox + cy * oy) if direction_opt else (cx - ox) ** 2 + (cy - oy) ** 2
    # Best feasible candidate per row: the smallest score on the (L, R) grid of pairs, whose
    # pairs are numbered in the grid's order (np.nonzero's).
    grid = np.full(violated.shape, np.inf)
    grid[pair_line, pair_row] = np.where(feasible, score, np.inf)
    best = grid.argmin(axis=0)
    columns = np.arange(len(best))
    rows = np.flatnonzero(grid[best, columns] < np.inf)
    pair = (np.cumsum(violated) - 1).reshape(violated.shape)[best[rows], rows]
    # The start arrays are fresh (_initial_result): update them in place.
    start_x[rows], start_y[rows] = cx[pair], cy[pair]
    start_ok[rows] = True
    return start_x, start_y, start_ok


def _linear_program3(lines: _Lines, num_obstacle_slots: int, radius, result_x, result_y):
    """RVO2's linearProgram3 on rows whose lines are infeasible: minimise the largest violation.

    Obstacle lines (slots < num_obstacle_slots) stay hard constraints, as in RVO2. Sequential over
    the slots; `_infeasible_velocities` leaves to it only what `_minimax` does not solve.
    """
    res_x, res_y = result_x.copy(), result_y.copy()
    distance = np.zeros(len(radius))
    for i in range(lines.px.shape[0]):
        violation = lines.dx[i] * (lines.py[i] - res_y) - lines.dy[i] * (lines.px[i] - res_x)
        active = np.flatnonzero(lines.valid[i] & (violation > distance))
        if len(active) == 0:
            continue
        sub = lines.columns(active)
        pix, piy, dix, diy = sub.px[i], sub.py[i], sub.dx[i], sub.dy[i]
        # Projected lines: the obstacle lines, then the bisectors between line i and each agent line j < i.
        agent = sub.slots(slice(num_obstacle_slots, i))
        determinant = dix * agent.dy - diy * agent.dx
        parallel = np.abs(determinant) <= EPSILON
        same_way = parallel & (dix * agent.dx + diy * agent.dy > 0.0)
        along = (agent.dx * (piy - agent.py) - agent.dy * (pix - agent.px)) / np.where(parallel, 1.0, determinant)
        bx, by = agent.dx - dix, agent.dy - diy
        norm = np.sqrt(bx * bx + by * by)
        norm = np.where(norm > 0.0, norm, 1.0)
        projected = _Lines.masked(
            np.where(parallel, 0.5 * (pix + agent.px), pix + along * dix),
            np.where(parallel, 0.5 * (piy + agent.py), piy + along * diy),
            bx / norm,
            by / norm,
            agent.valid & ~same_way,
        )
        projected = _Lines.concatenate(sub.slots(slice(0, num_obstacle_slots)), projected)
        cand_x, cand_y, feasible = _linear_program2(projected, radius[active], -diy, dix, direction_opt=True)
        # A failure here is floating-point noise (RVO2's comment): keep the previous result.
        res_x[active[feasible]], res_y[active[feasible]] = cand_x[feasible], cand_y[feasible]
        distance[active] = dix * (piy - res_y[active]) - diy * (pix - res_x[active])
    return res_x, res_y


@functools.cache
def _subsets(n: int, size: int) -> np.ndarray:
    """(size, C(n, size)) slot indices of every `size`-subset of n slots."""
    return np.array(list(itertools.combinations(range(n), size)), dtype=np.intp).reshape(-1, size).T


def _minimax(lines: _Lines, radius):
    """linearProgram3's velocities for rows whose agent lines admit none: (x, y, solved).

    linearProgram3 converges to the v in the speed circle that minimises the largest violation
    k_j - det(d_j, v) of the lines, k_j = det(d_j, p_j) (unique in general position). Without the
    circle that is an LP, whose dual optimum is a triple of lines with directions surrounding the
    origin (barycentric weights w_a = det(d_b, d_c), w_b, w_c of one sign); its value is the level
    t = sum(w k) / sum(w) at which the three violations are equal, and the LP optimum is the
    largest such level at its vertex. Where that vertex lies in the circle and no line exceeds t
    there, it is the answer; where there is none or it lies beyond the circle, the optimum is on
    the circle (`_minimax_on_circle`). A few array operations instead of RVO2's sequential pass
    over the slots (tests/world/test_orca.py compares the two); `solved` is False only for
    degenerate rows (a vertex in the circle that some line exceeds), left to `_linear_program3`.
    """
    dx, dy, offset = lines.dx, lines.dy, lines.offsets()
    n, rows = dx.shape
    columns = np.arange(rows)
    x, y = np.full(rows, np.nan), np.full(rows, np.nan)
    level = np.full(rows, -np.inf)
    a, b, c = _subsets(n, 3)
    if a.size:
        pair_det = (dx[:, None] * dy[None] - dy[:, None] * dx[None]).reshape(n * n, rows)  # det(d_i, d_j)
        w_a, w_b, w_c = pair_det[b * n + c], pair_det[c * n + a], pair_det[a * n + b]
        total = w_a + w_b + w_c
        surround = (np.minimum(np.minimum(w_a * total, w_b * total), w_c * total) >= 0.0) & (np.abs(total) > EPSILON)
        levels = np.where(surround, (w_a * offset[a] + w_b * offset[b] + w_c * offset[c]) / np.where(surround, total, 1.0), -np.inf)
        best = np.argmax(levels, axis=0)
        level = levels[best, columns]
        # The vertex from the best-conditioned two of the three lines: det(d, v) = k - level.
        weights = np.stack([w_a[best, columns], w_b[best, columns], w_c[best, columns]])
        which = np.argmax(np.abs(weights), axis=0)
        triple = np.stack([a[best], b[best], c[best]])
        first, second = triple[(which + 1) % 3, columns], triple[(which + 2) % 3, columns]
        lifted = np.maximum(level, 0.0)  # rows without a positive level go to the circle anyway
        r1, r2 = offset[first, columns] - lifted, offset[second, columns] - lifted
        x1, y1, x2, y2 = dx[first, columns], dy[first, columns], dx[second, columns], dy[second, columns]
        det = weights[which, columns]  # det(d_first, d_second)
        safe = np.where(det != 0.0, det, 1.0)
        x, y = (r1 * x2 - r2 * x1) / safe, (r1 * y2 - r2 * y1) / safe
    inside = (level > 0.0) & (x * x + y * y <= radius * radius)
    worst = (offset - (dx * y - dy * x)).max(axis=0, initial=-np.inf)
    solved = inside & (worst <= level + _MINIMAX_TOLERANCE)
    # Not inside (no surrounding triple, or its vertex beyond the circle): the optimum is on the circle.
    outside = np.flatnonzero(~inside)
    if len(outside):
        x[outside], y[outside] = _minimax_on_circle(lines.columns(outside), radius[outside])
        solved[outside] = True
    return x, y, solved


def _minimax_on_circle(lines: _Lines, radius):
    """The point of the speed circle with the smallest largest violation: (x, y).

    There the optimum is the minimum of one line's violation (radius * perp(d_a)) or one of the two
    points where two lines' violations are equal; every candidate is scored by its largest
    violation.
    """
    dx, dy, offset = lines.dx, lines.dy, lines.offsets()
    n = dx.shape[0]
    a, b = _subsets(n, 2)
    # Equal violations of a and b: w . v = h with w = perp(d_a) - perp(d_b), h = k_a - k_b.
    wx, wy, h = dy[b] - dy[a], dx[a] - dx[b], offset[a] - offset[b]
    w_sq = wx * wx + wy * wy
    reach_sq = radius * radius * w_sq - h * h
    meets = (w_sq > EPSILON) & (reach_sq >= 0.0)
    half = np.sqrt(np.maximum(reach_sq, 0.0))
    inv = 1.0 / np.where(meets, w_sq, 1.0)
    x = np.concatenate([-radius * dy, (h * wx - half * wy) * inv, (h * wx + half * wy) * inv])
    y = np.concatenate([radius * dx, (h * wy + half * wx) * inv, (h * wy - half * wx) * inv])
    ok = np.concatenate([np.ones_like(dx, dtype=bool), meets, meets])
    worst = (offset[:, None] - (dx[:, None] * y - dy[:, None] * x)).max(axis=0)  # (candidates, rows)
    best = np.argmin(np.where(ok, worst, np.inf), axis=0)
    columns = np.arange(dx.shape[1])
    return x[best, columns], y[best, columns]


def _infeasible_velocities(lines: _Lines, num_obstacle_slots: int, radius, result_x, result_y):
    """linearProgram3's velocities for rows whose lines admit none (all rows given are such)."""
    x, y = result_x.copy(), result_y.copy()
    free = ~lines.valid[:num_obstacle_slots].any(axis=0)
    rest = np.flatnonzero(~free)
    if free.any():
        rows = np.flatnonzero(free)
        agent = lines.slots(slice(num_obstacle_slots, None))
        fx, fy, solved = _minimax(agent if len(rows) == len(radius) else agent.columns(rows), radius[rows])
        x[rows[solved]], y[rows[solved]] = fx[solved], fy[solved]
        rest = np.union1d(rest, rows[~solved])
    if len(rest):
        x[rest], y[rest] = _linear_program3(lines.columns(rest), num_obstacle_slots, radius[rest], result_x[rest], result_y[rest])
    return x, y


def _agent_lines(x, y, vx, vy, radius, neighbors, neighbor_valid, inv_time_horizon, dt) -> _Lines:
    """ORCA half-planes induced by the selected neighbours (K, R) of each row.

    Most pairs project on the cut-off circle (with DS-RNN's 5 s horizon, four in five): that case
    is computed for all pairs, and the legs and collisions, on the flat indices where they apply.
    """
    rx, ry = x[neighbors] - x, y[neighbors] - y  # relative position (K, R)
    ux, uy = vx - vx[neighbors], vy - vy[neighbors]  # relative velocity
    dist_sq = rx * rx + ry * ry
    r = radius + radius[neighbors]
    r_sq = r * r
    # No collision: project on the cut-off circle ...
    wx, wy = ux - inv_time_horizon * rx, uy - inv_time_horizon * ry
    w_sq = wx * wx + wy * wy
    dot = wx * rx + wy * ry
    w_len = np.sqrt(w_sq)
    safe_w = np.where(w_len > 0.0, w_len, 1.0)
    cut_x, cut_y = wx / safe_w, wy / safe_w  # unit w
    cut_scale = r * inv_time_horizon - w_len
    # Line direction and u (the smallest change of relative velocity out of the obstacle).
    dir_x, dir_y = cut_y, -cut_x
    u_x, u_y = cut_scale * cut_x, cut_scale * cut_y
    # ... or on a leg of the truncated cone.
    on_leg = np.flatnonzero((dot >= 0.0) | (dot * dot <= r_sq * w_sq))
    if len(on_leg):
        lx, ly, lux, luy, lwx, lwy, ld, lr = (a.take(on_leg) for a in (rx, ry, ux, uy, wx, wy, dist_sq, r))
        leg = np.sqrt(np.maximum(ld - lr * lr, 0.0))
        inv_d = 1.0 / np.where(ld > 0.0, ld, 1.0)
        side = np.where(lx * lwy - ly * lwx > 0.0, 1.0, -1.0)  # left leg or right leg
        leg_x, leg_y = (side * lx * leg - ly * lr) * inv_d, (lx * lr + side * ly * leg) * inv_d
        leg_dot = lux * leg_x + luy * leg_y
        for a, value in zip((dir_x, dir_y, u_x, u_y), (leg_x, leg_y, leg_dot * leg_x - lux, leg_dot * leg_y - luy)):
            np.put(a, on_leg, value)
    # Collision now: project on the cut-off circle of one time step.
    colliding = np.flatnonzero(dist_sq <= r_sq)
    if len(colliding):
        cx, cy, cux, cuy, cr = (a.take(colliding) for a in (rx, ry, ux, uy, r))
        nx, ny = cux - cx / dt, cuy - cy / dt
        n_len = np.sqrt(nx * nx + ny * ny)
        safe_n = np.where(n_len > 0.0, n_len, 1.0)
        now_x, now_y = nx / safe_n, ny / safe_n
        now_scale = cr / dt - n_len
        for a, value in zip((dir_x, dir_y, u_x, u_y), (now_y, -now_x, now_scale * now_x, now_scale * now_y)):
            np.put(a, colliding, value)
    # point = v + u / 2, in place.
    u_x *= 0.5
    u_y *= 0.5
    return _Lines.masked(np.add(u_x, vx, out=u_x), np.add(u_y, vy, out=u_y), dir_x, dir_y, neighbor_valid)


def _perp_left(v):
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def _obstacle_line(pos, vel, radius, inv_tho, e: dict):
    """RVO2's obstacle ORCA line for one edge per row: (added, point, direction).

    `added` before RVO2's "already covered" test, which `_obstacle_lines` applies.
    """
    p1, p2 = e["start"], e["end"]
    convex1, convex2 = e["start_convex"], e["end_convex"]
    dir1, dir_prev, dir2 = e["direction"], e["previous_direction"], e["next_direction"]
    rel1, rel2 = p1 - pos, p2 - pos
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
    added = np.where(collided, collision_added, ~skip & (on_circle | leg_added))
    return added, point, direction


def _obstacle_lines(position, velocity, radius, max_speed, edges: Edges, time_horizon_obst: float) -> _Lines:
    """Obstacle ORCA lines per row, nearest edge first, as RVO2 (agent right of the edge, in range).

    position, velocity: (B, A, 2); radius, max_speed: (R,) with R = B * A.
    """
    batch, agents, _ = position.shape
    rows = batch * agents
    # Agents (B, A, 1) against their episode's edges (B, 1, E), component-wise (the same
    # arithmetic as on (..., 2) vectors, without reductions over a trailing axis of 2).
    x, y = position[..., 0][..., None], position[..., 1][..., None]
    start_x, start_y = edges.start[:, None, :, 0], edges.start[:, None, :, 1]
    edge_x, edge_y = edges.end[:, None, :, 0] - start_x, edges.end[:, None, :, 1] - start_y
    length_sq = edge_x * edge_x + edge_y * edge_y
    r = ((x - start_x) * edge_x + (y - start_y) * edge_y) / np.where(length_sq > 0.0, length_sq, 1.0)
    along = np.clip(r, 0.0, 1.0)
    gap_x, gap_y = x - (start_x + along * edge_x), y - (start_y + along * edge_y)
    dist_sq = (gap_x * gap_x + gap_y * gap_y).reshape(rows, -1)
    agent_right_of_line = ((start_x - x) * edge_y - (start_y - y) * edge_x < 0.0).reshape(rows, -1)  # RVO2's leftOf < 0
    obstacle_range = time_horizon_obst * max_speed + radius
    episode = np.repeat(np.arange(batch), agents)
    candidate = edges.mask[episode] & agent_right_of_line & (dist_sq < (obstacle_range**2)[:, None])
    count = int(candidate.sum(axis=1).max(initial=0))
    order = np.argsort(np.where(candidate, dist_sq, np.inf), axis=1, kind="stable")[:, :count]
    inv_tho = 1.0 / time_horizon_obst
    fields = ("start", "end", "direction", "previous_direction", "next_direction", "start_convex", "end_convex")
    # Gather only the selected edges: flat indices into the (B * E) edges.
    selected = order + (episode * edges.count)[:, None]
    gathered = {name: getattr(edges, name).reshape((-1,) + getattr(edges, name).shape[2:])[selected] for name in fields}
    in_range = np.take_along_axis(candidate, order, axis=1)
    flat_position, flat_velocity = position.reshape(rows, 2), velocity.reshape(rows, 2)
    # Every (row, in-range edge) line at once: only RVO2's "already covered" test depends on the
    # nearer edges' lines.
    pair_row, pair_slot = np.nonzero(in_range)
    e = {name: gathered[name][pair_row, pair_slot] for name in fields}
    added, line_point, line_direction = _obstacle_line(flat_position[pair_row], flat_velocity[pair_row], radius[pair_row], inv_tho, e)
    point, direction = np.zeros((rows, count, 2)), np.zeros((rows, count, 2))
    point[pair_row, pair_slot], direction[pair_row, pair_slot] = line_point, line_direction
    candidate_line = np.zeros((rows, count), dtype=bool)
    candidate_line[pair_row, pair_slot] = added
    # Already covered by a nearer edge's line: both cut-off vertices beyond it. Sequential over
    # the slots, as whether a line counts depends on the nearer ones that count.
    cutoff1 = inv_tho * (gathered["start"] - flat_position[:, None])
    cutoff2 = inv_tho * (gathered["end"] - flat_position[:, None])
    r_th = inv_tho * radius
    valid = np.zeros((rows, count), dtype=bool)
    for k in range(count):
        r = np.flatnonzero(candidate_line[:, k])
        if k and len(r):
            previous_point, previous_direction = point[r, :k], direction[r, :k]
            c1 = cross(cutoff1[r, k][:, None] - previous_point, previous_direction) - r_th[r, None] >= -EPSILON
            c2 = cross(cutoff2[r, k][:, None] - previous_point, previous_direction) - r_th[r, None] >= -EPSILON
            r = r[~np.any(valid[r, :k] & c1 & c2, axis=1)]
        valid[r, k] = True
    return _Lines.masked(point[..., 0].T, point[..., 1].T, direction[..., 0].T, direction[..., 1].T, valid.T)


@functools.cache
def _every_other(batch: int, agents: int) -> tuple[np.ndarray, np.ndarray]:
    """(K, R) row indices of every other agent of the same episode (K = agents - 1) and their flat
    indices in an (R, agents) array; cached, as they depend only on the shape."""
    others = np.arange(agents - 1) + (np.arange(agents - 1) >= np.arange(agents)[:, None])  # others[i] skips i
    order = np.tile(others, (batch, 1))
    rows = np.arange(batch * agents)[:, None]
    neighbors, flat = np.ascontiguousarray((order + rows // agents * agents).T), np.ascontiguousarray((order + rows * agents).T)
    neighbors.flags.writeable = flat.flags.writeable = False
    return neighbors, flat


def _neighbors(position, sees, config: OrcaConfig):
    """(K, R) row indices of each row's neighbours and whether each counts.

    The max_neighbors closest seen agents strictly within neighbor_dist. Their order does not
    matter: both programs have a unique optimum, whatever the order of the lines.
    """
    batch, agents, _ = position.shape
    rows = batch * agents
    x, y = position[..., 0], position[..., 1]
    gap_x, gap_y = x[:, None] - x[:, :, None], y[:, None] - y[:, :, None]
    dist_sq = gap_x * gap_x + gap_y * gap_y
    candidate = sees & (dist_sq < config.neighbor_dist**2)
    k = min(config.max_neighbors, agents - 1)  # an agent never neighbours itself
    if k == agents - 1:
        # Every other agent: no selection needed.
        neighbors, flat = _every_other(batch, agents)
        return neighbors, candidate.reshape(-1)[flat]
    keyed = np.where(candidate, dist_sq, np.inf).reshape(rows, agents)
    order = np.argpartition(keyed, k - 1, axis=1)[:, :k] if k > 0 else np.zeros((rows, 0), dtype=np.intp)
    valid = np.take_along_axis(candidate.reshape(rows, agents), order, axis=1)
    neighbors = order + (np.arange(rows) // agents * agents)[:, None]
    return np.ascontiguousarray(neighbors.T), np.ascontiguousarray(valid.T)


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
    obstacle_radius: np.ndarray | None = None,
) -> np.ndarray:
    """New velocities (B, A, 2) of A agents in each of B episodes, as one RVO2 doStep computes them.

    position, velocity, pref_velocity: (B, A, 2); radius (already including any safety space) and
    max_speed: (B, A); sees: (B, A, A) bool, sees[b, i, j] = agent i takes agent j into account
    (the diagonal and absent agents must be False; a one-way True models a robot that the crowd
    ignores). edges: static obstacles of each episode, or None. obstacle_radius (B, A): the radius
    kept from the static obstacles where it differs from `radius` (RVO2 has one; default `radius`).
    """
    batch, agents, _ = position.shape
    rows = batch * agents
    if rows == 0:
        return np.zeros((batch, agents, 2))
    x, y = (np.ascontiguousarray(position[..., i]).reshape(rows) for i in (0, 1))
    vx, vy = (np.ascontiguousarray(velocity[..., i]).reshape(rows) for i in (0, 1))
    pref_x, pref_y = (np.ascontiguousarray(pref_velocity[..., i]).reshape(rows) for i in (0, 1))
    rad = radius.reshape(rows)
    speed = max_speed.reshape(rows)

    neighbors, neighbor_valid = _neighbors(position, sees, config)
    lines = _agent_lines(x, y, vx, vy, rad, neighbors, neighbor_valid, 1.0 / config.time_horizon, dt)
    num_obstacle_slots = 0
    if edges is not None and edges.count:
        obstacle_rad = rad if obstacle_radius is None else obstacle_radius.reshape(rows)
        obstacle = _obstacle_lines(position, velocity, obstacle_rad, speed, edges, config.time_horizon_obst)
        num_obstacle_slots = obstacle.px.shape[0]
        lines = _Lines.concatenate(obstacle, lines)
    result_x, result_y, feasible = _linear_program2(lines, speed, pref_x, pref_y, direction_opt=False)
    if not feasible.all():
        # RVO2 enters linearProgram3 at its first failing line with its partial result; the
        # minimax optimum it converges to is the same when started from the first line with the
        # start point (tests/world/test_orca.py compares against RVO2).
        infeasible = np.flatnonzero(~feasible)
        result_x[infeasible], result_y[infeasible] = _infeasible_velocities(
            lines.columns(infeasible), num_obstacle_slots, speed[infeasible], result_x[infeasible], result_y[infeasible]
        )
    return np.stack([result_x, result_y], axis=-1).reshape(batch, agents, 2)
