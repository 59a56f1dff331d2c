"""Typed configs of the fast world: one `ScenarioConfig` says everything about an episode family.

Loaded from YAML with `conav_drake.config.load_yaml(ScenarioConfig, path)` or built from a name
with `scenario_config("circle_crossing", humans=10)`. Every field is validated where it is defined;
errors name the field and the allowed range. Defaults follow the paper (Kodur & Kyrarini 2023)
and DS-RNN's crowd_sim; docs/world.md says where each number comes from.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from conav_drake.config import ConfigError, check_positive, check_range, from_dict, load_yaml
from conav_drake.platform import (
    BASE_CIRCUMSCRIBED_RADIUS_M,
    BASE_MAX_ACCELERATION_MPS2,
    BASE_VELOCITY_TIME_CONSTANT_S,
    CONTACT_DISTANCE_M,
    LIDAR_RANGE_MAX_M,
)
from conav_drake.world.orca import OrcaConfig
from conav_drake.world.social_force import SocialForceConfig


def _check_interval(name: str, interval: tuple[float, float], low: float, high: float) -> None:
    check_range(f"{name}[0]", interval[0], low, high)
    check_range(f"{name}[1]", interval[1], interval[0], high)


@dataclass(frozen=True)
class RobotConfig:
    """The holonomic base as the fast world sees it: a disc with a speed cap and a goal tolerance."""

    # The disc circumscribing the Ridgeback's 0.96 x 0.793 m footprint: it never misses a contact of
    # the real footprint (docs/world.md discusses the paper's 1.21 m and DS-RNN's 0.3 m).
    radius_m: float = BASE_CIRCUMSCRIBED_RADIUS_M
    max_speed_mps: float = 1.0  # Joosse et al.: at most 1 m/s near people
    goal_tolerance_m: float = 0.25  # the paper's text: success when d_goal < 0.25 m
    # Not in the paper (probability 0: every episode at max_speed_mps). For training a policy that
    # runs behind the safety filter's speed table: this share of episodes caps the base's speed at
    # a value drawn from U[slow_speed_mps] for the whole episode, so the policy also learns to arrive
    # from a slow approach (docs/policy.md, session 9). The policy is not told the cap. The fast
    # world only: the Drake diagram's base always has max_speed_mps.
    slow_episode_probability: float = 0.0
    slow_speed_mps: tuple[float, float] = (0.4, 0.8)
    # How the base follows a command (world.base_response). 0 and None (the paper's and DS-RNN's
    # holonomic robot): at the command over the whole step. Otherwise each axis reaches it with
    # this first-order time constant, accelerating at most max_acceleration_mps2, as the Drake
    # diagram's plant does (scenario_config's base "plant": 0.0507 s and 6.58 m/s^2). That base runs on
    # 0.08 m after a stop command at 1 m/s, which a paused patient's contact may not have left
    # (docs/policy.md, session 12). The observed velocity is the one at the end of the step.
    velocity_time_constant_s: float = 0.0
    max_acceleration_mps2: float | None = None

    @property
    def instant_base(self) -> bool:
        """Whether the base moves at its command over the whole step (no lag, no acceleration limit)."""
        return self.velocity_time_constant_s == 0.0 and self.max_acceleration_mps2 is None

    @property
    def base_model(self) -> str:
        """The BASE_MODELS name of this base ("instant", "plant"), or "custom"."""
        fields = (self.velocity_time_constant_s, self.max_acceleration_mps2)
        return next((name for name, model in BASE_MODELS.items() if model == fields), "custom")

    def __post_init__(self) -> None:
        check_range("radius_m", self.radius_m, 0.05, 2.0)
        check_range("velocity_time_constant_s", self.velocity_time_constant_s, 0.0, 1.0)
        if self.max_acceleration_mps2 is not None:
            check_range("max_acceleration_mps2", self.max_acceleration_mps2, 0.1, 100.0)
        check_range("max_speed_mps", self.max_speed_mps, 0.05, 3.0)
        check_range("goal_tolerance_m", self.goal_tolerance_m, 0.01, 3.0)
        check_range("slow_episode_probability", self.slow_episode_probability, 0.0, 1.0)
        if self.slow_episode_probability > 0.0:
            _check_interval("slow_speed_mps", self.slow_speed_mps, 0.05, self.max_speed_mps)


@dataclass(frozen=True)
class PatientConfig:
    """How the patient's hands move relative to the handle.

    `paper`: Eq. 7, v_p = v_r + N(0, sigma^2) per axis. `coupled`: the patient walks towards the
    handle with the robot's velocity seen `reaction_lag_steps` late, a proportional correction of
    the hands-handle offset, gait fluctuation and occasional stops (docs/world.md gives sources).
    """

    model: Literal["paper", "coupled"] = "coupled"
    paper_sigma_mps: float = 1.0  # as printed in the paper
    max_speed_mps: float = 1.2  # a patient cannot keep up beyond a brisk walk
    tracking_gain_per_s: float = 2.0  # closes the hands-handle offset with a 0.5 s time constant
    reaction_lag_steps: int = 1  # 0.25 s, a haptic reaction time
    speed_variability: float = 0.05  # stride-to-stride speed coefficient of variation
    lateral_sway_mps: float = 0.05  # std of the side-to-side gait velocity
    stop_rate_per_s: float = 0.02  # about one pause per 50 s of walking
    mean_stop_duration_s: float = 1.5

    def __post_init__(self) -> None:
        check_range("paper_sigma_mps", self.paper_sigma_mps, 0.0, 5.0)
        check_range("max_speed_mps", self.max_speed_mps, 0.1, 3.0)
        check_range("tracking_gain_per_s", self.tracking_gain_per_s, 0.0, 4.0)
        check_range("reaction_lag_steps", self.reaction_lag_steps, 0, 8)
        check_range("speed_variability", self.speed_variability, 0.0, 1.0)
        check_range("lateral_sway_mps", self.lateral_sway_mps, 0.0, 1.0)
        check_range("stop_rate_per_s", self.stop_rate_per_s, 0.0, 10.0)
        check_positive("mean_stop_duration_s", self.mean_stop_duration_s)


@dataclass(frozen=True)
class CrowdConfig:
    """The moving humans: their motion model and how their attributes and goals are drawn."""

    model: Literal["orca", "social_force"] = "orca"
    # DS-RNN's default: the robot is invisible to the crowd (robot.visible = False).
    react_to_robot: bool = False
    orca: OrcaConfig = field(default_factory=OrcaConfig)
    social_force: SocialForceConfig = field(default_factory=SocialForceConfig)
    randomize_attributes: bool = True  # DS-RNN: radius ~ U(0.3, 0.5), v_pref ~ U(0.5, 1.5)
    radius_m: float = 0.3  # used when not randomised
    preferred_speed_mps: float = 1.0
    radius_range_m: tuple[float, float] = (0.3, 0.5)
    speed_range_mps: tuple[float, float] = (0.5, 1.5)
    # DS-RNN: every 5 s each human changes goal with chance 0.25; a reached goal is always replaced.
    goal_change_interval_steps: int = 20
    goal_change_chance: float = 0.25
    end_goal_change_chance: float = 1.0

    def __post_init__(self) -> None:
        check_range("radius_m", self.radius_m, 0.05, 1.0)
        check_range("preferred_speed_mps", self.preferred_speed_mps, 0.0, 3.0)
        _check_interval("radius_range_m", self.radius_range_m, 0.05, 1.0)
        _check_interval("speed_range_mps", self.speed_range_mps, 0.0, 3.0)
        check_range("goal_change_interval_steps", self.goal_change_interval_steps, 1, 100000)
        check_range("goal_change_chance", self.goal_change_chance, 0.0, 1.0)
        check_range("end_goal_change_chance", self.end_goal_change_chance, 0.0, 1.0)


@dataclass(frozen=True)
class CircleCrossingConfig:
    """DS-RNN's circle crossing: humans start near a circle and head for the mirrored point."""

    circle_radius_m: float = 6.0
    # Holonomic robot: start and goal ~ U(-r, r)^2, at least this far apart (DS-RNN: 6 m).
    robot_min_travel_m: float = 6.0

    def __post_init__(self) -> None:
        check_range("circle_radius_m", self.circle_radius_m, 1.0, 100.0)
        check_range("robot_min_travel_m", self.robot_min_travel_m, 0.5, 2.0 * 2**0.5 * self.circle_radius_m)


