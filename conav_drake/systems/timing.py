"""Wall-clock timing of LeafSystem event handlers (for the per-tick latency figures).

`timed` wraps an event handler so every call appends its duration, in seconds, to the system's
`tick_seconds` list. It is instrumentation, not simulation state: it lives on the system object,
not in the context.
"""

from __future__ import annotations

import functools
import time


def timed(handler):
    @functools.wraps(handler)
    def wrapper(self, context, state):
        start = time.perf_counter()
        result = handler(self, context, state)
        self.__dict__.setdefault("tick_seconds", []).append(time.perf_counter() - start)
        return result

    return wrapper
