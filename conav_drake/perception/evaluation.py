"""Evaluation of the perception chain on a fixed held-out synthetic test set (`conav perception-eval`).

The test set is `simulate_episodes(scene, episodes, steps, seed=TEST_SEED)`: a seed no training
or validation split uses. Measured:

- detection AP at 0.3 m and 0.5 m (Hungarian matching, metrics.average_precision) of the U-Net and
  the classical baseline on the same scans; ground truth is every visible leg inside the grid;
- per-scan CPU time of each detector: one scan at a time, one thread, process time;
- the tracker + EKF fed by U-Net detections and noisy odometry: patient-position and gait-velocity
  RMSE in {R} against the pelvis truth, NEES (4-D state) and NIS (2-D innovation) averaged over the
  episodes at each scan, with their 95% chi-square bounds, the share of scans whose average lies
  inside them; identity switches (changes of whose legs were fused: an excursion onto a
  passer-by's legs and back counts two) and scans that fused non-patient legs, for the
  identity-keeping tracker and for the paper's literal "closest pair to the rear" rule;
- faults (`fault_metrics`): faulty scans and a 2 s full occlusion of the patient.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from conav_drake.config import ConfigError, check_range
from conav_drake.perception.detectors import Detections
from conav_drake.perception.frames import compose, inverse_pose, transform_points
from conav_drake.perception.metrics import average_precision, chi_square_bounds, normalised_error_squared
from conav_drake.perception.patient import PatientTracker, PatientTrackerConfig
from conav_drake.perception.synthetic import Episodes, SceneConfig, simulate_episodes
from conav_drake.perception.training import TEST_SEED

# A used detection belongs to the person whose true leg is nearest, if within this distance.
IDENTITY_RADIUS_M = 0.25
CLUTTER = -1


@dataclass(frozen=True)
class EvalConfig:
    """Size of the held-out test set and of the measurements."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    tracker: PatientTrackerConfig = field(default_factory=PatientTrackerConfig)
    episodes: int = 40
    steps: int = 200  # 20 s at 10 Hz
    detection_stride: int = 2  # AP on every 2nd scan (neighbouring scans are near duplicates)
    timing_scans: int = 200
    warmup_s: float = 1.0  # scans after a track starts that RMSE/NEES skip (the filter converging)
    odometry_noise_std: tuple[float, float, float] = (0.005, 0.005, 0.005)
    occlusion_episodes: int = 10
    occlusion_start_s: float = 5.0
    occlusion_duration_s: float = 2.0
    # The U-Net as the Drake diagram runs it (UNetLegDetector.cropped / fold_batch_norm): null
    # crop = the whole grid. With a crop the figures also give both detectors' AP on the legs
    # inside it ("unet_in_crop"; "unet_whole_grid_in_crop": the detector as given, uncropped and
    # unfolded), where the two do the same job.
    unet_crop_x_m: Optional[float] = None
    unet_crop_y_m: Optional[float] = None
    unet_fold_batch_norm: bool = False

    def __post_init__(self):
        if (self.unet_crop_x_m is None) != (self.unet_crop_y_m is None):
            raise ConfigError("unet_crop_x_m, unet_crop_y_m: give both or neither")
        check_range("episodes", self.episodes, 1, None)
        check_range("steps", self.steps, 2, None)
        check_range("detection_stride", self.detection_stride, 1, None)
        check_range("timing_scans", self.timing_scans, 1, None)
        check_range("warmup_s", self.warmup_s, 0.0, None)
        check_range("occlusion_episodes", self.occlusion_episodes, 1, None)
        check_range("occlusion_start_s", self.occlusion_start_s, 1.0, None)
        check_range("occlusion_duration_s", self.occlusion_duration_s, 0.1, None)
        for axis, std in zip(("x", "y", "yaw"), self.odometry_noise_std):
            check_range(f"odometry_noise_std ({axis})", std, 0.0, 1.0)


