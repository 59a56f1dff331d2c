"""Leg detectors: shipped weights load safely, detect legs, and reject bad files clearly."""

import json
import shutil
from pathlib import Path

import pytest
import torch

from conav_drake.config import ConfigError
from conav_drake.perception.detectors import ClassicalLegDetector, UNetLegDetector, fit_classical_detector
from conav_drake.perception.evaluation import ground_truth_legs
from conav_drake.perception.metrics import average_precision
from conav_drake.perception.synthetic import SceneConfig, flatten_frames, simulate_episodes
from conav_drake.perception.unet import UNet, UNetConfig, load_unet, save_unet

MODELS = Path(__file__).resolve().parents[2] / "models" / "perception"
UNET_WEIGHTS = MODELS / "unet_legs.safetensors"
CLASSICAL = MODELS / "classical_legs.json"


@pytest.fixture(scope="module")
def scans():
    torch.set_num_threads(1)
    episodes = simulate_episodes(SceneConfig(), batch=6, steps=10, seed=424242)
    return episodes, ground_truth_legs(episodes)


def detections_as_pairs(detections):
    return [(d.positions, d.scores) for d in detections]


def test_shipped_unet_finds_legs(scans):
    episodes, truths = scans
    detector = UNetLegDetector.from_file(UNET_WEIGHTS)
    ranges = episodes.ranges.reshape(-1, episodes.ranges.shape[-1])
    found = detector.detect(ranges)
    assert len(found) == ranges.shape[0]
    assert average_precision(detections_as_pairs(found), truths, 0.3) > 0.85


def test_shipped_classical_detector_finds_legs(scans):
    episodes, truths = scans
    detector = ClassicalLegDetector.from_file(CLASSICAL)
    found = detector.detect(episodes.ranges.reshape(-1, episodes.ranges.shape[-1]))
    assert average_precision(detections_as_pairs(found), truths, 0.3) > 0.7


def test_unet_output_shape_and_divisibility():
    model = UNet(UNetConfig(base_channels=2, depth=2))
    assert model(torch.zeros(3, 1, 16, 24)).shape == (3, 16, 24)
    with pytest.raises(ConfigError, match="multiples of 4"):
        model(torch.zeros(1, 1, 10, 16))


def test_weights_round_trip(tmp_path):
    model = UNet(UNetConfig(base_channels=2, depth=1))
    save_unet(model, tmp_path / "w.safetensors", {"note": "test"})
    loaded, info = load_unet(tmp_path / "w.safetensors")
    assert info["note"] == "test" and info["architecture"]["base_channels"] == 2
    for name, tensor in model.state_dict().items():
        assert torch.equal(tensor, loaded.state_dict()[name])


def test_corrupt_or_mismatched_weights_give_a_clear_error(tmp_path):
    corrupt = tmp_path / "bad.safetensors"
    corrupt.write_bytes(b"this is not a safetensors file at all")
    shutil.copy(UNET_WEIGHTS.with_suffix(".json"), corrupt.with_suffix(".json"))
    with pytest.raises(ConfigError, match="not a readable safetensors"):
        load_unet(corrupt)
    # Right file, wrong architecture in its JSON.
    mismatched = tmp_path / "other.safetensors"
    shutil.copy(UNET_WEIGHTS, mismatched)
    info = json.loads(UNET_WEIGHTS.with_suffix(".json").read_text())
    info["architecture"]["base_channels"] += 1
    mismatched.with_suffix(".json").write_text(json.dumps(info))
    with pytest.raises(ConfigError, match="do not match the architecture"):
        load_unet(mismatched)
    with pytest.raises(ConfigError, match="not found"):
        load_unet(tmp_path / "missing.safetensors")
    info["architecture"]["depth"] = "deep"
    mismatched.with_suffix(".json").write_text(json.dumps(info))
    with pytest.raises(ConfigError, match="architecture.depth"):
        load_unet(mismatched)


def test_classical_fit_separates_legs_from_clutter():
    episodes = simulate_episodes(SceneConfig(), batch=30, steps=5, seed=99)
    ranges, legs, visible, _ = flatten_frames(episodes)
    config = episodes.config
    detector = fit_classical_detector(ranges, legs, visible, config.grid, config.lidar, iterations=300)
    truths = ground_truth_legs(episodes)
    ap = average_precision(detections_as_pairs(detector.detect(ranges)), truths, 0.3)
    assert ap > 0.7


def test_unfitted_classical_detector_is_refused():
    from conav_drake.perception.detectors import ClassicalDetectorConfig
    from conav_drake.perception.grid import GridConfig
    from conav_drake.perception.lidar import LidarModel

    with pytest.raises(ConfigError, match="fit_classical_detector"):
        ClassicalLegDetector(ClassicalDetectorConfig(), GridConfig(), LidarModel())
