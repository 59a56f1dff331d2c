"""The co-navigation Diagram, built from one typed config (DESIGN.md's data flow).

    crowd generator ─humans─► scene ─► rear/front PlanarLidar ─► leg detector ─► gait EKF ─┐
    plant (Ridgeback + Panda, patient) ◄── base velocity ◄── safety stop ◄── OSQP filter ◄── policy
    patient gait ◄── robot velocity                       episode monitor (ends the episode)

An episode is one fast-world episode (`CoNavWorld`, B = 1, reset with the config's seed): its robot
start and goal, static obstacles, crowd and patient model are the fast world's, run in Drake with
the plant, the lidars and (with `perception: "ekf"`) the perception chain in the loop instead of
ground truth. Control ticks every dt (0.25 s); within a tick the stages run in data-flow order,
1 ms apart (lidar, detector, EKF, policy, filter, stop), so a command never waits a whole tick
for its inputs; the base and the patient follow their commands through the plant's PD actuators.

`CoNavDiagramConfig` is loaded with Drake's `yaml_load_typed` (an unknown field is an error naming
it) and embeds Drake's MultibodyPlantConfig and SimulatorConfig.
"""


import copyreg
import dataclasses
import math
import numbers
import time
from pathlib import Path
from typing import Optional

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import MatrixGain, VectorLogSink

from conav_drake.config import ConfigError, check_positive, check_range, check_seed, yaml_problem
from conav_drake.control.safety_stop import SafetyStopConfig, stop_before_contact_loss
from conav_drake.robot import (
    ActuationConfig,
    add_patient,
    add_robot,
    base_velocity_time_constant,
    exclude_robot_self_collisions,
    set_default_start_state,
)
from conav_drake.scene import add_static_obstacles


def diagram_safety_stop() -> SafetyStopConfig:
    """The diagram's stop: the fast world's (stop_before_contact_loss) looking 0.1 s ahead."""
    return dataclasses.replace(stop_before_contact_loss(), lookahead_s=0.1)


CHOICES = {
    "perception": ("ground_truth", "ekf"),
    "crowd_geometry": ("legs", "cylinder"),
    "detector": ("unet", "classical"),
}
# The string values Drake's MultibodyPlantConfig accepts (tests check each against Drake).
PLANT_CHOICES = {
    "contact_model": ("point", "hydroelastic", "hydroelastic_with_fallback"),
    "discrete_contact_approximation": ("", "tamsi", "sap", "similar", "lagged"),
    "contact_surface_representation": ("triangle", "polygon"),
}
STAGE_OFFSET_S = 0.001  # between consecutive pipeline stages within a control tick


# Drake's MultibodyPlantConfig and SimulatorConfig do not pickle; a CoNavDiagramConfig embedding
# them does, as their YAML, so it can travel to a worker process (run_drake_episodes --workers).
def _drake_config_from_yaml(schema: type, text: str):
    return yaml_load_typed(schema=schema, data=text)


for _schema in (MultibodyPlantConfig, SimulatorConfig):
    copyreg.pickle(_schema, lambda config: (_drake_config_from_yaml, (type(config), yaml_dump_typed(config))))