def ground_truth_legs(episodes: Episodes) -> list[np.ndarray]:
    """Per scan (B*T), the visible legs inside the grid, in {L}."""
    grid = episodes.config.grid
    legs = episodes.legs_lidar.reshape(-1, episodes.legs_lidar.shape[2], 2)
    visible = episodes.leg_visible.reshape(-1, legs.shape[1])
    _, _, inside = grid.cell_of(legs)
    return [leg[seen] for leg, seen in zip(legs, visible & inside)]


def detect_all(detector, ranges: np.ndarray, batch: int = 256) -> list[Detections]:
    results = []
    for start in range(0, ranges.shape[0], batch):
        results.extend(detector.detect(ranges[start:start + batch]))
    return results


def cpu_ms_per_scan(detector, ranges: np.ndarray) -> float:
    """Mean CPU (process) time of one detector call on one scan, in ms."""
    detector.detect(ranges[:1])  # warm-up (allocations, first-call overheads)
    start = time.process_time()
    for scan in ranges:
        detector.detect(scan[None])
    return 1e3 * (time.process_time() - start) / ranges.shape[0]


def detection_metrics(detections: list[Detections], truths: list[np.ndarray]) -> dict:
    pairs = [(d.positions, d.scores) for d in detections]
    return {"ap_0.3": round(average_precision(pairs, truths, 0.3), 4), "ap_0.5": round(average_precision(pairs, truths, 0.5), 4)}


@dataclass
class TrackLog:
    """Per episode and scan: tracker outputs and who the fused legs belonged to."""

    tracked: np.ndarray  # (B, T) a track existed
    position: np.ndarray  # (B, T, 2)
    velocity: np.ndarray  # (B, T, 2)
    covariance: np.ndarray  # (B, T, 4, 4)
    nis: np.ndarray  # (B, T), NaN without an update
    identity: np.ndarray  # (B, T) person index of the fused legs, CLUTTER, or -2 for none
    since_start: np.ndarray  # (B, T) seconds since the current track began


def run_tracker(episodes: Episodes, detections: list[Detections], config: PatientTrackerConfig,
                odometry_noise_std, seed: int) -> TrackLog:
    """Runs one tracker per episode over its scans (dt and noisy odometry from the robot poses)."""
    batch, steps = episodes.ranges.shape[:2]
    dt = episodes.config.dt_s
    rng = np.random.default_rng(seed)
    log = TrackLog(
        tracked=np.zeros((batch, steps), dtype=bool),
        position=np.full((batch, steps, 2), np.nan),
        velocity=np.full((batch, steps, 2), np.nan),
        covariance=np.full((batch, steps, 4, 4), np.nan),
        nis=np.full((batch, steps), np.nan),
        identity=np.full((batch, steps), -2),
        since_start=np.zeros((batch, steps)),
    )
    legs_robot = transform_points(inverse_pose(episodes.robot_pose)[:, :, None, :], episodes.legs_world[..., None, :])[..., 0, :]
    increments = compose(inverse_pose(episodes.robot_pose[:, :-1]), episodes.robot_pose[:, 1:])
    for b in range(batch):
        tracker = PatientTracker(config)
        started = None
        for t in range(steps):
            odometry = np.zeros(3) if t == 0 else increments[b, t - 1] + rng.normal(0.0, odometry_noise_std)
            tracks_before = tracker.ekf.tracks_started
            found = detections[b * steps + t]
            estimate = tracker.step(found.positions, found.scores, dt, odometry)
            if not estimate.has_patient:
                started = None
                continue
            # A new track, also one acquired in the scan that dropped a coasting one: its warm-up restarts.
            if started is None or tracker.ekf.tracks_started != tracks_before:
                started = t
            log.tracked[b, t] = True
            log.position[b, t], log.velocity[b, t] = estimate.position, estimate.velocity
            log.covariance[b, t] = estimate.covariance
            log.since_start[b, t] = (t - started) * dt
            if estimate.detected:
                log.nis[b, t] = np.nan if tracker.ekf.last_nis is None else tracker.ekf.last_nis
                truth = legs_robot[b, t][episodes.leg_exists[b]]
                owner = episodes.leg_person[episodes.leg_exists[b]]
                distance = np.linalg.norm(estimate.legs_used[:, None] - truth[None], axis=-1)
                nearest = np.argmin(distance, axis=1)
                people = np.where(distance[np.arange(len(nearest)), nearest] <= IDENTITY_RADIUS_M, owner[nearest], CLUTTER)
                # The identity of a pair is the patient only if both legs are the patient's.
                log.identity[b, t] = 0 if np.all(people == 0) else int(people[people != 0][0])
    return log


