"""OSQP safety filter: the velocity closest to the policy's that keeps collision and contact constraints.

Each tick it solves, over the base velocity u (world frame, m/s) and slacks s >= 0,

    minimise   |u - u_policy|^2 + sum_i (w_col s_i + q s_i^2) + (w_con s_c + q s_c^2)
    subject to n_i . u + s_i >= n_i . v_i - gamma_col h_i / dt                 (collision rows i)
               m_k . (d + (u - v_p) dt) <= rho cos(pi/K_c) + s_c dt       (contact rows k = 1..K_c)
               m'_k . (d + u dt) <= rho' cos(pi/K_c) + s_c dt              (pause rows k = 1..K_c)
               m"_k . (d + (u - v_r - k_p d) dt) <= rho" cos(pi/K_c) + s_c dt  (led rows k = 1..K_c)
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
- Contact if the patient pauses (`contact_pause_decay`, None: no such rows): the same polygon for
  v_p = 0 with its own decay gamma' (default 1: the worst case may use the whole margin,
  h(t+dt) >= 0). A patient's next step lies between pausing and walking on, and the disc
  condition is convex in v_p, so both polygons together keep contact for any velocity between.
  The gait estimate cannot foresee a pause: without these rows a robot at 1 m/s opens the
  0.25 m contact distance in the one tick a pause takes to show (docs/control.md, session 4).
- Contact if the patient is led by the handle (`contact_led_decay`, None: no such rows): the
  polygon for v_p = v_r + k_p d, the base's velocity now (which the patient feels, a reaction
  time late) plus the patient's correction of the offset (k_p = `patient_led_gain_per_s`, the
  coupled patient model's tracking gain). The gait estimate is the patient's last step; a robot
  that turns sharply leaves a led patient walking on along its old heading for that tick.
- Speed: |u| <= v_cap is the inscribed regular K_s-gon with one vertex along u_policy, so a
  command that is only too fast is scaled back to exactly v_cap; in other directions the cap is
  between v_cap cos(pi/K_s) and v_cap (at most 7.6 % lower for K_s = 8). v_cap is max_speed_mps,
  lowered by each entry of the speed table that applies (default: Joosse et al., slow, 0.4 m/s,
  while a human is within 1.2 m edge distance).

Each tick is solved in two stages, both OSQP problems set up once:
1. The hard problem (the rows above without slacks). If OSQP solves it, that is the answer: the
   hard optimum, with polishing (bench/control.py measures the error against an exact
   enumeration solver). Skipped when an exact 2-D test (feasibility_2d.rows_feasible, Seidel's
   incremental LP, a few microseconds) proves that no u misses the hard rows by at most
   feasibility_tolerance: no answer of OSQP's could then count as optimal, and certifying
   infeasibility took ADMM about a hundred iterations.
2. Only when the hard problem is infeasible (or OSQP fails on it): the soft problem. Only the
   speed rows are hard there, so u = 0 with large enough slacks is always feasible and the QP
   always has a solution. The slack penalty is linear (exact) plus a small quadratic; collisions
   weigh more than contact, so when both cannot hold, contact gives way first. The soft
   problem alone is not enough: where the feasible set is a sliver between near-opposite rows,
   the multipliers exceed any moderate slack weight and the soft optimum gives up a constraint
   that could be kept (2 of 10,000 benchmark ticks), while huge weights make ADMM crawl.
Eight-sided polygons, eps 3e-3 with polishing (and a second pass to refine_eps, or to the looser
relaxed_refine_eps for the soft problem, when polishing misses the active set) and no Ruiz
scaling came out of measurements (docs/control.md).

Rows that no u inside the speed polygon (relaxed by feasibility_tolerance) can violate are left
out of OSQP's problems and the feasibility test (exact; _kept_rows). A
typical tick keeps about 8 of the 40 collision and contact rows, and ADMM's time per iteration
grows with the rows, so each episode slot holds OSQP pairs in a few sizes (_TIER_ROWS) and a
tick uses the smallest that holds its kept rows. Each has fixed sparsity (unused rows get
l = -inf; which rows carry a collision slack is a coefficient, not structure), and every tick
is an in-place update of q, l and the matrix values, warm-started from that pair's previous
solution. The rows are built per tick in plain Python floats, not numpy: a tick has a few dozen
2-D rows, and numpy's ~1 us per call, paid on each small array operation, cost several times the
solve (bench/control.py times the whole call).

Outcomes: "pass" (u_policy already satisfies every hard row: returned unchanged, no solve),
"optimal" (solved, hard rows satisfied within feasibility_tolerance), "relaxed" (solved, but the
hard problem was infeasible: the least-penalised violation), "brake" (the solver did not report
"solved", or the hard problem was infeasible and on_infeasible is "brake": u = 0). The filter
never raises on the numbers it is given; invalid inputs (NaN, wrong shapes) are rejected by
`CoNavState` and `check_velocity` with a ValueError naming the field.
"""

from __future__ import annotations

import bisect
import ctypes
import dataclasses
import itertools
import math
import os
import sys
import threading
from typing import Literal, NamedTuple

import numpy as np
import osqp
from scipy import sparse

