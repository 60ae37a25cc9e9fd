"""The monitor's state on the web server's event loop: the latest record, trends, set points in flight.

Everything here runs on one asyncio loop (the operator link hands records over with
``call_soon_threadsafe``), so nothing needs a lock.

A set point sent from the page is answered from the controller's own status records: accepted
once ``setpoint_target`` equals it, refused once one of the loop's ``setpoint_*`` rejection
counters has grown since it was sent (the protocol has no other reply), unconfirmed if neither
shows within the timeout or the status carries no set point (the CAN summary).
"""

from __future__ import annotations

import asyncio
import statistics
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from neuroctl.monitor.loopinfo import LoopInfo
from neuroctl.monitor.trends import TrendBuffer

SETPOINT_REASONS = ("setpoint_range", "setpoint_length", "setpoint_nonfinite")
EVENTS_KEPT = 50


@dataclass
class PendingSetpoint:
    values: list[float]
    baseline: dict[str, int]                     # the loop's set-point rejection counters when sent
    future: asyncio.Future = field(repr=False)


class MonitorState:
    def __init__(self, info: LoopInfo, capacity: int) -> None:
        self.info = info
        self.trends = TrendBuffer(capacity)
        self.latest: dict[str, Any] | None = None
        self.records = 0
        self.link_error: str | None = None
        self.events: deque[dict[str, Any]] = deque(maxlen=EVENTS_KEPT)
        self.event_total = 0
        self.info_changed = False
        self._latest_at: float | None = None        # monotonic reception time of ``latest``
        self._gaps: deque[float] = deque(maxlen=20)  # seconds between records, for the expected period
        self._pending: list[PendingSetpoint] = []
        self._restarts_seen = 0

    # --- records from the link ----------------------------------------------------------------

    def on_status(self, record: dict[str, Any]) -> None:
        now = time.monotonic()
        if self._latest_at is not None:
            self._gaps.append(now - self._latest_at)
        self.latest, self._latest_at = record, now
        self.records += 1
        if self.info.learn(record):
            self.info_changed = True
        self.trends.add(record, self.info.ts)
        if self.trends.restarts != self._restarts_seen:
            self._restarts_seen = self.trends.restarts
            self.event("warn", "the controller restarted (its step count went back): trends cleared")
        self._resolve(record)

    def event(self, level: str, text: str) -> None:
        self.event_total += 1
        self.events.append({"n": self.event_total, "wall": time.time(), "level": level, "text": text})

    # --- set points ----------------------------------------------------------------------------

    def expect(self, values: list[float]) -> PendingSetpoint:
        """Start waiting for the controller's answer to ``values`` (call before sending)."""
        loop_rejected = ((self.latest or {}).get("rejected") or {}).get("loop") or {}
        baseline = {r: int(loop_rejected.get(r, 0)) for r in SETPOINT_REASONS}
        pending = PendingSetpoint(values, baseline, asyncio.get_running_loop().create_future())
        self._pending.append(pending)
        return pending

    def forget(self, pending: PendingSetpoint) -> None:
        if pending in self._pending:
            self._pending.remove(pending)

    def _resolve(self, record: dict[str, Any]) -> None:
        for p in list(self._pending):
            outcome = _outcome(p, record)
            if outcome is not None:
                self._pending.remove(p)
                if not p.future.done():
                    p.future.set_result(outcome)

    # --- what the page and /api/status see ---------------------------------------------------------

    def link_summary(self) -> dict[str, Any]:
        age = None if self._latest_at is None else time.monotonic() - self._latest_at
        period = statistics.median(self._gaps) if self._gaps else None
        # Silent: no record for three expected periods (and at least 2 s: a busy machine jitters).
        silent_after = max(2.0, 3 * period) if period else 5.0
        return {"records": self.records, "last_record_age_s": None if age is None else round(age, 3),
                "status_period_s": None if period is None else round(period, 4),
                "silent": age is None or age > silent_after, "restarts": self.trends.restarts,
                "error": self.link_error}

    def snapshot(self) -> dict[str, Any]:
        """``GET /api/status``: the latest record, what the monitor knows of the loop, the trend buffers."""
        return {"status": self.latest, "info": self.info.as_dict(), "link": self.link_summary(),
                "trends": self.trends.columns(), "events": list(self.events)}


def _outcome(p: PendingSetpoint, record: dict[str, Any]) -> tuple[str, str | None] | None:
    """(state, reason) once ``record`` answers ``p``, else None."""
    if "setpoint_target" not in record:
        return ("unconfirmed", None)  # a status summary without set points (CAN)
    if record["setpoint_target"] == p.values:
        return ("accepted", None)
    loop_rejected = (record.get("rejected") or {}).get("loop") or {}
    for reason in SETPOINT_REASONS:
        if int(loop_rejected.get(reason, 0)) > p.baseline[reason]:
            return ("refused", reason)
    return None
