"""A local process pool for independent jobs (ablation cells, Drake episodes).

Each job must depend only on its own inputs (seeded from them), never on which process ran it or
when, so any number of workers gives the same results.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

from conav_drake.config import check_range

Item = TypeVar("Item")
Result = TypeVar("Result")


def process_map(function: Callable[[Item], Result], items: Iterable[Item], workers: int,
                ordered: bool = True) -> Iterator[Result]:
    """`function(item)` for each item, in this process for `workers` = 1, else in that many fresh
    ("spawn") processes; results come in the items' order, or as they finish (`ordered` False).

    `function` must be a module-level function and the items picklable. Spawned workers start
    clean: no forked OSQP, CasADi, torch or Drake state is shared with this process.
    """
    check_range("workers", workers, 1, 256)
    if workers == 1:
        yield from map(function, items)
        return
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        yield from (pool.imap if ordered else pool.imap_unordered)(function, items)
