"""Plots of simulation results (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from conav_drake import platform  # noqa: E402


def plot_walk(result: dict, path: Path) -> None:
    """Top-down trajectories and the handle-to-hands distance over time."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7), gridspec_kw={"height_ratios": [2, 1]})
    top.plot(*result["commanded"].T, "k--", lw=1, label="commanded base path")
    top.plot(*result["base"][:, :2].T, label="base {R}")
    top.plot(*result["handle"].T, label="handle")
    top.plot(*result["hands"].T, ":", label="patient hands")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.legend(loc="best", fontsize=8)
    top.set_title("Co-navigation plant, top view")
    bottom.plot(result["times"], result["contact_distance"], label="handle to hands")
    bottom.axhline(platform.CONTACT_DISTANCE_M, color="r", ls="--", lw=1, label="contact limit 0.25 m")
    bottom.set_xlabel("t [s]")
    bottom.set_ylabel("distance [m]")
    bottom.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
