"""CasADi MPC baseline: model-based co-navigation of a holonomic base with a coupled patient.

Over a horizon of N steps (dt 0.25 s, N = 16 by default) it chooses base velocities u_0..u_{N-1}:

    robot      p_{k+1} = p_k + u_k dt                       (holonomic, heading held)
    handle     h_k = p_k + R(theta) handle_in_base
    patient    q_{k+1} = q_k + (u_{k-lag} + g (h_k - q_k)) dt   (walks after the handle: the robot's
               velocity seen `lag` ticks late plus a proportional correction with gain g; u_{-1} is
               the velocity applied last tick; the fast world's "coupled" patient, without noise)
    humans     c_{i,k} = c_i + v_i k dt                     (constant-velocity prediction)

    minimise   sum_k w_goal |p_k - goal|~ + w_terminal |p_N - goal|~ + w_effort |u_k|^2
               + w_smooth |u_k - u_{k-1}|^2 + sum_k (w_slack_lin s_k + w_slack_quad s_k^2) (all slacks)
    subject to |u_k|^2 <= v_cap^2                                           (hard)
               |p_k - c_{i,k}|^2 >= (r_robot + r_i + margin)^2 - s^col_k     (soft, per step)
               |p_k - o_j|^2 >= (r_robot + margin)^2 - s^col_k               (soft; static points)
               |h_k - q_k|^2 <= (r_contact - margin)^2 + s^con_k              (soft, per step)
               s >= 0

where |x|~ = sqrt(|x|^2 + 0.01) is a smoothed distance (bounded gradient, so a far goal does not
drown the slack penalties), with one collision and one contact slack per step (shared by the humans and obstacles of that
step). v_cap follows the same speed table as the safety filter (Joosse et al.), evaluated at the
current tick. The robot and patient positions are variables tied to the controls by the model's
equality rows (multiple shooting), which keeps IPOPT's KKT matrix banded; eliminating them made
it dense and the solve about 1.7x slower (docs/control.md, session 19). It is built once as an
`nlpsol` with IPOPT over SX expressions (parameters: the state), and each tick is warm-started
from the previous solution's controls and slacks shifted by one step, with the positions rolled
out from the current state under those controls. IPOPT's console output is off (print_level 0,
print_time off, banner suppressed).
Success means IPOPT reported Solve_Succeeded or Solved_To_Acceptable_Level; otherwise the
command falls back to the brake (u = 0) and the result says so.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from conav_drake.config import check_positive, check_range
from conav_drake.control.geometry import closest_points_on_segments
from conav_drake.control.safety_filter import SpeedLimit, speed_cap
from conav_drake.control.state import CoNavState, check_velocity
from conav_drake.platform import CONTACT_DISTANCE_M

_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
# Where a padded (absent) human or obstacle slot sits relative to the robot: never close.
_FAR_M = 1e3


@dataclasses.dataclass
class MpcConfig:
    horizon: int = 16
    dt_s: float = 0.25
    max_speed_mps: float = 1.0
    speed_limits: list[SpeedLimit] = dataclasses.field(default_factory=lambda: [SpeedLimit(1.2, 0.4)])
    max_humans: int = 6  # nearest humans modelled
    max_obstacles: int = 6  # nearest static points (segment closest points included)
    human_margin_m: float = 0.05
    obstacle_margin_m: float = 0.05
    contact_distance_m: float = CONTACT_DISTANCE_M
    contact_margin_m: float = 0.03
    patient_gain_per_s: float = 2.0
    patient_lag_steps: int = 1  # 0 or 1
    goal_weight: float = 1.0
    terminal_weight: float = 10.0
    effort_weight: float = 0.05
    smoothness_weight: float = 0.5
    collision_slack_weight: float = 200.0  # linear; quadratic is the same times 10
    contact_slack_weight: float = 100.0
    ipopt_max_iter: int = 60
    ipopt_tol: float = 1e-4

    def __post_init__(self) -> None:
        check_range("horizon", self.horizon, 2, 60)
        check_positive("dt_s", self.dt_s)
        check_positive("max_speed_mps", self.max_speed_mps)
        check_range("max_humans", self.max_humans, 0)
        check_range("max_obstacles", self.max_obstacles, 0)
        check_range("human_margin_m", self.human_margin_m, 0.0)
        check_range("obstacle_margin_m", self.obstacle_margin_m, 0.0)
        check_positive("contact_distance_m", self.contact_distance_m)
        check_range("contact_margin_m", self.contact_margin_m, 0.0, 0.99 * self.contact_distance_m)
        check_range("patient_gain_per_s", self.patient_gain_per_s, 0.0)
        check_range("patient_lag_steps", self.patient_lag_steps, 0, 1)
        for name in ("goal_weight", "terminal_weight", "effort_weight", "smoothness_weight"):
            check_range(name, getattr(self, name), 0.0)
        check_positive("collision_slack_weight", self.collision_slack_weight)
        check_positive("contact_slack_weight", self.contact_slack_weight)
        check_range("ipopt_max_iter", self.ipopt_max_iter, 1)
        check_positive("ipopt_tol", self.ipopt_tol)


@dataclasses.dataclass(frozen=True)
class MpcResult:
    u: np.ndarray  # (2,) the command for this tick (zero on failure)
    plan: np.ndarray  # (N, 2) the planned velocities
    predicted_positions: np.ndarray  # (N + 1, 2) robot positions under the plan
    success: bool
    status: str  # IPOPT's return status
    iterations: int
    solve_time_s: float  # wall-clock time of the nlpsol call
    speed_cap_mps: float


class MpcController:
    """One IPOPT problem built once; `solve(state, goal)` per tick, warm-started."""

    def __init__(self, config: MpcConfig | None = None) -> None:
        import casadi  # heavy import: only when an MPC is made

        self.config = config or MpcConfig()
        self._ca = casadi
        self._build()
        self._previous: np.ndarray | None = None  # last solution vector, for the shifted warm start
        self._last_u = np.zeros(2)

    # --- the NLP -------------------------------------------------------------------------------
    def _build(self) -> None:
        ca, c = self._ca, self.config
        n, nh, no, dt = c.horizon, c.max_humans, c.max_obstacles, c.dt_s
        u = ca.SX.sym("u", 2, n)
        s_col = ca.SX.sym("s_col", n)
        s_con = ca.SX.sym("s_con", n)
        # Parameters: robot p0, handle offset in world (rotated), patient q0, last u, goal, v_cap,
        # humans (pos, vel, clearance, mask), obstacles (pos, clearance, mask), robot radius.
        p0, handle_offset, q0, u_last, goal = (ca.SX.sym(name, 2) for name in ("p0", "handle", "q0", "u_last", "goal"))
        v_cap = ca.SX.sym("v_cap")
        human_pos, human_vel = ca.SX.sym("human_pos", 2, nh), ca.SX.sym("human_vel", 2, nh)
        human_clearance, human_mask = ca.SX.sym("human_clear", nh), ca.SX.sym("human_mask", nh)
        obstacle_pos = ca.SX.sym("obstacle_pos", 2, no)
        obstacle_clearance, obstacle_mask = ca.SX.sym("obstacle_clear", no), ca.SX.sym("obstacle_mask", no)
        params = [p0, handle_offset, q0, u_last, goal, v_cap, ca.vec(human_pos), ca.vec(human_vel), human_clearance,
                  human_mask, ca.vec(obstacle_pos), obstacle_clearance, obstacle_mask]

        def goal_distance(position):
            # Smoothed |p - goal|: its gradient is at most 1, so a far goal cannot outweigh the
            # slack penalties the way a squared distance (gradient 2|p - goal|) would.
            return ca.sqrt(ca.sumsqr(position - goal) + 0.01)

        def step(p, q, uk, previous_u):
            """Robot and patient one step on (the model in the module docstring)."""
            patient_drive = previous_u if c.patient_lag_steps == 1 else uk
            q_next = q + (patient_drive + c.patient_gain_per_s * (p + handle_offset - q)) * dt
            return p + uk * dt, q_next

        # The positions are variables tied to the controls by equality rows (multiple shooting):
        # eliminating them makes every later row depend on every earlier u, and MUMPS then factors
        # a dense KKT matrix (2 ms per IPOPT iteration at N = 16; banded, it is a fraction of that).
        positions, patients = ca.SX.sym("positions", 2, n), ca.SX.sym("patients", 2, n)
        cost = 0
        g_dynamics, g_speed, g_collision, g_contact = [], [], [], []
        p, q = p0, q0
        previous_u = u_last
        contact_radius_sq = (c.contact_distance_m - c.contact_margin_m) ** 2
        for k in range(n):
            uk = u[:, k]
            p_next, q_next = step(p, q, uk, previous_u)
            p, q = positions[:, k], patients[:, k]
            g_dynamics += [p - p_next, q - q_next]
            handle = p + handle_offset
            cost += c.goal_weight * goal_distance(p) + c.effort_weight * ca.sumsqr(uk)
            cost += c.smoothness_weight * ca.sumsqr(uk - previous_u)
            cost += c.collision_slack_weight * (s_col[k] + 10.0 * s_col[k] ** 2)
            cost += c.contact_slack_weight * (s_con[k] + 10.0 * s_con[k] ** 2)
            g_speed.append(ca.sumsqr(uk) - v_cap**2)
            for i in range(nh):
                centre = human_pos[:, i] + human_vel[:, i] * (k + 1) * dt
                g_collision.append(human_mask[i] * (human_clearance[i] ** 2 - ca.sumsqr(p - centre)) - s_col[k])
            for j in range(no):
                g_collision.append(obstacle_mask[j] * (obstacle_clearance[j] ** 2 - ca.sumsqr(p - obstacle_pos[:, j])) - s_col[k])
            g_contact.append(ca.sumsqr(handle - q) - contact_radius_sq - s_con[k])
            previous_u = uk
        cost += c.terminal_weight * goal_distance(p)

        # The same model rolled out from the state: a dynamically consistent start for the positions.
        p, q, previous_u, rolled_p, rolled_q = p0, q0, u_last, [], []
        for k in range(n):
            p, q = step(p, q, u[:, k], previous_u)
            rolled_p, rolled_q, previous_u = [*rolled_p, p], [*rolled_q, q], u[:, k]
        self._rollout = ca.Function("conav_mpc_rollout", [ca.vec(u), ca.vertcat(*params)],
                                    [ca.vertcat(*rolled_p, *rolled_q)])

        x = ca.vertcat(ca.vec(u), s_col, s_con, ca.vec(positions), ca.vec(patients))
        g = ca.vertcat(*g_dynamics, *g_speed, *g_collision, *g_contact)
        options = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": c.ipopt_max_iter,
            "ipopt.tol": c.ipopt_tol,
            "ipopt.acceptable_tol": 10 * c.ipopt_tol,
            "ipopt.acceptable_iter": 5,
            "ipopt.mu_strategy": "adaptive",
            # Bound multipliers start at mu / slack rather than 1: with this many slack bounds the
            # constant start cost 1-2 extra iterations and an occasional max_iter failure.
            "ipopt.bound_mult_init_method": "mu-based",
            "expand": True,
        }
        self._solver = ca.nlpsol("conav_mpc", "ipopt", {"x": x, "p": ca.vertcat(*params), "f": cost, "g": g}, options)
        self._num_x = x.shape[0]
        self._lbx = np.concatenate([np.full(2 * n, -np.inf), np.zeros(2 * n), np.full(4 * n, -np.inf)])
        self._ubx = np.full(self._num_x, np.inf)
        self._ubg = np.zeros(g.shape[0])
        self._lbg = np.concatenate([np.zeros(4 * n), np.full(g.shape[0] - 4 * n, -np.inf)])
        # The previous solution one step on: each block (u as [u_0x, u_0y, u_1x, ...], then the two
        # slack rows) drops its first step and repeats its last.
        def shifted(start: int, steps: int, width: int) -> np.ndarray:
            order = np.minimum(np.arange(1, steps + 1), steps - 1)
            return start + (order[:, None] * width + np.arange(width)).ravel()

        self._forward = np.concatenate([shifted(0, n, 2), shifted(2 * n, n, 1), shifted(3 * n, n, 1)])

    def _parameters(self, state: CoNavState, goal: np.ndarray, cap: float) -> np.ndarray:
        c = self.config
        robot = state.robot_position

        def nearest(positions: np.ndarray, count: int, extra_key=None):
            """The `count` rows nearest the robot (indices), and a 0/1 mask padded to `count`."""
            order = np.argsort(np.linalg.norm(positions - robot, axis=1) - (0 if extra_key is None else extra_key))
            chosen = order[:count]
            mask = np.zeros(count)
            mask[: len(chosen)] = 1.0
            return chosen, mask

        humans = np.flatnonzero(state.human_mask)
        chosen, human_mask = nearest(state.human_positions[humans], c.max_humans, state.human_radii[humans])
        chosen = humans[chosen]
        human_pos = np.tile(robot + _FAR_M, (c.max_humans, 1))
        human_vel = np.zeros((c.max_humans, 2))
        human_clear = np.zeros(c.max_humans)
        human_pos[: len(chosen)] = state.human_positions[chosen]
        human_vel[: len(chosen)] = state.human_velocities[chosen]
        human_clear[: len(chosen)] = state.robot_radius + state.human_radii[chosen] + c.human_margin_m

        obstacles = np.concatenate([state.obstacle_points,
                                    closest_points_on_segments(robot, state.obstacle_segments)])
        chosen_o, obstacle_mask = nearest(obstacles, c.max_obstacles)
        obstacle_pos = np.tile(robot + _FAR_M, (c.max_obstacles, 1))
        obstacle_pos[: len(chosen_o)] = obstacles[chosen_o]
        obstacle_clear = np.full(c.max_obstacles, state.robot_radius + c.obstacle_margin_m)

        handle_offset = state.handle_position() - robot
        # Without a patient estimate the patient starts on the handle: the contact row is then slack.
        patient = state.handle_position() if state.patient_position is None else state.patient_position
        return np.concatenate([robot, handle_offset, patient, self._last_u, goal, [cap],
                               human_pos.ravel(), human_vel.ravel(), human_clear,
                               human_mask, obstacle_pos.ravel(), obstacle_clear, obstacle_mask])

    def reset(self) -> None:
        """Forgets the warm start and the last command (new episode)."""
        self._previous = None
        self._last_u = np.zeros(2)

    def solve(self, state: CoNavState, goal, last_u=None) -> MpcResult:
        """Plans from `state` towards `goal` (2,); `last_u` overrides the remembered last command."""
        c = self.config
        goal = check_velocity("goal", goal)
        if last_u is not None:
            self._last_u = check_velocity("last_u", last_u)
        cap = speed_cap(self.config.max_speed_mps, self.config.speed_limits, state.nearest_human_gap())
        params = self._parameters(state, goal, cap)
        if self._previous is None:
            # Cold start: straight at the goal at the cap, no slack.
            direction = goal - state.robot_position
            direction = direction / max(np.linalg.norm(direction), 1e-9) * cap
            x0 = np.concatenate([np.tile(direction, c.horizon), np.zeros(2 * c.horizon)])
        else:
            x0 = self._previous[self._forward]
        x0 = np.concatenate([x0, np.asarray(self._rollout(x0[: 2 * c.horizon], params)).ravel()])
        start = time.perf_counter()
        solution = self._solver(x0=x0, p=params, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg, ubg=self._ubg)
        elapsed = time.perf_counter() - start
        stats = self._solver.stats()
        status = str(stats.get("return_status", "unknown"))
        x = np.asarray(solution["x"]).ravel()
        success = status in _SUCCESS and bool(np.all(np.isfinite(x)))
        plan = x[: 2 * c.horizon].reshape(c.horizon, 2)
        if success:
            self._previous = x
            command = plan[0].copy()
            # IPOPT's tolerance can leave |u| a hair above the cap; the command must not be.
            speed = math.hypot(*command)
            if speed > cap:
                command *= cap / speed
        else:
            self._previous = None
            command = np.zeros(2)
        self._last_u = command
        positions = state.robot_position + np.concatenate([[np.zeros(2)], np.cumsum(plan * c.dt_s, axis=0)])
        return MpcResult(command, plan, positions, success, status, int(stats.get("iter_count", -1)), elapsed, cap)
