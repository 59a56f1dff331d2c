"""The safety layer and the MPC in the fast world (conav_drake.world): per-episode states and wrappers.

What the safety layer knows about each episode of a `CoNavWorld` (duck-typed; nothing from the
world package is imported):
- robot: position, fixed heading, disc radius (the world's robot config);
- humans: `human_source` "truth" gives every present human within `sensing_range_m` with its true
  position and velocity, as the robot's front and rear lidars together (2 x 270 degrees) would
  track them; "belief" gives the policy's own DS-RNN belief (`world.last_seen`: the 70-degree
  field of view, humans out of view extrapolated at their last seen velocity);
- static obstacles: the world's obstacle edges as segments (the map);
- patient: the hands' position from the world, where they were `EKF_POSITION_AGE_S` ago (the
  Drake diagram's filter reads the EKF's estimate held at its last scan), and the observation's
  noisy gait velocity, which the filter reads through `GaitVelocityEstimate`, a first-order
  stand-in for the EKF's lag.
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Literal

import numpy as np

from conav_drake.config import ConfigError, check_range
from conav_drake.control.mpc import MpcConfig, MpcController
from conav_drake.control.safety_filter import SafetyFilter, SafetyFilterConfig
from conav_drake.control.safety_stop import (
    SafetyStop,
    SafetyStopConfig,
    growth_rates,
    stop_before_contact_loss,
)
from conav_drake.control.state import CoNavBatch, CoNavState
from conav_drake.platform import HANDLE_IN_BASE, LIDAR_RANGE_MAX_M

HumanSource = Literal["truth", "belief"]


def _crowd(world, human_source: HumanSource, sensing_range_m: float):
    """(positions, velocities, mask) of the humans the safety layer knows about (module docstring)."""
    if human_source == "truth":
        positions, velocities = world.human_position, world.human_velocity
        in_range = np.linalg.norm(positions - world.robot_position[:, None], axis=-1) <= sensing_range_m
        return positions, velocities, world.human_present & in_range
    if human_source == "belief":
        return world.last_seen[..., :2], world.last_seen[..., 2:], world.human_present
    raise ValueError(f"human_source: must be 'truth' or 'belief', got {human_source!r}")


def episode_batch(world, observation, human_source: HumanSource = "truth",
                  sensing_range_m: float = LIDAR_RANGE_MAX_M, patient_velocity: np.ndarray | None = None,
                  patient_position: np.ndarray | None = None) -> CoNavBatch:
    """All episodes of `world` as one CoNavBatch (see the module docstring for what it holds);
    `patient_velocity` and `patient_position` replace the observation's gait velocity and the
    world's hands position when given."""
    positions, velocities, mask = _crowd(world, human_source, sensing_range_m)
    edges = world.edges
    return CoNavBatch.from_arrays(
        robot_position=world.robot_position,
        robot_heading=world.robot_heading,
        robot_radius=world.config.robot.radius_m,
        human_positions=positions,
        human_velocities=velocities,
        human_radii=world.human_radius,
        human_mask=mask,
        obstacle_segments=np.stack([edges.start, edges.end], axis=2),
        segment_mask=edges.mask,
        patient_position=world.patient_position if patient_position is None else patient_position,
        patient_velocity=np.asarray(observation["patient_velocity"] if patient_velocity is None else patient_velocity,
                                    dtype=float),
        handle_in_base=np.asarray(HANDLE_IN_BASE[:2]),
        robot_velocity=world.robot_velocity,
    )


def episode_states(world, observation, human_source: HumanSource = "truth",
                   sensing_range_m: float = LIDAR_RANGE_MAX_M) -> list[CoNavState]:
    """One CoNavState per episode of `world` (the MPC plans one episode at a time)."""
    positions, velocities, masks = _crowd(world, human_source, sensing_range_m)
    edges = world.edges
    gait = np.asarray(observation["patient_velocity"], dtype=float)
    states = []
    for b in range(world.num_envs):
        used = edges.mask[b]
        states.append(
            CoNavState(
                robot_position=world.robot_position[b],
                robot_heading=float(world.robot_heading[b]),
                robot_radius=world.config.robot.radius_m,
                human_positions=positions[b],
                human_velocities=velocities[b],
                human_radii=world.human_radius[b],
                human_mask=masks[b],
                obstacle_segments=np.stack([edges.start[b][used], edges.end[b][used]], axis=1),
                patient_position=world.patient_position[b],
                patient_velocity=gait[b],
                handle_in_base=np.asarray(HANDLE_IN_BASE[:2]),
                robot_velocity=world.robot_velocity[b],
            )
        )
    return states