@dataclasses.dataclass
class CoNavDiagramConfig:
    """Everything one co-navigation episode in Drake depends on."""

    scenario: str = "circle_crossing"  # a built-in scenario name or a scenario YAML file
    humans: Optional[int] = None  # overrides the scenario's human count
    patient_model: Optional[str] = None  # "coupled" or "paper": overrides the scenario's
    # Humans avoid the robot and patient by default: the crowd the shipped policies were trained
    # with (docs/policy.md). None keeps the scenario's own crowd.react_to_robot (DS-RNN: False).
    crowd_reacts: Optional[bool] = True
    seed: int = 0  # the episode (fast-world reset seed); also seeds the lidar noise
    # A scripted policy, a shipped model (policy.shipped.SHIPPED_MODELS) or a .safetensors checkpoint. v1_layer is
    # V1 trained for the safety layer (docs/control.md, session 18): with filter and stop on, 96.5 / 85.0 % success
    # at 5 / 10 humans against v1_deploy's 93.5 / 81.0 %; alone, v1 keeps its patients better.
    policy: str = "v1_layer"
    filter: bool = True  # the OSQP safety filter between the policy and the base
    stop: bool = True  # the Fig. 8 safety stop
    # Where the stop acts: at 0.20 m, before the EpisodeMonitor ends the episode at 0.25 m (as the
    # fast world's stop arm; SafetyStopConfig's own defaults are the paper's 0.25 m, which could
    # never act first), and 0.1 s ahead along the base's velocity: the check period (0.05 s) plus
    # the base's time to stand (0.05 s), which a base at walking speed would otherwise spend
    # moving 8 cm past the threshold (docs/diagram.md, session 7).
    safety_stop: SafetyStopConfig = dataclasses.field(default_factory=diagram_safety_stop)
    # How often the stop checks the estimated distance; None: once per control tick (dt), as in the
    # fast world. 0.05 s: after every scan's EKF update and every control tick, so it can brake
    # between ticks when a patient pauses just after one. It must divide dt, so each new command
    # passes the stop at once.
    stop_period_s: Optional[float] = 0.05
    # How far inside the 0.25 m the filter keeps the estimated handle-patient distance
    # (SafetyFilterConfig.contact_margin_m). The EKF's in-loop position error is 0.06-0.07 m RMSE;
    # 0.06 traded contact loss for timeouts (6 -> 2 % and 13 -> 20 %, docs/diagram.md).
    filter_contact_margin_m: float = 0.02
    perception: str = "ekf"  # "ekf": lidar -> legs -> EKF; "ground_truth": the true patient
    detector: str = "unet"  # the leg detector of the "ekf" perception: "unet" or "classical"
    # The gait EKF in the loop: a patient who starts and stops with the robot accelerates far more
    # than the synthetic walkers the EKF's defaults were tuned on (0.05 m/s^2, 0.015 m); with
    # those it gates out correct detections and coasts (measured: position RMSE 0.20 m vs 0.07 m
    # with these values, docs/diagram.md).
    ekf_acceleration_std_mps2: float = 0.5
    ekf_midpoint_std_m: float = 0.03
    # True: the estimate at the reading tick's time, carried from the last scan with the gait
    # velocity (GaitEkf.predict_to_output_time). Held at the scan (false), it lags the walking
    # patient by 0.03 m on average, but that lag errs on the safe side of the filter's contact rows
    # and the stop (the patient looks farther back), while the carried estimate overshoots a patient
    # who has just paused; 200 episodes showed no difference in contact loss (docs/diagram.md).
    ekf_predict_to_output_time: bool = False
    # True: the filter and the stop get, of the EKF's hands estimate and this scan's measured leg
    # midpoint (+ reach), the one farther from the handle (GaitEkf.conservative_position): at a
    # pause the EKF's constant-velocity model carries the estimate on, towards the handle, for 3-4
    # scans, while the measurement stops with the patient. With the per-tick stop it cut contact
    # loss from 7.0 to 2.5 %; on top of the default stop (every 0.05 s, 0.1 s look-ahead) it
    # changed nothing (0.0 % either way, docs/diagram.md, session 7), so it is off.
    ekf_conservative_position: bool = False
    # The U-Net runs on the grid's cells with x in [0, detector_crop_x_m) and |y| < detector_crop_y_m / 2
    # of the rear lidar only: where the tracker can acquire the patient (x up to 1.6 m, |y| up to
    # 0.8 m) plus a margin. 48 x 48 of the 80 x 80 cells, 2.5x cheaper with the batch norms folded;
    # the tracked patient and the seeded outcomes do not change meaningfully (docs/diagram.md).
    # 3.2 and 3.2 (the whole grid) with detector_fold_batch_norm false is the detector as trained
    # and evaluated in docs/perception.md. Multiples of 0.32 m (the U-Net's 8-cell stride).
    detector_crop_x_m: float = 1.92
    detector_crop_y_m: float = 1.92
    detector_fold_batch_norm: bool = True
    crowd_geometry: str = "legs"
    lidar_noise: bool = True
    lidar_period_s: float = 0.1  # rear lidar, leg detector and EKF (the paper's 10 Hz scans)
    front_lidar_period_s: float = 0.25  # the front scan feeds only the 4 Hz policy (V2)
    plant: MultibodyPlantConfig = dataclasses.field(
        default_factory=lambda: MultibodyPlantConfig(time_step=0.01, discrete_contact_approximation="sap")
    )
    simulator: SimulatorConfig = dataclasses.field(default_factory=SimulatorConfig)

    def __post_init__(self) -> None:
        for name, allowed in CHOICES.items():
            value = getattr(self, name)
            if value not in allowed:
                raise ConfigError(f"{name}: must be one of {list(allowed)}, got {value!r}")
        if self.patient_model not in (None, "coupled", "paper"):
            raise ConfigError(f"patient_model: must be 'coupled', 'paper' or null, got {self.patient_model!r}")
        check_seed("seed", self.seed)
        check_range("filter_contact_margin_m", self.filter_contact_margin_m, 0.0, 0.2)
        for name in ("ekf_acceleration_std_mps2", "ekf_midpoint_std_m"):
            check_positive(name, getattr(self, name))
        for name in ("detector_crop_x_m", "detector_crop_y_m"):
            check_range(name, getattr(self, name), 0.32, 3.2)
        # The Python API and worker processes reach here without the YAML path's type checks: a
        # string such as "false" would otherwise switch a flag on.
        for name in ("filter", "stop", "lidar_noise", "detector_fold_batch_norm", "ekf_predict_to_output_time",
                     "ekf_conservative_position"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name}: must be true or false, got {getattr(self, name)!r}")
        if self.crowd_reacts is not None and not isinstance(self.crowd_reacts, bool):
            raise ConfigError(f"crowd_reacts: must be true, false or null, got {self.crowd_reacts!r}")
        if self.humans is not None:
            if not isinstance(self.humans, numbers.Integral) or isinstance(self.humans, bool):
                raise ConfigError(f"humans: must be a whole number or null, got {self.humans!r}")
            self.humans = int(self.humans)  # a numpy integer too, as scenario_config takes it
        for name in ("lidar_period_s", "front_lidar_period_s"):
            if not isinstance(getattr(self, name), (int, float)) or not getattr(self, name) > 0:
                raise ConfigError(f"{name}: must be > 0, got {getattr(self, name)}")
        _check_policy_name(self.policy)
        if not (math.isfinite(self.plant.time_step) and self.plant.time_step > 0):
            raise ConfigError(f"plant.time_step: must be finite and > 0 (the velocity-controlled joints need a "
                              f"discrete plant), got {self.plant.time_step}")
        # Drake checks these only when the plant or the simulator is built, some by ending the process.
        for section, name in (("plant", "penetration_allowance"), ("plant", "stiction_tolerance"),
                              ("simulator", "max_step_size"), ("simulator", "accuracy")):
            check_positive(f"{section}.{name}", getattr(getattr(self, section), name))
        check_range("plant.sap_near_rigid_threshold", self.plant.sap_near_rigid_threshold, 0.0, None)
        check_range("simulator.target_realtime_rate", self.simulator.target_realtime_rate, 0.0, None)
        for name, allowed in PLANT_CHOICES.items():
            if getattr(self.plant, name) not in allowed:
                raise ConfigError(f"plant.{name}: must be one of {list(allowed)}, got {getattr(self.plant, name)!r}")
        from pydrake.systems.analysis import GetIntegrationSchemes

        if self.simulator.integration_scheme not in GetIntegrationSchemes():
            raise ConfigError(f"simulator.integration_scheme: must be one of {GetIntegrationSchemes()}, "
                              f"got {self.simulator.integration_scheme!r}")
        if self.stop and self.stop_period_s is not None and not (math.isfinite(self.stop_period_s)
                                                                 and self.stop_period_s >= self.plant.time_step):
            raise ConfigError(f"stop_period_s: must be null or finite and >= plant.time_step "
                              f"({self.plant.time_step} s), got {self.stop_period_s}")
        if not isinstance(self.safety_stop, SafetyStopConfig):
            raise ConfigError(f"safety_stop: must be a SafetyStopConfig mapping, got {self.safety_stop!r}")
        # Drake's YAML loader fills nested dataclasses field by field, past their own checks.
        try:
            dataclasses.replace(self.safety_stop)
        except ConfigError as error:
            raise ConfigError(f"safety_stop.{error}") from None

    def stop_period(self, dt: float) -> float:
        """How often the stop checks, given the control tick dt: stop_period_s, or dt when null."""
        return dt if self.stop_period_s is None else self.stop_period_s