from conav_drake.config import ConfigError, check_positive, check_range
from conav_drake.control.feasibility_2d import rows_feasible
from conav_drake.control.geometry import regular_polygon_normals
from conav_drake.control.state import CoNavBatch, CoNavState, check_velocity
from conav_drake.platform import CONTACT_DISTANCE_M

# Large finite bound instead of inf: OSQP clips at its OSQP_INFTY (1e30) anyway.
_INF = 1e30
# u_policy violating the hard rows by no more than this (rounding at a row's boundary) is passed
# through without a solve.
PASS_TOLERANCE = 1e-9
# OSQP's polish step prints "Polishing not needed ..." with printf even with verbose=False (a known
# quirk of OSQP 1.x when it finds no active row, which a loose tolerance near the boundary can
# cause), so the C-level stdout is pointed at the null device while OSQP runs.
_LIBC = ctypes.CDLL(None)
_C_STDOUT = ctypes.c_void_p.in_dll(_LIBC, "stdout")
_NULL_FD = os.open(os.devnull, os.O_WRONLY)


_NULL_TEXT = open(os.devnull, "w")  # noqa: SIM115 (held for the process's life)


class _QuietCStdout:
    """fd 1 -> /dev/null while OSQP runs; libc's stdout buffer is flushed on both sides. Python's
    sys.stdout too: the extension prints its errors (e.g. refused data) through it. Filters in
    several threads share the redirection: the first to enter makes it, the last to leave undoes it."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._depth = 0

    def __enter__(self) -> None:
        with self._lock:
            self._depth += 1
            if self._depth == 1:
                _LIBC.fflush(_C_STDOUT)
                self._saved = os.dup(1)
                os.dup2(_NULL_FD, 1)
                self._python_stdout, sys.stdout = sys.stdout, _NULL_TEXT

    def __exit__(self, *exc) -> None:
        with self._lock:
            self._depth -= 1
            if self._depth == 0:
                sys.stdout = self._python_stdout
                _LIBC.fflush(_C_STDOUT)
                os.dup2(self._saved, 1)
                os.close(self._saved)


_quiet_c_stdout = _QuietCStdout()


# Push-out direction when a centre sits exactly on the robot's (any unit vector is a valid row).
_DEGENERATE_NORMAL = (1.0, 0.0)
_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
_DATA_REJECTED = -1  # not an OSQP status: the in-place update refused the tick's data
_ALL = itertools.repeat(True)  # the mask of a list without one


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
    if isinstance(nearest_human_gap_m, (float, int)):  # plain floats: the filter asks every tick
        return float(min([max_speed_mps] + [limit.max_speed_mps for limit in limits
                                            if nearest_human_gap_m <= limit.within_m]))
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
    # True: each tick's solve starts from the slot's previous solution and the rho OSQP adapted
    # to. False: every tick starts afresh, from zero iterates and `rho`, so an answer depends on
    # its tick alone (what a resumed training run needs). The filter resets the iterates itself:
    # OSQP's warm_start(), which the filter calls after a failed solve, switches OSQP's own flag on.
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
    # gamma of the contact CBF if the patient pauses over the tick; None: no pause rows.
    contact_pause_decay: float | None = 1.0
    # gamma of the contact CBF for a patient led by the handle: the base's current velocity plus
    # patient_led_gain_per_s times the handle offset (the coupled patient model's tracking gain,
    # docs/world.md); None: no such rows.
    contact_led_decay: float | None = 0.5
    patient_led_gain_per_s: float = 2.0
    # Time constant of the base's velocity tracking (s): the contact rows then predict the handle
    # as a first-order lag from the base's velocity now to u. 0: the base takes u at once (Eq. 8,
    # the fast world's default); the Drake diagram sets its plant's mass / damping (docs/diagram.md).
    # The base's acceleration limit is not modelled: stopping from 1 m/s, the plant's base runs on
    # 3 cm more than these rows predict.
    base_lag_s: float = 0.0
    max_humans: int = 8  # the nearest ones by edge distance get a row each
    max_obstacles: int = 8  # nearest obstacle points / segment closest points
    # Linear (exact-penalty) slack weights, per m/s of violation: collisions outrank contact.
    collision_slack_weight: float = 20.0
    contact_slack_weight: float = 10.0
    slack_quadratic_weight: float = 1.0
    on_infeasible: Literal["relax", "brake"] = "relax"
    feasibility_tolerance: float = 1e-4  # hard-row violation above this means "infeasible"
    refine_eps: float | None = 1e-5  # second-pass OSQP tolerance when polishing fails (None: no second pass)
    # The same for the soft problem: its answer is a fallback, and a tight second pass there was
    # most of the filter's p99 (docs/control.md, session 8).
    relaxed_refine_eps: float | None = 3e-4
    intervention_tolerance_mps: float = 1e-6
    osqp: OsqpSettings = dataclasses.field(default_factory=OsqpSettings)

    @classmethod
    def for_scenario(cls, scenario) -> SafetyFilterConfig:
        """The defaults with a scenario's control tick, speed limit and base time constant
        (duck-typed ScenarioConfig; `base_lag_s` 0 when the base has no time constant, e.g. the
        instant base; its acceleration limit is not modelled), and its obstacle margin
        beyond the distance the reward counts as a static collision (Eq. 6's d_o < 0.3 m ends an
        episode, so a filter that let the base within 0.05 m of furniture would allow it)."""
        margin = scenario.reward.static_distance_m + cls.obstacle_margin_m
        # base_lag_s is the base's time constant tau (the rows derive the handle's lag from it).
        tau = scenario.robot.velocity_time_constant_s
        if tau > scenario.dt_s / 2:
            raise ConfigError(f"robot.velocity_time_constant_s: the safety filter models a base lag of at most "
                              f"half a tick ({scenario.dt_s / 2:g} s), got {tau:g}")
        return cls(dt_s=scenario.dt_s, max_speed_mps=scenario.robot.max_speed_mps, obstacle_margin_m=margin,
                   base_lag_s=tau)

    def __post_init__(self) -> None:
        check_positive("dt_s", self.dt_s)
        check_range("collision_decay", self.collision_decay, 1e-6, 1.0)
        check_range("contact_decay", self.contact_decay, 1e-6, 1.0)
        for name in ("contact_pause_decay", "contact_led_decay"):
            if getattr(self, name) is not None:
                check_range(name, getattr(self, name), 1e-6, 1.0)
        check_range("patient_led_gain_per_s", self.patient_led_gain_per_s, 0.0, 10.0)
        check_range("base_lag_s", self.base_lag_s, 0.0, self.dt_s / 2)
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
        for name in ("refine_eps", "relaxed_refine_eps"):
            if getattr(self, name) is not None:
                check_positive(name, getattr(self, name))
        check_range("intervention_tolerance_mps", self.intervention_tolerance_mps, 0.0)
        for i, limit in enumerate(self.speed_limits):
            if not isinstance(limit, SpeedLimit):
                raise ConfigError(f"speed_limits[{i}]: must be a SpeedLimit, got {limit!r}")


@dataclasses.dataclass(frozen=True)
class LinearConstraints:
    """The filter's hard constraints at one tick, all in the form a u >= b (rows with b = -inf are unused).

    Rows are ordered [collision (max_humans + max_obstacles), contact (K_c for the gait estimate,
    then K_c each for a pause and a led patient when configured), speed (K_s)].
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


