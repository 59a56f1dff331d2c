"""CoNavPolicy: a co-navigation policy at the control rate, with zero-order hold.

At each tick (dt, 4 Hz as in DS-RNN) it writes what the diagram knows into a one-episode copy of
the fast world (robot state, the crowd's states, the patient estimate) and asks the fast
world's own `observe()` for the observation, so field-of-view masking, the unseen-human belief
and the node features are the training code's, not a second implementation. For V2 the front
lidar vector is the diagram's PlanarLidar scan, sampled at the observation's beam angles. The
policy (learned or scripted, the fast world's protocol) runs on the system; its recurrent state
(a learned policy's GRU states) and the observer's belief about unseen humans are discrete state
of the context, restored before and saved after every tick. The command is clipped to
|v| <= v_max as the fast world clips it.

Ports
- input  `robot_state` (4,): x, y, vx, vy
- input  `robot_yaw` (1,): the base heading (sets the camera's field of view)
- input  `human_states` (4 N,): the crowd (as a camera-based tracker would report it)
- input  `patient_estimate` (4,): the gait EKF's hands x, y and gait velocity, world frame. The
  gait velocity is the paper's patient input; a policy trained with `observation.patient_offset`
  also reads hands - handle, taken as 0 (the hands on the handle) while the EKF has no patient
- input  `front_ranges` (K,): the front lidar scan (only for policies that read the lidar)
- output `velocity_command` (2,): the policy's velocity
- output `value` (1,): the critic's value of the last observation (the paper's "action value");
  NaN for scripted policies
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
from pydrake.systems.framework import LeafSystem

from conav_drake.systems.patient_estimate import patient_position
from conav_drake.systems.timing import timed
from conav_drake.world.observation import lidar_beam_angles, lidar_features
from conav_drake.world.world import CoNavWorld, limit_speed


def nearest_beams(source_angles: np.ndarray, target_angles: np.ndarray) -> np.ndarray:
    """Indices of the source beams nearest to each target angle."""
    return np.abs(source_angles[None, :] - target_angles[:, None]).argmin(axis=1)


class CoNavPolicy(LeafSystem):
    def __init__(self, world: CoNavWorld, policy_factory, front_lidar_angles: np.ndarray | None = None, offset_s: float = 0.0):
        """`policy_factory(world) -> policy` builds the policy on the observer world."""
        super().__init__()
        if world.num_envs != 1:
            raise ValueError(f"world: one episode at a time, got num_envs={world.num_envs}")
        observer = copy.deepcopy(world)
        # The diagram measures the patient with the EKF: no synthetic noise or lag on top.
        observation = dataclasses.replace(observer.config.observation, patient_velocity_noise_mps=0.0,
                                          patient_offset_noise_m=0.0, patient_velocity_lag_gain=1.0)
        observer.config = dataclasses.replace(observer.config, observation=observation)
        self._dt = world.config.dt_s
        self._v_max = world.config.robot.max_speed_mps
        self._uses_lidar = observation.lidar
        if self._uses_lidar:
            if front_lidar_angles is None:
                raise ValueError("front_lidar_angles: needed when the scenario observes the lidar (observation.lidar)")
            wanted = lidar_beam_angles(observation)
            self._beams = nearest_beams(np.asarray(front_lidar_angles), wanted)
        humans = world.config.humans

        self._robot_state_input = self.DeclareVectorInputPort("robot_state", 4)
        self._robot_yaw_input = self.DeclareVectorInputPort("robot_yaw", 1)
        self._human_states_input = self.DeclareVectorInputPort("human_states", 4 * humans)
        self._patient_estimate_input = self.DeclareVectorInputPort("patient_estimate", 4)
        if self._uses_lidar:
            self._front_ranges_input = self.DeclareVectorInputPort("front_ranges", len(front_lidar_angles))
        # The policy and the observer world are calculators kept on the system; what they remember
        # between ticks (the recurrent state, the unseen-human belief) is numeric context state.
        self._observer = observer
        self._policy = policy_factory(observer)
        hidden = getattr(self._policy, "hidden", {})
        self._hidden_spec = [(name, tuple(hidden[name].shape)) for name in sorted(hidden)]
        size = sum(int(np.prod(shape)) for _, shape in self._hidden_spec)
        self._hidden = self.DeclareDiscreteState(max(size, 1))
        self._belief = self.DeclareDiscreteState(observer.last_seen[0].ravel().copy())
        self._started = self.DeclareDiscreteState(1)
        self.last_observation: dict | None = None  # instrumentation for notebooks, not state
        self.last_attention = np.zeros(0)
        self._command = self.DeclareDiscreteState(2)
        self._value = self.DeclareDiscreteState(np.array([np.nan]))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._dt, offset_s, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)  # ExecuteForcedEvents: act now
        self.DeclareStateOutputPort("velocity_command", self._command)
        self.DeclareStateOutputPort("value", self._value)

    @property
    def policy(self):
        return self._policy

    def _set_hidden(self, vector: np.ndarray) -> None:
        import torch

        hidden, offset = {}, 0
        for name, shape in self._hidden_spec:
            count = int(np.prod(shape))
            hidden[name] = torch.tensor(vector[offset : offset + count].reshape(shape), dtype=torch.float32)
            offset += count
        self._policy.hidden = hidden

    def _get_hidden(self) -> np.ndarray:
        if not self._hidden_spec:
            return np.zeros(1)
        return np.concatenate([self._policy.hidden[name].numpy().ravel() for name, _ in self._hidden_spec]).astype(float)

    @timed
    def _tick(self, context, state) -> None:
        world = self._observer
        robot = self._robot_state_input.Eval(context)
        humans = self._human_states_input.Eval(context).reshape(-1, 4)
        world.robot_position[0], world.robot_velocity[0] = robot[:2], robot[2:]
        world.robot_heading[0] = self._robot_yaw_input.Eval(context)[0]
        world.human_position[0], world.human_velocity[0] = humans[:, :2], humans[:, 2:]
        patient = self._patient_estimate_input.Eval(context)
        world.patient_velocity[0] = patient[2:]
        position = patient_position(patient)
        world.patient_position[0] = position if position is not None else world.handle_position()[0]
        belief = state.get_mutable_discrete_state(self._belief)
        world.last_seen[0] = belief.get_value().reshape(world.last_seen[0].shape)
        started = state.get_mutable_discrete_state(self._started)
        observation = world.observe(np.array([0]), reset=not bool(started.get_value()[0]))
        if self._uses_lidar:
            ranges = self._front_ranges_input.Eval(context)[self._beams][None]
            observation["lidar"] = lidar_features(ranges, world.robot_heading[:1], world.config.observation).astype(np.float32)
        belief.set_value(world.last_seen[0].ravel())
        started.set_value([1.0])
        hidden = state.get_mutable_discrete_state(self._hidden)
        if self._hidden_spec:
            self._set_hidden(hidden.get_value())
        command = limit_speed(np.asarray(self._policy(observation), dtype=float), self._v_max)[0]
        if self._hidden_spec:
            hidden.set_value(self._get_hidden())
        state.get_mutable_discrete_state(self._command).set_value(command)
        value = getattr(self._policy, "last_value", None)
        state.get_mutable_discrete_state(self._value).set_value([float(value[0]) if value is not None else np.nan])
        self.last_observation = observation
        self.last_attention = np.asarray(getattr(self._policy, "last_attention", np.zeros((1, 0))))[0]