# The Drake diagram's EKF (10 Hz scans, acceleration std 0.5 m/s^2, leg-midpoint std 0.03 m) has
# taken up 51-75 % of a step in the gait velocity one 0.25 s tick after it, depending on where the
# step falls between scans: 64 % on average (tests/control/test_world_adapter.py measures it).
EKF_TICK_GAIN = 0.64
# The diagram's control tick reads the EKF's estimate held at its last scan, 0.048 or 0.098 s old
# (docs/diagram.md, "Held at the scan"): 0.073 s on average. Where the fast world's filter read the
# true hands instead, V2 in the ward succeeded 10 points more often than in the diagram behind
# the same layer; with the hands this much back, 1 point (docs/diagram.md, session 13).
EKF_POSITION_AGE_S = 0.073


class GaitVelocityEstimate:
    """The gait velocity the filter reads in the fast world: the observation's, through a first-order
    lag with gain `gain` per tick, restarting at each episode's first observation.

    The fast world observes the patient's velocity over the last step (plus noise), which follows
    the robot's command of a tick before. Rows that trust it make a two-tick limit cycle with the
    coupled patient: a braking command slows the patient a tick later, whose slow velocity then
    holds the next command back, and so on (docs/control.md, session 13). The diagram's filter reads
    the EKF, whose estimate lags a velocity step by about a tick; this gives the fast world's
    filter the same lag. gain 1 is the raw observation.
    """

    def __init__(self, gain: float = EKF_TICK_GAIN):
        check_range("gait_velocity_gain", gain, 1e-6, 1.0)
        self.gain = gain
        self.velocity: np.ndarray | None = None  # (B, 2)
        self.episode_id: np.ndarray | None = None  # (B,) the episode each row's estimate belongs to

    def __call__(self, observed: np.ndarray, episode_id: np.ndarray) -> np.ndarray:
        observed = np.asarray(observed, dtype=float)
        if self.velocity is None or self.velocity.shape != observed.shape:
            self.velocity, self.episode_id = observed.copy(), np.array(episode_id)
            return self.velocity.copy()
        # A row restarts when its episode id changes, or after restart() (ids repeat after a seeded reset).
        fresh = np.asarray(episode_id) != self.episode_id
        self.velocity = np.where(fresh[:, None], observed, self.velocity + self.gain * (observed - self.velocity))
        self.episode_id = np.array(episode_id)
        return self.velocity.copy()

    def restart(self, rows: np.ndarray | None = None) -> None:
        """Forgets the estimate of `rows` (a boolean mask; None: all of them)."""
        if self.velocity is None:
            return
        if rows is None:
            self.velocity = self.episode_id = None
        else:
            self.episode_id = np.where(np.asarray(rows, dtype=bool), -1, self.episode_id)

    def memory(self) -> dict[str, np.ndarray]:
        """The estimate and its episode ids (empty before the first observation)."""
        if self.velocity is None:
            return {}
        return {"velocity": self.velocity.copy(), "episode_id": self.episode_id.copy()}

    def set_memory(self, memory: dict[str, np.ndarray]) -> None:
        self.velocity = np.array(memory["velocity"]) if memory else None
        self.episode_id = np.array(memory["episode_id"]) if memory else None