class _Episode(NamedTuple):
    """One tick's inputs as plain Python floats and lists (field names as in CoNavBatch).

    The rows are built with scalar math on these: for one tick's handful of 2-D rows that is
    several times faster than numpy, whose ~1 us per call is paid on every small array operation.
    Point arrays come transposed (_POINT_FIELDS: [x's, y's]; segments [[x0's, x1's], [y0's, y1's]]):
    a few flat lists instead of one per point.
    """

    robot_position: list
    robot_heading: float
    robot_radius: float
    human_positions: list
    human_velocities: list
    human_radii: list
    human_mask: list
    obstacle_points: list
    point_mask: list | None  # None: all valid
    obstacle_segments: list
    segment_mask: list | None
    patient_position: list
    patient_known: bool
    patient_velocity: list
    handle_in_base: list
    robot_velocity: list

    @staticmethod
    def of_state(state: CoNavState) -> _Episode:
        known = state.patient_position is not None
        patient = state.patient_position.tolist() if known else [0.0, 0.0]  # as CoNavBatch pads it
        return _Episode(
            state.robot_position.tolist(), state.robot_heading, state.robot_radius,
            state.human_positions.T.tolist(), state.human_velocities.T.tolist(), state.human_radii.tolist(),
            state.human_mask.tolist(), state.obstacle_points.T.tolist(), None,
            state.obstacle_segments.T.tolist(), None, patient, known, state.patient_velocity.tolist(),
            state.handle_in_base.tolist(), state.robot_velocity.tolist(),
        )

    @staticmethod
    def of_batch(batch: CoNavBatch, ticks=None):
        """The batch's episodes in order (those of `ticks` only, when given), each converted when
        its turn comes: converting the whole batch at once kept thousands of lists alive through
        the call, and the garbage collector, promoting them, ran a full collection (~20 ms here)
        every ~50 batches."""
        fields = [(getattr(batch, name), name in _POINT_FIELDS) for name in _Episode._fields]
        for i in range(batch.size) if ticks is None else ticks:
            yield _Episode._make([(value[i].T if points else value[i]).tolist() for value, points in fields])


_POINT_FIELDS = ("human_positions", "human_velocities", "obstacle_points", "obstacle_segments")


def _closest_point(x: float, y: float, x0: float, y0: float, x1: float, y1: float) -> tuple[float, float]:
    """geometry.closest_points_on_segments for one point and segment (x0, y0)-(x1, y1), in plain floats."""
    dx, dy = x1 - x0, y1 - y0
    length_sq = dx * dx + dy * dy
    t = ((x - x0) * dx + (y - y0) * dy) / (length_sq if length_sq > 0 else 1.0)  # zero length: t = 0
    t = min(max(t, 0.0), 1.0)
    return x0 + t * dx, y0 + t * dy


def _unit(x: float, y: float) -> tuple[float, float]:
    """(cos, sin) of the angle of (x, y), without trigonometry; (0, 0) has angle 0, as in arctan2."""
    r = math.hypot(x, y)
    return (x / r, y / r) if r > 0.0 else (1.0, 0.0)