def load_diagram_config(path: str | Path | None = None, **overrides) -> CoNavDiagramConfig:
    """Reads a CoNavDiagramConfig YAML (Drake's typed loader), then applies keyword overrides."""
    config = CoNavDiagramConfig()
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"config file not found: {path}")
        problem = _yaml_problem(path)
        if problem:
            raise ConfigError(f"{path}: {problem}")
        try:
            config = yaml_load_typed(filename=str(path), defaults=config)
        except (RuntimeError, ValueError, KeyError, TypeError) as error:
            raise ConfigError(f"{path}: {error}") from None
    config = dataclasses.replace(config, **{k: v for k, v in overrides.items() if v is not None})
    diagram_scenario(config)  # what needs the scenario's dt is checked now, before any episode runs
    return config


def _check_policy_name(policy: str) -> None:
    """A scripted policy, a shipped model or an existing .safetensors file, else a ConfigError
    listing them (before anything is built)."""
    from conav_drake.policy.shipped import SHIPPED_MODELS, unknown_policy_error
    from conav_drake.world.policies import SCRIPTED_POLICIES

    if policy in SCRIPTED_POLICIES or policy in SHIPPED_MODELS:
        return
    if not (policy.endswith(".safetensors") and Path(policy).is_file()):
        raise unknown_policy_error(policy)