class FilterLayer:
    """The batched SafetyFilter over the world's episodes (one warm-started OSQP pair each), reading
    the gait velocity through `GaitVelocityEstimate(gait_velocity_gain)` and the hands where they
    were `patient_position_age_s` ago (0: where they are)."""

    def __init__(self, world, config: SafetyFilterConfig, human_source: HumanSource = "truth",
                 gait_velocity_gain: float = EKF_TICK_GAIN, patient_position_age_s: float = EKF_POSITION_AGE_S):
        self.world, self.human_source = world, human_source
        self.gait_velocity = GaitVelocityEstimate(gait_velocity_gain)
        check_range("patient_position_age_s", patient_position_age_s, 0.0, world.config.dt_s)
        self.patient_position_age_s = patient_position_age_s
        self.safety_filter = SafetyFilter(config, batch_size=world.num_envs)
        self.calls = 0
        self.interventions = 0
        self.outcomes: collections.Counter = collections.Counter()
        self.solve_times_s: list[float] = []

    def __call__(self, observation, actions: np.ndarray, only=None) -> np.ndarray:
        """The filtered commands; with `only` (increasing episode indices), of those episodes alone,
        the others' actions returned as they are (and left out of the statistics)."""
        gait = self.gait_velocity(observation["patient_velocity"], self.world.episode_id)
        # The hands moved at the world's last-step velocity since then (the age is under a step).
        hands = self.world.patient_position - self.patient_position_age_s * self.world.patient_velocity
        batch = episode_batch(self.world, observation, self.human_source, patient_velocity=gait, patient_position=hands)
        results = self.safety_filter.filter_batch(batch, actions, only)
        for result in results:
            self.calls += 1
            self.interventions += result.intervened
            self.outcomes[result.outcome] += 1
            if result.outcome != "pass":
                self.solve_times_s.append(result.solve_time_s)
        commands = np.array(actions, dtype=float)
        commands[slice(None) if only is None else only] = [result.u for result in results]
        return commands

    def memory_tensors(self) -> dict:
        """The gait-velocity estimate as tensors, for a trainer checkpoint (loaded with weights_only)."""
        import torch

        return {k: torch.from_numpy(v) for k, v in self.gait_velocity.memory().items()}

    def load_memory_tensors(self, tensors: dict) -> None:
        self.gait_velocity.set_memory({k: v.numpy() for k, v in tensors.items()})

    def reset(self, done: np.ndarray) -> None:
        """Restarts the gait-velocity estimate of the finished episodes (their next observation is
        taken as it is), whatever episode ids the world gives next."""
        self.gait_velocity.restart(done)

    def settings(self) -> dict:
        """What this layer does beyond the filter's defaults, for a training run's record."""
        return {"gait_velocity_gain": self.gait_velocity.gain, "patient_position_age_s": self.patient_position_age_s,
                "base_lag_s": self.safety_filter.config.base_lag_s}

    def stats(self) -> dict:
        return {
            "calls": self.calls,
            "intervention_rate": self.interventions / max(self.calls, 1),
            "outcomes": dict(self.outcomes),
        }


class StopLayer:
    """The Fig. 8 safety stop on the world's handle-to-hands distance, batched.

    The world's base takes the command at once (Eq. 8), so the distance's growth rate for a
    look-ahead (SafetyStopConfig.lookahead_s) is the command's component along it."""

    def __init__(self, world, config: SafetyStopConfig):
        self.world = world
        self.stop = SafetyStop(config, world.num_envs)
        self.calls = 0
        self.stopped_steps = 0

    def __call__(self, actions: np.ndarray) -> np.ndarray:
        w = self.world
        offset = w.handle_position() - w.patient_position
        d_pr = np.linalg.norm(offset, axis=-1)
        velocity = w.executed_velocity(actions)
        decision = self.stop.step(d_pr, actions, growth_rates(offset, velocity))
        self.calls += len(d_pr)
        self.stopped_steps += int(decision.stopped.sum())
        return decision.commands

    def reset(self, done: np.ndarray) -> None:
        self.stop.reset(done)

    def stats(self) -> dict:
        return {"stopped_share": self.stopped_steps / max(self.calls, 1)}


