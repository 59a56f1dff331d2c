"""Leg detectors: the U-Net segmenter and a classical clustering baseline, one interface.

Both take a batch of scans (B, K) from the rear lidar and return, per scan, leg centres (n, 2) in
the lidar frame {L} with confidence scores (n,). NaN/inf ranges and non-returns are ignored, and an
empty scan yields no detections, so a faulty scan never makes up a leg.

- `UNetLegDetector`: scan -> occupancy image -> U-Net leg probabilities -> peaks (a cell that is the
  maximum of its 5x5 neighbourhood) -> probability-weighted centroid of the 3x3 cells around it.
- `ClassicalLegDetector` (the ROS leg_detector family: Arras et al. 2007, Leigh et al. 2015):
  split the scan into clusters at range jumps, compute geometric features per cluster (points,
  width, linearity, circularity, distance) and score them with a logistic regression fitted on the
  training split (`fit_classical_detector`). The leg centre is the cluster mean pushed back by a
  nominal calf radius along the beam, since the scanner sees only the near side of a leg.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from conav_drake import platform
from conav_drake.config import ConfigError, check_positive, check_range, from_dict, to_dict
from conav_drake.perception.files import read_json
from conav_drake.perception.frames import scan_points
from conav_drake.perception.grid import GridConfig, scans_to_grid
from conav_drake.perception.lidar import LidarModel


@dataclass(frozen=True)
class Detections:
    """Leg detections of one scan, in the lidar frame."""

    positions: np.ndarray  # (n, 2)
    scores: np.ndarray  # (n,)

    @staticmethod
    def empty() -> Detections:
        return Detections(np.zeros((0, 2)), np.zeros(0))

    def above(self, threshold: float) -> Detections:
        keep = self.scores >= threshold
        return Detections(self.positions[keep], self.scores[keep])


def _sanitised(ranges, lidar: LidarModel) -> np.ndarray:
    """(B, K) float ranges with NaN/inf turned into non-returns; B = 1 for a single scan."""
    ranges = np.asarray(ranges, dtype=float)
    if ranges.ndim == 1:
        ranges = ranges[None]
    if ranges.ndim != 2:
        raise ConfigError(f"ranges: must have shape (K,) or (B, K), got {ranges.shape}")
    return np.where(np.isfinite(ranges), ranges, lidar.range_max_m)


class UNetLegDetector:
    """Legs from the U-Net's per-cell probabilities."""

    def __init__(self, model, grid: GridConfig, lidar: LidarModel, min_score: float = 0.05,
                 fold_batch_norm: bool = False):
        import torch

        check_range("min_score", min_score, 0.0, 1.0)
        if not isinstance(fold_batch_norm, bool):
            raise ConfigError(f"fold_batch_norm: must be true or false, got {fold_batch_norm!r}")
        self.fold_batch_norm = fold_batch_norm
        self.model, self.grid, self.lidar, self.min_score = model, grid, lidar, min_score
        self._torch = torch
        self._angles = lidar.angles
        self._centres = grid.cell_centres()
        # Constant per detector: the cell centres padded by one cell (the 3x3 centroid window).
        self._padded_centres = np.pad(self._centres, ((1, 1), (1, 1), (0, 0)), mode="edge")
        self._window = tuple(np.meshgrid(np.arange(3), np.arange(3), indexing="ij"))
        # The network as a flat list of the same aten calls (eval mode): the module tree's Python
        # dispatch costs about as much as the convolutions for one 80x80 scan, the results are identical.
        # Folding batch norm into the convolutions (opt-in here; the Drake diagram's default) saves
        # 15 kernels per scan and changes the logits by ~5e-6 (docs/perception.md).
        from conav_drake.perception.unet import UNet, inference_forward

        if not isinstance(model, UNet):
            self._forward = model
        else:
            self._forward = inference_forward(model, fold_batch_norm)

    @classmethod
    def from_file(cls, path: str | Path, lidar: LidarModel | None = None, min_score: float = 0.05,
                  fold_batch_norm: bool = False) -> UNetLegDetector:
        from conav_drake.perception.unet import load_unet

        model, info = load_unet(path)
        grid = from_dict(GridConfig, info.get("grid"), _path=f"{path}: grid")
        return cls(model, grid, lidar or LidarModel(), min_score, fold_batch_norm)

    def cropped(self, x_extent_m: float, y_extent_m: float) -> UNetLegDetector:
        """The same network run only on the part of the grid nearest the lidar: x in [0, x_extent_m),
        y in [-y_extent_m/2, y_extent_m/2), the cells of the trained grid there (so the patient's legs
        fall in the same cells). The U-Net is fully convolutional, so this is the same detector on an
        image that leaves out far returns; it costs about the crop's share of the cells. Detections
        outside the crop are lost, and the zero padding at the crop's edges changes the
        probabilities next to them (docs/perception.md measures both)."""
        grid = self.grid
        for name, value, full in (("x_extent_m", x_extent_m, grid.x_extent_m), ("y_extent_m", y_extent_m, grid.y_extent_m)):
            check_range(f"crop {name}", value, grid.cell_m, full)
        crop = GridConfig(x_extent_m=x_extent_m, y_extent_m=y_extent_m, cell_m=grid.cell_m)  # whole cells, or ConfigError
        margin = (grid.y_extent_m - y_extent_m) / 2 / grid.cell_m
        if abs(margin - round(margin)) > 1e-6:
            raise ConfigError(f"crop y_extent_m: the grid's {grid.y_extent_m} m less {y_extent_m} m must leave a whole "
                              f"number of {grid.cell_m} m cells on each side")
        depth = getattr(getattr(self.model, "config", None), "depth", 0)
        for name, cells in zip(("x_extent_m", "y_extent_m"), crop.shape):
            if cells % 2**depth:
                raise ConfigError(f"crop {name}: must be a multiple of {2**depth} cells ({2**depth * grid.cell_m:g} m) "
                                  f"for the U-Net's {depth} down-samplings, got {cells} cells")
        return UNetLegDetector(self.model, crop, self.lidar, self.min_score, self.fold_batch_norm)

    def probabilities(self, ranges) -> np.ndarray:
        """(B, rows, cols) leg probabilities of scans (B, K)."""
        ranges = _sanitised(ranges, self.lidar)
        if ranges.shape[1] == 0:
            return np.zeros((ranges.shape[0],) + self.grid.shape, dtype=np.float32)
        images = scans_to_grid(ranges, self._angles, self.grid, self.lidar.range_max_m)
        torch = self._torch
        with torch.inference_mode():
            logits = self._forward(torch.from_numpy(images[:, None]))
            return torch.sigmoid(logits).numpy()

    def detect(self, ranges) -> list[Detections]:
        probabilities = self.probabilities(ranges)
        if not probabilities.any():
            return [Detections.empty() for _ in range(probabilities.shape[0])]
        peaks = (probabilities == _max_filter_5x5(probabilities)) & (probabilities >= self.min_score)
        padded = np.pad(probabilities, ((0, 0), (1, 1), (1, 1)))
        centres = self._padded_centres
        dr, dc = self._window
        results = []
        for scan, peak in enumerate(peaks):
            rows, cols = np.nonzero(peak)
            # 3x3 window around each peak (in padded coordinates the peak is at +1).
            r, c = rows[:, None, None] + dr, cols[:, None, None] + dc
            weight = padded[scan, r, c]
            position = np.sum(weight[..., None] * centres[r, c], axis=(1, 2)) / np.sum(weight, axis=(1, 2))[:, None]
            results.append(Detections(position, probabilities[scan, rows, cols].astype(float)))
        return results


