"""Trend buffers: one point per status record, the newest ``capacity`` kept.

A point is what the controller reported at that moment: the sample time of its last step, the
measurement it used, the set point in force and its target, the input it applied, and whether
it was on the model.  The x axis is the loop's own sample time (``t`` of the status record, else
``steps * ts``), so a SIL run at ``time_scale: 0.01`` reads in plant seconds like a real one.

A controller restart (its step count goes back) clears the buffers: two runs' times would
otherwise overlap on one axis.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

SERIES = ("y", "setpoint", "setpoint_target", "u")


class TrendBuffer:
    def __init__(self, capacity: int) -> None:
        self.points: deque[dict[str, Any]] = deque(maxlen=capacity)
        self.restarts = 0
        self.total = 0            # points ever added; each point's "n" is its number, a client's cursor
        self._last_steps: int | None = None

    def add(self, record: dict[str, Any], ts: float | None) -> dict[str, Any] | None:
        """The point for ``record``, appended; None when it carries no trend (no y/u: a CAN summary)."""
        steps = record.get("steps")
        if not isinstance(steps, int) or isinstance(steps, bool):
            return None
        if self._last_steps is not None and steps < self._last_steps:
            self.points.clear()
            self.restarts += 1
        if steps == self._last_steps and self.points:
            return None  # the final record repeats the last periodic one
        self._last_steps = steps
        if not isinstance(record.get("u"), list):
            return None
        t = record.get("t")
        if not _finite(t):
            t = steps * ts if ts else record.get("uptime_s")
        if not _finite(t):
            return None
        self.total += 1
        point = {"n": self.total, "t": float(t), "steps": steps, "mode": record.get("mode"),
                 "stale": bool(record.get("stale"))}
        for name in SERIES:
            point[name] = _values(record.get(name))
        self.points.append(point)
        return point

    def columns(self) -> dict[str, Any]:
        """The buffer as columns (``t``, ``steps``, ``mode``, ``stale``, and per series one list per signal)."""
        pts = list(self.points)
        out: dict[str, Any] = {k: [p[k] for p in pts] for k in ("t", "steps", "mode", "stale")}
        for name in SERIES:
            width = max((len(p[name]) for p in pts if p[name] is not None), default=0)
            out[name] = [[(p[name][i] if p[name] is not None else None) for p in pts] for i in range(width)]
        return out


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _values(v: Any) -> list[float | None] | None:
    if not isinstance(v, list):
        return None
    return [float(x) if _finite(x) else None for x in v]
