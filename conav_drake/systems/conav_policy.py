"""CoNavPolicy: a co-navigation policy at the control rate, with zero-order hold.

At each tick (dt, 4 Hz as in DS-RNN) it writes what the diagram knows into a one-episode copy of
the fast world (robot state, the crowd's states, the estimated gait velocity) and asks the fast
world's own `observe()` for the observation, so field-of-view masking, the unseen-human belief
and the node features are the training code's, not a second implementation. For V2 the front
lidar vector is the diagram's PlanarLidar scan, sampled at the observation's beam angles. The
policy (learned or scripted, the fast world's protocol) and its recurrent state live in the
context's abstract state; the command is clipped to |v| <= v_max as the fast world clips it.

Ports
- input  `robot_state` (4,): x, y, vx, vy
- input  `robot_yaw` (1,): the base heading (sets the camera's field of view)
- input  `human_states` (4 N,): the crowd (as a camera-based tracker would report it)
- input  `patient_velocity` (2,): the gait EKF's estimate, world frame
- input  `front_ranges` (K,): the front lidar scan (only for policies that read the lidar)
- output `velocity_command` (2,): the policy's velocity
- output `value` (1,): the critic's value of the last observation (the paper's "action value");
  NaN for scripted policies
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from conav_drake.world.world import CoNavWorld
from conav_drake.systems.timing import timed


@dataclasses.dataclass
class _Brain:
    """What the policy remembers between ticks: the observer world and the policy itself."""

    world: CoNavWorld
    policy: object
    started: bool = False
    last_observation: dict | None = None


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
        # The diagram measures the gait velocity with the EKF: no synthetic noise on top.
        observation = dataclasses.replace(observer.config.observation, patient_velocity_noise_mps=0.0)
        observer.config = dataclasses.replace(observer.config, observation=observation)
        self._dt = world.config.dt_s
        self._v_max = world.config.robot.max_speed_mps
        self._uses_lidar = observation.lidar
        if self._uses_lidar:
            if front_lidar_angles is None:
                raise ValueError("front_lidar_angles: needed when the scenario observes the lidar (observation.lidar)")
            from conav_drake.platform import LIDAR_FOV_RAD

            wanted = np.linspace(-LIDAR_FOV_RAD / 2, LIDAR_FOV_RAD / 2, observation.lidar_beams)
            self._beams = nearest_beams(np.asarray(front_lidar_angles), wanted)
        humans = world.config.humans

        self.DeclareVectorInputPort("robot_state", 4)
        self.DeclareVectorInputPort("robot_yaw", 1)
        self.DeclareVectorInputPort("human_states", 4 * humans)
        self.DeclareVectorInputPort("patient_velocity", 2)
        if self._uses_lidar:
            self.DeclareVectorInputPort("front_ranges", len(front_lidar_angles))
        self._brain = self.DeclareAbstractState(AbstractValue.Make(_Brain(observer, policy_factory(observer))))
        self._command = self.DeclareDiscreteState(2)
        self._value = self.DeclareDiscreteState(np.array([np.nan]))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._dt, offset_s, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)  # ExecuteForcedEvents: act now
        self.DeclareStateOutputPort("velocity_command", self._command)
        self.DeclareStateOutputPort("value", self._value)

    def observation(self, context) -> dict[str, np.ndarray]:
        """The observation the policy saw at the last tick (for notebooks and tests)."""
        return context.get_abstract_state(int(self._brain)).get_value().last_observation

    def attention(self, context) -> np.ndarray:
        """The last attention weights of a learned policy (empty for scripted ones)."""
        policy = context.get_abstract_state(int(self._brain)).get_value().policy
        return np.asarray(getattr(policy, "last_attention", np.zeros((1, 0))))[0]

    @timed
    def _tick(self, context, state) -> None:
        brain: _Brain = state.get_mutable_abstract_state(int(self._brain)).get_value()
        world = brain.world
        robot = self.get_input_port(0).Eval(context)
        humans = self.get_input_port(2).Eval(context).reshape(-1, 4)
        world.robot_position[0], world.robot_velocity[0] = robot[:2], robot[2:]
        world.robot_heading[0] = self.get_input_port(1).Eval(context)[0]
        world.human_position[0], world.human_velocity[0] = humans[:, :2], humans[:, 2:]
        world.patient_velocity[0] = self.get_input_port(3).Eval(context)
        observation = world.observe(np.array([0]), reset=not brain.started)
        if self._uses_lidar:
            observation["lidar"] = self.get_input_port(4).Eval(context)[self._beams][None].astype(np.float32)
        brain.started = True
        brain.last_observation = observation
        command = np.asarray(brain.policy(observation), dtype=float)[0]
        speed = float(np.linalg.norm(command))
        if speed > self._v_max:
            command = command * (self._v_max / speed)
        state.get_mutable_discrete_state(self._command).set_value(command)
        value = getattr(brain.policy, "last_value", None)
        state.get_mutable_discrete_state(self._value).set_value([float(value[0]) if value is not None else np.nan])