@dataclass(frozen=True)
class FurnitureConfig:
    """How many pieces of each kind of hospital furniture a layout holds."""

    beds: int = 2  # 2.1 x 1.0 m
    chairs: int = 2  # 0.5 x 0.5 m
    carts: int = 1  # 0.8 x 0.5 m
    standing_people: int = 1  # discs of 0.25 m radius
    sitting_people: int = 1  # discs of 0.35 m radius (person on a chair)

    def __post_init__(self) -> None:
        for name in ("beds", "chairs", "carts", "standing_people", "sitting_people"):
            check_range(name, getattr(self, name), 0, 50)


@dataclass(frozen=True)
class HospitalCorridorConfig(FurnitureConfig):
    """A straight corridor along x with furniture and standing/sitting people along the walls."""

    length_m: float = 22.0
    # A wide main corridor: beside a parked 1 m bed it leaves 2.45 m, room for the 1.24 m robot disc
    # with the 0.3 m static margin on both sides (at 3 m that margin would be 0.05 m).
    width_m: float = 3.5
    robot_start_x_m: float = -7.0
    goal_x_m: float = 7.0
    # Keep right, as hospital corridors are signed: walkers use the right half for their direction
    # and the robot starts and ends in its right lane. Without it, oncoming walkers and a robot in
    # the middle deadlock (docs/world.md: the guide succeeds in 9 % at 5 humans).
    keep_right: bool = True
    lane_gap_m: float = 0.3  # walkers' centres stay this far from the centre line, on their side

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("length_m", self.length_m, 4.0, 200.0)
        check_range("width_m", self.width_m, 1.5, 20.0)
        half = self.length_m / 2
        check_range("robot_start_x_m", self.robot_start_x_m, -half + 1.0, half - 1.0)
        check_range("goal_x_m", self.goal_x_m, -half + 1.0, half - 1.0)
        check_range("lane_gap_m", self.lane_gap_m, 0.0, self.width_m / 2 - 0.5)


