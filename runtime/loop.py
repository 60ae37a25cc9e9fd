"""The loop driver: ``read -> update -> write`` around one ControllerCore and one Transport.

Library API (``neuroctl run`` uses it; ``neuroctl sil`` runs it in a thread or a subprocess):

    from neuroctl.runtime.deploy import load_deploy
    from neuroctl.runtime.loop import build_loop

    cfg = load_deploy("deploy.yaml")               # everything checked before anything starts
    loop = build_loop(cfg)                         # or build_loop(cfg, transport=my_transport)
    status = loop.run(max_steps=None, stop=None)   # blocks; returns the final status record
    loop.stop()                                    # from another thread (or set the ``stop`` Event)

``run`` opens the transport and closes it when it returns (pass ``manage_transport=False`` to
``build_loop`` to keep that yourself).  It returns on ``max_steps`` (argument, else
``timing.max_steps``), on ``stop``, or when the transport raises.

Timing modes (``timing.mode``):

- ``periodic``: a tick every ``ts * time_scale`` wall seconds on the monotonic clock; between
  ticks the loop receives (measurements keep the latest, set points are checked).  At a tick the
  latest measurement is used (sample and hold), including one already waiting when the loop woke
  late (up to 64 waiting samples are taken then, so a flood cannot hold the tick).  A tick woken
  more than a period late counts the skipped ticks as ``deadline_misses`` and does not replay
  them (no bursts of catch-up inputs).
  Jitter is the wake-up lateness against the tick's deadline (after skipping missed slots).
  ``u`` goes out with the tick number as seq, the wall clock as t; the core sees t = k * ts.
- ``lockstep`` (deterministic software-in-the-loop): one step per new measurement; ``u`` answers
  with the measurement's seq and t, and the core sees the measurement's t.  (Sequence order,
  repeats and sender restarts are the transport's to check: it knows the sender's stream id.)
  No sample is ever invented.

Set points (``setpoint`` section): a message outside [min, max] (any element) or of the wrong
length is rejected and counted (``setpoint_range``, ``setpoint_length``); the set point in force
keeps its value.  Rate: an accepted set point becomes the *target*, and the set point in force
ramps towards it by at most ``max_rate * ts`` per step (ramp-limited, never rejected for its rate,
so an operator's step becomes a ramp).  The first set point is in force at once unless
``setpoint.initial`` was given, which is then the start of the ramp.  With no set point at all the
core holds ``initial_u`` (fallback reason ``no_setpoint``).

Staleness: no accepted measurement for ``fallback.stale_timeout_s`` (process seconds, scaled like
everything else, measured on this device's clock from reception, not the sender's stamp) is a
stale period: ``stale: true`` in the status, counted once per period in ``stale_periods``.  In
periodic mode each tick then calls ``core.fallback(t, STALE)`` (hold or safe input, still
limited, history still fed); the first tick after a fresh measurement is back on the model, rate
limited from the held input (bumpless).  Before the first measurement the reason is
``no_measurement`` and no input is sent at all (the plant keeps what it holds).  In lockstep mode
there is no tick to fill: the stale period is flagged and the last input stays applied until the
next measurement.

Bumpless (re)start: the first accepted measurement's ``u_applied`` (the plant gateway's readback
of the input it really applies, docs/protocol.md) becomes u[k-1] and the first row of the
history, so the first move is rate-limited from what the actuator holds.  Without a readback
the loop logs so and starts from ``initial_u``.

Status record (``transport.send_status``, every ``status.period_s`` process seconds and once at
the end; all plain JSON types):

    format "neuroctl.status/1", model, timing, mode ("model"|"fallback"), fallback_reason, stale,
    steps, model_steps, fallback_steps {reason: n}, fallback_entries, stale_periods,
    deadline_misses, jitter_us {last, mean, max, p50, p99} (periodic; percentiles to 1 us), last_step_us,
    max_step_us,
    rejected {transport: {...}, loop: {...}, core: {...}}, limited {rate, bounds}, received, sent,
    link {lost, restarts, resent, send_errors} (or null), u, y, setpoint, setpoint_target, uptime_s,
    t (sample time of the last step), ts, limits {u_min, u_max, du_max, setpoint_min, setpoint_max,
    setpoint_max_rate}, realtime {timer_slack_ns, sched_fifo_priority, cpu_affinity, lock_memory,
    gc_frozen}: what runtime/realtime.py applied at start (a value, or "refused: why")
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from neuroctl.runtime import realtime
from neuroctl.runtime.controller import ControllerCore
from neuroctl.runtime.deploy import DeployConfig, SetpointLimits, make_transport
from neuroctl.runtime.fallback import NO_MEASUREMENT, NO_SETPOINT, STALE
from neuroctl.runtime.log import event
from neuroctl.runtime.notify import Notifier

if TYPE_CHECKING:
    from neuroctl.runtime.transport.base import Sample, Transport

log = logging.getLogger("neuroctl.runtime.loop")

STATUS_FORMAT = "neuroctl.status/1"
JITTER_BINS_US = 10_000  # 1 us bins up to 10 ms (the last bin holds everything later): percentiles in O(1) memory
MAX_WAIT_S = 0.05  # longest single wait in wall seconds, so stop() is honoured within ~50 ms
LATE_TAKE_MAX = 64  # samples a late tick still takes from what is waiting: bounded, so a flood cannot hold the tick
DEADLINE_SUMMARY_S = 60.0  # wall seconds between two log lines summing up deadline misses
_log = logging.getLogger("neuroctl.runtime.loop")


def build_loop(cfg: DeployConfig, transport: Transport | None = None, *, manage_transport: bool = True,
               on_status: Callable[[dict], None] | None = None, notifier: Notifier | None = None) -> ControlLoop:
    """A ready loop for ``cfg``: the core is loaded (and verified again); the transport is not opened yet.

    ``on_status`` is called with every status record too (``neuroctl run --print-status``, tests).
    """
    core = ControllerCore.from_manifest(cfg.model_path, cfg.plant, limits=cfg.limits, fallback=cfg.fallback.policy(),
                                        verify_blob=cfg.verify_blob)
    if transport is None:
        transport = make_transport(cfg)
    return ControlLoop(core, transport, cfg, manage_transport=manage_transport, on_status=on_status,
                       notifier=notifier)


class SetpointFilter:
    """Range check and rate ramp of the set point (see the module docstring)."""

    def __init__(self, limits: SetpointLimits, ts: float) -> None:
        self.limits = limits
        self.max_step = limits.max_rate * ts   # inf where unlimited
        self.target: np.ndarray | None = None if limits.initial is None else limits.initial.copy()
        self.in_force: np.ndarray | None = self.target.copy() if self.target is not None else None

    def offer(self, values: np.ndarray) -> str | None:
        """Accept a new target, or return why not."""
        why = self.limits.refusal(values)
        if why is not None:
            return why
        self.target = values.astype(float, copy=True)
        if self.in_force is None:
            self.in_force = self.target.copy()
        self._ramping = True
        return None

    _ramping = True  # until advance() finds the set point in force at its target

    def advance(self) -> np.ndarray | None:
        """One step of the ramp; the set point in force for this sample."""
        if self.in_force is None:
            return None
        if self._ramping:  # the comparison costs more than the model of a small loop: only after news
            if np.array_equal(self.in_force, self.target):
                self._ramping = False
            else:
                step = np.clip(self.target - self.in_force, -self.max_step, self.max_step)
                self.in_force = self.in_force + step
        return self.in_force


class ControlLoop:
    def __init__(self, core: ControllerCore, transport: Transport, cfg: DeployConfig, *,
                 manage_transport: bool = True, on_status: Callable[[dict], None] | None = None,
                 notifier: Notifier | None = None) -> None:
        self.core, self.transport, self.cfg = core, transport, cfg
        self.manage_transport = manage_transport
        self.on_status = on_status
        # $NOTIFY_SOCKET (systemd Type=notify); a no-op without one.  Pinged from the loop thread.
        self.notifier = notifier if notifier is not None else Notifier()
        self._stop = threading.Event()
        self.realtime: dict = {}
        self._reset_state()
        core.warm_up()  # the session's first-run costs, here rather than on the first ticks
        realtime.freeze_heap()  # the model and buffers are built: the collector need not walk them again

    def _reset_state(self) -> None:
        self.setpoint = SetpointFilter(self.cfg.setpoint, self.cfg.timing.ts)
        self.steps = 0
        self.t: float | None = None   # the core's sample time of the last step
        self.stale = False
        self.stale_periods = 0
        self.deadline_misses = 0
        self.rejected: dict[str, int] = {}
        self._jitter_last = self._jitter_sum = self._jitter_max = 0.0
        self._jitter_n = 0
        self._jitter_hist = [0] * (JITTER_BINS_US + 1)
        self.last_step_us = self.max_step_us = 0.0
        self._y: np.ndarray | None = None
        self._y_wall = 0.0
        self._start_wall = time.monotonic()
        self._seeded = False                  # u[k-1] taken from the first measurement's readback
        self._logged_state: tuple = ("model", None)
        self._logged_restarts = 0
        self._logged_misses = 0
        self._next_miss_summary = self._start_wall + DEADLINE_SUMMARY_S

    # --- control -------------------------------------------------------------------------------

    def stop(self) -> None:
        """Ask ``run`` to return (thread-safe); it does so within about MAX_WAIT_S."""
        self._stop.set()

    def run(self, max_steps: int | None = None, stop: threading.Event | None = None) -> dict[str, Any]:
        """Run until ``max_steps`` steps, ``stop`` or ``self.stop()``; return the final status record."""
        if max_steps is None:
            max_steps = self.cfg.timing.max_steps
        self._stop.clear()
        external = stop

        def stopping() -> bool:
            return self._stop.is_set() or (external is not None and external.is_set())

        if not self.cfg.certify.required:
            # Allowed (SIL, bench work), but never silently: every start says so.
            log.warning("%s: certify.required is false: model %s runs without a certificate check",
                        self.cfg.path, self.cfg.model_path)
        t = self.cfg.timing
        self.realtime = realtime.apply(t.sched_fifo_priority, t.cpu_affinity, t.lock_memory)
        self.core.reset(self.cfg.initial_u)
        if self.manage_transport:
            self.transport.open()
        # The clock starts once the transport is up: opening a session takes milliseconds, and
        # deadlines counted from before it would be missed before the loop had begun.
        self._reset_state()
        try:
            self._next_status = self._start_wall + self._status_period_wall()
            cfg = self.cfg
            event(_log, logging.INFO, "start",
                  f"running {self.core.manifest.name} ({cfg.timing.mode}, ts {cfg.timing.ts:g} s); u[k-1] will be "
                  f"the plant's readback of its applied input if the first measurement carries one, else "
                  f"initial_u {cfg.initial_u.tolist()}", model=self.core.manifest.name)
            self.notifier.ready(f"running {self.core.manifest.name}, waiting for the first measurement")
            if cfg.timing.mode == "lockstep":
                self._run_lockstep(max_steps, stopping)
            else:
                self._run_periodic(max_steps, stopping)
            self.notifier.stopping()
            final = self.status()
            self._log_changes(final_summary=True)
            self._publish(final)
            event(_log, logging.INFO, "stop", f"stopped after {self.steps} steps", steps=self.steps)
            return final
        finally:
            if self.manage_transport:
                self.transport.close()

    # --- the two timing modes ---------------------------------------------------------------------

    def _run_periodic(self, max_steps: int | None, stopping) -> None:
        ts, scale = self.cfg.timing.ts, self.cfg.timing.time_scale
        period = ts * scale
        stale_wall = self.cfg.fallback.stale_timeout_s * scale
        clock = time.monotonic
        self._y_wall = self._start_wall   # the first measurement is due within the stale timeout
        deadline = self._start_wall + period
        core, send = self.core, self.transport.send
        k = 0
        while max_steps is None or k < max_steps:
            self._receive_until(deadline, stopping)
            if stopping():
                return
            now = clock()
            late = now - deadline
            if late >= period:
                missed = int(late // period)
                self.deadline_misses += missed
                deadline += missed * period
                late -= missed * period
            self._record_jitter(late)  # lateness within the slot; whole missed slots are counted above
            t0 = time.perf_counter_ns()
            t = k * ts
            sp = self.setpoint.advance()
            if now - self._y_wall > stale_wall:
                self._mark_stale(True)
                u = core.fallback(t, STALE)
            else:
                self._mark_stale(False)
                if self._y is None:
                    u = core.fallback(t, NO_MEASUREMENT)
                elif sp is None:
                    u = core.fallback(t, NO_SETPOINT)
                else:
                    u = core.update(self._y, sp, t)
            if self._y is not None:
                # Before the first measurement nothing is sent: the runtime does not know yet what
                # the actuator holds (its readback comes with y), and the plant keeps its own input.
                send("u", k, time.time(), u)
            self._record_step(t0, t)
            k += 1
            deadline += period
            self._log_changes()
            self._maybe_status(clock())

    def _run_lockstep(self, max_steps: int | None, stopping) -> None:
        stale_wall = self.cfg.fallback.stale_timeout_s * self.cfg.timing.time_scale
        clock = time.monotonic
        self._y_wall = self._start_wall
        core, recv, send = self.core, self.transport.recv, self.transport.send
        while (max_steps is None or self.steps < max_steps) and not stopping():
            sample = recv(MAX_WAIT_S)
            now = clock()
            accepted = sample is not None and self._accept(sample, now)
            if accepted and sample.kind == "y":
                t0 = time.perf_counter_ns()
                self._mark_stale(False)
                sp = self.setpoint.advance()
                u = core.fallback(sample.t, NO_SETPOINT) if sp is None else core.update(self._y, sp, sample.t)
                send("u", sample.seq, sample.t, u)
                self._record_step(t0, sample.t)
            elif now - self._y_wall > stale_wall:
                # Nothing to answer, so nothing is sent; flagged so the operator sees it.
                self._mark_stale(True)
            self._log_changes()
            self.notifier.ping(now)
            self._maybe_status(now)

    # --- pieces -----------------------------------------------------------------------------

    def _receive_until(self, deadline: float, stopping) -> None:
        clock, recv = time.monotonic, self.transport.recv
        while True:
            remaining = deadline - clock()
            if stopping():
                return
            if remaining <= 0:
                break
            sample = recv(min(remaining, MAX_WAIT_S))
            self.notifier.ping()
            if sample is not None:
                self._accept(sample, clock())
        # What arrived before the tick is the tick's to use, even when the loop woke too late to
        # wait for it (a loaded machine, a slow first open): take what is already waiting.
        for _ in range(LATE_TAKE_MAX):
            sample = recv(0.0)
            if sample is None:
                return
            self._accept(sample, clock())

    def _accept(self, s: Sample, now: float) -> bool:
        """Take in one received sample; True when it was an accepted measurement or set point."""
        values = np.asarray(s.values, float).reshape(-1)
        if s.kind == "y":
            if values.shape != (self.cfg.n_y,):
                return self._reject("y_length")
            if not np.isfinite(values).all():  # the method: np.all's Python wrapper costs more
                return self._reject("y_nonfinite")
            if not self._seeded:
                self._seed_from_readback(s)
            self._y, self._y_wall = values, now
            return True
        if s.kind == "setpoint":
            why = self.setpoint.offer(values)
            if why is None:
                event(_log, logging.INFO, "setpoint_accepted", f"set point {values.tolist()} accepted",
                      setpoint=values.tolist())
                return True
            lim = self.cfg.setpoint
            event(_log, logging.WARNING, "setpoint_rejected",
                  f"set point {values.tolist()} rejected ({why}; accepted: [{lim.y_min.tolist()}, "
                  f"{lim.y_max.tolist()}])", setpoint=values.tolist(), reason=why)
            return self._reject(why)
        return self._reject("unexpected_kind")

    def _seed_from_readback(self, s: Sample) -> None:
        """Bumpless (re)start: u[k-1] is what the actuator really holds, when the plant says so."""
        self._seeded = True
        readback = getattr(s, "u_applied", None)
        if readback is not None:
            ua = np.asarray(readback, float).reshape(-1)
            if ua.shape == (self.cfg.n_u,) and np.all(np.isfinite(ua)):
                self.core.seed_input(ua)
                event(_log, logging.INFO, "seeded", f"bumpless start: u[k-1] = {ua.tolist()}, the plant's "
                      "readback of its applied input; the first move is rate-limited from it", u=ua.tolist())
                return
            self._reject("u_applied_invalid")
        event(_log, logging.WARNING, "no_readback",
              f"the plant reports no applied input (u_applied) in its y frames: u[k-1] starts from initial_u "
              f"{self.cfg.initial_u.tolist()}, not from what the actuator holds", u=self.cfg.initial_u.tolist())

    def _log_changes(self, final_summary: bool = False) -> None:
        """One log line per change of state: fallback and back, a plant stream restart, deadline misses."""
        core = self.core
        state = ("fallback", "stale") if self.stale else (core.mode, core.fallback_reason)
        if state != self._logged_state:
            if state[0] == "fallback":
                event(_log, logging.WARNING, "fallback", f"model -> fallback ({state[1]}): "
                      f"{self.cfg.fallback.mode} input {core.u.tolist()}", reason=state[1], u=core.u.tolist())
            else:
                event(_log, logging.INFO, "model", f"fallback ({self._logged_state[1]}) -> model", reason=None)
            self._logged_state = state
        link = getattr(self.transport, "link", None)
        restarts = getattr(link, "restarts", 0) if link is not None else 0
        if restarts != self._logged_restarts:
            event(_log, logging.WARNING, "stream_restart", f"a sender restarted its stream (new stream id; "
                  f"{restarts} restarts so far)", restarts=restarts)
            self._logged_restarts = restarts
        now = time.monotonic()
        if self.deadline_misses != self._logged_misses and (final_summary or now >= self._next_miss_summary):
            n = self.deadline_misses - self._logged_misses
            event(_log, logging.WARNING, "deadline_misses", f"{n} deadline misses (ticks skipped) since the last "
                  f"summary, {self.deadline_misses} in all; max jitter {self._jitter_max:.0f} us",
                  misses=n, total=self.deadline_misses)
            self._logged_misses = self.deadline_misses
            self._next_miss_summary = now + DEADLINE_SUMMARY_S

    def _reject(self, reason: str) -> bool:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        return False

    def _mark_stale(self, stale: bool) -> None:
        if stale and not self.stale:
            self.stale_periods += 1
        self.stale = stale

    def _record_jitter(self, late_wall: float) -> None:
        us = max(0.0, late_wall) * 1e6
        self._jitter_last = us
        self._jitter_sum += us
        self._jitter_n += 1
        self._jitter_hist[int(us) if us < JITTER_BINS_US else JITTER_BINS_US] += 1
        if us > self._jitter_max:
            self._jitter_max = us

    def _jitter_percentile(self, q: float) -> float:
        """The q-th percentile of the jitter so far, to the 1 us bin (upper edge), from the histogram."""
        rank, seen = q / 100.0 * self._jitter_n, 0
        for i, n in enumerate(self._jitter_hist):
            seen += n
            if n and seen >= rank:
                return float(min(i + 1, self._jitter_max)) if i < JITTER_BINS_US else self._jitter_max
        return 0.0

    def _record_step(self, t0_ns: int, t: float) -> None:
        self.steps += 1
        self.t = t
        us = (time.perf_counter_ns() - t0_ns) / 1e3
        self.last_step_us = us
        if us > self.max_step_us:
            self.max_step_us = us

    def _status_period_wall(self) -> float:
        p = self.cfg.status.period_s
        return math.inf if p <= 0 else p * self.cfg.timing.time_scale

    def _maybe_status(self, now: float) -> None:
        if now >= self._next_status:
            self._publish(self.status())
            period = self._status_period_wall()
            self._next_status += period
            if self._next_status <= now:  # fell behind (e.g. a stall): do not send a burst
                self._next_status = now + period

    # --- status -----------------------------------------------------------------------------

    def _publish(self, record: dict[str, Any]) -> None:
        self.transport.send_status(record)
        if self.on_status is not None:
            self.on_status(record)

    def status(self) -> dict[str, Any]:
        core, c = self.core, self.core.counters
        mode = "fallback" if self.stale or core.mode == "fallback" else "model"
        reason = STALE if self.stale else core.fallback_reason
        sp, target = self.setpoint.in_force, self.setpoint.target
        tc = self.transport.counters
        link = getattr(self.transport, "link", None)
        return {
            "format": STATUS_FORMAT,
            "model": core.manifest.name,
            "timing": self.cfg.timing.mode,
            "mode": mode,
            "fallback_reason": reason if mode == "fallback" else None,
            "stale": self.stale,
            "steps": self.steps,
            "model_steps": c.model_steps,
            "fallback_steps": dict(c.fallback_steps),
            "fallback_entries": c.fallback_entries,
            "stale_periods": self.stale_periods,
            "deadline_misses": self.deadline_misses,
            "jitter_us": (None if self.cfg.timing.mode == "lockstep" else {
                "last": round(self._jitter_last, 1),
                "mean": round(self._jitter_sum / self._jitter_n, 1) if self._jitter_n else 0.0,
                "max": round(self._jitter_max, 1),
                "p50": round(self._jitter_percentile(50), 1),
                "p99": round(self._jitter_percentile(99), 1)}),
            "last_step_us": round(self.last_step_us, 1),
            "max_step_us": round(self.max_step_us, 1),
            "rejected": {"transport": dict(tc.rejected), "loop": dict(self.rejected), "core": dict(c.rejected)},
            "limited": dict(c.limited),
            "received": tc.received,
            "sent": tc.sent,
            # Zenoh and CAN transports also count gaps, sender restarts and lockstep resends.
            "link": link.as_dict() if link is not None and hasattr(link, "as_dict") else None,
            "u": core.u.tolist(),
            "y": None if self._y is None else self._y.tolist(),
            "setpoint": None if sp is None else sp.tolist(),
            "setpoint_target": None if target is None else target.tolist(),
            "uptime_s": round(time.monotonic() - self._start_wall, 3),
            "t": self.t,
            "ts": self.cfg.timing.ts,
            "limits": self._limits_record(),
            "realtime": dict(self.realtime),
        }

    def _limits_record(self) -> dict[str, list]:
        """The limits in force, so that an operator client can draw and check them without the deploy file."""
        lim, sp = self.core.limits, self.cfg.setpoint
        return {"u_min": lim.u_min.tolist(), "u_max": lim.u_max.tolist(), "du_max": lim.du_max.tolist(),
                "setpoint_min": sp.y_min.tolist(), "setpoint_max": sp.y_max.tolist(),
                # null where the set point is not ramped (inf): the status JSON is strict
                "setpoint_max_rate": [r if math.isfinite(r) else None for r in sp.max_rate.tolist()]}