class MpcPolicy:
    """The CasADi MPC as a fast-world policy: one controller per episode, goal from the observation."""

    def __init__(self, world, config: MpcConfig, human_source: HumanSource = "truth"):
        self.world, self.human_source = world, human_source
        self.controllers = [MpcController(config) for _ in range(world.num_envs)]
        self.calls = 0
        self.failures = 0
        self.solve_times_s: list[float] = []

    def __call__(self, observation) -> np.ndarray:
        goals = np.asarray(observation["robot_node"][:, 4:6], dtype=float)
        states = episode_states(self.world, observation, self.human_source)
        actions = np.empty((self.world.num_envs, 2))
        for b, (controller, state) in enumerate(zip(self.controllers, states)):
            result = controller.solve(state, goals[b], last_u=self.world.robot_velocity[b])
            actions[b] = result.u
            self.calls += 1
            self.failures += not result.success
            self.solve_times_s.append(result.solve_time_s)
        return actions

    def reset(self, done: np.ndarray) -> None:
        for b in np.flatnonzero(done):
            self.controllers[b].reset()

    def stats(self) -> dict:
        times = np.asarray(self.solve_times_s) * 1e3
        return {
            "calls": self.calls,
            "failure_rate": self.failures / max(self.calls, 1),
            "median_ms": float(np.median(times)) if len(times) else float("nan"),
            "p95_ms": float(np.percentile(times, 95)) if len(times) else float("nan"),
        }


class SafetyStack:
    """policy -> optional safety filter -> optional safety stop, with the world's policy protocol."""

    def __init__(self, policy, filter_layer: FilterLayer | None = None, stop_layer: StopLayer | None = None):
        self.policy, self.filter_layer, self.stop_layer = policy, filter_layer, stop_layer

    def __call__(self, observation) -> np.ndarray:
        actions = np.asarray(self.policy(observation), dtype=float)
        if self.filter_layer is not None:
            actions = self.filter_layer(observation, actions)
        if self.stop_layer is not None:
            actions = self.stop_layer(actions)
        return actions

    def reset(self, done: np.ndarray) -> None:
        self.policy.reset(done)
        if self.filter_layer is not None:
            self.filter_layer.reset(done)
        if self.stop_layer is not None:
            self.stop_layer.reset(done)


def behind_safety_layer(policy, world, scenario, safety_filter: bool = True, stop: bool = True) -> SafetyStack:
    """`policy` behind the OSQP filter (the scenario's defaults, `SafetyFilterConfig.for_scenario`)
    and the safety stop at 0.20 m (`stop_before_contact_loss`), or either alone: the layer
    `conav evaluate --safety-layer` evaluates with and `scripts/select_checkpoint.py` selects with."""
    return SafetyStack(policy, FilterLayer(world, SafetyFilterConfig.for_scenario(scenario)) if safety_filter else None,
                       StopLayer(world, stop_before_contact_loss()) if stop else None)


def stateless_filter_layer(world, config: SafetyFilterConfig, human_source: HumanSource = "truth") -> FilterLayer:
    """A FilterLayer whose OSQP problems keep no state between ticks (each tick's solve starts from
    zero iterates and the configured rho, `OsqpSettings.warm_starting` false), so a resumed
    training run does not depend on solver state its checkpoint does not hold; its only memory is
    the gait-velocity estimate (`FilterLayer.memory_tensors`), which the run's state saves. Rho
    still adapts within a solve, as in the deployed filter (before session 20 it was fixed, and
    4 % of the ticks ran out of iterations and braked)."""
    stateless = dataclasses.replace(config, osqp=dataclasses.replace(config.osqp, warm_starting=False))
    return FilterLayer(world, stateless, human_source)


