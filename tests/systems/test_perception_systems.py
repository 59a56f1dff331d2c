"""LegDetector and GaitEkf LeafSystems on the co-navigation plant's rear scan."""


import numpy as np
import pytest

from conav_drake import platform
from conav_drake.perception.lidar import LidarModel
from conav_drake.robot import frame_pose, set_default_start_state
from conav_drake.systems.gait_ekf import GaitEkf
from conav_drake.systems.leg_detector import LegDetector
from conav_drake.systems.planar_lidar import PlanarLidar

from .conftest import build_scene


@pytest.fixture(scope="module")
def rear_scan():
    builder, plant, scene_graph, robot, patient = build_scene(obstacles=False)
    lidar = builder.AddSystem(PlanarLidar(plant, scene_graph.model_inspector(), robot.rear_lidar_frame, noisy=False, excluded_bodies=robot.bodies))
    builder.Connect(scene_graph.get_query_output_port(), lidar.get_input_port(0))
    builder.Connect(plant.get_body_poses_output_port(), lidar.get_input_port(1))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    set_default_start_state(plant, pc, robot, patient)
    lc = lidar.GetMyMutableContextFromRoot(context)
    lidar.ExecuteForcedEvents(lc)
    hands = frame_pose(plant, pc, patient.hands_frame).translation()[:2]
    return lidar.get_output_port(0).Eval(lc).copy(), hands


@pytest.mark.parametrize("kind", ["unet", "classical"])
def test_detector_finds_the_patients_two_legs(rear_scan, kind):
    ranges, _ = rear_scan
    detector = LegDetector(LidarModel(), period_s=0.1, detector=kind)
    context = detector.CreateDefaultContext()
    detector.get_input_port(0).FixValue(context, ranges)
    detector.ExecuteForcedEvents(context)
    slots = detector.get_output_port(0).Eval(context).reshape(-1, 3)
    found = slots[np.all(np.isfinite(slots), axis=1)]
    confident = found[found[:, 2] >= 0.5]
    assert len(confident) == 2, found
    # Legs at (-0.99, +-0.10) in the world = {R}; in the rear lidar frame x = 0.597, y = -+0.10.
    expected = np.array([[0.597, 0.10], [0.597, -0.10]])
    for leg in expected:
        assert np.min(np.linalg.norm(confident[:, :2] - leg, axis=1)) < 0.05


def test_empty_scan_reports_no_legs():
    detector = LegDetector(LidarModel(), period_s=0.1)
    context = detector.CreateDefaultContext()
    detector.get_input_port(0).FixValue(context, np.full(platform.LIDAR_NUM_BEAMS, platform.LIDAR_RANGE_MAX_M))
    detector.ExecuteForcedEvents(context)
    assert np.all(np.isnan(detector.get_output_port(0).Eval(context)))
    with pytest.raises(ValueError, match="detector"):
        LegDetector(LidarModel(), period_s=0.1, detector="radar")


@pytest.fixture(scope="module")
def rear_detections(rear_scan):
    ranges, hands = rear_scan
    detector = LegDetector(LidarModel(), period_s=0.1)
    dc = detector.CreateDefaultContext()
    detector.get_input_port(0).FixValue(dc, ranges)
    detector.ExecuteForcedEvents(dc)
    return detector.get_output_port(0).Eval(dc).copy(), hands


def test_ekf_acquires_the_patient_and_coasts_without_detections(rear_detections):
    detections, hands = rear_detections
    ekf = GaitEkf(period_s=0.1)
    context = ekf.CreateDefaultContext()
    ekf.get_input_port(1).FixValue(context, np.zeros(6))  # the robot stands at the origin
    ekf.get_input_port(0).FixValue(context, np.full_like(detections, np.nan))
    ekf.ExecuteForcedEvents(context)
    estimate = ekf.get_output_port(0).Eval(context)
    assert np.all(np.isnan(estimate[:2])) and ekf.get_output_port(1).Eval(context)[0] == 0  # no patient
    ekf.get_input_port(0).FixValue(context, detections)
    for _ in range(20):
        ekf.ExecuteForcedEvents(context)
    estimate = ekf.get_output_port(0).Eval(context)
    assert np.linalg.norm(estimate[:2] - hands) < 0.05  # the hands, via the leg midpoint + reach
    assert np.linalg.norm(estimate[2:]) < 0.1  # standing still
    status = ekf.get_output_port(1).Eval(context)
    assert status[0] == 1  # tracking
    # Legs hidden for 2 s: the filter coasts with a growing covariance, then still reports.
    ekf.get_input_port(0).FixValue(context, np.full_like(detections, np.nan))
    spreads = []
    for _ in range(20):
        ekf.ExecuteForcedEvents(context)
        spreads.append(ekf.get_output_port(1).Eval(context)[1])
    assert ekf.get_output_port(1).Eval(context)[0] == 2  # coasting
    assert np.all(np.diff(spreads) > 0)
    assert np.all(np.isfinite(ekf.get_output_port(0).Eval(context)))


