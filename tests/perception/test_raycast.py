"""The ray caster against intersections worked out by hand."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conav_drake.config import ConfigError
from conav_drake.perception.raycast import beam_angles, boxes_to_segments, cast_rays


def test_beam_angles_match_the_hokuyo_layout():
    angles = beam_angles(math.radians(270.0), math.radians(0.25))
    assert angles.shape == (1081,)
    assert angles[0] == pytest.approx(-math.radians(135.0))
    assert angles[540] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(np.diff(angles), math.radians(0.25))


def test_circle_straight_ahead_hits_its_near_side():
    ranges = cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0]), circles=[[[3.0, 0.0, 0.5]]])
    assert ranges[0, 0] == pytest.approx(2.5)


@given(
    distance=st.floats(0.5, 8.0),
    radius=st.floats(0.02, 0.4),
    offset_fraction=st.floats(-0.99, 0.99),
    heading=st.floats(-math.pi, math.pi),
)
@settings(max_examples=60, deadline=None)
def test_circle_chord_formula(distance, radius, offset_fraction, heading):
    # A beam at perpendicular offset h from the centre hits at d - sqrt(r^2 - h^2) (d along the beam).
    offset = offset_fraction * radius
    c, s = math.cos(heading), math.sin(heading)
    centre = np.array([distance * c - offset * s, distance * s + offset * c])
    origin = np.array([[0.3, -0.2]])
    circle = np.concatenate([centre + origin[0], [radius]])[None, None, :]
    ranges = cast_rays(origin, heading, np.array([0.0]), circles=circle, max_range=20.0)
    expected = distance - math.sqrt(radius**2 - offset**2)
    assert ranges[0, 0] == pytest.approx(expected, abs=1e-9)


def test_beam_that_passes_beside_a_circle_reads_max_range():
    ranges = cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0]), circles=[[[3.0, 0.6, 0.5]]], max_range=10.0)
    assert ranges[0, 0] == 10.0


def test_circle_behind_the_sensor_is_not_seen():
    ranges = cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0]), circles=[[[-3.0, 0.0, 0.5]]], max_range=10.0)
    assert ranges[0, 0] == 10.0


def test_sensor_inside_a_circle_sees_its_far_wall():
    ranges = cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0, math.pi / 2]), circles=[[[0.1, 0.0, 0.5]]])
    assert ranges[0, 0] == pytest.approx(0.6)
    assert ranges[0, 1] == pytest.approx(math.sqrt(0.5**2 - 0.1**2))


def test_segment_crossing_at_an_angle():
    # Wall x = 2 from y = -5 to 5; a beam at angle a hits at 2 / cos(a).
    angles = np.radians([-40.0, 0.0, 25.0, 60.0])
    ranges = cast_rays(np.zeros((1, 2)), 0.0, angles, segments=[[[2.0, -5.0, 2.0, 5.0]]], max_range=50.0)
    assert np.allclose(ranges[0], 2.0 / np.cos(angles))


def test_segment_end_points_bound_the_hit():
    # Segment from (2, 0) to (2, 1): beams at 45 and -5 deg would cross x = 2 past its ends.
    angles = np.radians([0.0, 20.0, 45.0, -5.0])
    ranges = cast_rays(np.zeros((1, 2)), 0.0, angles, segments=[[[2.0, 0.0, 2.0, 1.0]]], max_range=10.0)
    assert ranges[0, 0] == pytest.approx(2.0)
    assert ranges[0, 1] == pytest.approx(2.0 / math.cos(math.radians(20.0)))
    assert ranges[0, 2] == 10.0 and ranges[0, 3] == 10.0


def test_parallel_beam_misses_segment():
    ranges = cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0]), segments=[[[1.0, 1.0, 5.0, 1.0]]], max_range=10.0)
    assert ranges[0, 0] == 10.0


def test_nearest_of_several_primitives_wins_and_hit_index_names_it():
    circles = [[[4.0, 0.0, 0.5], [2.0, 0.0, 0.25]]]
    segments = [[[3.0, -1.0, 3.0, 1.0]]]
    hits = cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0, math.pi]), circles=circles, segments=segments,
                     return_hits=True)
    assert hits.ranges[0, 0] == pytest.approx(1.75)
    assert hits.hit_index[0, 0] == 1
    assert hits.hit_index[0, 1] == -1 and hits.ranges[0, 1] == 10.0
    # Without the small circle the wall (index M + 0 = 2) is first.
    hits = cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0]), circles=circles, circle_mask=[[True, False]],
                     segments=segments, return_hits=True)
    assert hits.ranges[0, 0] == pytest.approx(3.0) and hits.hit_index[0, 0] == 2


def test_masked_primitives_are_invisible_per_episode():
    circles = np.array([[[2.0, 0.0, 0.5]], [[2.0, 0.0, 0.5]]])
    ranges = cast_rays(np.zeros((2, 2)), 0.0, np.array([0.0]), circles=circles, circle_mask=[[True], [False]])
    assert ranges[0, 0] == pytest.approx(1.5) and ranges[1, 0] == 10.0


def test_ranges_are_clipped_to_the_sensor_limits():
    circles = [[[0.51, 0.0, 0.5], [20.0, 0.0, 0.5]]]
    ranges = cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0, 0.0]), circles=circles, range_min=0.02, max_range=10.0)
    assert ranges[0, 0] == pytest.approx(0.02)
    far = cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0]), circles=[[[20.0, 0.0, 0.5]]], max_range=10.0)
    assert far[0, 0] == 10.0


def test_per_episode_origins_and_headings():
    # From (0, 0) facing +x the wall x = 3 is 3 m away; from (1, 1) facing +y the wall y = 4 is too.
    segments = np.array([[[3.0, -9.0, 3.0, 9.0], [-9.0, 4.0, 9.0, 4.0]]] * 2)
    ranges = cast_rays(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([0.0, math.pi / 2]), np.array([0.0]),
                       segments=segments)
    assert ranges[0, 0] == pytest.approx(3.0)
    assert ranges[1, 0] == pytest.approx(3.0)


def test_batched_result_equals_one_episode_at_a_time():
    rng = np.random.default_rng(0)
    batch, angles = 7, beam_angles(math.radians(270.0), math.radians(1.0))
    origins = rng.uniform(-1, 1, (batch, 2))
    headings = rng.uniform(-math.pi, math.pi, batch)
    circles = np.concatenate([rng.uniform(-5, 5, (batch, 6, 2)), rng.uniform(0.05, 0.5, (batch, 6, 1))], -1)
    circle_mask = rng.random((batch, 6)) < 0.7
    segments = rng.uniform(-6, 6, (batch, 5, 4))
    segment_mask = rng.random((batch, 5)) < 0.7
    together = cast_rays(origins, headings, angles, circles=circles, circle_mask=circle_mask, segments=segments,
                         segment_mask=segment_mask)
    for b in range(batch):
        alone = cast_rays(origins[b:b + 1], headings[b], angles, circles=circles[b:b + 1][:, circle_mask[b]],
                          segments=segments[b:b + 1][:, segment_mask[b]])
        assert np.allclose(together[b], alone[0])


def test_axis_aligned_box_as_segments():
    segments, mask = boxes_to_segments(np.array([[[3.0, 0.0, 0.5, 1.0]]]))
    assert segments.shape == (1, 4, 4) and mask.shape == (1, 4) and mask.all()
    angles = np.array([0.0, math.atan2(0.9, 2.5)])
    ranges = cast_rays(np.zeros((1, 2)), 0.0, angles, segments=segments, segment_mask=mask)
    assert ranges[0, 0] == pytest.approx(2.5)
    assert ranges[0, 1] == pytest.approx(math.hypot(2.5, 0.9))


def test_oriented_box_corner_faces_the_sensor():
    # A unit square rotated 45 deg at (3, 0): its nearest corner is at x = 3 - sqrt(2)/2.
    segments, mask = boxes_to_segments(np.array([[[3.0, 0.0, 0.5, 0.5, math.pi / 4]]]))
    ranges = cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0]), segments=segments, segment_mask=mask)
    assert ranges[0, 0] == pytest.approx(3.0 - math.sqrt(0.5))


def test_box_mask_repeats_per_side():
    _, mask = boxes_to_segments(np.zeros((2, 3, 4)), np.array([[True, False, True], [False, False, True]]))
    assert mask.tolist()[0] == [True] * 4 + [False] * 4 + [True] * 4


def test_bad_shapes_name_the_argument():
    with pytest.raises(ConfigError, match="circles"):
        cast_rays(np.zeros((2, 2)), 0.0, np.array([0.0]), circles=np.zeros((1, 3, 3)))
    with pytest.raises(ConfigError, match="segment_mask"):
        cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0]), segments=np.zeros((1, 2, 4)), segment_mask=np.ones((1, 3)))
    with pytest.raises(ConfigError, match="boxes"):
        boxes_to_segments(np.zeros((1, 2, 3)))
    with pytest.raises(ConfigError, match="max_range"):
        cast_rays(np.zeros((1, 2)), 0.0, np.array([0.0]), range_min=5.0, max_range=1.0)


def test_no_primitives_reads_max_range_everywhere():
    ranges = cast_rays(np.zeros((3, 2)), 0.0, np.linspace(-1, 1, 5), max_range=7.5)
    assert ranges.shape == (3, 5) and np.all(ranges == 7.5)
