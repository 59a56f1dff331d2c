"""OSQP safety filter: the velocity closest to the policy's that keeps collision and contact constraints.

Each tick it solves, over the base velocity u (world frame, m/s) and slacks s >= 0,

    minimise   |u - u_policy|^2 + sum_i (w_col s_i + q s_i^2) + (w_con s_c + q s_c^2)
    subject to n_i . u + s_i >= n_i . v_i - gamma_col h_i / dt                 (collision rows i)
               m_k . (d + (u - v_p) dt) <= rho cos(pi/K_c) + s_c dt       (contact rows k = 1..K_c)
               e_k . u <= v_cap cos(pi/K_s)                                 (speed rows, hard)

Where the rows come from (discrete-time control barrier functions, h(t+dt) >= (1 - gamma) h(t),
with the robot moving by u dt, each human by its estimated velocity v_i dt and the patient by
its estimated gait velocity v_p dt over one tick; the heading is held over the tick, so the
handle moves with the base's translation):

- Collision with human i: h_i = |p_r - p_i| - (r_robot + r_i + margin), the edge distance.
  |.| is convex, so |d + w| >= |d| + n.w with n = d/|d|; asking the linear lower bound to meet
  the CBF condition gives the row n.(u - v_i) >= -gamma h_i / dt. It implies the exact condition
  (conservative): its only error is that sideways motion is not credited.
- Static obstacles: a point is a human with zero velocity and zero radius; a segment is replaced
  by its closest point to the robot. The distance to a convex set is convex in p_r, so the same
  linear lower bound holds and the row is again conservative.
- Contact: h_c = r_c - |d|, d = handle - patient grip point, r_c = contact_distance_m -
  contact_margin_m. The CBF condition is the disc |d + (u - v_p) dt| <= rho with
  rho = gamma r_c + (1 - gamma)|d|; it is replaced by the regular K_c-gon inscribed in the disc,
  with one vertex towards u_policy. Inscribed means conservative: along the edge normals the
  polygon reaches only rho cos(pi/K_c) (7.6 % less for the default K_c = 8), at the vertices
  (including the one towards u_policy) the full rho.
- Speed: |u| <= v_cap is the inscribed regular K_s-gon with one vertex along u_policy, so a
  command that is only too fast is scaled back to exactly v_cap; in other directions the cap is
  between v_cap cos(pi/K_s) and v_cap (at most 7.6 % lower for K_s = 8). v_cap is max_speed_mps,
  lowered by each entry of the speed table that applies (default: Joosse et al., slow, 0.4 m/s,
  while a human is within 1.2 m edge distance).

Each tick is solved in two stages, both OSQP problems set up once:
1. The hard problem (the rows above without slacks). If OSQP solves it, that is the answer: the
   hard optimum, with polishing (bench/control.py measures the error against an exact
   enumeration solver).
2. Only when OSQP reports the hard problem infeasible (or fails on it): the soft problem. Only the
   speed rows are hard there, so u = 0 with large enough slacks is always feasible and the QP
   always has a solution. The slack penalty is linear (exact) plus a small quadratic; collisions
   weigh more than contact, so when both cannot hold, contact gives way first. The soft
   problem alone is not enough: where the feasible set is a sliver between near-opposite rows,
   the multipliers exceed any moderate slack weight and the soft optimum gives up a constraint
   that could be kept (2 of 10,000 benchmark ticks), while huge weights make ADMM crawl.
Eight-sided polygons, eps 3e-3 with polishing (and a second pass to refine_eps when polishing
misses the active set) and no Ruiz scaling came out of measurements (docs/control.md).

Both problems have fixed sparsity (fixed numbers of human, obstacle, contact and speed rows;
unused rows get l = -inf) and every tick is an in-place `update` of q, l and the matrix
values, warm-started from the previous tick's solution.

Outcomes: "pass" (u_policy already satisfies every hard row: returned unchanged, no solve),
"optimal" (solved, hard rows satisfied within feasibility_tolerance), "relaxed" (solved, but the
hard problem was infeasible: the least-penalised violation), "brake" (the solver did not report
"solved", or the hard problem was infeasible and on_infeasible is "brake": u = 0). The filter
never raises on the numbers it is given; invalid inputs (NaN, wrong shapes) are rejected by
`CoNavState` and `check_velocity` with a ValueError naming the field.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import os
from typing import Literal

import numpy as np
import osqp
import scipy.sparse as sparse

from conav_drake.config import ConfigError, check_positive, check_range
from conav_drake.control.geometry import closest_points_on_segments, regular_polygon_normals
from conav_drake.control.state import CoNavBatch, CoNavState, check_velocity
from conav_drake.platform import CONTACT_DISTANCE_M

# Large finite bound instead of inf: OSQP clips at its OSQP_INFTY (1e30) anyway.
_INF = 1e30
# u_policy violating the hard rows by no more than this is passed through without a solve.
_PASS_TOLERANCE = 1e-9
# OSQP's polish step prints "Polishing not needed ..." with printf even with verbose=False (a known
# quirk of OSQP 1.x when it finds no active row, which a loose tolerance near the boundary can
# cause), so the C-level stdout is pointed at the null device while OSQP runs.
_LIBC = ctypes.CDLL(None)
_C_STDOUT = ctypes.c_void_p.in_dll(_LIBC, "stdout")
_NULL_FD = os.open(os.devnull, os.O_WRONLY)


class _QuietCStdout:
    """fd 1 -> /dev/null while OSQP runs; libc's stdout buffer is flushed on both sides."""

    def __enter__(self) -> None:
        _LIBC.fflush(_C_STDOUT)
        self._saved = os.dup(1)
        os.dup2(_NULL_FD, 1)

    def __exit__(self, *exc) -> None:
        _LIBC.fflush(_C_STDOUT)
        os.dup2(self._saved, 1)
        os.close(self._saved)


