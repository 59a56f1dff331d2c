"""An open-loop scripted walk of the co-navigation plant (a plant and actuation check).

`make_scripted_walk_diagram` drives the co-navigation plant open loop: the base follows a
speed-limited polyline through its velocity-controlled joints and the patient walks the same
velocity profile with a gait, hands on the handle. It checks the plant, the actuation and the
contact geometry end to end; the closed loop (perception, policy, safety filter) builds on it.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from conav_drake import platform
from conav_drake.config import ConfigError, check_positive, check_range
from conav_drake.robot import (
    ActuationConfig,
    PatientModel,
    RobotModel,
    add_co_navigation_plant,
    frame_pose,
    planar_pose,
    set_default_start_state,
)
from conav_drake.trajectory import hip_pitch_angles, trapezoidal_polyline


@dataclasses.dataclass
class ScriptedWalkConfig:
    """An open-loop walk: the base's path and speed, the patient's cadence, the plant's step."""

    waypoints: list[tuple[float, float]] = dataclasses.field(
        default_factory=lambda: [(0.0, 0.0), (2.0, 0.6), (4.0, 0.6), (6.0, 0.0)]
    )
    max_speed_mps: float = 0.6
    max_acceleration_mps2: float = 0.5
    cadence_steps_per_min: float = 105.0
    settle_time_s: float = 1.0  # simulated after arrival, to see the base come to rest
    time_step_s: float = 0.01
    actuation: ActuationConfig = dataclasses.field(default_factory=ActuationConfig)

    def __post_init__(self) -> None:
        check_positive("max_speed_mps", self.max_speed_mps)
        check_positive("max_acceleration_mps2", self.max_acceleration_mps2)
        check_positive("cadence_steps_per_min", self.cadence_steps_per_min)
        # The plant's step: at most half the base's velocity response (0.05 s), or the PD-driven
        # joints no longer follow the profile (at 5 s the base ended 3 m from its goal).
        check_range("time_step_s", self.time_step_s, 1e-4, platform.BASE_VELOCITY_TIME_CONSTANT_S / 2)
        check_range("settle_time_s", self.settle_time_s, low=0.0)
        if len(self.waypoints) < 2:
            raise ConfigError(f"waypoints: need at least 2 waypoints, got {len(self.waypoints)}")
        for i, point in enumerate(self.waypoints):
            if len(point) != 2 or not all(math.isfinite(v) for v in point):
                raise ConfigError(f"waypoints[{i}]: must be a finite (x, y) pair, got {point!r}")
            if i and tuple(point) == tuple(self.waypoints[i - 1]):
                raise ConfigError(f"waypoints[{i}]: repeats waypoints[{i - 1}] {point!r}; consecutive waypoints must differ")


@dataclasses.dataclass
class ScriptedWalk:
    """The built diagram and the handles needed to run and inspect it."""

    diagram: Diagram
    robot: RobotModel
    patient: PatientModel
    plant: object
    state_log: VectorLogSink
    commanded_times: np.ndarray
    commanded_positions: np.ndarray
    duration_s: float


def _desired_state_source(times: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> TrajectorySource:
    samples = np.hstack([positions, velocities]).T
    return TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, samples))


