"""LegDetector: legs in the rear scan (paper Sec. 4.1), a thin wrapper over conav_drake.perception.

Each scan it runs the shipped U-Net detector (or the classical clustering baseline) on the rear
lidar's ranges and holds the detections, padded to a fixed number of slots. The U-Net can run on
the part of its grid where the patient can be (`crop_m`) with batch norm folded into its
convolutions (`fold_batch_norm`): the diagram's defaults, 2.5x cheaper (docs/diagram.md).

Ports
- input  `ranges` (K,): the rear lidar scan
- output `detections` (3 M,): per slot x, y (in the lidar frame {L}) and score; unused slots NaN
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from conav_drake.perception.lidar import LidarModel
from conav_drake.systems.timing import timed

MODELS_DIR = Path(__file__).resolve().parent.parent.parent / "models" / "perception"
DETECTORS = ("unet", "classical")


def load_detector(kind: str, lidar: LidarModel, crop_m: tuple[float, float] | None = None, fold_batch_norm: bool = False):
    """The shipped detector of a kind: the U-Net or the classical baseline. For the U-Net, `crop_m`
    (x, y extents in m) runs it on that part of its grid only and `fold_batch_norm` folds its batch
    norms into the convolutions (UNetLegDetector.cropped, inference_forward(fold_batch_norm=True))."""
    from conav_drake.perception.detectors import ClassicalLegDetector, UNetLegDetector

    if kind == "unet":
        detector = UNetLegDetector.from_file(MODELS_DIR / "unet_legs.safetensors", lidar, fold_batch_norm=fold_batch_norm)
        return detector if crop_m is None else detector.cropped(*crop_m)
    if kind == "classical":
        return ClassicalLegDetector.from_file(MODELS_DIR / "classical_legs.json", lidar)
    raise ValueError(f"detector: must be one of {list(DETECTORS)}, got {kind!r}")


class LegDetector(LeafSystem):
    def __init__(self, lidar: LidarModel, period_s: float, offset_s: float = 0.0, detector: str = "unet", max_legs: int = 16,
                 crop_m: tuple[float, float] | None = None, fold_batch_norm: bool = False):
        super().__init__()
        if period_s <= 0:
            raise ValueError(f"period_s: must be > 0, got {period_s}")
        self._detector = load_detector(detector, lidar, crop_m, fold_batch_norm)
        self._max_legs = max_legs
        self._ranges_input = self.DeclareVectorInputPort("ranges", len(lidar.angles))
        self._detections = self.DeclareDiscreteState(np.full(3 * max_legs, np.nan))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, offset_s, self._tick)
        self.DeclareForcedUnrestrictedUpdateEvent(self._tick)  # ExecuteForcedEvents: detect now
        self.DeclareStateOutputPort("detections", self._detections)

    @property
    def max_legs(self) -> int:
        return self._max_legs

    @timed
    def _tick(self, context, state) -> None:
        (found,) = self._detector.detect(self._ranges_input.Eval(context)[None])
        order = np.argsort(-found.scores)[: self._max_legs]  # the most confident first
        slots = np.full((self._max_legs, 3), np.nan)
        slots[: len(order), :2] = found.positions[order]
        slots[: len(order), 2] = found.scores[order]
        state.get_mutable_discrete_state(self._detections).set_value(slots.ravel())