def _turned(base: list, y: float, x: float) -> tuple[list, list]:
    """([x's], [y's]) of the vectors `base` ((x, y) pairs) turned by the angle of (x, y)."""
    cos, sin = _unit(x, y)
    return [bx * cos - by * sin for bx, by in base], [bx * sin + by * cos for bx, by in base]


def _violation(ax: list, ay: list, b: list, u0: float, u1: float) -> float:
    """max(0, max_j b_j - a_j u) on the rows as float lists (BatchConstraints.violations' arithmetic)."""
    return max(0.0, max([bj - (x * u0 + y * u1) for x, y, bj in zip(ax, ay, b)]))


class SafetyFilter:
    """The OSQP problem pairs (hard, soft; one pair per size) for each of `batch_size` episodes, set up once.

    `filter(state, u_policy)` filters one tick (episode slot 0); `filter_batch(batch, u_policies)`
    filters B ticks at once: each episode's rows are built, then its OSQP pair is updated and
    solved, warm-started from that episode's previous tick.
    """

    def __init__(self, config: SafetyFilterConfig | None = None, batch_size: int = 1) -> None:
        self.config = config or SafetyFilterConfig()
        check_range("batch_size", batch_size, 1)
        c = self.config
        self.batch_size = batch_size
        self._num_collision = c.max_humans + c.max_obstacles
        self._contact_shrink = math.cos(math.pi / c.contact_polygon_sides)
        self._speed_shrink = math.cos(math.pi / c.speed_polygon_sides)
        # A base that reaches u with time constant tau moves the handle u (dt - lag) + v_r lag over
        # a tick, lag = tau (1 - exp(-dt/tau)); tau = 0 gives lag 0 and the instant base's rows.
        tau = c.base_lag_s
        self._handle_lag = tau * -math.expm1(-c.dt_s / tau) if tau > 0.0 else 0.0
        self._lag_tick = c.dt_s - self._handle_lag
        cases = 1 + (c.contact_pause_decay is not None) + (c.contact_led_decay is not None)
        self._num_contact = c.contact_polygon_sides * cases
        self._speed_start = self._num_collision + self._num_contact  # rows before it can be screened
        # The rows a = -normal of both polygons with a vertex at angle 0; each tick turns them
        # towards its vertex direction (negating before or after turning gives the same bits).
        self._contact_base = (-regular_polygon_normals(c.contact_polygon_sides, 0.0)).tolist()
        self._speed_base = (-regular_polygon_normals(c.speed_polygon_sides, 0.0)).tolist()
        full = self._speed_start  # collision + contact rows
        self._tier_rows = sorted({min(rows, full) for rows in _TIER_ROWS} | {full})
        problems = [self._problem_data(rows) for rows in self._tier_rows]
        # Per episode slot, its OSQP pairs by size, set up here rather than on first use: a setup
        # takes about a millisecond, which the Drake diagram's control chain cannot spare.
        self._slots = [[self._setup_tier(rows, data) for rows, data in zip(self._tier_rows, problems)]
                       for _ in range(batch_size)]

    # --- problem structure ---------------------------------------------------------------------
    def _tier(self, tiers: list[_Tier], rows: int) -> _Tier:
        """The slot's smallest OSQP pair that holds `rows` kept collision and contact rows."""
        return tiers[bisect.bisect_left(self._tier_rows, rows)]

    def _problem_data(self, capacity: int) -> dict:
        """The setup data of the hard and soft problems with room for `capacity` collision and
        contact rows (placeholder values), shared by every episode slot's pair of that size.

        Rows: [kept collision and contact rows (capacity, unused ones get l = -inf), speed (K_s)];
        the soft problem adds [slack >= 0 (capacity + 1)]. Columns: u_x and u_y touch every row;
        the soft problem gives each of the first `capacity` rows its own slack (the coefficient is
        1 in a collision row, 0 in a contact row, whose own slack then stays 0) and one slack
        shared by the contact rows (coefficient 1 in each contact row, 0 elsewhere). Which rows are
        collision rows changes from tick to tick, so the slack coefficients are values, not
        structure.
        """
        c = self.config
        n, m = capacity, capacity + c.speed_polygon_sides
        # The soft problem. Exact (L1) penalty on the slacks plus a small quadratic term: the weights
        # rank collisions above contact, and P stays well conditioned for ADMM (a huge quadratic
        # weight made OSQP need thousands of iterations).
        slack_weights = np.full(n + 1, 2.0 * c.slack_quadratic_weight)
        rows = np.arange(m)
        indices = [rows, rows]
        indices += [np.array([i, m + i]) for i in range(n)]
        indices += [np.concatenate([np.arange(n), [m + n]])]
        indptr = np.concatenate([[0], np.cumsum([len(i) for i in indices])])
        Ax = np.ones(indptr[-1])  # placeholders, and the slacks' bound rows' ones
        soft = {
            "P": sparse.diags(np.concatenate([[2.0, 2.0], slack_weights]), format="csc"),
            "q": np.concatenate([[0.0, 0.0], np.full(n, c.collision_slack_weight), [c.contact_slack_weight]]),
            "A": sparse.csc_matrix((Ax.copy(), np.concatenate(indices), indptr),
                                   shape=(m + n + 1, 2 + n + 1)),
            "l": np.concatenate([np.full(m, -_INF), np.zeros(n + 1)]),
            "u": np.full(m + n + 1, _INF),
        }
        # The hard rows alone, without slacks (same row order), solved first. Solving the soft
        # problem alone is not enough: a sliver between near-opposite rows can need multipliers
        # above the slack weights, and the soft optimum then gives up a constraint that could be
        # kept (measured: 2 of 10,000 ticks).
        hard = {
            "P": sparse.diags([2.0, 2.0], format="csc"),
            "q": np.zeros(2),
            "A": sparse.csc_matrix((np.ones(2 * m), np.concatenate([rows, rows]), [0, m, 2 * m]),
                                   shape=(m, 2)),
            "l": np.full(m, -_INF),
            "u": np.full(m, _INF),
        }
        return {"soft": soft, "hard": hard, "Ax": Ax}

    def _setup_tier(self, capacity: int, data: dict) -> _Tier:
        """One episode slot's hard and soft OSQP problems of one size (_problem_data), and their buffers."""
        settings = dataclasses.asdict(self.config.osqp)
        soft, hard = osqp.OSQP(), osqp.OSQP()
        soft.setup(**data["soft"], verbose=False, **settings)
        hard.setup(**data["hard"], verbose=False, **settings)
        return _Tier(capacity=capacity, q=data["soft"]["q"].copy(), lower=data["soft"]["l"].copy(),
                     Ax=data["Ax"].copy(), soft=soft, hard=hard)

    def _collision_rows(self, ax, ay, b, count, x, y, radius, discs) -> float:
        """Appends `count` rows (a u >= b) for the nearest `discs`; returns the nearest gap (inf if none).

        discs: the valid (centre x, y, velocity x, y, clearance) tuples, kept in input order; rows
        beyond the discs are unused (a = 0, b = -inf). (OSQP's warm start of a row's dual comes
        from whichever row held that place when the same problem size was last used.)
        """
        gaps = [math.sqrt((x - cx) * (x - cx) + (y - cy) * (y - cy)) - radius - clearance
                for cx, cy, _, _, clearance in discs]
        if count == 0:  # no rows, but the speed table still reads the nearest gap
            return min(gaps, default=math.inf)
        keep = range(len(discs))
        if len(discs) > count:
            keep = sorted(sorted(keep, key=gaps.__getitem__)[:count])
        rate = -self.config.collision_decay / self.config.dt_s
        for i in keep:
            cx, cy, vx, vy, _ = discs[i]
            dx, dy = x - cx, y - cy
            distance = math.sqrt(dx * dx + dy * dy)
            # A centre on the robot's own gives no direction: any unit normal is a valid row.
            nx, ny = (dx / distance, dy / distance) if distance >= 1e-9 else _DEGENERATE_NORMAL
            ax.append(nx), ay.append(ny), b.append(rate * gaps[i] + (nx * vx + ny * vy))
        unused = count - len(keep)
        ax += [0.0] * unused
        ay += [0.0] * unused
        b += [-_INF] * unused
        return min(gaps, default=math.inf)

    def _contact_rows(self, ax, ay, b, decay, dx, dy, distance, vx, vy, ux, uy, patient_known, dt) -> None:
        """Appends the K_c rows of the contact polygon for a patient velocity (vx, vy) and CBF decay.

        The polygon is inscribed in the CBF disc (in u) around v_p - d/dt, with a vertex pointing
        from the disc's centre towards u_policy, where the projection onto the disc lands when the
        contact rows alone are active. `distance` is |d| now; d and dt may be the lag-corrected
        offset and tick (_rows).
        """
        c = self.config
        rho = decay * (c.contact_distance_m - c.contact_margin_m) + (1.0 - decay) * distance
        contact_x, contact_y = _turned(self._contact_base, uy - (vy - dy / dt), ux - (vx - dx / dt))
        ax += contact_x
        ay += contact_y
        if patient_known:  # (m.d - rho cos(pi/K_c)) / dt - m.v_p with the outward normal m = -a
            shrunk = rho * self._contact_shrink
            b += [(-(rx * dx + ry * dy) - shrunk) / dt + (rx * vx + ry * vy)
                  for rx, ry in zip(contact_x, contact_y)]
        else:
            b += [-_INF] * c.contact_polygon_sides

    def _rows(self, episode: _Episode, ux: float, uy: float) -> tuple[list, list, list, float]:
        """The hard rows a u >= b of one tick (module docstring gives their form) as float lists
        a_x, a_y, b in the row order of LinearConstraints, and the speed cap."""
        c = self.config
        (robot, heading, radius, humans, human_velocities, human_radii, human_mask, points, point_mask,
         segments, segment_mask, patient, patient_known, patient_velocity, handle_in_base, robot_velocity) = episode
        x, y = robot
        ax, ay, b = [], [], []
        # Collision rows: the nearest humans, then the nearest obstacle points (velocity 0).
        margin = c.human_margin_m
        discs = [(cx, cy, vx, vy, r + margin)
                 for cx, cy, vx, vy, r, ok in zip(*humans, *human_velocities, human_radii, human_mask) if ok]
        nearest_human = self._collision_rows(ax, ay, b, c.max_humans, x, y, radius, discs)
        margin = c.obstacle_margin_m
        discs = [(px, py, 0.0, 0.0, margin) for px, py, ok in zip(*points, point_mask or _ALL) if ok]
        (x0, x1), (y0, y1) = segments
        discs += [(*_closest_point(x, y, *segment), 0.0, 0.0, margin)
                  for *segment, ok in zip(x0, y0, x1, y1, segment_mask or _ALL) if ok]
        self._collision_rows(ax, ay, b, c.max_obstacles, x, y, radius, discs)

        # Contact rows for the estimated gait velocity, a pause (v_p = 0) and a patient led by the handle.
        cos_h, sin_h = math.cos(heading), math.sin(heading)
        hx, hy = handle_in_base
        px, py = patient
        dx, dy = x + (cos_h * hx - sin_h * hy) - px, y + (sin_h * hx + cos_h * hy) - py
        distance = math.sqrt(dx * dx + dy * dy)
        # A lagging base (base_lag_s): the rows for offset d + (v_r - v_p) lag and tick dt - lag.
        lag, tick = self._handle_lag, self._lag_tick
        rvx, rvy = robot_velocity

        def rows_for(decay, vx, vy):
            ex, ey = dx + (rvx - vx) * lag, dy + (rvy - vy) * lag
            self._contact_rows(ax, ay, b, decay, ex, ey, distance, vx, vy, ux, uy, patient_known, tick)

        rows_for(c.contact_decay, *patient_velocity)
        if c.contact_pause_decay is not None:
            rows_for(c.contact_pause_decay, 0.0, 0.0)
        if c.contact_led_decay is not None:
            gain = c.patient_led_gain_per_s
            rows_for(c.contact_led_decay, rvx + gain * dx, rvy + gain * dy)

        # Speed rows, a vertex along u_policy: a command that is only too fast is scaled back to
        # exactly v_cap. The gap the speed table uses has no safety margin in it.
        cap = speed_cap(c.max_speed_mps, c.speed_limits, nearest_human + c.human_margin_m)
        speed_x, speed_y = _turned(self._speed_base, uy, ux)
        ax += speed_x
        ay += speed_y
        b += [-(cap * self._speed_shrink)] * c.speed_polygon_sides
        return ax, ay, b, cap

    def batch_constraints(self, batch: CoNavBatch, u_policies: np.ndarray) -> BatchConstraints:
        """The hard rows a u >= b of B ticks (module docstring gives their form)."""
        u_policies = np.asarray(u_policies, dtype=np.float64)
        rows = [self._rows(e, *u) for e, u in zip(_Episode.of_batch(batch), u_policies.tolist())]
        a = np.ascontiguousarray(np.array([(ax, ay) for ax, ay, _, _ in rows]).transpose(0, 2, 1))
        return BatchConstraints(a, np.array([b for _, _, b, _ in rows]), np.array([cap for *_, cap in rows]))

    def constraints(self, state: CoNavState, u_policy) -> LinearConstraints:
        """The hard rows a u >= b of one tick."""
        u_policy = check_velocity("u_policy", u_policy)
        ax, ay, b, cap = self._rows(_Episode.of_state(state), *u_policy.tolist())
        return LinearConstraints(np.stack([ax, ay], axis=1), np.array(b), self._num_collision,
                                 self._num_contact, cap)

    # --- ticks ---------------------------------------------------------------------------------
    def filter(self, state: CoNavState, u_policy) -> FilterResult:
        """The safe velocity for one tick (episode slot 0). Raises ValueError only for invalid u_policy."""
        u_policy = check_velocity("u_policy", u_policy)
        return self._filter_slot(self._slots[0], _Episode.of_state(state), u_policy)

    def filter_batch(self, batch: CoNavBatch, u_policies, only=None) -> list[FilterResult]:
        """The safe velocities of B ticks, one per episode slot (B <= batch_size); with `only`
        (increasing tick indices), of those ticks alone, in that order, each on its own slot."""
        u_policies = np.asarray(u_policies, dtype=np.float64)
        if u_policies.shape != (batch.size, 2) or not np.all(np.isfinite(u_policies)):
            raise ValueError(f"u_policy: must be finite with shape ({batch.size}, 2), got {u_policies!r}")
        if batch.size > self.batch_size:
            raise ValueError(f"batch: {batch.size} ticks for a filter of batch_size {self.batch_size}")
        ticks = range(batch.size) if only is None else [int(i) for i in only]
        if only is not None and not (all(0 <= i < batch.size for i in ticks)
                                     and all(a < b for a, b in itertools.pairwise(ticks))):
            raise ValueError(f"only: must be increasing tick indices in [0, {batch.size}), got {list(ticks)}")
        return [self._filter_slot(self._slots[i], episode, u_policies[i])
                for i, episode in zip(ticks, _Episode.of_batch(batch, ticks))]

    def _filter_slot(self, tiers: list[_Tier], episode: _Episode, u_policy: np.ndarray) -> FilterResult:
        """One tick on one episode slot's OSQP pairs: pass, hard stage, soft stage (module docstring)."""
        c = self.config
        ux, uy = u_policy.tolist()
        ax, ay, b, cap = self._rows(episode, ux, uy)
        # A u_policy faster than the cap misses the speed row next to its own direction by
        # cos(pi/K_s) (|u| - cap): no pass then, and no need to scan the rows.
        if math.sqrt(ux * ux + uy * uy) <= cap + 1e-8 and _violation(ax, ay, b, ux, uy) <= PASS_TOLERANCE:
            return FilterResult(u_policy, u_policy, False, 0.0, "pass", 0.0, cap, "not run", 0, 0.0)
        # Rows that cannot matter are left out of OSQP's problems (exact), and the smallest problem
        # that holds the rest (_TIER_ROWS) needs fewer and cheaper ADMM iterations. The checks use
        # the full rows.
        screenable = self._speed_start
        kept = self._kept_rows(b, cap)
        kept_ax, kept_ay, kept_b = [ax[j] for j in kept], [ay[j] for j in kept], [b[j] for j in kept]
        speed_ax, speed_ay, speed_b = ax[screenable:], ay[screenable:], b[screenable:]
        tier = self._tier(tiers, len(kept))
        num_collision = sum(j < self._num_collision for j in kept)
        tier.load(ux, uy, kept_ax, kept_ay, kept_b, num_collision, speed_ax, speed_ay, speed_b[0])

        # Stage 1: the hard rows alone, unless they provably cannot hold within the tolerance that
        # "optimal" allows (then OSQP would only spend its iterations certifying that). Feasible
        # ticks end here, exactly on the hard optimum.
        u, status_val, status, solve_time, iterations = None, None, None, 0.0, 0  # hard problem not run
        if self._hard_rows_feasible(speed_ax + kept_ax, speed_ay + kept_ay, speed_b + kept_b, cap, ux, uy):
            u, status_val, status, solve_time, iterations = self._solve(
                tier.hard, tier.hard_q, tier.hard_lower, tier.hard_Ax, c.refine_eps
            )
        if status_val == _SOLVED and math.isfinite(u[0]) and math.isfinite(u[1]):
            violation = _violation(ax, ay, b, *u.tolist())
            if violation > c.feasibility_tolerance:
                # A barely feasible problem: polishing can report success on an active set that
                # misses a row by more than the tolerance; ADMM to refine_eps settles it.
                u, status_val, status, solve_time, iterations = self._refine(
                    tier.hard, c.refine_eps, solve_time, iterations, u, status_val, status)
                violation = _violation(ax, ay, b, *u.tolist()) if status_val == _SOLVED else math.inf
            if violation <= c.feasibility_tolerance:
                return self._result(u, u_policy, "optimal", violation, cap, status, iterations, solve_time)
        if status_val is not None:
            # An infeasible (or failed) solve leaves ADMM iterates that grow without bound (the
            # infeasibility certificate); the next tick starts that problem afresh instead.
            tier.hard.warm_start(x=np.zeros(2), y=np.zeros(len(tier.hard_lower)))
        # Stage 2: infeasible (or unsolved) hard problem: the soft problem always has a solution.
        x, status_val, status, soft_time, soft_iterations = self._solve(
            tier.soft, tier.q, tier.lower, tier.Ax, c.relaxed_refine_eps
        )
        solve_time += soft_time
        iterations += soft_iterations
        u = x[:2].copy()
        solved = status_val == _SOLVED and math.isfinite(u[0]) and math.isfinite(u[1])
        outcome = "relaxed" if solved and c.on_infeasible == "relax" else "brake"
        if not solved:
            tier.soft.warm_start(x=np.zeros(len(tier.q)), y=np.zeros(len(tier.lower)))
        if outcome == "brake":
            u = np.zeros(2)
        else:
            # The speed rows are hard, but OSQP meets them only to its tolerance: scale u back
            # into the speed polygon (it contains 0, so the scaled command is inside).
            u0, u1 = u.tolist()
            reach = max([-(x * u0 + y * u1) for x, y in zip(speed_ax, speed_ay)])
            limit = -speed_b[0]
            if reach > limit:
                u = u * (limit / reach)
        return self._result(u, u_policy, outcome, _violation(ax, ay, b, *u.tolist()), cap, status, iterations,
                            solve_time)

    def _kept_rows(self, b: list, cap: float) -> list[int]:
        """The collision and contact rows that some u inside the speed polygon, relaxed by
        feasibility_tolerance, can violate: every used row has |a| = 1, so a row with
        b - tolerance <= -R, R the relaxed polygon's circumradius, holds everywhere in it (and in
        the polygon itself, inside the disc of radius cap < R). The feasibility test and OSQP get
        these rows only, exactly the same problems as with every row."""
        tolerance = self.config.feasibility_tolerance
        threshold = tolerance - (cap * self._speed_shrink + tolerance) / self._speed_shrink
        return [j for j in range(self._speed_start) if b[j] > threshold]

    def _hard_rows_feasible(self, ax, ay, b, cap, ux, uy) -> bool:
        """Whether some u misses none of the rows `ax, ay, b` (the speed rows, then those _kept_rows
        keeps) by more than feasibility_tolerance (exact, in 2-D).

        The rows left out by _kept_rows hold everywhere in the relaxed speed polygon, so these
        decide. The search starts at the speed polygon's vertex along u_policy, which no relaxed
        speed row cuts off (feasibility_2d.rows_feasible).
        """
        tolerance = self.config.feasibility_tolerance
        cos, sin = _unit(ux, uy)  # the speed polygon's vertex direction (_turned)
        return rows_feasible(ax, ay, [bj - tolerance for bj in b], (cap * cos, cap * sin),
                             self.config.speed_polygon_sides, (cos, sin))

    def _solve(self, problem, q, l, Ax, refine_eps: float | None):
        """update + solve; a second pass to `refine_eps` (None: none) when polishing missed the active set.

        Returns (x, status value, status string, OSQP's time, iterations). Each tick goes to the
        extension's solver object under osqp.OSQP's Python wrapper (`OSQP._solver`): the wrapper
        adds ~12 us per update + solve (clipped copies of l and u, a derivative cache, a namespace
        of every info field), as much as a typical hard solve, and the vectors here are already
        within OSQP's bounds. Setup, warm starts and settings go through the wrapper.
        """
        solver = problem._solver
        with _quiet_c_stdout:
            # OSQP refuses data beyond its infinity (1e30, e.g. from a diverged estimate) and keeps
            # the previous tick's: a failed solve (the brake, if the soft problem's fails too).
            if solver.update_data_vec(q, l, None) or solver.update_data_mat(None, None, Ax, None):
                return np.full(len(q), np.nan), _DATA_REJECTED, "data rejected", 0.0, 0
            if not self.config.osqp.warm_starting:
                solver.update_rho(self.config.osqp.rho)
                solver.warm_start(np.zeros(len(q)), np.zeros(len(l)))
            solver.solve()
        info = solver.info
        status_val = info.status_val
        solve_time = info.update_time + info.solve_time + info.polish_time
        iterations = info.iter
        if status_val == _SOLVED and info.status_polish != 1:
            x = solver.solution.x
            return self._refine(problem, refine_eps, solve_time, iterations, x, status_val, info.status)
        return solver.solution.x, status_val, info.status, solve_time, iterations  # x: a fresh copy

    def _refine(self, problem, eps, solve_time, iterations, x, status_val, status):
        """The same problem (its data already in place) again to tolerance `eps`: the second pass of
        `_solve`; returns its answer in `_solve`'s form, or the given one when eps is None."""
        if eps is None:
            return x, status_val, status, solve_time, iterations
        solver = problem._solver
        problem.update_settings(eps_abs=eps, eps_rel=eps)
        with _quiet_c_stdout:
            solver.solve()
        problem.update_settings(eps_abs=self.config.osqp.eps_abs, eps_rel=self.config.osqp.eps_rel)
        info = solver.info
        return (solver.solution.x, info.status_val, info.status, solve_time + info.solve_time + info.polish_time,
                iterations + info.iter)

    def _result(self, u, u_policy, outcome, violation, cap, status, iterations, solve_time) -> FilterResult:
        offset = u - u_policy
        deviation = math.sqrt(offset.dot(offset))  # np.linalg.norm's arithmetic, without its overhead
        intervened = deviation > self.config.intervention_tolerance_mps
        return FilterResult(u, u_policy, intervened, deviation, outcome, violation, cap, status, iterations,
                            solve_time)