@dataclass(frozen=True)
class WardCrossingConfig(FurnitureConfig):
    """Circle crossing in a walled ward hall with furniture standing about: the humans, robot start
    and goal of `circle_crossing`, the static obstacles of SOADRL's scenes (Table 2's baseline)."""

    beds: int = 1
    hall_half_size_m: float = 7.5  # walls at +-this in x and y
    # Furniture centres lie within +-this (in x and y) and keep furniture_gap_m between pieces.
    furniture_half_spread_m: float = 4.5
    furniture_gap_m: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("hall_half_size_m", self.hall_half_size_m, 2.0, 100.0)
        check_range("furniture_half_spread_m", self.furniture_half_spread_m, 0.0, self.hall_half_size_m)
        check_range("furniture_gap_m", self.furniture_gap_m, 0.0, 10.0)


@dataclass(frozen=True)
class RegionConfig:
    """An axis-aligned rectangle [x_min, x_max] x [y_min, y_max]."""

    x_min: float
    y_min: float
    x_max: float
    y_max: float

    def __post_init__(self) -> None:
        if not (self.x_min < self.x_max and self.y_min < self.y_max):
            raise ConfigError(f"region: need x_min < x_max and y_min < y_max, got {dataclasses.asdict(self)}")


@dataclass(frozen=True)
class ObstacleConfig:
    """One static obstacle: exactly one of polygon (CCW vertices), segment (a wall), box, disc."""

    polygon: list[tuple[float, float]] | None = None
    segment: tuple[tuple[float, float], tuple[float, float]] | None = None
    box: tuple[float, float, float, float, float] | None = None  # cx, cy, length, width, yaw [rad]
    disc: tuple[float, float, float] | None = None  # cx, cy, radius; an octagon around it

    def __post_init__(self) -> None:
        given = [name for name in ("polygon", "segment", "box", "disc") if getattr(self, name) is not None]
        if len(given) != 1:
            raise ConfigError(f"obstacle: give exactly one of polygon, segment, box, disc; got {given or 'none'}")
        if self.polygon is not None and len(self.polygon) < 3:
            raise ConfigError(f"polygon: needs at least 3 vertices, got {len(self.polygon)}")
        if self.box is not None:
            check_positive("box[2] (length)", self.box[2])
            check_positive("box[3] (width)", self.box[3])
        if self.disc is not None:
            check_positive("disc[2] (radius)", self.disc[2])


