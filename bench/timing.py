"""What the benchmark scripts share: the best wall time of repeated runs, publishing a table."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path


def best_of(fn: Callable[[], object], repeat: int) -> float:
    """The least wall-clock seconds of ``repeat`` calls of ``fn`` (the run least disturbed by other jobs)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def publish(lines: list[str], out: Path) -> None:
    """Print a result table and write it to ``out`` (its folder made if missing)."""
    print("\n".join(lines))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"\nwritten to {out}")
