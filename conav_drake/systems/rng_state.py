"""A numpy Generator's state as a numeric vector, for a LeafSystem's discrete state.

Drake copies a system's abstract state (twice) around every unrestricted update, and a Python
object is copied with `copy.deepcopy`: for a `np.random.Generator` that is ~80 us per copy, more
than some whole ticks. Held as numbers instead (the PCG64 state and increment as 32-bit words,
exact in doubles) the copy is a memcpy; each tick loads it into a scratch Generator, draws, and
stores it back, so the random stream is the same draw for draw.
"""

from __future__ import annotations

import numpy as np

RNG_STATE_SIZE = 10  # 4 + 4 words of state and increment, has_uint32, uinteger
_WORDS = 4
_MASK = 0xFFFFFFFF


def _words(value: int) -> list[float]:
    return [float((value >> (32 * i)) & _MASK) for i in range(_WORDS)]


def _integer(words) -> int:
    return sum(int(word) << (32 * i) for i, word in enumerate(words))


def rng_to_vector(rng: np.random.Generator) -> np.ndarray:
    """(RNG_STATE_SIZE,) the exact state of a PCG64 Generator."""
    state = rng.bit_generator.state
    if state["bit_generator"] != "PCG64":
        raise ValueError(f"rng: only PCG64 Generators can be stored as numbers, got {state['bit_generator']}")
    inner = state["state"]
    return np.array(_words(inner["state"]) + _words(inner["inc"]) + [float(state["has_uint32"]), float(state["uinteger"])])


def load_rng(vector, rng: np.random.Generator | None = None) -> np.random.Generator:
    """`rng` (a new PCG64 Generator when None) set to the state stored in `vector`."""
    vector = np.asarray(vector)
    rng = rng if rng is not None else np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": _integer(vector[:_WORDS]), "inc": _integer(vector[_WORDS : 2 * _WORDS])},
        "has_uint32": int(vector[2 * _WORDS]),
        "uinteger": int(vector[2 * _WORDS + 1]),
    }
    return rng