def _max_filter_5x5(images: np.ndarray) -> np.ndarray:
    """(B, H, W) maximum over each cell's 5x5 neighbourhood (cells outside the image ignored): the
    same as torch's max_pool2d(5, stride 1, padding 2), separably in numpy (a max is exact)."""
    padded = np.pad(images, ((0, 0), (2, 2), (2, 2)), constant_values=-np.inf)
    rows = images.shape[1]
    columns = np.maximum.reduce([padded[:, i : i + rows] for i in range(5)])
    cols = images.shape[2]
    return np.maximum.reduce([columns[:, :, j : j + cols] for j in range(5)])


@dataclass(frozen=True)
class ClassicalDetectorConfig:
    """Clustering and the fitted feature classifier of the classical baseline."""

    jump_distance_m: float = 0.08  # consecutive points farther apart than this start a new cluster
    min_points: int = 3
    max_width_m: float = 0.35  # clusters wider than this are walls/furniture, not a calf
    centre_offset_m: float = platform.PATIENT_LEG_RADIUS_M
    # Logistic regression on the standardised features (see `cluster_features`), fitted by
    # fit_classical_detector; all zeros means "not fitted".
    feature_mean: tuple[float, ...] = ()
    feature_scale: tuple[float, ...] = ()
    weights: tuple[float, ...] = ()
    bias: float = 0.0

    def __post_init__(self):
        check_positive("jump_distance_m", self.jump_distance_m)
        check_range("min_points", self.min_points, 1, 1000)
        check_positive("max_width_m", self.max_width_m)
        check_range("centre_offset_m", self.centre_offset_m, 0.0, 0.5)
        if not (len(self.feature_mean) == len(self.feature_scale) == len(self.weights)):
            raise ConfigError("feature_mean, feature_scale, weights: must have the same length")


