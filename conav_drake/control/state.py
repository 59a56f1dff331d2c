"""The state the safety layer and the MPC see at one control tick, as a small typed dataclass.

All quantities are in the world frame, in metres, m/s and radians. The filter and the MPC read
the same `CoNavState`, so the fast world, the Drake systems and the benchmarks build it once.

Validation happens here, once: every array is converted to float64 with the expected shape and
checked for NaN/inf; a bad field raises `ValueError` naming the field, never a silent fix.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from conav_drake.platform import HANDLE_IN_BASE


def _as_array(name: str, value, shape: tuple[int | None, ...]) -> np.ndarray:
    """`value` as a float64 array of `shape` (None = any length), finite, or ValueError naming `name`."""
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != len(shape) or any(want is not None and got != want for got, want in zip(array.shape, shape)):
        pretty = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: must have shape {pretty}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: must be finite (no NaN or inf), got {value!r}")
    return array


@dataclasses.dataclass(frozen=True)
class CoNavState:
    """Robot, patient, crowd and obstacles at one tick.

    Fields:
      robot_position (2,), robot_heading (rad), robot_radius (m): the base as a disc.
      human_positions (H, 2), human_velocities (H, 2), human_radii (H,): estimated crowd state;
        human_mask (H,) bool marks the valid rows (a batched world pads to a fixed H).
      obstacle_points (P, 2): static obstacles as points (e.g. lidar returns), radius 0.
      obstacle_segments (S, 2, 2): static obstacles as segments (map walls, furniture edges).
      patient_position (2,) or None: the estimated patient grip point, i.e. the point whose
        distance to the handle is the paper's d_pr (contact when <= CONTACT_DISTANCE_M).
      patient_velocity (2,): the estimated gait velocity (the EKF's output).
      handle_in_base (2,): the handle point in the robot frame {R} (x, y of HANDLE_IN_BASE).
    """

    robot_position: np.ndarray
    robot_heading: float
    robot_radius: float
    human_positions: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))
    human_velocities: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))
    human_radii: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    human_mask: np.ndarray | None = None
    obstacle_points: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))
    obstacle_segments: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2, 2)))
    patient_position: np.ndarray | None = None
    patient_velocity: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))
    handle_in_base: np.ndarray = dataclasses.field(default_factory=lambda: np.asarray(HANDLE_IN_BASE[:2]))

    def __post_init__(self) -> None:
        def put(name: str, value) -> None:
            object.__setattr__(self, name, value)

        put("robot_position", _as_array("robot_position", self.robot_position, (2,)))
        for name in ("robot_heading", "robot_radius"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value):
                raise ValueError(f"{name}: must be a finite number, got {value!r}")
            put(name, float(value))
        if self.robot_radius <= 0:
            raise ValueError(f"robot_radius: must be > 0, got {self.robot_radius!r}")
        put("human_positions", _as_array("human_positions", self.human_positions, (None, 2)))
        count = len(self.human_positions)
        put("human_velocities", _as_array("human_velocities", self.human_velocities, (count, 2)))
        put("human_radii", _as_array("human_radii", self.human_radii, (count,)))
        if np.any(self.human_radii < 0):
            raise ValueError(f"human_radii: must be >= 0, got {self.human_radii!r}")
        if self.human_mask is None:
            put("human_mask", np.ones(count, dtype=bool))
        else:
            mask = np.asarray(self.human_mask)
            if mask.shape != (count,) or mask.dtype != bool:
                raise ValueError(f"human_mask: must be a bool array of shape ({count},), got {mask!r}")
            put("human_mask", mask)
        put("obstacle_points", _as_array("obstacle_points", self.obstacle_points, (None, 2)))
        put("obstacle_segments", _as_array("obstacle_segments", self.obstacle_segments, (None, 2, 2)))
        if self.patient_position is not None:
            put("patient_position", _as_array("patient_position", self.patient_position, (2,)))
        put("patient_velocity", _as_array("patient_velocity", self.patient_velocity, (2,)))
        put("handle_in_base", _as_array("handle_in_base", self.handle_in_base, (2,)))

    def handle_position(self) -> np.ndarray:
        """The handle in the world frame: robot position + R(heading) handle_in_base."""
        c, s = math.cos(self.robot_heading), math.sin(self.robot_heading)
        hx, hy = self.handle_in_base
        return self.robot_position + np.array([c * hx - s * hy, s * hx + c * hy])

    def nearest_human_gap(self) -> float:
        """Smallest edge distance from the robot's disc to a valid human's (inf without humans)."""
        if not np.any(self.human_mask):
            return math.inf
        positions = self.human_positions[self.human_mask]
        gaps = np.linalg.norm(positions - self.robot_position, axis=1) - self.robot_radius - self.human_radii[self.human_mask]
        return float(np.min(gaps))

    def contact_distance(self) -> float:
        """The paper's d_pr: handle to patient grip point (inf when there is no patient estimate)."""
        if self.patient_position is None:
            return math.inf
        return float(np.linalg.norm(self.handle_position() - self.patient_position))


def check_velocity(name: str, value) -> np.ndarray:
    """A finite (2,) velocity command, or ValueError naming `name`."""
    return _as_array(name, value, (2,))
