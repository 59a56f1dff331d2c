"""A Generator stored as numbers continues the same random stream."""

import numpy as np
import pytest

from conav_drake.systems.rng_state import RNG_STATE_SIZE, load_rng, rng_to_vector


def test_stored_generator_continues_the_same_stream():
    rng = np.random.default_rng(2024)
    rng.normal(size=3)
    rng.integers(0, 7, size=5, dtype=np.uint32)  # leaves a buffered 32-bit half word
    vector = rng_to_vector(rng)
    assert vector.shape == (RNG_STATE_SIZE,) and vector.dtype == float
    copy = load_rng(vector)
    assert np.array_equal(copy.normal(size=50), rng.normal(size=50))
    assert np.array_equal(copy.integers(0, 1000, 20), rng.integers(0, 1000, 20))
    scratch = np.random.default_rng(0)
    assert load_rng(rng_to_vector(rng), scratch) is scratch
    assert scratch.bit_generator.state == rng.bit_generator.state


def test_other_bit_generators_are_refused():
    with pytest.raises(ValueError, match="PCG64"):
        rng_to_vector(np.random.Generator(np.random.MT19937(0)))