def _scalar_kinds(schema) -> dict[str, str]:
    """"flag" or "number" for each field of a config class that is one: from a dataclass's type
    hints (an optional field's default None shows no type), else from Drake's default values."""
    import typing

    defaults = schema()
    if dataclasses.is_dataclass(schema):
        try:
            hints = typing.get_type_hints(schema)
        except (NameError, TypeError):
            hints = {}
        fields = {field.name: hints.get(field.name, type(getattr(defaults, field.name)))
                  for field in dataclasses.fields(schema)}
    else:
        fields = {field.name: type(getattr(defaults, field.name)) for field in getattr(schema, "__fields__", ())}
    kinds = {}
    for name, hint in fields.items():
        options = set(typing.get_args(hint)) - {type(None)} if typing.get_args(hint) else {hint}
        if options == {bool}:
            kinds[name] = "flag"
        elif options and options <= {int, float}:
            kinds[name] = "number"
    return kinds


def _scalar_type_problem(kind: str | None, value) -> str | None:
    """Where a YAML value cannot be a number or flag field's, in words: Drake's loader says "could
    not convert string to float" without naming the field. None is left to the loader (optional
    fields), and so is text Drake reads as a number ("1e-3": YAML 1.1 wants "1.0e-3")."""
    if value is None or kind is None:
        return None
    if kind == "flag":
        return None if isinstance(value, bool) else f"must be true or false, got {value!r}"
    if isinstance(value, bool):
        return f"must be a number, got {value!r}"
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return f"must be a number, got {value!r}"
        return None
    return None if isinstance(value, (int, float)) else f"must be a number, got {value!r}"


def _yaml_problem(path: Path) -> str | None:
    """What makes a config YAML unreadable as a CoNavDiagramConfig, in words, or None: not YAML,
    not a mapping, a field its section lacks (Drake's loader names the field but not where it
    is), or a section that is not a mapping (Drake's loader fails on those with an assertion)."""
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        return yaml_problem(error)
    if data is None:
        return "is empty: give at least one CoNavDiagramConfig field, or leave the config file out"

    def field_names(schema) -> list[str]:
        if dataclasses.is_dataclass(schema):
            return [field.name for field in dataclasses.fields(schema)]
        return [field.name for field in getattr(schema, "__fields__", ())]

    def first_problem(mapping, schema, prefix: str) -> str | None:
        names = field_names(schema)
        if not isinstance(mapping, dict):
            where = prefix.rstrip(".") or "the file"
            return f"{where}: must be a mapping of {schema.__name__} fields {names}, got {mapping!r}"
        defaults, kinds = schema(), _scalar_kinds(schema)
        for key, value in mapping.items():
            if key not in names:
                return f"{prefix}{key}: not a field of {schema.__name__}; the fields are {names}"
            problem = _scalar_type_problem(kinds.get(key), value)
            if problem:
                return f"{prefix}{key}: {problem}"
            nested = type(getattr(defaults, key))
            if field_names(nested):
                found = first_problem(value, nested, f"{prefix}{key}.")
                if found:
                    return found
        return None

    return first_problem(data, CoNavDiagramConfig, "")


def diagram_scenario(config: CoNavDiagramConfig):
    """The ScenarioConfig this config runs, checked against what the diagram can run (ConfigError
    naming the field otherwise): the fast-world-only options off, and the periods that must fit
    the control tick dt."""
    from conav_drake.world.config import scenario_config

    scenario = scenario_config(
        config.scenario, humans=config.humans, patient_model=config.patient_model, crowd_reacts=config.crowd_reacts
    )
    if scenario.robot.slow_episode_probability > 0.0:
        raise ConfigError("robot.slow_episode_probability: a training option of the fast world; the "
                          "diagram's base has one top speed (robot.max_speed_mps), so set it to 0")
    if not scenario.reward.contact_loss_ends_episode:
        raise ConfigError("reward.contact_loss_ends_episode: false is the fast world's evaluation of the paper's "
                          "counting; the diagram's EpisodeMonitor ends an episode at its contact loss, so set it "
                          "to true")
    if not scenario.robot.instant_base:
        raise ConfigError("robot.velocity_time_constant_s, robot.max_acceleration_mps2: the fast world's model of "
                          "the base; the diagram's base is the plant itself, so leave them at 0 and null")
    dt = scenario.dt_s
    for name in ("lidar_period_s", "front_lidar_period_s"):
        # A scan at least once per control tick: the EKF and the policy read the latest one.
        if getattr(config, name) > dt:
            raise ConfigError(f"{name}: must be at most the control tick dt = {dt} s, got {getattr(config, name)}")
    if config.stop:
        stop_period = config.stop_period(dt)
        ticks_per_stop = dt / stop_period
        if round(ticks_per_stop) < 1 or abs(ticks_per_stop - round(ticks_per_stop)) > 1e-9:
            raise ConfigError(f"stop_period_s: must divide the control tick dt = {dt} s (e.g. {dt / 5:g}), "
                              f"got {stop_period}")
    return scenario


