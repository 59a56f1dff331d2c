"""Plots of simulation results (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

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


def plot_episode(result: dict, path: Path, title: str = "") -> None:
    """Top view of a Drake co-navigation episode, d_pr over time and the critic's value."""
    from conav_drake.world.world import rotate

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    logs = result["logs"]
    world = result["built"].world
    fig = plt.figure(figsize=(11, 6))
    top = fig.add_subplot(1, 2, 1)
    if world.layout.has_obstacles:
        for vertices, count in zip(world.polygons.vertices[0], world.polygons.vertex_count[0]):
            if count:
                closed = vertices[:count] if count == 2 else np.vstack([vertices[:count], vertices[:1]])
                top.plot(*closed.T, color="0.4", lw=2 if count == 2 else 1)
    humans = logs["human_states"].data().T.reshape(len(logs["human_states"].sample_times()), -1, 4)
    present = world.human_present[0]
    for i in np.flatnonzero(present):
        top.plot(humans[:, i, 0], humans[:, i, 1], color="tab:green", lw=0.8, alpha=0.6)
        top.add_patch(plt.Circle(humans[-1, i, :2], world.human_radius[0, i], color="tab:green", alpha=0.3))
    robot = logs["robot_state"].data().T
    top.plot(robot[:, 0], robot[:, 1], color="tab:blue", lw=2, label="robot")
    top.add_patch(plt.Circle(robot[-1, :2], world.config.robot.radius_m, color="tab:blue", alpha=0.25))
    true = logs["true_patient"].data().T
    top.plot(true[:, 0], true[:, 1], color="tab:orange", lw=1.5, label="patient hands (true)")
    estimate = logs["patient_estimate"].data().T
    top.plot(estimate[:, 0], estimate[:, 1], ":", color="tab:red", lw=1.5, label="patient (estimate)")
    top.plot(*world.robot_goal[0], "k*", ms=14, label="goal")
    top.plot(*robot[0, :2], "ko", ms=6, label="start")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.legend(loc="best", fontsize=7)
    top.set_title(title or f"outcome: {result['metrics']['outcome']}")

    times = logs["robot_state"].sample_times()
    heading = np.full(len(times), float(world.robot_heading[0]))
    handle = robot[:, :2] + rotate(heading, np.asarray(platform.HANDLE_IN_BASE[:2]))
    distance = fig.add_subplot(2, 2, 2)
    n = min(len(handle), len(true))
    distance.plot(times[:n], np.linalg.norm(handle[:n] - true[:n, :2], axis=1), label="true d_pr")
    m = min(len(handle), len(estimate))
    distance.plot(times[:m], np.linalg.norm(handle[:m] - estimate[:m, :2], axis=1), ":", label="estimated d_pr")
    distance.axhline(platform.CONTACT_DISTANCE_M, color="r", ls="--", lw=1, label="contact limit")
    distance.set_ylabel("handle to patient [m]")
    distance.legend(loc="best", fontsize=7)
    value = fig.add_subplot(2, 2, 4, sharex=distance)
    value.plot(logs["value"].sample_times(), logs["value"].data()[0], color="tab:purple")
    value.axhline(0.0, color="0.5", lw=0.8)
    value.set_xlabel("t [s]")
    value.set_ylabel("critic value V(s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
