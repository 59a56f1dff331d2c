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
    """`function(item)` for each item, in this process for `workers` = 1, else in up to that many
    fresh ("spawn") processes (never more than there are items); results come in the items'
    order, or as they finish (`ordered` False). An exception in a job is raised here, and the
    pool is stopped.

    `function` must be a module-level function and the items picklable. Spawned workers start
    clean: no forked OSQP, CasADi, torch or Drake state is shared with this process.
    """
    check_range("workers", workers, 1, 256)  # here, not when the first result is asked for
    items = list(items)
    workers = min(workers, max(len(items), 1))
    if workers == 1:
        return map(function, items)
    return _pooled(function, items, workers, ordered)


def _pooled(function, items: list, workers: int, ordered: bool) -> Iterator:
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        yield from (pool.imap if ordered else pool.imap_unordered)(function, items)