def episode_world(config: CoNavDiagramConfig):
    """The fast-world episode (B = 1) this config describes, reset with its seed."""
    from conav_drake.policy.runner import scenario_for_policy
    from conav_drake.world.world import CoNavWorld

    world = CoNavWorld(scenario_for_policy(diagram_scenario(config), config.policy), 1, config.seed)
    world.reset(seed=config.seed)
    return world


@dataclasses.dataclass
class CoNavDiagram:
    """The built Diagram and handles to its parts (valid for this diagram only)."""

    diagram: Diagram
    config: CoNavDiagramConfig
    world: object
    plant: object
    scene_graph: object
    robot: object
    patient: object
    systems: dict  # name -> LeafSystem
    logs: dict  # name -> VectorLogSink
    visualizer: MeshcatVisualizer | None


def _robot_selectors(builder, plant, robot):
    """Gains that pick [x, y, vx, vy] and [yaw] from the base state [x, y, yaw, vx, vy, w]."""
    pick_state = np.zeros((4, 6))
    pick_state[[0, 1, 2, 3], [0, 1, 3, 4]] = 1.0
    state = builder.AddNamedSystem("robot_state", MatrixGain(pick_state))
    yaw = builder.AddNamedSystem("robot_yaw", MatrixGain(np.eye(6)[[2]]))
    for gain in (state, yaw):
        builder.Connect(plant.get_state_output_port(robot.base_instance), gain.get_input_port())
    return state.get_output_port(), yaw.get_output_port()


def _connect(builder, system, **sources) -> None:
    """Connects each named input port of `system` to its source output port."""
    for name, source in sources.items():
        builder.Connect(source, system.GetInputPort(name))


def _add_perception(builder, add, config: CoNavDiagramConfig, lidar_model, rear_ranges, base_state):
    """The rear scan's leg detector and the gait EKF; returns the EKF's patient_estimate port."""
    from conav_drake.perception.ekf import GaitEkfConfig
    from conav_drake.perception.patient import PatientTrackerConfig
    from conav_drake.systems.gait_ekf import GaitEkf
    from conav_drake.systems.leg_detector import LegDetector

    try:
        detector = LegDetector(lidar_model, config.lidar_period_s, offset_s=STAGE_OFFSET_S, detector=config.detector,
                               crop_m=(config.detector_crop_x_m, config.detector_crop_y_m),
                               fold_batch_norm=config.detector_fold_batch_norm)
    except ConfigError as error:
        raise ConfigError(f"detector_crop_x_m / detector_crop_y_m: {error}") from None
    detector = add("leg_detector", detector)
    _connect(builder, detector, ranges=rear_ranges)
    ekf_config = GaitEkfConfig(
        acceleration_std_mps2=config.ekf_acceleration_std_mps2, midpoint_std_m=config.ekf_midpoint_std_m
    )
    ekf = add("gait_ekf", GaitEkf(config.lidar_period_s, offset_s=2 * STAGE_OFFSET_S,
                                  config=PatientTrackerConfig(ekf=ekf_config),
                                  predict_to_output_time=config.ekf_predict_to_output_time,
                                  conservative_position=config.ekf_conservative_position))
    _connect(builder, ekf, detections=detector.GetOutputPort("detections"), base_state=base_state)
    return ekf.GetOutputPort("patient_estimate")


