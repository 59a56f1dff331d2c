"""Patient selection, identity keeping, and the faults of issue 4: empty, NaN/inf, all-dropout
scans and a patient fully occluded for 2 s."""

from pathlib import Path

import numpy as np
import pytest
import torch

from conav_drake.perception.detectors import ClassicalLegDetector, UNetLegDetector
from conav_drake.perception.evaluation import run_tracker
from conav_drake.perception.frames import inverse_pose, transform_points
from conav_drake.perception.lidar import REAR_MOUNT, LidarModel
from conav_drake.perception.patient import PatientTracker, PatientTrackerConfig
from conav_drake.perception.synthetic import SceneConfig, simulate_episodes

MODELS = Path(__file__).resolve().parents[2] / "models" / "perception"


@pytest.fixture(scope="module")
def detectors():
    torch.set_num_threads(1)
    return {
        "unet": UNetLegDetector.from_file(MODELS / "unet_legs.safetensors"),
        "classical": ClassicalLegDetector.from_file(MODELS / "classical_legs.json"),
    }


def lidar_points(points_robot):
    """Robot-frame points into the rear lidar frame (inverse of Eq. 2)."""
    return transform_points(inverse_pose(np.asarray(REAR_MOUNT)), np.asarray(points_robot, dtype=float))


@pytest.mark.parametrize("name", ["unet", "classical"])
@pytest.mark.parametrize(
    "scan",
    [
        np.zeros(0),  # an empty scan message
        np.full(1081, np.nan),
        np.r_[np.full(540, np.inf), np.full(541, -np.inf)],
        np.full(1081, LidarModel().range_max_m),  # all beams dropped out
    ],
    ids=["empty", "nan", "inf", "all-dropout"],
)
def test_faulty_scans_give_no_detections_and_no_patient(detectors, name, scan):
    found = detectors[name].detect(scan)
    assert len(found) == 1 and found[0].positions.shape == (0, 2)
    tracker = PatientTracker()
    estimate = tracker.step(found[0].positions, found[0].scores, 0.1)
    assert estimate.status == "no patient" and not estimate.has_patient and estimate.velocity is None


def test_partly_nan_scan_still_shows_the_patient(detectors):
    episodes = simulate_episodes(SceneConfig(max_other_people=0), batch=1, steps=1, seed=5)
    scan = episodes.ranges[0, 0].astype(float)
    scan[::7] = np.nan
    scan[3::11] = np.inf
    for detector in detectors.values():
        found = detector.detect(scan)[0].above(0.5)
        truth = episodes.legs_lidar[0, 0, :2]
        nearest = np.min(np.linalg.norm(found.positions[:, None] - truth[None], axis=-1), axis=0)
        assert np.all(nearest < 0.1)


def test_acquires_the_pair_closest_to_the_rear():
    tracker = PatientTracker()
    patient = [[-0.9, 0.1], [-1.0, -0.1]]
    other = [[-1.6, 0.4], [-1.7, 0.6]]
    estimate = tracker.step(lidar_points(patient + other), np.ones(4), 0.1)
    assert estimate.status == "tracking"
    assert np.allclose(estimate.position, [-0.95, 0.0])
    # A single leg never starts a track.
    fresh = PatientTracker()
    assert fresh.step(lidar_points([[-0.9, 0.0]]), np.ones(1), 0.1).status == "no patient"


def test_keeps_identity_when_a_passer_by_comes_nearer_than_the_patient():
    """The patient stands 1 m behind; a passer-by's legs sweep past just off the robot's rear
    corner, closer to the rear than the patient's. The closest-pair rule jumps to the passer-by,
    the tracker does not."""
    patient = np.array([[-0.95, 0.1], [-0.95, -0.1]])
    results = {}
    for rule in ("track", "closest"):
        tracker = PatientTracker(PatientTrackerConfig(association=rule))
        positions = []
        for step in range(40):
            legs = [patient]
            if step >= 10:  # from 1 s on, a person's legs 0.45 m from the rear edge, drifting past
                y = 0.6 - 0.03 * (step - 10)
                legs.append(np.array([[-0.55, y + 0.1], [-0.6, y - 0.1]]))
            detections = lidar_points(np.concatenate(legs))
            positions.append(tracker.step(detections, np.ones(len(detections)), 0.1).position)
        results[rule] = np.array(positions)
    assert np.max(np.linalg.norm(results["track"] - [-0.95, 0.0], axis=1)) < 0.05
    assert np.max(np.linalg.norm(results["closest"] - [-0.95, 0.0], axis=1)) > 0.3


def test_two_second_occlusion_coasts_with_growing_covariance_then_recovers(detectors):
    steps, hidden_from, hidden_to = 80, 30, 50  # 10 Hz: hidden for 2.0 s
    hidden = np.zeros((2, steps), dtype=bool)
    hidden[:, hidden_from:hidden_to] = True
    config = SceneConfig(max_other_people=1)
    episodes = simulate_episodes(config, batch=2, steps=steps, seed=77, patient_hidden=hidden)
    assert not episodes.leg_visible[:, hidden_from:hidden_to, :2].any()
    ranges = episodes.ranges.reshape(-1, episodes.ranges.shape[-1])
    log = run_tracker(episodes, detectors["unet"].detect(ranges), PatientTrackerConfig(), (0.005,) * 3, seed=0)
    assert log.tracked.all()  # the track coasts through the occlusion, it is not dropped
    occluded = slice(hidden_from, hidden_to)
    assert np.all(log.identity[:, occluded] == -2)  # nothing fused: "no patient detected"
    trace = np.trace(log.covariance[:, occluded, :2, :2], axis1=-2, axis2=-1)
    assert np.all(np.diff(trace, axis=1) > 0)
    # After the occlusion the same patient is picked up again.
    assert np.all(log.identity[:, hidden_to + 5:] == 0)
    error = np.linalg.norm(log.position[:, -1] - episodes.patient_position_in_robot[:, -1], axis=-1)
    assert np.all(error < 0.1)


def test_a_track_acquired_in_the_scan_that_drops_the_old_one_restarts_its_warm_up():
    """A coasting track dropped inside predict() and a new pair acquired in the same scan: the new
    track's since_start restarts at 0, so the metrics skip its warm-up."""
    from conav_drake.perception.detectors import Detections

    scene = SceneConfig(max_other_people=0, max_clutter_objects=0, wall_probability=0.0)
    episodes = simulate_episodes(scene, 1, 80, seed=5)
    legs = episodes.legs_lidar[0, :, :2]
    gap = range(10, 39)  # ends in the scan where the coasting track times out
    detections = [Detections(np.zeros((0, 2)), np.zeros(0)) if t in gap else Detections(legs[t].copy(), np.ones(2))
                  for t in range(80)]
    config = PatientTrackerConfig()
    tracker, fresh = PatientTracker(config), []
    for t, found in enumerate(detections):
        started = tracker.ekf.tracks_started
        tracker.step(found.positions, found.scores, scene.dt_s)
        if tracker.ekf.tracks_started != started:
            fresh.append(t)
    assert fresh == [0, 39]
    log = run_tracker(episodes, detections, config, (0.0, 0.0, 0.0), seed=0)
    assert log.tracked[0, 38] and log.tracked[0, 39]  # tracked through the scan: no gap in the log
    assert log.since_start[0, 39] == 0.0 and log.since_start[0, 40] == pytest.approx(scene.dt_s)
