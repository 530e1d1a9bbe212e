"""In which order a library build starts its thickness tasks.

Two orders:

- `refinement_order`: both ends of the thickness range, then recursively the middle of
  every gap. A build stopped early has an evenly spread subset of the thicknesses.
- `longest_first`: by expected task time, longest first (Graham's LPT rule). With
  independent tasks and a pool of identical workers it keeps the last worker's tail
  short. The eighth session's build ran in refinement order: one worker ended 264 s
  after the other, and the longest-first order of the same task times would have ended
  103 s sooner (`expected_makespan`).

The expected times come from an earlier build's library file (`expected_task_times`):
each curve's recorded ``wall_time_s``, interpolated linearly in t, used only when that
file was built from the same source on the same mesh preset. Pure functions, except
for reading that file.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["refinement_order", "longest_first", "expected_makespan", "expected_task_times"]


def refinement_order(n: int) -> list[int]:
    """Indices 0..n-1 ordered coarse to fine: both ends, then recursively the middle of
    every gap, widest gaps first."""
    if n <= 0:
        return []
    order = [0] + ([n - 1] if n > 1 else [])
    gaps = [(0, n - 1)] if n > 2 else []
    while gaps:
        gaps.sort(key=lambda g: (-(g[1] - g[0]), g[0]))
        lo, hi = gaps.pop(0)
        mid = (lo + hi) // 2
        order.append(mid)
        gaps += [g for g in ((lo, mid), (mid, hi)) if g[1] - g[0] > 1]
    return order


def longest_first(costs: Sequence[float]) -> list[int]:
    """Indices of ``costs`` by decreasing cost (ties: lower index first)."""
    return sorted(range(len(costs)), key=lambda i: (-float(costs[i]), i))


def expected_makespan(costs_in_start_order: Sequence[float], workers: int) -> float:
    """Wall time of tasks started in this order on ``workers`` identical workers, each
    taking the next task when it is free (list scheduling)."""
    if workers < 1:
        raise ValueError(f"expected_makespan: `workers` must be >= 1, got {workers!r}")
    free_at = [0.0] * min(workers, max(len(costs_in_start_order), 1))
    heapq.heapify(free_at)
    for c in costs_in_start_order:
        heapq.heappush(free_at, heapq.heappop(free_at) + float(c))
    return max(free_at)


def _seconds(meta) -> float:
    try:
        return float(meta["wall_time_s"])
    except (TypeError, KeyError, ValueError):
        return float("nan")


def expected_task_times(path, thicknesses_m: Sequence[float], preset: str, source: str = "fe") -> np.ndarray | None:
    """Expected wall time [s] of each thickness's task, from the library file ``path``.

    Linear in t between the recorded thicknesses, and the nearest recorded time beyond
    them. Returns None when the file is missing or unreadable, was built from another
    source (FE or synthetic) or on another mesh preset, or records fewer than two task
    times.
    """
    from .library import LibraryFormatError, read_library

    path = Path(path)
    if not path.is_file():
        return None
    try:
        lib = read_library(path)
    except (OSError, LibraryFormatError, KeyError, ValueError):
        return None
    mesh = lib.attrs.get("mesh")
    if lib.attrs.get("source") != source or not isinstance(mesh, dict) or mesh.get("preset") != preset:
        return None
    known = sorted((c.thickness_m, _seconds(c.meta)) for c in lib.raw)
    known = [(t, s) for t, s in known if np.isfinite(s)]
    if len(known) < 2:
        return None
    t, s = np.array(known).T
    return np.interp(np.asarray(thicknesses_m, dtype=float), t, s)