_quiet_c_stdout = _QuietCStdout()


# Push-out direction when a centre sits exactly on the robot's (any unit vector is a valid row).
_DEGENERATE_NORMAL = np.array([1.0, 0.0])


@dataclasses.dataclass
class SpeedLimit:
    """Cap the speed at max_speed_mps while some human is within within_m (edge distance)."""

    within_m: float
    max_speed_mps: float

    def __post_init__(self) -> None:
        check_range("within_m", self.within_m, 0.0)
        check_positive("max_speed_mps", self.max_speed_mps)


def speed_cap(max_speed_mps: float, limits: list[SpeedLimit], nearest_human_gap_m):
    """v_cap: max_speed_mps, lowered by every speed-table entry the nearest human is within.

    `nearest_human_gap_m` may be a number or an array (one cap per entry).
    """
    gap = np.asarray(nearest_human_gap_m, dtype=float)
    cap = np.full(gap.shape, float(max_speed_mps))
    for limit in limits:
        cap = np.where(gap <= limit.within_m, np.minimum(cap, limit.max_speed_mps), cap)
    return float(cap) if cap.ndim == 0 else cap


@dataclasses.dataclass
class OsqpSettings:
    """The OSQP settings the filter passes to setup (names as in OSQP >= 1.0)."""

    # Loose: polishing then makes the solution exact (bench/control.py measures it); when polishing
    # fails the filter continues to SafetyFilterConfig.refine_eps.
    eps_abs: float = 3e-3
    eps_rel: float = 3e-3
    max_iter: int = 4000
    polishing: bool = True
    warm_starting: bool = True
    polish_refine_iter: int = 5
    rho: float = 0.1
    alpha: float = 1.6
    check_termination: int = 5
    adaptive_rho: bool = True
    scaling: int = 0  # Ruiz equilibration off: the rows are unit normals already; measured faster

    def __post_init__(self) -> None:
        check_positive("eps_abs", self.eps_abs)
        check_positive("eps_rel", self.eps_rel)
        check_range("max_iter", self.max_iter, 1)
        check_range("polish_refine_iter", self.polish_refine_iter, 0)
        check_positive("rho", self.rho)
        check_range("alpha", self.alpha, 0.01, 1.99)
        check_range("check_termination", self.check_termination, 1)
        check_range("scaling", self.scaling, 0)