@dataclass(frozen=True)
class FreeFormConfig:
    """A layout given in YAML: obstacles and where humans and the robot start and go."""

    obstacles: list[ObstacleConfig] = field(default_factory=list)
    human_spawn_regions: list[RegionConfig] = field(default_factory=list)
    # A human's goal is drawn from these; on arrival its next goal comes from the spawn regions, and so on.
    human_goal_regions: list[RegionConfig] = field(default_factory=list)
    robot_start_region: RegionConfig | None = None
    robot_goal_region: RegionConfig | None = None

    def __post_init__(self) -> None:
        for name in ("human_spawn_regions", "human_goal_regions"):
            if not getattr(self, name):
                raise ConfigError(f"{name}: give at least one region")
        for name in ("robot_start_region", "robot_goal_region"):
            if getattr(self, name) is None:
                raise ConfigError(f"{name}: required")


LIDAR_FORMATS = ("ranges", "points")
MAX_HUMANS = 500  # a scenario's moving humans, at most
GOAL_INPUTS = ("goal", "waypoint")


@dataclass(frozen=True)
class ObservationConfig:
    """What the policy sees (paper Eq. 1 and Sec. 4.2)."""

    fov_deg: float = 70.0  # Tables 1 and 2
    # The camera looks along the base heading; DS-RNN's holonomic robot looked along its velocity.
    fov_center: Literal["heading", "velocity"] = "heading"
    # DS-RNN puts never-seen humans at this absolute point; seen ones then move on at their last velocity.
    unseen_position_m: tuple[float, float] = (15.0, 15.0)
    patient_velocity_noise_mps: float = 0.05  # like a gait EKF's velocity error
    # The observed gait velocity through a first-order lag with this gain per tick, restarting at
    # each episode's first observation; 1 is no lag. The Drake diagram's EKF answers a velocity
    # step with about 0.64 per tick (control.world_adapter.EKF_TICK_GAIN), so a policy trained with
    # that gain meets the diagram's lag, not only its noise (docs/policy.md, session 15).
    patient_velocity_lag_gain: float = 1.0
    lidar: bool = False  # V2's front-lidar vector
    lidar_beams: int = 91  # over the UST-10LX's 270 deg: a 3 deg step
    lidar_max_range_m: float = LIDAR_RANGE_MAX_M
    # "ranges": the scan as the paper gives it (robot frame). "points": each beam's end point
    # relative to the robot, in world axes, the frame of the spatial edges and of the action: with
    # ranges in the base frame and a heading that differs per episode, V2 had to learn to rotate
    # by the heading, and did not (docs/policy.md, session 3).
    lidar_format: str = "points"
    # g_r in the robot node. "goal": the episode's goal (the paper). "waypoint": where the shortest
    # path around the static map (known to a hospital robot) leads 1.5 m on, the goal once in
    # sight; the same plan as the guide teacher's (navigation.robot_navigation_field), so a student
    # knows on which side the teacher passes a piece of furniture. Same as "goal" without a map.
    goal_input: str = "goal"
    # Append g_r - p_r (world axes, the frame of the spatial edges and the action) to the robot
    # node, which then has 11 entries. The paper's node gives both absolutely, so heading for a
    # waypoint 1.5 m off means subtracting two inputs of up to 7.5 m; a V2 student that read them
    # so hit the furniture that a privileged waypoint follower misses (docs/policy.md, session 5).
    goal_offset: bool = False
    # Also observe the patient's hands relative to the handle (world axes) beside the gait
    # velocity: the "patient_offset" key, which V1/V2 feed to the patient edge RNN_p with v_p. The
    # paper's patient edge is v_p alone, so a student must integrate v_r - v_p to know how far the
    # patient trails, while the guide it imitates corrects that offset directly (docs/policy.md,
    # session 6). The rear lidar's EKF estimates it (in the diagram, 0.03-0.06 m RMSE): noise per axis.
    patient_offset: bool = False
    patient_offset_noise_m: float = 0.03

    def __post_init__(self) -> None:
        check_range("fov_deg", self.fov_deg, 1.0, 360.0)
        if len(self.unseen_position_m) != 2:
            raise ConfigError(f"unseen_position_m: must be two numbers (x, y), got {list(self.unseen_position_m)}")
        for axis, value in zip("xy", self.unseen_position_m):
            check_range(f"unseen_position_m {axis}", value, -1000.0, 1000.0)
        check_range("patient_velocity_noise_mps", self.patient_velocity_noise_mps, 0.0, 5.0)
        check_range("patient_velocity_lag_gain", self.patient_velocity_lag_gain, 0.01, 1.0)
        check_range("patient_offset_noise_m", self.patient_offset_noise_m, 0.0, 1.0)
        check_range("lidar_beams", self.lidar_beams, 2, 4000)
        check_range("lidar_max_range_m", self.lidar_max_range_m, 0.1, 100.0)
        if self.lidar_format not in LIDAR_FORMATS:
            raise ConfigError(f"lidar_format: must be one of {list(LIDAR_FORMATS)}, got {self.lidar_format!r}")
        if self.goal_input not in GOAL_INPUTS:
            raise ConfigError(f"goal_input: must be one of {list(GOAL_INPUTS)}, got {self.goal_input!r}")


