"""Patient selection and identity-keeping tracking on top of a leg detector and the gait EKF.

Per scan: the leg detections (in the rear lidar frame {L}) are moved into the robot frame {R} by
Eq. 2 (^R p = ^R_L T ^L p with the rear mount pose), paired into people, and one candidate feeds
the EKF:

- acquiring (no track): legs are paired into people (tightest pairs first), and the pair closest
  to the robot's rear inside the region where a patient holding the handle can stand becomes the
  patient (the paper: "only the one closer to the robot's rear is considered the patient"); a
  single leg is never enough to start a track;
- tracking: the candidate most consistent with the EKF's prediction (smallest NIS inside the gate),
  pairs before single legs. Re-selecting "closest to the rear" every scan instead
  (`association="closest"`) swaps identity whenever a passer-by's legs come nearer than the
  patient's; the evaluation counts both.

When no candidate fits, the filter only predicts (its covariance grows) and the scan reports "no
patient detected"; before any pair is seen the tracker reports "no patient" rather than guessing.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from conav_drake import platform
from conav_drake.config import check_positive, check_range
from conav_drake.perception.ekf import GaitEkf, GaitEkfConfig
from conav_drake.perception.frames import transform_points
from conav_drake.perception.lidar import REAR_MOUNT

REAR_EDGE_IN_ROBOT = (-platform.BASE_LENGTH_M / 2, 0.0)
# Acquisition pairs at most this many legs (those nearest the rear): the exact pairing is exponential.
ACQUIRE_LEGS = 10


@dataclass(frozen=True)
class PatientTrackerConfig:
    """Leg pairing, acquisition region and association rule."""

    ekf: GaitEkfConfig = field(default_factory=GaitEkfConfig)
    min_leg_score: float = 0.5
    max_leg_separation_m: float = 0.9  # a long stride: legs up to ~0.8 m apart
    min_leg_separation_m: float = 0.08
    # Where a patient holding the handle can stand, in {R}.
    acquire_x_min_m: float = -2.0
    acquire_x_max_m: float = -platform.BASE_LENGTH_M / 2
    acquire_half_width_m: float = 0.8
    association: Literal["track", "closest"] = "track"
    # A lone leg can be half a step from the pelvis; fusing it (with the EKF's single_leg_std_m)
    # bridges scans where one leg hides the other, but lets passers-by's and clutter legs in while
    # the patient is occluded. Off by default: on the validation split it changed no RMSE and
    # added fused non-patient legs during 2 s occlusions (bench/perception.py measures both).
    use_single_legs: bool = False

    def __post_init__(self):
        check_range("min_leg_score", self.min_leg_score, 0.0, 1.0)
        check_positive("max_leg_separation_m", self.max_leg_separation_m)
        check_range("min_leg_separation_m", self.min_leg_separation_m, 0.0, self.max_leg_separation_m)
        check_range("acquire_x_max_m", self.acquire_x_max_m, self.acquire_x_min_m, None)
        check_positive("acquire_half_width_m", self.acquire_half_width_m)


@dataclass(frozen=True)
class PatientEstimate:
    """What the tracker reports after one scan."""

    status: Literal["no patient", "tracking", "coasting"]
    detected: bool  # this scan's detections contained the patient's legs
    position: np.ndarray | None  # (2,) in {R}
    velocity: np.ndarray | None  # (2,) gait velocity, {R} axes
    covariance: np.ndarray | None  # (4, 4)
    legs_used: np.ndarray  # (k, 2) the detections (in {R}) fused this scan, k in {0, 1, 2}

    @property
    def has_patient(self) -> bool:
        return self.status != "no patient"


@functools.lru_cache(maxsize=None)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """np.triu_indices(n, 1), read-only and built once per leg count (it is asked every scan)."""
    i, j = np.triu_indices(n, 1)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def legs_in_robot_frame(positions_lidar: np.ndarray, mount=REAR_MOUNT) -> np.ndarray:
    """Eq. 2: leg positions (n, 2) from the lidar frame {L} into the robot frame {R}."""
    positions_lidar = np.asarray(positions_lidar, dtype=float).reshape(-1, 2)
    return transform_points(np.asarray(mount, dtype=float), positions_lidar)


class PatientTracker:
    """Selects the patient's legs each scan and runs the gait EKF."""

    def __init__(self, config: PatientTrackerConfig | None = None):
        self.config = config or PatientTrackerConfig()
        self.ekf = GaitEkf(self.config.ekf)

    def _candidates(self, legs: np.ndarray):
        """(positions (c, 2), stds (c,), members (c, 2) leg indices, -1 for none); pairs first."""
        n = legs.shape[0]
        i, j = _pairs(n)
        separation = np.linalg.norm(legs[i] - legs[j], axis=1)
        ok = (separation >= self.config.min_leg_separation_m) & (separation <= self.config.max_leg_separation_m)
        pairs = np.stack([i[ok], j[ok]], -1)
        singles = np.stack([np.arange(n), np.full(n, -1)], -1)
        members = np.concatenate([pairs, singles]).astype(int)
        positions = np.concatenate([(legs[pairs[:, 0]] + legs[pairs[:, 1]]) / 2, legs])
        stds = np.concatenate([np.full(len(pairs), self.config.ekf.midpoint_std_m),
                               np.full(n, self.config.ekf.single_leg_std_m)])
        return positions, stds, members, len(pairs)

    def _pair_people(self, legs: np.ndarray) -> list[tuple[int, int]]:
        """Legs grouped into people: the pairing of least total separation (a lone leg costs half
        the largest allowed separation), over the legs nearest the rear (at most ACQUIRE_LEGS)."""
        nearest = np.argsort(np.linalg.norm(legs - np.asarray(REAR_EDGE_IN_ROBOT), axis=1))[:ACQUIRE_LEGS]
        separation = np.linalg.norm(legs[nearest][:, None] - legs[nearest][None], axis=-1)
        allowed = (separation >= self.config.min_leg_separation_m) & (separation <= self.config.max_leg_separation_m)
        lone_cost = self.config.max_leg_separation_m / 2

        @functools.lru_cache(maxsize=None)
        def best(remaining: frozenset) -> tuple[float, tuple]:
            if not remaining:
                return 0.0, ()
            first = min(remaining)
            rest = remaining - {first}
            cost, pairs = best(rest)
            options = [(cost + lone_cost, pairs)]
            for other in rest:
                if allowed[first, other]:
                    cost, pairs = best(rest - {other})
                    options.append((cost + separation[first, other], pairs + ((first, other),)))
            return min(options, key=lambda option: option[0])

        return [(int(nearest[i]), int(nearest[j])) for i, j in best(frozenset(range(nearest.size)))[1]]

    def _acquire(self, legs, positions, members, pair_count):
        """Index of the pair closest to the robot's rear inside the acquisition region, or None.

        Legs are first grouped into people (`_pair_people`): a passer-by's leg next to the
        patient's must not form the "closest pair" with one of them.
        """
        c = self.config
        index = {tuple(sorted(members[k])): k for k in range(pair_count)}
        best, best_distance = None, np.inf
        for i, j in self._pair_people(legs):
            k = index[tuple(sorted((i, j)))]
            x, y = positions[k]
            if c.acquire_x_min_m <= x <= c.acquire_x_max_m and abs(y) <= c.acquire_half_width_m:
                distance = float(np.linalg.norm(positions[k] - np.asarray(REAR_EDGE_IN_ROBOT)))
                if distance < best_distance:
                    best, best_distance = k, distance
        return best

    def _associate(self, positions, stds, pair_count):
        """Index of the gated candidate with the smallest NIS (pairs before singles), or None."""
        gate = self.config.ekf.gate
        groups = [range(pair_count)]
        if self.config.use_single_legs:
            groups.append(range(pair_count, len(positions)))
        for group in groups:
            best, best_nis = None, gate
            for k in group:
                _, _, nis = self.ekf.innovation(positions[k], stds[k])
                if nis <= best_nis:
                    best, best_nis = k, nis
            if best is not None:
                return best
        return None

    def step(self, positions_lidar, scores, dt: float, odometry=(0.0, 0.0, 0.0)) -> PatientEstimate:
        """One scan: detections in {L} (n, 2) with scores (n,), time step and odometry increment."""
        self.ekf.predict(dt, odometry)
        positions_lidar = np.asarray(positions_lidar, dtype=float).reshape(-1, 2)
        scores = np.asarray(scores, dtype=float).reshape(-1)
        keep = (scores >= self.config.min_leg_score) & np.all(np.isfinite(positions_lidar), axis=1)
        legs = legs_in_robot_frame(positions_lidar[keep])
        positions, stds, members, pair_count = self._candidates(legs)

        if self.ekf.initialised and self.config.association == "track":
            chosen = self._associate(positions, stds, pair_count)
        else:
            chosen = self._acquire(legs, positions, members, pair_count)
        if chosen is not None:
            # "closest" is the paper's literal rule: whatever pair is nearest the rear is fused.
            fused = self.ekf.update(positions[chosen], stds[chosen], gated=self.config.association == "track")
            chosen = chosen if fused else None
        legs_used = np.zeros((0, 2)) if chosen is None else legs[[m for m in members[chosen] if m >= 0]]
        if not self.ekf.initialised:
            return PatientEstimate("no patient", False, None, None, None, legs_used)
        return PatientEstimate(
            status="tracking" if chosen is not None else "coasting",
            detected=chosen is not None,
            position=self.ekf.state[:2].copy(),
            velocity=self.ekf.velocity,
            covariance=self.ekf.covariance.copy(),
            legs_used=legs_used,
        )