def identity_switches(identity: np.ndarray) -> int:
    """Changes of the fused identity along each episode (scans without an update skipped)."""
    switches = 0
    for row in identity:
        seen = row[row != -2]
        switches += int(np.sum(seen[1:] != seen[:-1]))
    return switches


def track_metrics(episodes: Episodes, log: TrackLog, warmup_s: float) -> dict:
    truth_position = episodes.patient_position_in_robot
    truth_velocity = episodes.patient_velocity_in_robot
    use = log.tracked & (log.since_start >= warmup_s)
    position_error = log.position - truth_position
    velocity_error = log.velocity - truth_velocity
    state_error = np.concatenate([position_error, velocity_error], -1)
    nees = np.full(use.shape, np.nan)
    nees[use] = normalised_error_squared(state_error[use], log.covariance[use])
    runs = episodes.ranges.shape[0]
    # Per-scan averages over the episodes that are tracked at that scan (all of them, normally).
    full = use.all(axis=0)
    nees_average = nees[:, full].mean(axis=0)
    low, high = chi_square_bounds(4, runs)
    nis = np.where(use, log.nis, np.nan)
    nis_full = ~np.isnan(nis).any(axis=0)
    nis_average = nis[:, nis_full].mean(axis=0)
    nis_low, nis_high = chi_square_bounds(2, runs)
    return {
        "velocity_rmse_mps": round(float(np.sqrt(np.mean(np.sum(velocity_error[use] ** 2, -1)))), 4),
        "position_rmse_m": round(float(np.sqrt(np.mean(np.sum(position_error[use] ** 2, -1)))), 4),
        "nees_mean": round(float(np.nanmean(nees)), 3),
        "nees_bounds": [round(low, 3), round(high, 3)],
        "nees_fraction_inside": round(float(np.mean((nees_average >= low) & (nees_average <= high))), 3)
        if nees_average.size else 0.0,
        "nis_mean": round(float(np.nanmean(nis)), 3),
        "nis_bounds": [round(nis_low, 3), round(nis_high, 3)],
        "nis_fraction_inside": round(float(np.mean((nis_average >= nis_low) & (nis_average <= nis_high))), 3)
        if nis_average.size else 0.0,
        "tracked_fraction": round(float(log.tracked.mean()), 4),
        "scans_used": int(use.sum()),
    }


def fault_metrics(config: EvalConfig, unet_detector, classical_detector) -> dict:
    """Faulty scans (empty, NaN, inf, all dropout) and a 2 s full occlusion of the patient.

    The occlusion runs on `occlusion_episodes` episodes of their own seed, hiding the patient's legs
    from t = occlusion_start_s for occlusion_duration_s. Reported: detections invented on faulty
    scans, whether tracks survived, how many scans fused something while the patient was hidden
    (an invented patient), the growth of the position covariance over the occlusion, the position
    error when it ends, and the share of episodes that fuse the patient again within 1 s after.
    """
    lidar = config.scene.lidar
    beams = lidar.angles.size
    faulty = {
        "empty": np.zeros((1, 0)),
        "nan": np.full((1, beams), np.nan),
        "inf": np.full((1, beams), np.inf),
        "all_dropout": np.full((1, beams), lidar.range_max_m),
    }
    invented = {f"{name}_scan_detections": int(sum(d.positions.shape[0] for det in (unet_detector, classical_detector)
                                                  for d in det.detect(scan)))
                for name, scan in faulty.items()}
    dt = config.scene.dt_s
    start = round(config.occlusion_start_s / dt)
    stop = start + round(config.occlusion_duration_s / dt)
    steps = stop + round(3.0 / dt)
    hidden = np.zeros((config.occlusion_episodes, steps), dtype=bool)
    hidden[:, start:stop] = True
    episodes = simulate_episodes(config.scene, config.occlusion_episodes, steps, seed=TEST_SEED + 1, patient_hidden=hidden)
    detections = detect_all(unet_detector, episodes.ranges.reshape(-1, episodes.ranges.shape[-1]))
    log = run_tracker(episodes, detections, config.tracker, config.odometry_noise_std, seed=TEST_SEED + 1)
    trace = np.trace(log.covariance[:, :, :2, :2], axis1=-2, axis2=-1)
    error = np.linalg.norm(log.position[:, stop - 1] - episodes.patient_position_in_robot[:, stop - 1], axis=-1)
    after = log.identity[:, stop:stop + round(1.0 / dt)]
    return {
        **invented,
        "occlusion_s": config.occlusion_duration_s,
        "occlusion_episodes": config.occlusion_episodes,
        "tracks_kept_through_occlusion": round(float(np.mean(log.tracked[:, start:stop].all(axis=1))), 3),
        "scans_fused_while_hidden": int(np.sum(log.identity[:, start:stop] != -2)),
        "position_covariance_growth": round(float(np.nanmedian(trace[:, stop - 1] / trace[:, start - 1])), 2),
        "position_error_at_end_m": round(float(np.nanmedian(error)), 3),
        "reacquired_within_1s": round(float(np.mean(np.any(after == 0, axis=1))), 3),
    }


