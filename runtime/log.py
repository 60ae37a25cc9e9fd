"""Logging for the runtime and the bridge: one line per state change, rate-limited, stderr by default.

Loggers are named ``neuroctl.<module>``; ``setup_logging`` (called by the CLI) attaches one
stderr handler to ``neuroctl`` with plain text or JSON lines (``--log-format json``: one object per
line with ``ts``, ``level``, ``logger``, ``msg`` and the record's ``event`` fields).

What is logged is a *change*: the loop enters fallback (and why) and comes back, the plant's
stream restarts, a set point is accepted or rejected, a summary of deadline misses.  Nothing is
logged per sample.  ``RateLimit`` caps each kind of message (its ``event`` name) at ``burst``
lines per ``period_s``; what it held back is counted and said in the next line of that kind, so
a flapping link cannot fill a disk or hide other messages.
"""

from __future__ import annotations

import json
import logging
import sys
import time

LEVELS = ("debug", "info", "warning", "error")
FORMATS = ("text", "json")


class RateLimit(logging.Filter):
    """At most ``burst`` records per ``event`` per ``period_s`` seconds; the rest counted, then reported."""

    def __init__(self, burst: int = 5, period_s: float = 10.0, clock=time.monotonic) -> None:
        super().__init__()
        self.burst, self.period_s, self.clock = burst, period_s, clock
        self._window: dict[str, tuple[float, int]] = {}
        self._held: dict[str, int] = {}

    def filter(self, record: logging.LogRecord) -> bool:
        event = getattr(record, "event", None) or record.getMessage()[:40]
        now = self.clock()
        start, n = self._window.get(event, (now, 0))
        if now - start >= self.period_s:
            start, n = now, 0
        if n >= self.burst:
            self._window[event] = (start, n)
            self._held[event] = self._held.get(event, 0) + 1
            return False
        self._window[event] = (start, n + 1)
        held = self._held.pop(event, 0)
        if held:
            record.msg = f"{record.msg} ({held} similar messages suppressed)"
            record.suppressed = held
        return True


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        out = {"ts": round(record.created, 3), "level": record.levelname.lower(), "logger": record.name,
               "msg": record.getMessage()}
        for key in ("event", "suppressed", "fields"):
            value = getattr(record, key, None)
            if value is not None:
                if key == "fields":
                    out.update(value)
                else:
                    out[key] = value
        return json.dumps(out, default=str)


def setup_logging(level: str = "info", fmt: str = "text", stream=None) -> logging.Logger:
    """The ``neuroctl`` logger with one handler on ``stream`` (stderr), replacing a previous one."""
    root = logging.getLogger("neuroctl")
    for h in list(root.handlers):
        if getattr(h, "_neuroctl", False):
            root.removeHandler(h)
    handler = logging.StreamHandler(stream or sys.stderr)
    handler._neuroctl = True  # type: ignore[attr-defined]
    handler.addFilter(RateLimit())
    handler.setFormatter(JsonFormatter() if fmt == "json" else
                         logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root.addHandler(handler)
    root.setLevel(getattr(logging, level.upper()))
    root.propagate = False
    return root


def event(logger: logging.Logger, level: int, name: str, msg: str, **fields) -> None:
    """Log ``msg`` as the state change ``name`` with structured ``fields`` (JSON output keeps them)."""
    logger.log(level, msg, extra={"event": name, "fields": fields or None})


def add_log_arguments(parser) -> None:
    """``--log-level`` and ``--log-format`` for a command whose work logs (run, sil, sim)."""
    parser.add_argument("--log-level", choices=LEVELS, default="info",
                        help="least severe log line shown on stderr (default: info)")
    parser.add_argument("--log-format", choices=FORMATS, default="text",
                        help="text lines, or one JSON object per line for a log collector (default: text)")
