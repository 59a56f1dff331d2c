"""Scan to occupancy-grid image (paper Fig. 3a): a binary image of the returns in the lidar frame.

The grid covers a rectangle in front of the (rear) lidar, i.e. behind the robot where the patient
walks: x in [0, x_extent_m) along the centre beam, y in [-y_extent_m/2, y_extent_m/2). Row i holds
x in [i*cell, (i+1)*cell), column j holds y from the left edge; a cell is 1 when a return lands in it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from conav_drake.config import ConfigError, check_positive
from conav_drake.perception.frames import scan_points


@dataclass(frozen=True)
class GridConfig:
    """Extent and resolution of the occupancy-grid image."""

    x_extent_m: float = 3.2
    y_extent_m: float = 3.2
    cell_m: float = 0.04

    def __post_init__(self):
        check_positive("x_extent_m", self.x_extent_m)
        check_positive("y_extent_m", self.y_extent_m)
        check_positive("cell_m", self.cell_m)
        for name in ("x_extent_m", "y_extent_m"):
            cells = getattr(self, name) / self.cell_m
            if abs(cells - round(cells)) > 1e-6:
                raise ConfigError(f"{name}: must be a whole number of cells of cell_m={self.cell_m}, got {cells:.3f}")

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) = (cells along x, cells along y)."""
        return round(self.x_extent_m / self.cell_m), round(self.y_extent_m / self.cell_m)

    def cell_of(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row and column of points (..., 2) in {L}, and whether each lies inside the grid."""
        points = np.asarray(points, dtype=float)
        rows, cols = self.shape
        row = np.floor(points[..., 0] / self.cell_m).astype(np.int64)
        col = np.floor((points[..., 1] + self.y_extent_m / 2) / self.cell_m).astype(np.int64)
        inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        return row, col, inside

    def cell_centres(self) -> np.ndarray:
        """(rows, cols, 2) centre of every cell in {L}."""
        rows, cols = self.shape
        x = (np.arange(rows) + 0.5) * self.cell_m
        y = (np.arange(cols) + 0.5) * self.cell_m - self.y_extent_m / 2
        return np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1)


def scans_to_grid(ranges, angles, config: GridConfig, max_range: float) -> np.ndarray:
    """(B, rows, cols) float32 occupancy images of scans (B, K); NaN/inf/no-return beams are skipped."""
    ranges = np.asarray(ranges, dtype=float)
    if ranges.ndim != 2:
        raise ConfigError(f"ranges: must have shape (B, K), got {ranges.shape}")
    batch = ranges.shape[0]
    rows, cols = config.shape
    grid = np.zeros((batch, rows, cols), dtype=np.float32)
    if ranges.shape[1] == 0:  # an empty scan message: nothing is occupied
        return grid
    if ranges.shape[1] != np.shape(angles)[-1]:
        raise ConfigError(f"ranges: {ranges.shape[1]} beams but {np.shape(angles)[-1]} beam angles")
    points, valid = scan_points(ranges, angles, max_range)
    row, col, inside = config.cell_of(points)
    keep = valid & inside
    episode = np.broadcast_to(np.arange(batch)[:, None], ranges.shape)
    grid[episode[keep], row[keep], col[keep]] = 1.0
    return grid