def _add_safety_layer(builder, add, config: CoNavDiagramConfig, world, base_lag_s: float, crowd, command,
                      robot_state, robot_yaw, human_states, patient_estimate):
    """The OSQP filter and the Fig. 8 stop after `command`, each if the config has it; returns the
    command the base gets."""
    from conav_drake.control.safety_filter import SafetyFilterConfig
    from conav_drake.systems.safety_filter import SafetyFilter
    from conav_drake.systems.safety_stop import SafetyStop

    scenario = world.config
    if config.filter:
        edges = world.edges
        used = edges.mask[0] if world.layout.has_obstacles else np.zeros(0, dtype=bool)
        segments = np.stack([edges.start[0][used], edges.end[0][used]], axis=1) if used.any() else np.zeros((0, 2, 2))
        safety = add("safety_filter", SafetyFilter(
            # The contact rows predict the handle with the plant's base lag (docs/diagram.md, session 5).
            dataclasses.replace(SafetyFilterConfig.for_scenario(scenario), contact_margin_m=config.filter_contact_margin_m,
                                base_lag_s=base_lag_s),
            scenario.robot.radius_m, crowd.human_radii, crowd.human_present, segments,
            offset_s=4 * STAGE_OFFSET_S,
        ))
        _connect(builder, safety, policy_command=command, robot_state=robot_state, robot_yaw=robot_yaw,
                 human_states=human_states, patient_estimate=patient_estimate)
        command = safety.GetOutputPort("velocity_command")
    if config.stop:
        # The period was checked against dt by diagram_scenario.
        stop = add("safety_stop", SafetyStop(config.safety_stop, config.stop_period(scenario.dt_s),
                                             offset_s=5 * STAGE_OFFSET_S))
        _connect(builder, stop, velocity_command=command, robot_state=robot_state, robot_yaw=robot_yaw,
                 patient_estimate=patient_estimate)
        command = stop.GetOutputPort("velocity_command")
    return command


def make_conav_diagram(config: CoNavDiagramConfig, meshcat: Meshcat | None = None, log: bool = True) -> CoNavDiagram:
    """Builds the episode's Diagram; `log` adds VectorLogSinks of the main signals (run_episode needs them)."""
    from conav_drake.perception.lidar import LidarModel
    from conav_drake.policy.runner import load_any_policy
    from conav_drake.systems.conav_policy import CoNavPolicy
    from conav_drake.systems.crowd_generator import CrowdGenerator
    from conav_drake.systems.episode_monitor import EpisodeMonitor
    from conav_drake.systems.patient_gait import PatientGait
    from conav_drake.systems.planar_lidar import PlanarLidar

    world = episode_world(config)
    scenario = world.config
    dt = scenario.dt_s
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(config.plant, builder)
    actuation = ActuationConfig()
    robot = add_robot(plant, actuation)
    patient = add_patient(plant, actuation)
    exclude_robot_self_collisions(plant, scene_graph, robot)
    if world.layout.has_obstacles:
        add_static_obstacles(plant, world.polygons.vertices[0], world.polygons.vertex_count[0])
    plant.Finalize()
    systems = {}

    def add(name, system):
        system.set_name(name)
        systems[name] = builder.AddSystem(system)
        return systems[name]

    robot_state, robot_yaw = _robot_selectors(builder, plant, robot)

    crowd = add("crowd_generator", CrowdGenerator(world, scene_graph, plant, geometry=config.crowd_geometry))
    human_states = crowd.GetOutputPort("human_states")
    builder.Connect(crowd.GetOutputPort("human_poses"), scene_graph.get_source_pose_port(crowd.source_id))

    gait = add("patient_gait", PatientGait(
        plant, robot, patient, scenario.patient, dt, seed=config.seed, offset_s=6 * STAGE_OFFSET_S,
    ))
    true_patient = gait.GetOutputPort("patient_state")
    builder.Connect(gait.GetOutputPort("desired_state"), plant.get_desired_state_input_port(patient.instance))
    _connect(builder, gait, body_poses=plant.get_body_poses_output_port())
    _connect(builder, crowd, robot_state=robot_state, patient_state=true_patient)

    lidar_model = LidarModel()
    lidars = {}
    mounts = (
        ("rear_lidar", robot.rear_lidar_frame, config.lidar_period_s),
        ("front_lidar", robot.front_lidar_frame, config.front_lidar_period_s),
    )
    for index, (name, frame, period) in enumerate(mounts):
        lidar = add(name, PlanarLidar(
            plant, scene_graph.model_inspector(), frame, lidar_model, period,
            seed=config.seed * 2 + index, noisy=config.lidar_noise, excluded_bodies=robot.bodies,
        ))
        _connect(builder, lidar, geometry_query=scene_graph.get_query_output_port(),
                 body_poses=plant.get_body_poses_output_port())
        lidars[name] = lidar

    if config.perception == "ekf":
        patient_estimate = _add_perception(builder, add, config, lidar_model, lidars["rear_lidar"].GetOutputPort("ranges"),
                                           plant.get_state_output_port(robot.base_instance))
    else:
        patient_estimate = true_patient
    policy = add("conav_policy", CoNavPolicy(
        world,
        lambda observer: load_any_policy(config.policy, observer),
        front_lidar_angles=lidars["front_lidar"].angles,
        offset_s=3 * STAGE_OFFSET_S,
    ))
    _connect(builder, policy, robot_state=robot_state, robot_yaw=robot_yaw, human_states=human_states,
             patient_estimate=patient_estimate)
    if scenario.observation.lidar:
        _connect(builder, policy, front_ranges=lidars["front_lidar"].GetOutputPort("ranges"))
    policy_command = command = policy.GetOutputPort("velocity_command")

    command = _add_safety_layer(builder, add, config, world, base_velocity_time_constant(plant, robot, actuation),
                                crowd, command, robot_state, robot_yaw, human_states, patient_estimate)

    # The patient feels the command the base gets for this tick, as in the fast world (Eq. 8). It
    # samples it at the control tick only: a stop between ticks reaches the patient model at the
    # next tick, within the model's own one-tick reaction lag.
    _connect(builder, gait, robot_velocity=command)

    # Base command: [q_d, v_d] with p = 0 gains, so only (vx, vy, 0) matters.
    to_desired = np.zeros((6, 2))
    to_desired[3, 0] = to_desired[4, 1] = 1.0
    base_command = builder.AddNamedSystem("base_velocity_command", MatrixGain(to_desired))
    builder.Connect(command, base_command.get_input_port())
    builder.Connect(base_command.get_output_port(), plant.get_desired_state_input_port(robot.base_instance))

    monitor = add("episode_monitor", EpisodeMonitor(world, robot, patient))
    _connect(builder, monitor, robot_state=robot_state, human_states=human_states,
             body_poses=plant.get_body_poses_output_port())

    logs = {}
    if log:
        logged = {"robot_state": robot_state, "patient_estimate": patient_estimate, "human_states": human_states,
                  "policy_command": policy_command, "command": command, "value": policy.GetOutputPort("value"),
                  "true_patient": true_patient}
        if config.filter:
            logged.update({name: systems["safety_filter"].GetOutputPort(name) for name in ("intervened", "deviation")})
        for name, port in logged.items():  # one sample per control tick
            logs[name] = builder.AddNamedSystem(f"log_{name}", VectorLogSink(port.size(), publish_period=dt))
            builder.Connect(port, logs[name].get_input_port())

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration, publish_period=0.05)
        )
    diagram = builder.Build()
    diagram.set_name("conav_drake")
    return CoNavDiagram(diagram, config, world, plant, scene_graph, robot, patient, systems, logs, visualizer)