@dataclass(frozen=True)
class RewardConfig:
    """Eq. 5 (no static obstacles) / Eq. 6 (with them); the numbers are the paper's."""

    collision_reward: float = -20.0
    contact_loss_reward: float = -20.0
    static_collision_reward: float = -20.0
    contact_distance_m: float = CONTACT_DISTANCE_M  # d_pr > 0.25 m: contact lost
    static_distance_m: float = 0.3  # d_o < 0.3 m: a static-obstacle collision
    discomfort_distance_m: float = 0.25
    discomfort_factor: float = 2.5  # DS-RNN: factor 10 x dt 0.25
    success_reward: float = 10.0
    progress_factor: float = 2.0
    # Not in the paper (factor 0: Eq. 5 / 6 as printed). A step that ends in no collision, contact
    # loss or goal (a timeout's last step included) and leaves the handle more than
    # contact_strain_distance_m from the hands costs contact_strain_factor per metre beyond it: a
    # dense signal ahead of the -20 for contact loss, so that a policy keeps slack for a patient
    # who pauses (docs/policy.md, session 8).
    contact_strain_factor: float = 0.0
    contact_strain_distance_m: float = 0.10
    # Not in the paper (0: Eq. 5 / 6 as printed). A training option: every step that ends in no
    # collision, contact loss or goal costs this much, so PPO prefers a quick arrival to a slow one.
    # Eq. 5's progress term pays the same for a path walked slowly or fast, and only the discount
    # tells the two apart (docs/control.md, session 18).
    time_cost_per_step: float = 0.0
    # True: contact loss ends the episode as a failure (our protocol). False: the paper's counting,
    # success = 100 - collisions - timeouts with contact loss reported beside it (its V1 row at 5
    # humans sums to 118 %), so the episode goes on after a loss and the world records it
    # (`CoNavWorld.contact_lost`; conav_drake.evaluate gives both countings). For evaluation: the
    # reward is unchanged, so every step beyond contact_distance_m pays contact_loss_reward.
    contact_loss_ends_episode: bool = True

    def __post_init__(self) -> None:
        # The penalties are <= 0 and the gains >= 0: a flipped sign would train for collisions.
        for name in ("collision_reward", "contact_loss_reward", "static_collision_reward"):
            check_range(name, getattr(self, name), -1000.0, 0.0)
        for name in ("success_reward", "progress_factor", "discomfort_factor"):
            check_range(name, getattr(self, name), 0.0, 1000.0)
        check_positive("contact_distance_m", self.contact_distance_m)
        check_range("contact_strain_factor", self.contact_strain_factor, 0.0, 100.0)
        check_range("time_cost_per_step", self.time_cost_per_step, 0.0, 10.0)
        check_range("contact_strain_distance_m", self.contact_strain_distance_m, 0.0, self.contact_distance_m)
        check_range("static_distance_m", self.static_distance_m, 0.0, 5.0)
        check_range("discomfort_distance_m", self.discomfort_distance_m, 0.0, 5.0)