def make_scripted_walk_diagram(config: ScriptedWalkConfig) -> ScriptedWalk:
    builder = DiagramBuilder()
    plant_config = MultibodyPlantConfig(time_step=config.time_step_s, discrete_contact_approximation="sap")
    plant, _, robot, patient = add_co_navigation_plant(builder, plant_config, config.actuation)

    dt = config.time_step_s
    times, xy, vxy = trapezoidal_polyline(
        np.asarray(config.waypoints), config.max_speed_mps, config.max_acceleration_mps2, dt
    )
    # Hold the final rest state while the plant settles.
    extra = np.arange(1, int(round(config.settle_time_s / dt)) + 1) * dt + times[-1]
    times = np.concatenate([times, extra])
    xy = np.vstack([xy, np.repeat(xy[-1:], len(extra), axis=0)])
    vxy = np.vstack([vxy, np.zeros((len(extra), 2))])
    zeros = np.zeros((len(times), 1))

    # The base heading stays fixed: the Ridgeback drives holonomically (as the fast world does).
    # With p = 0 gains only the velocities matter; positions are passed for completeness.
    base = builder.AddSystem(_desired_state_source(times, np.hstack([xy, zeros]), np.hstack([vxy, zeros])))
    base.set_name("base_velocity_command")
    builder.Connect(base.get_output_port(), plant.get_desired_state_input_port(robot.base_instance))

    speeds = np.linalg.norm(vxy, axis=1)
    hips, hip_rates = hip_pitch_angles(
        times, speeds, platform.PATIENT_HIP_HEIGHT_M, config.cadence_steps_per_min
    )
    patient_q = np.hstack([xy, zeros, hips])  # planar positions unused (p = 0)
    patient_v = np.hstack([vxy, zeros, hip_rates])
    walker = builder.AddSystem(_desired_state_source(times, patient_q, patient_v))
    walker.set_name("patient_gait_command")
    builder.Connect(walker.get_output_port(), plant.get_desired_state_input_port(patient.instance))

    log = builder.AddSystem(VectorLogSink(plant.num_multibody_states(), publish_period=dt))
    log.set_name("state_log")
    builder.Connect(plant.get_state_output_port(), log.get_input_port())
    diagram = builder.Build()
    diagram.set_name("scripted_walk")
    return ScriptedWalk(diagram, robot, patient, plant, log, times, xy, float(times[-1]))


def run_scripted_walk(config: ScriptedWalkConfig | None = None) -> dict:
    """Builds and simulates the scripted walk; returns metrics and the logged trajectories."""
    config = config or ScriptedWalkConfig()
    walk = make_scripted_walk_diagram(config)
    plant = walk.plant
    simulator = Simulator(walk.diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    start = np.asarray(config.waypoints[0], dtype=float)
    set_default_start_state(plant, plant_context, walk.robot, walk.patient, (start[0], start[1], 0.0), config.actuation)
    simulator.Initialize()
    wall_start = time.perf_counter()
    simulator.AdvanceTo(walk.duration_s)
    wall = time.perf_counter() - wall_start

    log = walk.state_log.FindLog(context)
    sample_times = log.sample_times()
    states = log.data().T
    # Replay the log through a scratch context to evaluate frame poses along the way.
    scratch = plant.CreateDefaultContext()
    base_xy_yaw, handle_xy, hands_xy, arm_deviation = [], [], [], []
    support = np.asarray(platform.PANDA_SUPPORT_Q)
    for state in states:
        plant.SetPositionsAndVelocities(scratch, state)
        base_xy_yaw.append(planar_pose(frame_pose(plant, scratch, walk.robot.base_frame)))
        handle_xy.append(frame_pose(plant, scratch, walk.robot.handle_frame).translation()[:2])
        hands_xy.append(frame_pose(plant, scratch, walk.patient.hands_frame).translation()[:2])
        arm_deviation.append(np.max(np.abs(plant.GetPositions(scratch, walk.robot.arm_instance) - support)))
    base_xy_yaw, handle_xy, hands_xy = map(np.asarray, (base_xy_yaw, handle_xy, hands_xy))
    contact = np.linalg.norm(handle_xy - hands_xy, axis=1)
    commanded = np.column_stack(
        [np.interp(sample_times, walk.commanded_times, walk.commanded_positions[:, i]) for i in range(2)]
    )
    tracking = np.linalg.norm(base_xy_yaw[:, :2] - commanded, axis=1)
    path = float(np.sum(np.linalg.norm(np.diff(base_xy_yaw[:, :2], axis=0), axis=1)))
    metrics = {
        "simulated_time_s": float(sample_times[-1]),
        "wall_time_s": wall,
        "real_time_factor": float(sample_times[-1] / wall) if wall > 0 else float("inf"),
        "path_length_m": path,
        "final_position_error_m": float(np.linalg.norm(base_xy_yaw[-1, :2] - np.asarray(config.waypoints[-1]))),
        "max_tracking_error_m": float(tracking.max()),
        "max_base_yaw_drift_rad": float(np.max(np.abs(base_xy_yaw[:, 2]))),
        "max_arm_deviation_rad": float(max(arm_deviation)),
        "max_handle_to_hands_m": float(contact.max()),
        "contact_kept": bool(contact.max() <= platform.CONTACT_DISTANCE_M),
    }
    return {
        "metrics": metrics,
        "times": sample_times,
        "base": base_xy_yaw,
        "handle": handle_xy,
        "hands": hands_xy,
        "commanded": commanded,
        "contact_distance": contact,
    }