@pytest.mark.parametrize("predict", [True, False])
def test_ekf_estimate_is_carried_to_the_output_time(rear_detections, predict):
    detections, _ = rear_detections
    ekf = GaitEkf(period_s=0.1, predict_to_output_time=predict)
    context = ekf.CreateDefaultContext()
    ekf.get_input_port(1).FixValue(context, np.zeros(6))  # the robot stands at the origin
    walking = detections.reshape(-1, 3).copy()
    for k in range(30):  # the legs walk away from the rear lidar (its +x is the world's -x) at 0.3 m/s
        walking[:, 0] += 0.3 * 0.1 * (k > 0)
        ekf.get_input_port(0).FixValue(context, walking.ravel())
        context.SetTime(0.1 * k)
        ekf.ExecuteForcedEvents(context)
    at_scan = ekf.get_output_port(0).Eval(context).copy()
    assert at_scan[2] == pytest.approx(-0.3, abs=0.05) and abs(at_scan[3]) < 0.05
    context.SetTime(0.1 * 29 + 0.08)  # the control tick reads it 0.08 s after the scan
    later = ekf.get_output_port(0).Eval(context)
    expected = at_scan[:2] + (0.08 * at_scan[2:] if predict else 0.0)
    np.testing.assert_allclose(later[:2], expected, atol=1e-12)
    np.testing.assert_array_equal(later[2:], at_scan[2:])


def _pause_after_walking(detections, conservative, towards=True):
    """The estimate at a scan where legs that walked 0.42 m at 0.3 m/s have stopped: towards the
    robot, ending 0.03 m behind the handle, or away from it, from the handle to 0.42 m behind it."""
    ekf = GaitEkf(period_s=0.1, predict_to_output_time=False, conservative_position=conservative)
    context = ekf.CreateDefaultContext()
    ekf.get_input_port(1).FixValue(context, np.zeros(6))  # the robot stands at the origin
    walking = detections.reshape(-1, 3).copy()  # the rear lidar's +x is the world's -x: away from the robot
    step = -0.3 * 0.1 if towards else 0.3 * 0.1
    walking[:, 0] += 0.45 if towards else 0.0
    for k in range(16):
        walking[:, 0] += step * (0 < k < 15)
        ekf.get_input_port(0).FixValue(context, walking.ravel())
        ekf.ExecuteForcedEvents(context)
    return ekf.get_output_port(0).Eval(context).copy()


def test_ekf_conservative_position_is_the_farther_of_estimate_and_measurement(rear_detections):
    detections, hands = rear_detections
    handle = np.asarray(platform.HANDLE_IN_BASE[:2])  # the robot is at the origin, heading +x
    plain = _pause_after_walking(detections, conservative=False)
    careful = _pause_after_walking(detections, conservative=True)
    # The EKF's constant-velocity model carries the estimate on past the stopped legs, towards the
    # handle; the conservative output keeps this scan's measured position, farther from the handle.
    assert np.linalg.norm(careful[:2] - handle) > np.linalg.norm(plain[:2] - handle) + 0.005
    stopped_at = hands - np.array([0.45 - 14 * 0.03, 0.0])  # the rear lidar's +x is the world's -x
    assert np.linalg.norm(careful[:2] - stopped_at) < 0.02
    np.testing.assert_array_equal(careful[2:], plain[2:])  # the gait velocity is the EKF's either way
    # Walking back from the handle, the EKF overshoots away from the handle: its estimate is kept.
    np.testing.assert_array_equal(_pause_after_walking(detections, True, towards=False),
                                  _pause_after_walking(detections, False, towards=False))
