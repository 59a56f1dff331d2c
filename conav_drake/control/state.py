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
    if not np.isfinite(array).all():  # the method, not np.all: ~1 us less on every field of every tick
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
      robot_velocity (2,): the base's velocity now (the command of the last tick), which a
        patient led by the handle follows (the filter's `contact_led_decay` rows).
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
    robot_velocity: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))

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
        put("robot_velocity", _as_array("robot_velocity", self.robot_velocity, (2,)))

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


@dataclasses.dataclass(frozen=True)
class CoNavBatch:
    """B ticks (one per episode) as padded arrays, for the batched safety filter.

    Fields as in CoNavState with a leading batch axis; ragged lists are padded and masked:
    human_* (B, N, ...) with human_mask, obstacle_points (B, P, 2) with point_mask,
    obstacle_segments (B, S, 2, 2) with segment_mask; patient_known (B,) is False where there is
    no patient estimate (patient_position is then ignored). Build one with `from_arrays`
    (validates every field, errors name it) or `stack` (from already validated CoNavStates).
    """

    robot_position: np.ndarray
    robot_heading: np.ndarray
    robot_radius: np.ndarray
    human_positions: np.ndarray
    human_velocities: np.ndarray
    human_radii: np.ndarray
    human_mask: np.ndarray
    obstacle_points: np.ndarray
    point_mask: np.ndarray
    obstacle_segments: np.ndarray
    segment_mask: np.ndarray
    patient_position: np.ndarray
    patient_known: np.ndarray
    patient_velocity: np.ndarray
    handle_in_base: np.ndarray
    robot_velocity: np.ndarray

    @property
    def size(self) -> int:
        return len(self.robot_position)

    @staticmethod
    def from_arrays(*, robot_position, robot_heading, robot_radius, human_positions, human_velocities,
                    human_radii, human_mask, obstacle_segments, segment_mask, patient_position,
                    patient_velocity, patient_known=None, obstacle_points=None, point_mask=None,
                    handle_in_base=None, robot_velocity=None) -> CoNavBatch:
        robot_position = _as_array("robot_position", robot_position, (None, 2))
        b = len(robot_position)
        human_positions = _as_array("human_positions", human_positions, (b, None, 2))
        n = human_positions.shape[1]
        obstacle_segments = _as_array("obstacle_segments", obstacle_segments, (b, None, 2, 2))
        points = np.zeros((b, 0, 2)) if obstacle_points is None else obstacle_points
        points = _as_array("obstacle_points", points, (b, None, 2))
        batch = CoNavBatch(
            robot_position=robot_position,
            robot_heading=_as_array("robot_heading", np.broadcast_to(robot_heading, (b,)), (b,)),
            robot_radius=_as_array("robot_radius", np.broadcast_to(robot_radius, (b,)), (b,)),
            human_positions=human_positions,
            human_velocities=_as_array("human_velocities", human_velocities, (b, n, 2)),
            human_radii=_as_array("human_radii", human_radii, (b, n)),
            human_mask=_as_mask("human_mask", human_mask, (b, n)),
            obstacle_points=points,
            point_mask=_as_mask("point_mask", np.ones(points.shape[:2], bool) if point_mask is None else point_mask,
                                points.shape[:2]),
            obstacle_segments=obstacle_segments,
            segment_mask=_as_mask("segment_mask", segment_mask, obstacle_segments.shape[:2]),
            patient_position=_as_array("patient_position", patient_position, (b, 2)),
            patient_known=_as_mask("patient_known", np.ones(b, bool) if patient_known is None else patient_known, (b,)),
            patient_velocity=_as_array("patient_velocity", patient_velocity, (b, 2)),
            handle_in_base=_as_array(
                "handle_in_base", np.broadcast_to(HANDLE_IN_BASE[:2] if handle_in_base is None else handle_in_base, (b, 2)),
                (b, 2),
            ),
            robot_velocity=_as_array("robot_velocity", np.zeros((b, 2)) if robot_velocity is None else robot_velocity, (b, 2)),
        )
        if np.any(batch.robot_radius <= 0):
            raise ValueError(f"robot_radius: must be > 0, got {batch.robot_radius!r}")
        if np.any(batch.human_radii < 0):
            raise ValueError("human_radii: must be >= 0")
        return batch

    @staticmethod
    def stack(states: list[CoNavState]) -> CoNavBatch:
        """Pads validated states into one batch (ragged humans / obstacles masked)."""
        b = len(states)
        if b == 1:
            return CoNavBatch._of_one(states[0])

        def padded(name: str, tail: tuple[int, ...]):
            values = [getattr(s, name) for s in states]
            width = max((len(v) for v in values), default=0)
            out = np.zeros((b, width, *tail))
            mask = np.zeros((b, width), dtype=bool)
            for i, v in enumerate(values):
                out[i, : len(v)] = v
                mask[i, : len(v)] = True
            return out, mask

        humans, present = padded("human_positions", (2,))
        velocities, _ = padded("human_velocities", (2,))
        radii, _ = padded("human_radii", ())
        human_mask = np.zeros_like(present)
        for i, s in enumerate(states):
            human_mask[i, : len(s.human_mask)] = s.human_mask
        points, point_mask = padded("obstacle_points", (2,))
        segments, segment_mask = padded("obstacle_segments", (2, 2))
        known = np.array([s.patient_position is not None for s in states])
        return CoNavBatch(
            robot_position=np.stack([s.robot_position for s in states]),
            robot_heading=np.array([s.robot_heading for s in states]),
            robot_radius=np.array([s.robot_radius for s in states]),
            human_positions=humans,
            human_velocities=velocities,
            human_radii=radii,
            human_mask=human_mask,
            obstacle_points=points,
            point_mask=point_mask,
            obstacle_segments=segments,
            segment_mask=segment_mask,
            patient_position=np.stack([np.zeros(2) if s.patient_position is None else s.patient_position for s in states]),
            patient_known=known,
            patient_velocity=np.stack([s.patient_velocity for s in states]),
            handle_in_base=np.stack([s.handle_in_base for s in states]),
            robot_velocity=np.stack([s.robot_velocity for s in states]),
        )

    @staticmethod
    def _of_one(state: CoNavState) -> CoNavBatch:
        """A batch of one without padding copies."""
        known = state.patient_position is not None
        return CoNavBatch(
            robot_position=state.robot_position[None],
            robot_heading=np.array([state.robot_heading]),
            robot_radius=np.array([state.robot_radius]),
            human_positions=state.human_positions[None],
            human_velocities=state.human_velocities[None],
            human_radii=state.human_radii[None],
            human_mask=state.human_mask[None],
            obstacle_points=state.obstacle_points[None],
            point_mask=np.ones((1, len(state.obstacle_points)), dtype=bool),
            obstacle_segments=state.obstacle_segments[None],
            segment_mask=np.ones((1, len(state.obstacle_segments)), dtype=bool),
            patient_position=(state.patient_position if known else np.zeros(2))[None],
            patient_known=np.array([known]),
            patient_velocity=state.patient_velocity[None],
            handle_in_base=state.handle_in_base[None],
            robot_velocity=state.robot_velocity[None],
        )


def _as_mask(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    mask = np.asarray(value)
    if mask.shape != tuple(shape) or mask.dtype != bool:
        raise ValueError(f"{name}: must be a bool array of shape {tuple(shape)}, got {mask.dtype} {mask.shape}")
    return mask