def initialize_context(built: CoNavDiagram, context) -> None:
    """The episode's start state: robot at the world's start facing its goal, patient on the handle."""
    world = built.world
    plant_context = built.plant.GetMyMutableContextFromRoot(context)
    start = world.robot_position[0]
    set_default_start_state(
        built.plant, plant_context, built.robot, built.patient, (start[0], start[1], float(world.robot_heading[0]))
    )


def run_episode(config: CoNavDiagramConfig, meshcat: Meshcat | None = None, on_step=None) -> dict:
    """Builds and simulates one episode; returns its metrics and logged trajectories.

    `on_step(built, root_context)`, when given, runs at every simulator step before the episode
    monitor decides whether to stop (instrumentation: scripts/patient_robot_contact.py)."""
    built = make_conav_diagram(config, meshcat)
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(config.simulator, simulator)
    context = simulator.get_mutable_context()
    initialize_context(built, context)
    monitor = built.systems["episode_monitor"]
    episode_monitor = monitor.simulator_monitor()
    if on_step is None:
        simulator.set_monitor(episode_monitor)
    else:
        def stepped(root_context):
            on_step(built, root_context)
            return episode_monitor(root_context)

        simulator.set_monitor(stepped)
    if built.visualizer is not None:
        built.visualizer.StartRecording()
    simulator.Initialize()
    horizon = (built.world.config.max_steps + 1) * built.world.config.dt_s
    wall = time.perf_counter()
    simulator.AdvanceTo(horizon)
    wall = time.perf_counter() - wall
    if built.visualizer is not None:
        built.visualizer.StopRecording()
        built.visualizer.PublishRecording()
    monitor_context = monitor.GetMyContextFromRoot(context)
    metrics = monitor.metrics(monitor_context)
    logs = {name: sink.FindLog(context) for name, sink in built.logs.items()}
    interventions = int(np.sum(logs["intervened"].data())) if "intervened" in logs else 0
    estimate, true = logs["patient_estimate"].data().T, logs["true_patient"].data().T
    count = min(len(estimate), len(true))
    tracked = np.all(np.isfinite(estimate[:count, :2]), axis=1)
    offset = (estimate[:count, :2] - true[:count, :2])[tracked]
    position_error = np.linalg.norm(offset, axis=1)
    velocity_error = np.linalg.norm(estimate[:count, 2:] - true[:count, 2:], axis=1)[tracked]
    # The estimate's error along the walking patient's direction (< 0: it lags behind the patient).
    walking_velocity = true[:count, 2:][tracked]
    speed = np.linalg.norm(walking_velocity, axis=1)
    walking = speed > 0.1
    along = np.sum(offset[walking] * walking_velocity[walking], axis=1) / speed[walking]
    sim_time = context.get_time()
    metrics.update(
        filter_interventions=interventions,
        patient_tracked_share=float(tracked.mean()) if count else 0.0,
        patient_position_rmse_m=float(np.sqrt(np.mean(position_error**2))) if tracked.any() else math.nan,
        gait_velocity_rmse_mps=float(np.sqrt(np.mean(velocity_error**2))) if tracked.any() else math.nan,
        patient_along_track_error_m=float(np.mean(along)) if len(along) else math.nan,
        simulated_time_s=sim_time,
        wall_time_s=wall,
        real_time_factor=sim_time / wall if wall > 0 else math.inf,
        tick_latency_ms=_tick_latencies(built),
    )
    chain = np.asarray(control_chain_seconds(built, config.lidar_period_s)) * 1e3
    metrics.update(control_chain_ms=chain.tolist(),
                   control_chain_p99_ms=float(np.percentile(chain, 99)) if len(chain) else math.nan)
    return {"metrics": metrics, "logs": logs, "built": built, "context": context}


