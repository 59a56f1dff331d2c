"""Perception benchmarks and the EKF tuning sweep; prints JSON.

    .venv/bin/python bench/perception.py raycast       # ray-caster throughput
    .venv/bin/python bench/perception.py ekf-tuning    # noise levels vs NEES/RMSE on the validation split

The tuning sweep never touches the test seed: it runs on validation-split episodes (VALIDATION_SEED
+ 77) with the shipped U-Net weights, and on a 2 s occlusion set (VALIDATION_SEED + 5) for the
single-leg option. The defaults in GaitEkfConfig / PatientTrackerConfig were picked from it.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import time

import numpy as np


def bench_raycast() -> dict:
    from conav_drake.perception.raycast import beam_angles, cast_rays

    rng = np.random.default_rng(0)
    angles = beam_angles(math.radians(270.0), math.radians(0.25))
    results = []
    for batch, circles, segments in ((1, 10, 8), (64, 20, 8), (64, 40, 40)):
        circ = np.concatenate([rng.uniform(-5, 5, (batch, circles, 2)), rng.uniform(0.05, 0.3, (batch, circles, 1))], -1)
        seg = rng.uniform(-6, 6, (batch, segments, 4))
        cast_rays(np.zeros((batch, 2)), 0.0, angles, circles=circ, segments=seg)
        repeats = 5
        start = time.perf_counter()
        for _ in range(repeats):
            cast_rays(np.zeros((batch, 2)), 0.0, angles, circles=circ, segments=seg)
        seconds = (time.perf_counter() - start) / repeats
        results.append({"episodes": batch, "beams": int(angles.size), "circles": circles, "segments": segments,
                        "ms_per_call": round(1e3 * seconds, 2), "ms_per_scan": round(1e3 * seconds / batch, 3)})
    return {"raycast": results}


def bench_ekf_tuning(weights: str) -> dict:
    import torch

    from conav_drake.perception.detectors import UNetLegDetector
    from conav_drake.perception.ekf import GaitEkfConfig
    from conav_drake.perception.evaluation import detect_all, identity_switches, run_tracker, track_metrics
    from conav_drake.perception.patient import PatientTrackerConfig
    from conav_drake.perception.synthetic import SceneConfig, simulate_episodes
    from conav_drake.perception.training import VALIDATION_SEED

    torch.set_num_threads(1)
    detector = UNetLegDetector.from_file(weights)
    episodes = simulate_episodes(SceneConfig(), 16, 200, VALIDATION_SEED + 77)
    detections = detect_all(detector, episodes.ranges.reshape(-1, episodes.ranges.shape[-1]))
    sweep = []
    for acceleration, midpoint in itertools.product((0.05, 0.1, 0.15, 0.25), (0.01, 0.015, 0.02, 0.05)):
        config = PatientTrackerConfig(ekf=GaitEkfConfig(acceleration_std_mps2=acceleration, midpoint_std_m=midpoint))
        log = run_tracker(episodes, detections, config, (0.005,) * 3, seed=0)
        metrics = track_metrics(episodes, log, 1.0)
        sweep.append({"acceleration_std_mps2": acceleration, "midpoint_std_m": midpoint,
                      **{k: metrics[k] for k in ("velocity_rmse_mps", "position_rmse_m", "nees_mean", "nees_bounds",
                                                 "nees_fraction_inside", "nis_mean", "nis_bounds")}})

    start, stop, steps = 50, 70, 100
    hidden = np.zeros((16, steps), dtype=bool)
    hidden[:, start:stop] = True
    occluded = simulate_episodes(SceneConfig(), 16, steps, VALIDATION_SEED + 5, patient_hidden=hidden)
    occluded_detections = detect_all(detector, occluded.ranges.reshape(-1, occluded.ranges.shape[-1]))
    single_legs = []
    for use in (False, True):
        config = PatientTrackerConfig(use_single_legs=use)
        normal = track_metrics(episodes, run_tracker(episodes, detections, config, (0.005,) * 3, seed=0), 1.0)
        log = run_tracker(occluded, occluded_detections, config, (0.005,) * 3, seed=0)
        single_legs.append({"use_single_legs": use, "velocity_rmse_mps": normal["velocity_rmse_mps"],
                            "scans_fused_while_hidden": int(np.sum(log.identity[:, start:stop] != -2)),
                            "identity_switches_occlusion_set": identity_switches(log.identity)})
    return {"weights": weights, "episodes": 16, "scans_per_episode": 200, "noise_sweep": sweep, "single_legs": single_legs}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", choices=["raycast", "ekf-tuning"])
    parser.add_argument("--weights", default="models/perception/unet_legs.safetensors")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    result = bench_raycast() if args.what == "raycast" else bench_ekf_tuning(args.weights)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
