"""PatientGait: walks the patient body of the plant with the fast world's patient model.

Every control tick (dt) it asks `conav_drake.world.patients.patient_velocity` (the `coupled` or
the `paper` model, with its lag, gait fluctuation and pauses) for the hands' velocity over the next
tick, given the robot's velocity and where the handle and the hands are now, and holds it (Eq. 8's
constant velocity over dt). The pelvis translates with the hands (they are rigidly attached), its
yaw is steered to the robot's heading so the hands stay in front of it, and the hips follow the
perception gait model's leg offsets for the distance walked, so the rear lidar sees two legs in
alternating stance and swing.

Ports
- input  `robot_velocity` (2,): the velocity the base is commanded for the coming tick, in the
  world (the diagram connects the final command, ticking `offset_s` after it changes: the fast
  world's patient model takes the robot's action over the step, and the measured velocity at the
  tick would still be the previous command's, one tick of extra reaction lag). No output depends
  on it directly, so it may close a loop through the policy.
- input  `body_poses`: the plant's body poses (handle, hands and pelvis)
- output `desired_state` (10,): [q_d, v_d] for the patient instance's PD actuators
  (x, y, yaw, left hip, right hip); the planar positions are unused (p = 0 gains)
- output `patient_state` (4,): hands x, y and the commanded hands velocity
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import InputPortIndex, LeafSystem

from conav_drake import platform
from conav_drake.perception.synthetic import gait_leg_offsets_one
from conav_drake.robot import PatientModel, RobotModel
from conav_drake.systems.rng_state import load_rng, rng_to_vector
from conav_drake.world.config import PatientConfig
from conav_drake.world.patients import PatientState, patient_velocity

STEP_LENGTH_M = 0.55  # a patient's short step (slower than the crowd's 0.65 m)
YAW_GAIN_PER_S = 2.0


def _yaw(pose: RigidTransform) -> float:
    """planar_pose(pose)[2] without building the (x, y, yaw) array."""
    matrix = pose.GetAsMatrix34()  # one call instead of rotation() then matrix()
    return math.atan2(matrix[1, 0], matrix[0, 0])


class PatientGait(LeafSystem):
    def __init__(
        self,
        plant: MultibodyPlant,
        robot: RobotModel,
        patient: PatientModel,
        config: PatientConfig,
        dt: float,
        seed: int = 0,
        offset_s: float = 0.0,
    ):
        super().__init__()
        if dt <= 0:
            raise ValueError(f"dt: must be > 0, got {dt}")
        self._config = config
        self._dt = dt
        self._handle = (robot.handle_frame.body().index(), robot.handle_frame.GetFixedPoseInBodyFrame())
        self._base = int(robot.base_body.index())
        self._hands = (patient.hands_frame.body().index(), patient.hands_frame.GetFixedPoseInBodyFrame())
        self._pelvis = int(patient.pelvis_body.index())

        self._robot_velocity_input = self.DeclareVectorInputPort("robot_velocity", 2)
        self._body_poses_input = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        # The model's memory (felt-velocity lag buffer, pause timer) is numeric context state.
        template = PatientState.zeros(1, config)
        self._lag_shape = template.lagged_robot_velocity.shape
        self._memory = self.DeclareDiscreteState(np.zeros(template.lagged_robot_velocity.size + 1))
        # The RNG's state is numeric too (rng_state): Drake deep-copies abstract state per update.
        self._rng = self.DeclareDiscreteState(rng_to_vector(np.random.default_rng(seed)))
        self._scratch_rng = np.random.default_rng(seed)  # a calculator: loaded from the context each tick
        # Commanded hands velocity, distance walked at the last tick and that tick's time.
        self._velocity = self.DeclareDiscreteState(2)
        self._walked = self.DeclareDiscreteState(1)
        self._tick_time = self.DeclareDiscreteState(1)
        self.DeclarePeriodicUnrestrictedUpdateEvent(dt, offset_s, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)  # ExecuteForcedEvents: tick now
        # The outputs read the state, the time and the poses, never the robot's velocity.
        depends = {self.time_ticket(), self.all_state_ticket(), self.input_port_ticket(InputPortIndex(1))}
        self.DeclareVectorOutputPort("desired_state", 10, self._calc_desired_state, prerequisites_of_calc=depends)
        self.DeclareVectorOutputPort("patient_state", 4, self._calc_patient_state, prerequisites_of_calc=depends)

    def _pose(self, poses, body_and_offset) -> RigidTransform:
        body, offset = body_and_offset
        return poses[int(body)] @ offset

    def _tick(self, context, state) -> None:
        poses = self._body_poses_input.Eval(context)
        handle = self._pose(poses, self._handle).translation()[:2]
        hands = self._pose(poses, self._hands).translation()[:2]
        robot_velocity = self._robot_velocity_input.Eval(context)
        stored_rng = state.get_mutable_discrete_state(self._rng)
        rng = load_rng(stored_rng.get_value(), self._scratch_rng)
        memory = state.get_mutable_discrete_state(self._memory)
        model_state = PatientState(memory.get_value()[:-1].reshape(self._lag_shape).copy(), memory.get_value()[-1:].copy())
        walked = state.get_mutable_discrete_state(self._walked)
        previous = state.get_discrete_state().get_vector(int(self._velocity)).get_value()
        walked.set_value(walked.get_value() + np.linalg.norm(previous) * self._dt)
        velocity = patient_velocity(
            self._config, model_state, rng, robot_velocity[None], hands[None], handle[None], self._dt
        )[0]
        memory.set_value(np.concatenate([model_state.lagged_robot_velocity.ravel(), model_state.stop_remaining_s]))
        stored_rng.set_value(rng_to_vector(rng))
        state.get_mutable_discrete_state(self._velocity).set_value(velocity)
        state.get_mutable_discrete_state(self._tick_time).set_value([context.get_time()])

    def _walked_now(self, context, speed: float) -> float:
        elapsed = context.get_time() - context.get_discrete_state(self._tick_time).get_value()[0]
        return float(context.get_discrete_state(self._walked).get_value()[0]) + speed * elapsed

    def _calc_desired_state(self, context, output) -> None:
        # Evaluated at every plant step (it reads the poses): kept to the few operations it needs.
        poses = self._body_poses_input.Eval(context)
        heading = _yaw(poses[self._base])
        yaw = _yaw(poses[self._pelvis])
        velocity = context.get_discrete_state(self._velocity).get_value()
        speed = float(np.linalg.norm(velocity))
        step = STEP_LENGTH_M if speed > 0.05 else 0.0
        offsets = np.array(gait_leg_offsets_one(self._walked_now(context, speed) / STEP_LENGTH_M, step))
        # A foot ahead of the pelvis is a negative pitch about the patient's +y (left) axis.
        hips = -np.arctan2(offsets, platform.PATIENT_HIP_HEIGHT_M)
        yaw_error = math.remainder(heading - yaw, 2 * math.pi)
        # Hip rate targets are zero: the stiff PD tracks the slowly varying angle with a small lag.
        output.SetFromVector([0.0, 0.0, 0.0, hips[0], hips[1], velocity[0], velocity[1], YAW_GAIN_PER_S * yaw_error, 0.0, 0.0])

    def _calc_patient_state(self, context, output) -> None:
        poses = self._body_poses_input.Eval(context)
        hands = self._pose(poses, self._hands).translation()[:2]
        output.SetFromVector([*hands, *context.get_discrete_state(self._velocity).get_value()])

