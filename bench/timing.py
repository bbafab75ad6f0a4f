"""What the benchmark scripts share: the best wall time of repeated runs."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_of(fn: Callable[[], object], repeat: int) -> float:
    """The least wall-clock seconds of ``repeat`` calls of ``fn`` (the run least disturbed by other jobs)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)