@dataclasses.dataclass
class SafetyFilterConfig:
    """Every number the filter uses; see the module docstring for where each one enters."""

    dt_s: float = 0.25
    collision_decay: float = 0.5  # gamma of the collision CBF, in (0, 1]; 1 = may close the gap in one tick
    contact_decay: float = 0.5  # gamma of the contact CBF
    human_margin_m: float = 0.05
    obstacle_margin_m: float = 0.05
    contact_distance_m: float = CONTACT_DISTANCE_M
    contact_margin_m: float = 0.02  # keeps d_pr this far inside the contact distance (estimate noise)
    max_speed_mps: float = 1.0  # Joosse et al.: at most 1 m/s near people
    speed_limits: list[SpeedLimit] = dataclasses.field(default_factory=lambda: [SpeedLimit(1.2, 0.4)])
    speed_polygon_sides: int = 8
    contact_polygon_sides: int = 8
    max_humans: int = 8  # the nearest ones by edge distance get a row each
    max_obstacles: int = 8  # nearest obstacle points / segment closest points
    # Linear (exact-penalty) slack weights, per m/s of violation: collisions outrank contact.
    collision_slack_weight: float = 20.0
    contact_slack_weight: float = 10.0
    slack_quadratic_weight: float = 1.0
    on_infeasible: Literal["relax", "brake"] = "relax"
    feasibility_tolerance: float = 1e-4  # hard-row violation above this means "infeasible"
    refine_eps: float | None = 1e-5  # second-pass OSQP tolerance when polishing fails (None: no second pass)
    intervention_tolerance_mps: float = 1e-6
    osqp: OsqpSettings = dataclasses.field(default_factory=OsqpSettings)

    def __post_init__(self) -> None:
        check_positive("dt_s", self.dt_s)
        check_range("collision_decay", self.collision_decay, 1e-6, 1.0)
        check_range("contact_decay", self.contact_decay, 1e-6, 1.0)
        check_range("human_margin_m", self.human_margin_m, 0.0)
        check_range("obstacle_margin_m", self.obstacle_margin_m, 0.0)
        check_positive("contact_distance_m", self.contact_distance_m)
        check_range("contact_margin_m", self.contact_margin_m, 0.0, self.contact_distance_m * 0.99)
        check_positive("max_speed_mps", self.max_speed_mps)
        check_range("speed_polygon_sides", self.speed_polygon_sides, 4)
        check_range("contact_polygon_sides", self.contact_polygon_sides, 4)
        check_range("max_humans", self.max_humans, 0)
        check_range("max_obstacles", self.max_obstacles, 0)
        check_positive("collision_slack_weight", self.collision_slack_weight)
        check_positive("contact_slack_weight", self.contact_slack_weight)
        check_positive("slack_quadratic_weight", self.slack_quadratic_weight)
        check_positive("feasibility_tolerance", self.feasibility_tolerance)
        if self.refine_eps is not None:
            check_positive("refine_eps", self.refine_eps)
        check_range("intervention_tolerance_mps", self.intervention_tolerance_mps, 0.0)
        for i, limit in enumerate(self.speed_limits):
            if not isinstance(limit, SpeedLimit):
                raise ConfigError(f"speed_limits[{i}]: must be a SpeedLimit, got {limit!r}")


@dataclasses.dataclass(frozen=True)
class LinearConstraints:
    """The filter's hard constraints at one tick, all in the form a u >= b (rows with b = -inf are unused).

    Rows are ordered [collision (max_humans + max_obstacles), contact (K_c), speed (K_s)].
    """

    a: np.ndarray  # (m, 2)
    b: np.ndarray  # (m,)
    num_collision: int
    num_contact: int
    speed_cap_mps: float

    def violation(self, u: np.ndarray) -> float:
        """max(0, max_j b_j - a_j u): how far u is outside the hard constraints."""
        return float(max(0.0, np.max(self.b - self.a @ u)))


