"""Reading the `patient_estimate` port (hands x, y, vx, vy) the same way in every system."""

from __future__ import annotations

import numpy as np


def patient_position(estimate: np.ndarray) -> np.ndarray | None:
    """The estimated hands position, or None when there is no estimate (a NaN position, as the
    GaitEkf writes before it has a track). A position with one NaN coordinate, an infinite one or
    a non-finite velocity beside a known position is a fault upstream, not "no estimate": it is
    rejected instead of silently dropping the contact constraint."""
    estimate = np.asarray(estimate, dtype=float)
    if np.all(np.isnan(estimate[:2])):
        return None
    if not np.all(np.isfinite(estimate)):
        raise ValueError(f"patient_estimate: must be finite, or NaN in both position entries for no estimate; "
                         f"got {estimate.tolist()}")
    return estimate[:2]