@dataclass(frozen=True)
class ScenarioConfig:
    """One family of co-navigation episodes."""

    kind: Literal["circle_crossing", "hospital_corridor", "ward_crossing", "free_form"] = "circle_crossing"
    humans: int = 5  # the most moving humans in an episode (Table 1: 5, 10, 17)
    humans_min: int | None = None  # per-episode count ~ U{humans_min..humans} (Table 2: 2-7)
    dt_s: float = 0.25
    max_steps: int = 100  # more steps is a timeout (paper Sec. 5.2)
    robot: RobotConfig = field(default_factory=RobotConfig)
    patient: PatientConfig = field(default_factory=PatientConfig)
    crowd: CrowdConfig = field(default_factory=CrowdConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    circle_crossing: CircleCrossingConfig = field(default_factory=CircleCrossingConfig)
    hospital_corridor: HospitalCorridorConfig = field(default_factory=HospitalCorridorConfig)
    ward_crossing: WardCrossingConfig = field(default_factory=WardCrossingConfig)
    free_form: FreeFormConfig | None = None
    # Bounded placement: candidates drawn per human per round, rounds, whole-episode restarts.
    placement_candidates: int = 32
    placement_rounds: int = 64
    placement_restarts: int = 50
    # Redraw layouts where the robot's disc, kept reward.static_distance_m + this margin from
    # every obstacle, cannot get from its start to its goal (None: keep every layout).
    passage_margin_m: float | None = 0.05

    def __post_init__(self) -> None:
        check_range("humans", self.humans, 0, MAX_HUMANS)
        if self.passage_margin_m is not None:
            check_range("passage_margin_m", self.passage_margin_m, 0.0, 5.0)
        if self.humans_min is not None:
            check_range("humans_min", self.humans_min, 0, self.humans)
        check_range("dt_s", self.dt_s, 0.01, 2.0)
        check_range("max_steps", self.max_steps, 1, 100000)
        check_range("placement_candidates", self.placement_candidates, 1, 4096)
        check_range("placement_rounds", self.placement_rounds, 1, 1000)
        check_range("placement_restarts", self.placement_restarts, 0, 10000)
        if self.kind == "free_form" and self.free_form is None:
            raise ConfigError("free_form: required when kind is 'free_form'")


SCENARIO_NAMES = ("circle_crossing", "hospital_corridor", "ward_crossing")
SCENARIO_HELP = ", ".join(SCENARIO_NAMES) + " or a scenario YAML file"  # the CLI's --scenario
# The shipped scenario files live next to the package, in configs/scenarios/.
SCENARIO_DIR = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


def scenario_config(
    name_or_path: str,
    humans: int | None = None,
    patient_model: str | None = None,
    crowd_reacts: bool | None = None,
    base: str | None = None,
    contact_loss_ends_episode: bool | None = None,
) -> ScenarioConfig:
    """A built-in scenario by name, or a YAML file. Overrides, each when not None: `humans` the
    human count, `patient_model` the patient model ("coupled" or "paper"), `crowd_reacts` whether
    humans avoid the robot and patient (crowd.react_to_robot; DS-RNN: False), `base` how the base
    follows its command (one of BASE_MODELS: the robot's velocity_time_constant_s and
    max_acceleration_mps2), `contact_loss_ends_episode` the reward config's (False: the paper's
    counting)."""
    if name_or_path in SCENARIO_NAMES:
        # Table 2's scenes: 2-7 humans with static obstacles (SOADRL's protocol).
        defaults = {"hospital_corridor": {"kind": "hospital_corridor", "humans": 7, "humans_min": 2,
                                          "crowd": {"goal_change_chance": 0.0}},
                    "ward_crossing": {"kind": "ward_crossing", "humans": 7, "humans_min": 2}}
        config = from_dict(ScenarioConfig, defaults.get(name_or_path, {"kind": name_or_path}))
    elif name_or_path.endswith((".yaml", ".yml")):
        config = load_yaml(ScenarioConfig, name_or_path)
    else:
        raise ConfigError(f"scenario: must be one of {list(SCENARIO_NAMES)} or a .yaml file, got {name_or_path!r}")
    if humans is not None:
        # An explicit count is exact (Table 2's "10 humans"), replacing any per-episode range.
        check_range("humans", humans, 0, MAX_HUMANS)
        config = dataclasses.replace(config, humans=humans, humans_min=None)
    if patient_model is not None:
        config = dataclasses.replace(config, patient=dataclasses.replace(config.patient, model=patient_model))
    if crowd_reacts is not None:
        config = dataclasses.replace(config, crowd=dataclasses.replace(config.crowd, react_to_robot=crowd_reacts))
    if base is not None:
        if base not in BASE_MODELS:
            raise ConfigError(f"base: must be one of {list(BASE_MODELS)}, got {base!r}")
        time_constant_s, max_acceleration_mps2 = BASE_MODELS[base]
        robot = dataclasses.replace(config.robot, velocity_time_constant_s=time_constant_s,
                                    max_acceleration_mps2=max_acceleration_mps2)
        config = dataclasses.replace(config, robot=robot)
    if contact_loss_ends_episode is not None:
        reward = dataclasses.replace(config.reward, contact_loss_ends_episode=contact_loss_ends_episode)
        config = dataclasses.replace(config, reward=reward)
    return config


# How the base follows its command (RobotConfig.velocity_time_constant_s, max_acceleration_mps2):
# "instant", the paper's holonomic robot; "plant", the Drake diagram's (platform's constants).
BASE_MODELS = {
    "instant": (0.0, None),
    "plant": (BASE_VELOCITY_TIME_CONSTANT_S, BASE_MAX_ACCELERATION_MPS2),
}
BASE_HELP = (f"how the base follows its command: 'instant' (the paper's holonomic robot) or 'plant' (the Drake "
             f"diagram's: time constant {BASE_VELOCITY_TIME_CONSTANT_S} s, at most {BASE_MAX_ACCELERATION_MPS2} "
             f"m/s^2 per axis); overrides the scenario's robot config")