class SafetyLayerEnv:
    """A vector env whose actions pass through the safety filter and/or stop before the world
    steps: training with the safety layer in the loop (`conav train --filter --stop`), so the
    policy learns to move within the limits it will be deployed with.

    The policy's own actions stay what PPO scores; the layer is part of the environment. The
    filter's OSQP problems are stateless here (`stateless_filter_layer`), so a resumed run gives
    the same bits as an uninterrupted one; `state_dict` holds the rest (the last observation, the
    stop's memory, the filter's gait-velocity estimate).

    `layered_share` < 1 puts the layer in front of the first round(share * num_envs) rows only
    (at least one); the others execute the policy's actions, so one run learns to move both with
    the layer and without it. The filter solves the layered rows only (its statistics count
    those); the stop, a few array operations, steps every row and only the layered rows'
    commands reach the world.
    """

    def __init__(self, env, filter_config: SafetyFilterConfig | None = None,
                 stop_config: SafetyStopConfig | None = None, human_source: HumanSource = "truth",
                 layered_share: float = 1.0):
        if filter_config is None and stop_config is None:
            raise ValueError("SafetyLayerEnv: give a filter_config, a stop_config or both")
        self.env, self.world, self.num_envs = env, env.world, env.num_envs
        self.layered_rows = self.layered_rows_of(layered_share, self.num_envs)
        self.layered_share = float(layered_share)
        self._filtered_rows = None if self.layered_rows.all() else np.flatnonzero(self.layered_rows)
        for name in ("single_observation_space", "single_action_space", "observation_space", "action_space", "metadata"):
            setattr(self, name, getattr(env, name))
        self.filter_layer = None
        if filter_config is not None:
            self.filter_layer = stateless_filter_layer(self.world, filter_config, human_source)
        self.stop_layer = StopLayer(self.world, stop_config) if stop_config is not None else None
        self._observation: dict[str, np.ndarray] | None = None

    @staticmethod
    def layered_rows_of(share: float, num_envs: int) -> np.ndarray:
        """(num_envs,) whether each row is behind the layer: the first round(share * num_envs),
        which must be at least one."""
        check_range("layered_share", share, 0.0, 1.0)
        count = int(np.floor(share * num_envs + 0.5))
        if count < 1:
            raise ConfigError(f"layered_share: {share} of {num_envs} environments puts the layer in front of none; "
                              f"give at least {1 / num_envs:.3g}")
        return np.arange(num_envs) < count

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        observation, info = self.env.reset(seed=seed, options=options)
        self._observation = observation
        everything = np.ones(self.num_envs, dtype=bool)
        if self.filter_layer is not None:
            self.filter_layer.reset(everything)
        if self.stop_layer is not None:
            self.stop_layer.reset(everything)
        return observation, info

    def step(self, actions):
        if self._observation is None:
            raise RuntimeError("SafetyLayerEnv: call reset() before step()")
        actions = np.asarray(actions, dtype=float)
        commands = actions
        if self.filter_layer is not None:  # the unlayered rows' actions go to the world as they are
            commands = self.filter_layer(self._observation, commands, self._filtered_rows)
        if self.stop_layer is not None:
            commands = self.stop_layer(commands)
        commands = np.where(self.layered_rows[:, None], commands, actions)
        observation, reward, terminated, truncated, info = self.env.step(commands)
        if self.stop_layer is not None:
            self.stop_layer.reset(terminated | truncated)
        self._observation = observation
        info["safe_action"] = commands
        return observation, reward, terminated, truncated, info

    def state_dict(self) -> dict:
        """Tensors only (the trainer's checkpoint is loaded with weights_only=True)."""
        import torch

        state = {"observation": {k: torch.from_numpy(np.array(v)) for k, v in (self._observation or {}).items()}}
        if self.stop_layer is not None:
            state["stop"] = torch.from_numpy(self.stop_layer.stop.memory())
        if self.filter_layer is not None:
            state["gait_velocity"] = self.filter_layer.memory_tensors()
        return state

    def load_state_dict(self, state: dict) -> None:
        self._observation = {k: v.numpy().copy() for k, v in state["observation"].items()} or None
        if self.stop_layer is not None:
            self.stop_layer.stop.set_memory(state["stop"].numpy())
        if self.filter_layer is not None:
            if "gait_velocity" not in state:
                raise ConfigError("--resume: this trainer state was saved before the filter read the gait velocity "
                                  "through GaitVelocityEstimate (session 13), so its run read the raw observation; "
                                  "start a new run")
            self.filter_layer.load_memory_tensors(state["gait_velocity"])