# Sizes of the OSQP pairs each episode slot holds, in collision and contact rows kept after
# screening (plus one with room for all of them): a typical tick keeps about 8 of the 40 default
# rows, and ADMM's time per iteration grows with the rows (bench/control.py).
_TIER_ROWS = (4, 8, 12, 16, 24)


@dataclasses.dataclass
class _Tier:
    """One size of an episode slot's OSQP pair and the buffers their in-place updates read."""

    capacity: int  # collision and contact rows it holds; the speed rows follow them
    q: np.ndarray
    lower: np.ndarray
    Ax: np.ndarray  # the soft problem's A values in CSC order; the hard problem's are the first 2m
    soft: osqp.OSQP
    hard: osqp.OSQP

    def __post_init__(self) -> None:
        n = self.capacity
        self.rows = len(self.lower) - (n + 1)  # n + the speed rows
        m = self.rows
        # Views: the hard problem's share of the soft problem's buffers, and the slack coefficients.
        self.hard_q, self.hard_lower, self.hard_Ax = self.q[:2], self.lower[:m], self.Ax[: 2 * m]
        self.own_slack = self.Ax[2 * m: 2 * m + 2 * n: 2]  # each row's own slack, in its row
        self.contact_slack = self.Ax[2 * m + 2 * n: 2 * m + 3 * n]  # the shared slack, in rows 0..n-1

    def load(self, ux, uy, ax, ay, b, num_collision, speed_ax, speed_ay, speed_b) -> None:
        """This tick's q, rows and slack coefficients: `ax, ay, b` the kept rows (collision rows
        first, `num_collision` of them), then the speed rows (all with b = speed_b)."""
        n, m, used = self.capacity, self.rows, len(b)
        self.q[0], self.q[1] = -2.0 * ux, -2.0 * uy
        pad = [0.0] * (n - used)
        self.Ax[:m] = ax + pad + speed_ax
        self.Ax[m: 2 * m] = ay + pad + speed_ay
        self.lower[:n] = b + [-_INF] * (n - used)
        self.lower[n:m] = speed_b
        self.own_slack[:] = 0.0
        self.own_slack[:num_collision] = 1.0
        self.contact_slack[:] = 0.0
        self.contact_slack[num_collision:used] = 1.0
