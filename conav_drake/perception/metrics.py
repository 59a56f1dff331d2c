"""Detection and filter-consistency metrics.

Detection AP follows the protocol DR-SPAAM (Jia et al. 2020) reports: per scan, detections above a
score threshold are matched one-to-one to ground-truth legs by the Hungarian algorithm on
Euclidean distance, a match counting only within the association radius (0.3 m or 0.5 m). Sweeping
the threshold over the detections' scores gives the precision-recall curve; AP is the area under
its monotone (interpolated) envelope.

NEES/NIS are checked against two-sided 95% chi-square bounds for the average over N independent
runs (Bar-Shalom, Li & Kirubarajan, "Estimation with Applications to Tracking and Navigation",
Sec. 5.4): average NEES of an n-dimensional state lies in chi2(N n)^-1(0.025, 0.975) / N.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2


def match_count(predicted: np.ndarray, truth: np.ndarray, radius: float) -> int:
    """True positives of a one-to-one Hungarian matching within `radius` (both (n, 2))."""
    if predicted.shape[0] == 0 or truth.shape[0] == 0:
        return 0
    distance = np.linalg.norm(predicted[:, None] - truth[None], axis=-1)
    # Pairs beyond the radius may not match: give them a cost no within-radius set can beat.
    cost = np.where(distance <= radius, distance, 1e6)
    rows, cols = linear_sum_assignment(cost)
    return int(np.sum(distance[rows, cols] <= radius))


def precision_recall(detections, truths, radius: float, thresholds: np.ndarray):
    """Precision and recall (len(thresholds),) over all scans.

    detections: per scan (positions (n, 2), scores (n,)); truths: per scan (m, 2).
    """
    true_positive = np.zeros(thresholds.size)
    predicted = np.zeros(thresholds.size)
    total_truth = sum(t.shape[0] for t in truths)
    for (positions, scores), truth in zip(detections, truths, strict=True):
        for i, threshold in enumerate(thresholds):
            keep = scores >= threshold
            count = int(keep.sum())
            if count == 0:
                break  # thresholds ascend: no higher one keeps anything either
            predicted[i] += count
            true_positive[i] += match_count(positions[keep], truth, radius)
    precision = np.where(predicted > 0, true_positive / np.maximum(predicted, 1), 1.0)
    recall = true_positive / max(total_truth, 1)
    return precision, recall


def average_precision(detections, truths, radius: float, levels: int = 40) -> float:
    """AP at the association radius; the score thresholds are `levels` quantiles of all detection
    scores (each is a Hungarian matching of every scan), which reads slightly lower than AP at
    every distinct score (0.003-0.008 on random sets: docs/perception.md)."""
    scores = np.concatenate([s for _, s in detections]) if detections else np.zeros(0)
    if scores.size == 0 or sum(t.shape[0] for t in truths) == 0:
        return 0.0
    thresholds = np.unique(np.quantile(scores, np.linspace(0.0, 1.0, levels)))
    precision, recall = precision_recall(detections, truths, radius, thresholds)
    order = np.argsort(recall)
    recall, precision = recall[order], precision[order]
    # Monotone envelope: precision at recall r is the best precision at any recall >= r.
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    recall = np.concatenate([[0.0], recall])
    return float(np.sum(np.diff(recall) * envelope))


def chi_square_bounds(dimension: int, runs: int, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided bounds of the average of `runs` chi-square(dimension) variables."""
    tail = (1.0 - probability) / 2
    return (float(chi2.ppf(tail, dimension * runs) / runs), float(chi2.ppf(1.0 - tail, dimension * runs) / runs))


def normalised_error_squared(error: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """e^T P^-1 e for errors (..., n) and covariances (..., n, n) (NEES, or NIS with innovations)."""
    return np.einsum("...i,...i->...", error, np.linalg.solve(covariance, error[..., None])[..., 0])