def evaluate(config: EvalConfig, unet_detector, classical_detector, progress=None):
    """All figures as a dict (the JSON of `conav perception-eval`), plus data for the plot."""
    def tick(message):  # one progress step per stage
        if progress is not None:
            progress.set_description(message)
            progress.update(1)

    started = time.time()
    original = whole_grid = unet_detector
    if config.unet_fold_batch_norm:
        whole_grid = type(unet_detector)(unet_detector.model, unet_detector.grid, unet_detector.lidar,
                                         unet_detector.min_score, fold_batch_norm=True)
    if config.unet_crop_x_m is not None:
        unet_detector = whole_grid.cropped(config.unet_crop_x_m, config.unet_crop_y_m)
    else:
        unet_detector = whole_grid
    episodes = simulate_episodes(config.scene, config.episodes, config.steps, seed=TEST_SEED)
    ranges = episodes.ranges.reshape(-1, episodes.ranges.shape[-1])
    truths = ground_truth_legs(episodes)
    tick("U-Net detections")
    unet_detections = detect_all(unet_detector, ranges)
    tick("classical detections")
    classical_detections = detect_all(classical_detector, ranges)
    picked = np.arange(0, ranges.shape[0], config.detection_stride)
    tick("average precision")
    results = {
        "unet": detection_metrics([unet_detections[i] for i in picked], [truths[i] for i in picked]),
        "classical": detection_metrics([classical_detections[i] for i in picked], [truths[i] for i in picked]),
    }
    if config.unet_crop_x_m is not None:
        # Both on the legs inside the crop (where the cropped U-Net looks): same task, same truths.
        crop = unet_detector.grid
        in_crop = [t[crop.cell_of(t)[2]] for t in truths]

        def inside(found: Detections) -> Detections:
            keep = crop.cell_of(found.positions)[2]
            return Detections(found.positions[keep], found.scores[keep])

        whole_detections = detect_all(original, ranges[picked])
        results["unet_in_crop"] = detection_metrics([unet_detections[i] for i in picked], [in_crop[i] for i in picked])
        results["unet_whole_grid_in_crop"] = detection_metrics([inside(d) for d in whole_detections],
                                                               [in_crop[i] for i in picked])
        results["unet_in_crop"]["ground_truth_legs"] = int(sum(in_crop[i].shape[0] for i in picked))
    tick("CPU time per scan")
    timing = ranges[np.linspace(0, ranges.shape[0] - 1, config.timing_scans).astype(int)]
    results["unet"]["ms_per_scan"] = round(cpu_ms_per_scan(unet_detector, timing), 3)
    results["classical"]["ms_per_scan"] = round(cpu_ms_per_scan(classical_detector, timing), 3)
    tick("tracking")
    log = run_tracker(episodes, unet_detections, config.tracker, config.odometry_noise_std, seed=TEST_SEED)
    results["ekf"] = track_metrics(episodes, log, config.warmup_s)
    results["ekf"]["identity_switches"] = identity_switches(log.identity)
    results["ekf"]["scans_fused_not_patient"] = int(np.sum((log.identity != 0) & (log.identity != -2)))
    closest = dataclasses.replace(config.tracker, association="closest")
    closest_log = run_tracker(episodes, unet_detections, closest, config.odometry_noise_std, seed=TEST_SEED)
    results["ekf"]["identity_switches_closest_rule"] = identity_switches(closest_log.identity)
    results["ekf"]["scans_fused_not_patient_closest_rule"] = int(
        np.sum((closest_log.identity != 0) & (closest_log.identity != -2)))
    results["ekf"]["velocity_rmse_mps_closest_rule"] = track_metrics(episodes, closest_log, config.warmup_s)["velocity_rmse_mps"]
    tick("faults")
    results["faults"] = fault_metrics(config, unet_detector, classical_detector)
    results["test_set"] = {
        "seed": TEST_SEED,
        "episodes": config.episodes,
        "scans": int(ranges.shape[0]),
        "scans_for_ap": int(picked.size),
        "ground_truth_legs_for_ap": int(sum(truths[i].shape[0] for i in picked)),
        "scan_rate_hz": round(1.0 / config.scene.dt_s, 3),
    }
    results["wall_time_s"] = round(time.time() - started, 1)
    tick("done")
    plot_data = {"episodes": episodes, "unet": unet_detections, "classical": classical_detections, "log": log}
    return results, plot_data