# The sensing-to-command chain of issue 7's latency target: lidar -> detector -> EKF -> policy -> filter.
CONTROL_CHAIN = ("rear_lidar", "leg_detector", "gait_ekf", "conav_policy", "safety_filter")


def control_chain_seconds(built: CoNavDiagram, scan_period_s: float) -> list[float]:
    """Wall time of the sensing-to-command chain per control tick of one simulated episode.

    Every stage ticks periodically from t = 0 (plus its 1 ms stage offset), so a stage's i-th
    recorded tick is at i * period; control tick k (t = k dt) uses the latest rear scan at or
    before t, that scan's detector and EKF ticks, then its own policy and filter ticks. A stage
    missing from the diagram (no filter, ground-truth perception) counts zero.
    """
    ticks = {name: getattr(built.systems.get(name), "tick_seconds", []) for name in CONTROL_CHAIN}
    dt = built.world.config.dt_s
    out = []
    for k, policy_seconds in enumerate(ticks["conav_policy"]):
        scan = math.floor(k * dt / scan_period_s + 1e-9)
        total = policy_seconds
        for name in ("rear_lidar", "leg_detector", "gait_ekf"):
            total += ticks[name][scan] if scan < len(ticks[name]) else 0.0
        total += ticks["safety_filter"][k] if k < len(ticks["safety_filter"]) else 0.0
        out.append(total)
    return out


def _tick_latencies(built: CoNavDiagram) -> dict:
    """Wall time per control tick of the sensing-to-command chain (systems that record it)."""
    names = (*CONTROL_CHAIN, "safety_stop")
    per_stage = {n: np.asarray(built.systems[n].tick_seconds) for n in names if n in built.systems and hasattr(built.systems[n], "tick_seconds")}
    if not per_stage:
        return {}
    return {name: float(np.percentile(values, 99) * 1e3) for name, values in per_stage.items() if len(values)}


def graphviz_string(config: CoNavDiagramConfig | None = None, max_depth: int = 1) -> str:
    """The Diagram's Graphviz source with Drake's process-dependent ids renumbered, so the same
    config always gives the same text (diagrams/ is compared against it in the tests)."""
    import re

    diagram = make_conav_diagram(config or CoNavDiagramConfig(), log=False).diagram
    text = diagram.GetGraphvizString(max_depth=max_depth)
    ids: dict[str, str] = {}

    def stable(prefix: str):
        def replace(match):
            key = prefix + match.group(1)
            ids.setdefault(key, str(sum(k.startswith(prefix) for k in ids)))
            return prefix + ids[key]

        return replace

    text = re.sub(r"(?<=digraph )_(\d+)", lambda m: "_0", text)
    text = re.sub(r"cluster(\d+)", stable("cluster"), text)
    lines = re.sub(r"\bs(\d+)\b", stable("s"), text).splitlines()
    # Drake lists the edges in pointer order: sort them (their block stays where it was).
    edge = re.compile(r"^s\d+:y\d+:e -> s\d+:u\d+:w$")
    slots = [i for i, line in enumerate(lines) if edge.match(line)]
    for slot, line in zip(slots, sorted(lines[i] for i in slots)):
        lines[slot] = line
    return "\n".join(lines) + "\n"