def cluster_features(points: np.ndarray, config: ClassicalDetectorConfig):
    """Clusters of one scan's valid points (N, 2, in beam order) and their features.

    Returns (centres (C, 2), features (C, F)). Features: point count, width (first to last point),
    linearity (minor/major spread), mean distance of points from their centroid, the sagitta (how
    far the middle of the cluster bulges towards the sensor from its chord, > 0 for a convex leg),
    and distance from the sensor; plus squares of the first five for a curved decision boundary.
    """
    if points.shape[0] == 0:
        return np.zeros((0, 2)), np.zeros((0, 11))
    gaps = np.linalg.norm(np.diff(points, axis=0), axis=1) > config.jump_distance_m
    label = np.concatenate([[0], np.cumsum(gaps)])
    count = np.bincount(label)
    starts = np.concatenate([[0], np.cumsum(count)[:-1]])
    ends = starts + count - 1
    mean = np.stack([np.bincount(label, points[:, i]) / count for i in range(2)], -1)
    centred = points - mean[label]
    cxx = np.bincount(label, centred[:, 0] ** 2) / count
    cyy = np.bincount(label, centred[:, 1] ** 2) / count
    cxy = np.bincount(label, centred[:, 0] * centred[:, 1]) / count
    spread = np.sqrt(np.maximum((cxx - cyy) ** 2 / 4 + cxy**2, 0.0))
    major, minor = (cxx + cyy) / 2 + spread, np.maximum((cxx + cyy) / 2 - spread, 0.0)
    linearity = np.sqrt(minor / np.maximum(major, 1e-12))
    width = np.linalg.norm(points[ends] - points[starts], axis=1)
    mean_radius = np.bincount(label, np.linalg.norm(centred, axis=1)) / count
    middle = points[(starts + ends) // 2]
    chord_mid = (points[starts] + points[ends]) / 2
    sagitta = np.linalg.norm(chord_mid, axis=1) - np.linalg.norm(middle, axis=1)
    distance = np.linalg.norm(mean, axis=1)
    base = np.stack([count.astype(float), width, linearity, mean_radius, sagitta, distance], -1)
    features = np.concatenate([base, base[:, :5] ** 2], -1)
    direction = mean / np.maximum(distance, 1e-9)[:, None]
    centres = mean + config.centre_offset_m * direction
    keep = (count >= config.min_points) & (width <= config.max_width_m)
    return centres[keep], features[keep]


class ClassicalLegDetector:
    """Clusters + geometric features + logistic regression."""

    def __init__(self, config: ClassicalDetectorConfig, grid: GridConfig, lidar: LidarModel):
        if not config.weights:
            raise ConfigError("classical detector: weights are empty; fit it with fit_classical_detector first")
        self.config, self.grid, self.lidar = config, grid, lidar
        self._angles = lidar.angles
        self._mean = np.asarray(config.feature_mean)
        self._scale = np.asarray(config.feature_scale)
        self._weights = np.asarray(config.weights)

    @classmethod
    def from_file(cls, path: str | Path, lidar: LidarModel | None = None) -> ClassicalLegDetector:
        info = read_json(path, "classical detector file")
        config = from_dict(ClassicalDetectorConfig, info.get("detector"), _path=f"{path}: detector")
        grid = from_dict(GridConfig, info.get("grid"), _path=f"{path}: grid")
        return cls(config, grid, lidar or LidarModel())

    def save(self, path: str | Path, metadata: dict) -> None:
        Path(path).write_text(json.dumps({"detector": to_dict(self.config), "grid": to_dict(self.grid), **metadata},
                                         indent=2) + "\n")

    def scan_clusters(self, scan: np.ndarray):
        """Cluster centres and features of one sanitised scan, inside the grid's region."""
        if scan.size == 0:
            return np.zeros((0, 2)), np.zeros((0, 11))
        points, valid = scan_points(scan, self._angles, self.lidar.range_max_m)
        _, _, inside = self.grid.cell_of(points)
        return cluster_features(points[valid & inside], self.config)

    def detect(self, ranges) -> list[Detections]:
        results = []
        for scan in _sanitised(ranges, self.lidar):
            centres, features = self.scan_clusters(scan)
            if centres.shape[0] == 0:
                results.append(Detections.empty())
                continue
            logit = ((features - self._mean) / self._scale) @ self._weights + self.config.bias
            _, _, inside = self.grid.cell_of(centres)
            results.append(Detections(centres[inside], 1.0 / (1.0 + np.exp(-logit[inside]))))
        return results


def fit_classical_detector(
    ranges: np.ndarray,
    legs_lidar: np.ndarray,
    visible: np.ndarray,
    grid: GridConfig,
    lidar: LidarModel,
    config: ClassicalDetectorConfig | None = None,
    match_distance_m: float = 0.15,
    iterations: int = 500,
) -> ClassicalLegDetector:
    """Fits the classical detector's logistic regression on labelled scans (N, K).

    A cluster is a positive example when its estimated centre lies within match_distance_m of a
    visible leg. Plain full-batch gradient descent with a little L2; positives are re-weighted to
    balance the classes.
    """
    config = config or ClassicalDetectorConfig()
    probe = ClassicalLegDetector(
        from_dict(ClassicalDetectorConfig, {**to_dict(config), "feature_mean": [0.0], "feature_scale": [1.0], "weights": [0.0]}),
        grid, lidar)
    all_features, all_labels = [], []
    for scan, legs, seen in zip(_sanitised(ranges, lidar), legs_lidar, visible):
        centres, features = probe.scan_clusters(scan)
        if centres.shape[0] == 0:
            continue
        truth = legs[seen]
        if truth.shape[0]:
            nearest = np.min(np.linalg.norm(centres[:, None] - truth[None], axis=-1), axis=1)
            all_labels.append(nearest <= match_distance_m)
        else:
            all_labels.append(np.zeros(centres.shape[0], dtype=bool))
        all_features.append(features)
    if not all_features:
        raise ConfigError("fit_classical_detector: the scans contain no clusters to learn from")
    x = np.concatenate(all_features)
    y = np.concatenate(all_labels).astype(float)
    mean, scale = x.mean(0), x.std(0) + 1e-9
    z = (x - mean) / scale
    positive_weight = (y.size - y.sum()) / max(y.sum(), 1.0)
    sample_weight = np.where(y > 0, positive_weight, 1.0)
    sample_weight /= sample_weight.mean()
    w, b = np.zeros(z.shape[1]), 0.0
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-(z @ w + b)))
        error = sample_weight * (p - y)
        w -= 0.5 * (z.T @ error / y.size + 1e-3 * w)
        b -= 0.5 * error.mean()
    fitted = from_dict(ClassicalDetectorConfig, {**to_dict(config), "feature_mean": mean.tolist(),
                                                 "feature_scale": scale.tolist(), "weights": w.tolist(), "bias": float(b)})
    return ClassicalLegDetector(fitted, grid, lidar)