@dataclasses.dataclass(frozen=True)
class FilterResult:
    u: np.ndarray  # the command to send (2,)
    u_policy: np.ndarray
    intervened: bool  # u differs from u_policy by more than intervention_tolerance_mps
    deviation_mps: float  # |u - u_policy|
    outcome: Literal["pass", "optimal", "relaxed", "brake"]
    max_violation: float  # of u against the hard constraints (0 when satisfied)
    speed_cap_mps: float
    solver_status: str  # OSQP's status string, "not run" on the pass path
    iterations: int
    solve_time_s: float  # OSQP's own update + solve time (0 on the pass path)

    @property
    def fallback(self) -> bool:
        """True when u is not the hard-feasible optimum: relaxed constraints or the brake."""
        return self.outcome in ("relaxed", "brake")


@dataclasses.dataclass(frozen=True)
class BatchConstraints:
    """The hard rows of B ticks: a (B, m, 2), b (B, m) in the form a u >= b, speed caps (B,)."""

    a: np.ndarray
    b: np.ndarray
    speed_cap_mps: np.ndarray

    def violations(self, u: np.ndarray) -> np.ndarray:
        """(B,) max(0, max_j b_j - a_j u_b) for commands u (B, 2)."""
        return np.maximum(0.0, np.max(self.b - np.einsum("bmi,bi->bm", self.a, u), axis=1))


