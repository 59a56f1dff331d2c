"""The Drake diagram's faster U-Net paths: batch norm folded into the convolutions, and the grid
cropped to where the patient can be. Neither is bit-identical; they must stay close."""

from pathlib import Path

import numpy as np
import pytest
import torch

from conav_drake.config import ConfigError
from conav_drake.perception.detectors import UNetLegDetector
from conav_drake.perception.grid import scans_to_grid
from conav_drake.perception.synthetic import SceneConfig, simulate_episodes
from conav_drake.perception.unet import inference_forward

UNET_WEIGHTS = Path(__file__).resolve().parents[2] / "models" / "perception" / "unet_legs.safetensors"


@pytest.fixture(scope="module")
def scans():
    torch.set_num_threads(1)
    episodes = simulate_episodes(SceneConfig(), batch=2, steps=6, seed=11)
    return episodes, episodes.ranges.reshape(-1, episodes.ranges.shape[-1])


def test_folded_batch_norm_gives_the_same_logits_to_float_rounding(scans):
    _, ranges = scans
    detector = UNetLegDetector.from_file(UNET_WEIGHTS)
    images = torch.from_numpy(scans_to_grid(ranges, detector.lidar.angles, detector.grid, detector.lidar.range_max_m)[:, None])
    with torch.inference_mode():
        reference = inference_forward(detector.model)(images)
        folded = inference_forward(detector.model, fold_batch_norm=True)(images)
    assert folded.shape == reference.shape
    assert torch.allclose(folded, reference, atol=1e-4, rtol=0)


def test_the_cropped_detector_finds_the_patients_legs_where_the_whole_grid_does(scans):
    episodes, ranges = scans
    whole = UNetLegDetector.from_file(UNET_WEIGHTS)
    cropped = UNetLegDetector.from_file(UNET_WEIGHTS, fold_batch_norm=True).cropped(1.92, 1.92)
    assert cropped.grid.shape == (48, 48)
    # A cell of the crop is the whole grid's cell (16 columns in): the same centres.
    assert np.allclose(cropped.grid.cell_centres(), whole.grid.cell_centres()[:48, 16:64])
    legs = episodes.legs_lidar.reshape(-1, episodes.legs_lidar.shape[2], 2)[:, :2]  # the patient's
    found_by_both = 0
    for found_whole, found_crop, patient in zip(whole.detect(ranges), cropped.detect(ranges), legs):
        assert np.all(cropped.grid.cell_of(found_crop.positions)[2])  # nothing outside the crop
        for leg in patient:  # a patient's leg the whole grid finds (score >= 0.5), the crop finds too
            whole_hit = found_whole.above(0.5).positions
            if whole_hit.shape[0] and np.min(np.linalg.norm(whole_hit - leg, axis=1)) < 0.1:
                crop_hit = found_crop.above(0.5).positions
                assert crop_hit.shape[0] and np.min(np.linalg.norm(crop_hit - leg, axis=1)) < 0.1
                found_by_both += 1
    assert found_by_both >= 10


@pytest.mark.parametrize("x, y, match", [
    (1.9, 1.92, "whole number of cells"),
    (1.92, 1.96, "whole number of 0.04 m cells on each side"),
    (1.0, 1.92, "multiple of 8 cells"),
    (4.0, 1.92, "crop x_extent_m: must be in"),
])
def test_a_bad_crop_is_a_config_error(x, y, match):
    with pytest.raises(ConfigError, match=match):
        UNetLegDetector.from_file(UNET_WEIGHTS).cropped(x, y)


def test_fold_batch_norm_must_be_a_bool():
    with pytest.raises(ConfigError, match="fold_batch_norm"):
        UNetLegDetector.from_file(UNET_WEIGHTS, fold_batch_norm="yes")
