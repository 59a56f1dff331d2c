"""The fast paths the Drake diagram uses give exactly (bit for bit) what the reference code gives."""

import math
from pathlib import Path

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conav_drake.perception.detectors import UNetLegDetector, _max_filter_5x5
from conav_drake.perception.raycast import beam_angles, cast_rays, cast_rays_culled
from conav_drake.perception.synthetic import SceneConfig, simulate_episodes
from conav_drake.perception.unet import inference_forward

UNET_WEIGHTS = Path(__file__).resolve().parents[2] / "models" / "perception" / "unet_legs.safetensors"
ANGLES = beam_angles(math.radians(270.0), math.radians(0.25))


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), circles=st.integers(0, 40), segments=st.integers(0, 10),
       spread=st.sampled_from([2.0, 6.0, 14.0]), heading=st.floats(-7.0, 7.0), inside=st.booleans())
def test_culled_ray_caster_is_bit_identical_to_the_dense_one(seed, circles, segments, spread, heading, inside):
    rng = np.random.default_rng(seed)
    circle = np.concatenate([rng.uniform(-spread, spread, (circles, 2)), rng.uniform(0.0, 0.5, (circles, 1))], -1)
    if inside and circles:
        circle[0, :2] = rng.uniform(-0.05, 0.05, 2)  # the sensor inside a circle
    segment = rng.uniform(-spread, spread, (segments, 4))
    origin = rng.uniform(-1.0, 1.0, 2)
    dense = cast_rays(origin[None], heading, ANGLES, circles=circle[None], segments=segment[None],
                      range_min=0.05, max_range=10.0)[0]
    culled = cast_rays_culled(origin, heading, ANGLES, circle, segment, range_min=0.05, max_range=10.0)
    assert np.array_equal(dense, culled)


def test_unet_inference_forward_and_peaks_are_bit_identical():
    torch.set_num_threads(1)
    detector = UNetLegDetector.from_file(UNET_WEIGHTS)
    episodes = simulate_episodes(SceneConfig(), batch=2, steps=5, seed=7)
    ranges = episodes.ranges.reshape(-1, episodes.ranges.shape[-1])
    from conav_drake.perception.grid import scans_to_grid

    images = torch.from_numpy(scans_to_grid(ranges, detector.lidar.angles, detector.grid, detector.lidar.range_max_m)[:, None])
    with torch.inference_mode():
        assert torch.equal(inference_forward(detector.model)(images), detector.model(images))
        probabilities = torch.sigmoid(detector.model(images))
        pooled = torch.nn.functional.max_pool2d(probabilities[:, None], 5, stride=1, padding=2)[:, 0]
    assert np.array_equal(_max_filter_5x5(probabilities.numpy()), pooled.numpy())


@settings(max_examples=300, deadline=None)
@given(steps=st.one_of(st.floats(0.0, 500.0), st.integers(0, 500).map(float), st.integers(0, 1000).map(lambda k: k / 2)),
       step_length=st.sampled_from([0.0, 0.55, 0.65, 0.3]))
def test_scalar_leg_offsets_are_bit_identical_to_the_vectorised_ones(steps, step_length):
    from conav_drake.perception.synthetic import gait_leg_offsets, gait_leg_offsets_one

    expected = gait_leg_offsets(np.array(steps), np.array(step_length))
    got = np.array(gait_leg_offsets_one(steps, step_length))
    assert np.array_equal(expected, got) and np.array_equal(np.signbit(expected), np.signbit(got))