def plot_evaluation(plot_data: dict, unet_detector, path, episode: int = 0, scan: int = 60) -> None:
    """One figure: a scan, its grid with U-Net probabilities and detections, and the EKF track."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes: Episodes = plot_data["episodes"]
    log: TrackLog = plot_data["log"]
    steps = episodes.ranges.shape[1]
    scan = min(scan, steps - 1)
    index = episode * steps + scan
    lidar, grid = episodes.config.lidar, episodes.config.grid
    ranges = episodes.ranges[episode, scan]
    angles = lidar.angles
    valid = ranges < lidar.range_max_m
    truth = ground_truth_legs(episodes)[index]
    unet, classical = plot_data["unet"][index].above(0.5), plot_data["classical"][index].above(0.5)

    figure, axes = plt.subplots(2, 2, figsize=(12, 10))
    ax = axes[0, 0]
    ax.scatter(ranges[valid] * np.cos(angles[valid]), ranges[valid] * np.sin(angles[valid]), s=2, c="k", label="returns")
    ax.scatter(truth[:, 0], truth[:, 1], s=80, facecolors="none", edgecolors="g", label="true legs")
    ax.scatter(unet.positions[:, 0], unet.positions[:, 1], marker="x", c="r", label="U-Net (p>=0.5)")
    ax.scatter(classical.positions[:, 0], classical.positions[:, 1], marker="+", c="b", label="classical (p>=0.5)")
    ax.add_patch(plt.Rectangle((0, -grid.y_extent_m / 2), grid.x_extent_m, grid.y_extent_m, fill=False, ls="--"))
    ax.set(xlim=(-1, 4), ylim=(-2.5, 2.5), aspect="equal", xlabel="x_L [m]", ylabel="y_L [m]",
           title=f"rear scan (episode {episode}, scan {scan}), lidar frame")
    ax.legend(loc="upper right", fontsize=8)

    ax = axes[0, 1]
    image = np.zeros(grid.shape + (3,))
    occupancy = unet_detector.probabilities(ranges[None])[0]
    from conav_drake.perception.grid import scans_to_grid

    image[..., 0] = scans_to_grid(ranges[None], angles, grid, lidar.range_max_m)[0]
    image[..., 1] = occupancy
    extent = (-grid.y_extent_m / 2, grid.y_extent_m / 2, 0, grid.x_extent_m)
    ax.imshow(image, origin="lower", extent=extent)
    ax.scatter(truth[:, 1], truth[:, 0], s=80, facecolors="none", edgecolors="w")
    ax.scatter(unet.positions[:, 1], unet.positions[:, 0], marker="x", c="c")
    ax.invert_xaxis()  # a top view: +y_L (the lidar's left) to the left
    ax.set(xlabel="y_L [m]", ylabel="x_L [m]", title="occupancy grid (red), U-Net leg probability (green)")

    times = np.arange(steps) * episodes.config.dt_s
    truth_position = episodes.patient_position_in_robot[episode]
    ax = axes[1, 0]
    for axis, colour in ((0, "tab:blue"), (1, "tab:orange")):
        name = "xy"[axis]
        ax.plot(times, truth_position[:, axis], c=colour, label=f"true p_{name}")
        ax.plot(times, log.position[episode, :, axis], c=colour, ls="--", label=f"EKF p_{name}")
    ax.set(xlabel="t [s]", ylabel="patient position in {R} [m]", title="EKF track (U-Net detections)")
    ax.legend(fontsize=8)

    ax = axes[1, 1]
    truth_velocity = episodes.patient_velocity_in_robot[episode]
    for axis, colour in ((0, "tab:blue"), (1, "tab:orange")):
        name = "xy"[axis]
        sigma = np.sqrt(log.covariance[episode, :, 2 + axis, 2 + axis])
        estimate = log.velocity[episode, :, axis]
        ax.plot(times, truth_velocity[:, axis], c=colour, label=f"true v_{name}")
        ax.plot(times, estimate, c=colour, ls="--", label=f"EKF v_{name}")
        ax.fill_between(times, estimate - 2 * sigma, estimate + 2 * sigma, color=colour, alpha=0.2)
    ax.set(xlabel="t [s]", ylabel="gait velocity, {R} axes [m/s]", title="gait velocity with 2-sigma band")
    ax.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def results_table(results: dict) -> str:
    """The figures as a Markdown table, with the issue's targets."""
    unet, classical, ekf = results["unet"], results["classical"], results["ekf"]
    rows = [
        ("U-Net AP@0.3", unet["ap_0.3"], ">= 0.90 and > classical"),
        ("U-Net AP@0.5", unet["ap_0.5"], ""),
        ("U-Net CPU ms/scan (1 thread)", unet["ms_per_scan"], "<= 5"),
        ("classical AP@0.3", classical["ap_0.3"], ""),
        ("classical AP@0.5", classical["ap_0.5"], ""),
        ("classical CPU ms/scan", classical["ms_per_scan"], ""),
        ("gait-velocity RMSE [m/s]", ekf["velocity_rmse_mps"], "<= 0.08 at 10 Hz"),
        ("patient-position RMSE [m]", ekf["position_rmse_m"], ""),
        ("NEES mean (4-D)", ekf["nees_mean"], f"in {ekf['nees_bounds']}"),
        ("share of scans with average NEES in bounds", ekf["nees_fraction_inside"], ""),
        ("NIS mean (2-D)", ekf["nis_mean"], f"in {ekf['nis_bounds']}"),
        ("identity switches (tracker)", ekf["identity_switches"], ""),
        ("identity switches (closest-to-rear rule)", ekf["identity_switches_closest_rule"], ""),
        ("scans fusing non-patient legs (tracker / closest rule)",
         f"{ekf['scans_fused_not_patient']} / {ekf['scans_fused_not_patient_closest_rule']}", ""),
    ]
    faults = results["faults"]
    rows += [
        ("detections on empty/NaN/inf/all-dropout scans",
         sum(faults[f"{k}_scan_detections"] for k in ("empty", "nan", "inf", "all_dropout")), "0"),
        (f"tracks kept through a {faults['occlusion_s']} s occlusion", faults["tracks_kept_through_occlusion"], "1.0"),
        ("scans fusing an invented patient while hidden", faults["scans_fused_while_hidden"], "0"),
        ("position covariance growth over the occlusion (x)", faults["position_covariance_growth"], "> 1"),
        ("re-acquired within 1 s after it", faults["reacquired_within_1s"], ""),
    ]
    lines = ["| metric | measured | target |", "|---|---|---|"]
    lines += [f"| {name} | {value} | {target} |" for name, value, target in rows]
    return "\n".join(lines)