class SafetyFilter:
    """The two OSQP problems (hard, soft) for each of `batch_size` episodes, set up once.

    `filter(state, u_policy)` filters one tick (episode slot 0); `filter_batch(batch, u_policies)`
    filters B ticks at once: the rows of all B problems are built with one set of numpy operations,
    then each episode's OSQP pair is updated and solved, warm-started from that episode's previous
    tick.
    """

    def __init__(self, config: SafetyFilterConfig | None = None, batch_size: int = 1) -> None:
        self.config = config or SafetyFilterConfig()
        check_range("batch_size", batch_size, 1)
        c = self.config
        self.batch_size = batch_size
        self._num_collision = c.max_humans + c.max_obstacles
        self._contact_shrink = math.cos(math.pi / c.contact_polygon_sides)
        self._speed_shrink = math.cos(math.pi / c.speed_polygon_sides)
        self._num_rows = self._num_collision + c.contact_polygon_sides + c.speed_polygon_sides
        m = self._num_rows
        self._contact_rows = slice(self._num_collision, self._num_collision + c.contact_polygon_sides)
        self._speed_rows = slice(self._num_collision + c.contact_polygon_sides, m)
        self._slots = [self._setup() for _ in range(batch_size)]

    # --- problem structure ---------------------------------------------------------------------
    def _setup(self) -> "_Slot":
        """One episode's OSQP pair with fixed sparsity and placeholder values, set up once."""
        c = self.config
        nc, kc, m = self._num_collision, c.contact_polygon_sides, self._num_rows
        ns = nc + 1  # one slack per collision row, one for the whole contact polygon
        # The soft problem. Exact (L1) penalty on the slacks plus a small quadratic term: the weights
        # rank collisions above contact, and P stays well conditioned for ADMM (a huge quadratic
        # weight made OSQP need thousands of iterations).
        P = sparse.diags(np.concatenate([[2.0, 2.0], np.full(ns, 2.0 * c.slack_quadratic_weight)]), format="csc")
        # Rows: [constraints (m): collision, contact, speed] + [slack >= 0 (ns)]. Columns: u_x and
        # u_y touch every constraint row; slack i touches collision row i and its bound row; the
        # contact slack touches every contact row and its bound row. Speed rows have no slack.
        rows = np.arange(m)
        indices = [rows, rows]
        indices += [np.array([i, m + i]) for i in range(nc)]
        indices += [np.concatenate([nc + np.arange(kc), [m + nc]])]
        indptr = np.concatenate([[0], np.cumsum([len(i) for i in indices])])
        placeholder = np.ones(indptr[-1])
        A = sparse.csc_matrix((placeholder, np.concatenate(indices), indptr), shape=(m + ns, 2 + ns))
        slot = _Slot(
            q=np.concatenate([[0.0, 0.0], np.full(nc, c.collision_slack_weight), [c.contact_slack_weight]]),
            lower=np.concatenate([np.full(m, -_INF), np.zeros(ns)]),
            upper=np.full(m + ns, _INF),
            hard_upper=np.full(m, _INF),
            # The values of A in CSC order: [u_x column, u_y column, slack ones]; the hard problem's
            # A values are the first 2m of them.
            Ax=placeholder.copy(),
            soft=osqp.OSQP(),
            hard=osqp.OSQP(),
        )
        slot.soft.setup(P, slot.q, A, slot.lower, slot.upper, verbose=False, **dataclasses.asdict(c.osqp))
        # The hard rows alone, without slacks (same row order), solved first. Solving the soft
        # problem alone is not enough: a sliver between near-opposite rows can need multipliers
        # above the slack weights, and the soft optimum then gives up a constraint that could be
        # kept (measured: 2 of 10,000 ticks).
        hard_A = sparse.csc_matrix((np.ones(2 * m), np.concatenate([rows, rows]), [0, m, 2 * m]), shape=(m, 2))
        slot.hard.setup(sparse.diags([2.0, 2.0], format="csc"), np.zeros(2), hard_A, np.full(m, -_INF),
                        slot.hard_upper, verbose=False, **dataclasses.asdict(c.osqp))
        return slot

    def _collision_rows(self, a, b, start, count, robot, radius, centres, velocities, clearances, valid) -> np.ndarray:
        """Writes up to `count` rows per episode from `start` for the nearest valid discs.

        centres (B, K, 2), velocities (B, K, 2) or None, clearances (B, K), valid (B, K).
        Returns the nearest gap per episode (inf where none is valid).
        """
        if count == 0 or centres.shape[1] == 0:
            return np.full(len(robot), np.inf)
        offsets = robot[:, None, :] - centres
        distances = np.sqrt(np.sum(offsets * offsets, axis=-1))
        gaps = np.where(valid, distances - radius[:, None] - clearances, np.inf)
        nearest_gap = gaps.min(axis=1)
        if gaps.shape[1] > count:
            # The nearest `count`, kept in input order so a row keeps its human from tick to tick
            # (OSQP warm-starts each row's dual from the previous tick).
            keep = np.sort(np.argpartition(gaps, count - 1, axis=1)[:, :count], axis=1)
            offsets = np.take_along_axis(offsets, keep[..., None], axis=1)
            distances = np.take_along_axis(distances, keep, axis=1)
            gaps = np.take_along_axis(gaps, keep, axis=1)
            if velocities is not None:
                velocities = np.take_along_axis(velocities, keep[..., None], axis=1)
        # A centre on the robot's own gives no direction: any unit normal is a valid row.
        degenerate = distances < 1e-9
        if degenerate.any():
            offsets = np.where(degenerate[..., None], _DEGENERATE_NORMAL, offsets)
            distances = np.where(degenerate, 1.0, distances)
        normals = offsets / distances[..., None]
        used = np.isfinite(gaps)
        bound = -self.config.collision_decay / self.config.dt_s * np.where(used, gaps, 0.0)
        if velocities is not None:
            bound = bound + np.sum(normals * velocities, axis=-1)
        rows = slice(start, start + gaps.shape[1])
        a[:, rows] = np.where(used[..., None], normals, 0.0)
        b[:, rows] = np.where(used, bound, -_INF)
        return nearest_gap

    def batch_constraints(self, batch: CoNavBatch, u_policies: np.ndarray) -> BatchConstraints:
        """The hard rows a u >= b of B ticks (module docstring gives their form)."""
        c = self.config
        size = batch.size
        a = np.zeros((size, self._num_rows, 2))
        b = np.full((size, self._num_rows), -_INF)
        robot, radius = batch.robot_position, batch.robot_radius
        # Collision rows: the nearest humans, then the nearest obstacle points (velocity 0).
        nearest_human = self._collision_rows(
            a, b, 0, c.max_humans, robot, radius, batch.human_positions, batch.human_velocities,
            batch.human_radii + c.human_margin_m, batch.human_mask,
        )
        obstacles = np.concatenate([batch.obstacle_points,
                                    closest_points_on_segments(robot, batch.obstacle_segments)], axis=1)
        obstacle_valid = np.concatenate([batch.point_mask, batch.segment_mask], axis=1)
        self._collision_rows(a, b, c.max_humans, c.max_obstacles, robot, radius, obstacles, None,
                             np.full(obstacle_valid.shape, c.obstacle_margin_m), obstacle_valid)

        # Contact rows: the inscribed polygon of the CBF disc (in u) around v_p - d/dt, with a
        # vertex pointing from the disc's centre towards u_policy, where the projection onto the
        # disc lands when the contact row alone is active.
        d = batch.handle_positions() - batch.patient_position
        radius_c = c.contact_distance_m - c.contact_margin_m
        rho = c.contact_decay * radius_c + (1.0 - c.contact_decay) * np.linalg.norm(d, axis=1)
        centre = batch.patient_velocity - d / c.dt_s
        towards = u_policies - centre
        m = regular_polygon_normals(c.contact_polygon_sides, np.arctan2(towards[:, 1], towards[:, 0]))
        a[:, self._contact_rows] = -m
        contact_bound = (np.einsum("bki,bi->bk", m, d) - (rho * self._contact_shrink)[:, None]) / c.dt_s
        contact_bound -= np.einsum("bki,bi->bk", m, batch.patient_velocity)
        b[:, self._contact_rows] = np.where(batch.patient_known[:, None], contact_bound, -_INF)

        # Speed rows, a vertex along u_policy: a command that is only too fast is scaled back to
        # exactly v_cap. The gap the speed table uses has no safety margin in it.
        cap = speed_cap(c.max_speed_mps, c.speed_limits, nearest_human + c.human_margin_m)
        a[:, self._speed_rows] = -regular_polygon_normals(
            c.speed_polygon_sides, np.arctan2(u_policies[:, 1], u_policies[:, 0])
        )
        b[:, self._speed_rows] = -(cap * self._speed_shrink)[:, None]
        return BatchConstraints(a, b, cap)

    def constraints(self, state: CoNavState, u_policy) -> LinearConstraints:
        """The hard rows a u >= b of one tick."""
        u_policy = check_velocity("u_policy", u_policy)
        rows = self.batch_constraints(CoNavBatch.stack([state]), u_policy[None])
        return LinearConstraints(rows.a[0], rows.b[0], self._num_collision, self.config.contact_polygon_sides,
                                 float(rows.speed_cap_mps[0]))

    # --- ticks ---------------------------------------------------------------------------------
    def filter(self, state: CoNavState, u_policy) -> FilterResult:
        """The safe velocity for one tick (episode slot 0). Raises ValueError only for invalid u_policy."""
        u_policy = check_velocity("u_policy", u_policy)
        return self.filter_batch(CoNavBatch.stack([state]), u_policy[None])[0]

    def filter_batch(self, batch: CoNavBatch, u_policies) -> list[FilterResult]:
        """The safe velocities of B ticks, one per episode slot (B <= batch_size)."""
        c = self.config
        u_policies = np.asarray(u_policies, dtype=np.float64)
        if u_policies.shape != (batch.size, 2) or not np.all(np.isfinite(u_policies)):
            raise ValueError(f"u_policy: must be finite with shape ({batch.size}, 2), got {u_policies!r}")
        if batch.size > self.batch_size:
            raise ValueError(f"batch: {batch.size} ticks for a filter of batch_size {self.batch_size}")
        rows = self.batch_constraints(batch, u_policies)
        violations = rows.violations(u_policies)
        # Rows no u inside the speed disc can violate (b <= -cap |a|; the speed polygon lies in
        # that disc) are dropped from OSQP's copy: exact, and fewer near-redundant rows let ADMM
        # converge in fewer iterations. (The checks use the full rows.)
        soft = slice(0, self._speed_rows.start)
        norms = np.linalg.norm(rows.a[:, soft], axis=-1)
        screened = rows.b.copy()
        screened[:, soft] = np.where(rows.b[:, soft] <= -rows.speed_cap_mps[:, None] * norms, -_INF, rows.b[:, soft])
        m = self._num_rows
        results = []
        for i in range(batch.size):
            u_policy, cap = u_policies[i], float(rows.speed_cap_mps[i])
            if violations[i] <= _PASS_TOLERANCE:
                results.append(FilterResult(u_policy, u_policy, False, 0.0, "pass", 0.0, cap, "not run", 0, 0.0))
                continue
            slot = self._slots[i]
            slot.q[:2] = -2.0 * u_policy
            slot.Ax[:m] = rows.a[i, :, 0]
            slot.Ax[m: 2 * m] = rows.a[i, :, 1]
            slot.lower[:m] = screened[i]
            a_i, b_i = rows.a[i], rows.b[i]

            def violation(u: np.ndarray) -> float:
                return float(max(0.0, np.max(b_i - a_i @ u)))

            # Stage 1: the hard rows alone. Feasible ticks end here, exactly on the hard optimum.
            hard, solve_time, iterations = self._solve(
                slot.hard, q=slot.q[:2], l=slot.lower[:m], u=slot.hard_upper, Ax=slot.Ax[: 2 * m]
            )
            if hard.info.status_val == osqp.SolverStatus.OSQP_SOLVED:
                u = np.array(hard.x)
                if np.all(np.isfinite(u)) and violation(u) <= c.feasibility_tolerance:
                    results.append(self._result(u, u_policy, "optimal", violation(u), cap, hard.info.status,
                                                iterations, solve_time))
                    continue
            # An infeasible (or failed) solve leaves ADMM iterates that grow without bound (the
            # infeasibility certificate); the next tick starts that problem afresh instead.
            slot.hard.warm_start(x=np.zeros(2), y=np.zeros(m))
            # Stage 2: infeasible (or unsolved) hard problem: the soft problem always has a solution.
            soft_result, soft_time, soft_iterations = self._solve(
                slot.soft, q=slot.q, l=slot.lower, u=slot.upper, Ax=slot.Ax
            )
            solve_time += soft_time
            iterations += soft_iterations
            u = np.array(soft_result.x[:2]) if soft_result.x is not None else np.full(2, np.nan)
            solved = soft_result.info.status_val == osqp.SolverStatus.OSQP_SOLVED and np.all(np.isfinite(u))
            outcome = "relaxed" if solved and c.on_infeasible == "relax" else "brake"
            if not solved:
                slot.soft.warm_start(x=np.zeros(len(slot.q)), y=np.zeros(len(slot.lower)))
            if outcome == "brake":
                u = np.zeros(2)
            else:
                # The speed rows are hard, but OSQP meets them only to its tolerance: scale u back
                # into the speed polygon (it contains 0, so the scaled command is inside).
                reach = float(np.max(-a_i[self._speed_rows] @ u))
                limit = -float(b_i[self._speed_rows][0])
                if reach > limit:
                    u = u * (limit / reach)
            results.append(self._result(u, u_policy, outcome, violation(u), cap, soft_result.info.status,
                                        iterations, solve_time))
        return results

    def _solve(self, solver, **data):
        """update + solve; a second pass to refine_eps when polishing missed the active set."""
        solver.update(**data)
        with _quiet_c_stdout:
            result = solver.solve(raise_error=False)
        info = result.info
        solve_time = info.update_time + info.solve_time + info.polish_time
        iterations = info.iter
        eps = self.config.refine_eps
        if eps is not None and info.status_val == osqp.SolverStatus.OSQP_SOLVED and info.status_polish != 1:
            solver.update_settings(eps_abs=eps, eps_rel=eps)
            with _quiet_c_stdout:
                result = solver.solve(raise_error=False)
            solver.update_settings(eps_abs=self.config.osqp.eps_abs, eps_rel=self.config.osqp.eps_rel)
            solve_time += result.info.solve_time + result.info.polish_time
            iterations += result.info.iter
        return result, solve_time, iterations

    def _result(self, u, u_policy, outcome, violation, cap, status, iterations, solve_time) -> FilterResult:
        deviation = float(np.linalg.norm(u - u_policy))
        return FilterResult(u, u_policy, deviation > self.config.intervention_tolerance_mps, deviation, outcome,
                            violation, cap, status, iterations, solve_time)


@dataclasses.dataclass
class _Slot:
    """One episode's OSQP problems and the buffers their in-place updates read."""

    q: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    hard_upper: np.ndarray
    Ax: np.ndarray
    soft: object
    hard: object
