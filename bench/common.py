"""Shared pieces of the benchmarks: the machine's load, percentiles, alternating timed blocks."""

from __future__ import annotations

import os
import time
from collections.abc import Callable

import numpy as np


def load_average() -> list[float]:
    """1, 5 and 15 minute load averages (printed beside every figure: the machine is shared)."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return []


def stats_us(samples_ns) -> dict[str, float]:
    a = np.asarray(samples_ns, float) / 1e3
    return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)), "n": int(a.size)}


def time_calls(fn: Callable[[], object], n: int) -> list[int]:
    """Nanoseconds of each of n calls of ``fn``."""
    clock = time.perf_counter_ns
    out = []
    for _ in range(n):
        t0 = clock()
        fn()
        out.append(clock() - t0)
    return out


def alternate(fns: dict[str, Callable[[], object]], steps: int, block: int = 500, warm: int = 500) -> dict:
    """Time each function in alternating blocks of ``block`` calls, so machine load hits all alike."""
    for fn in fns.values():
        for _ in range(warm):
            fn()
    times: dict[str, list[int]] = {k: [] for k in fns}
    for _ in range(max(1, steps // block)):
        for k, fn in fns.items():
            times[k] += time_calls(fn, block)
    return {k: stats_us(v) for k, v in times.items()}
