"""The software-in-the-loop plant bridge: the shared ``Plant`` behind a plant-role transport.

It speaks the protocol a real plant gateway speaks (docs/protocol.md): it publishes y and takes
u, so the runtime cannot tell it from a plant.  Two ways of stepping:

- ``run_lockstep`` (deterministic): publish y[k] with seq k and t = k*Ts, wait for u with seq k,
  step, repeat.  If no u[k] comes within ``retry_s`` it publishes y[k] again (same seq: the
  controller answers a repeat with the same u[k] and does not run its model twice).  The
  trajectory then equals ``closed_loop.run_closed_loop``'s for the same controller exactly.
- ``run_realtime``: every Ts * time_scale wall seconds publish y[k] (t = wall clock) and apply
  the latest u received (the resting input until the first one): a plant that does not wait.

Sample convention as in ``sim_bridge.plant``: y[k] is read at k, u[k] applied over [k, k+1).

Like a real gateway it applies an input only within the plant's input bounds (and the tighter
``u_limits`` if given): an input from the wire is clamped there, and every y carries the input
really applied when it was read (``u_applied``, the actuator readback; docs/protocol.md).  The
transport's sequence rules (no one-frame takeover) guard the u it accepts.

Faults (``sim_bridge.faults``): a ``FaultInjector`` on the transport acts on the frames; its
``stall`` makes the gateway hang for K samples: no y goes out, the process plant moves on with
the input held, paced at ``stall_pace_s`` wall seconds a sample so the controller's clock sees it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from neuroctl.runtime.log import event
from neuroctl.runtime.transport.base import Transport
from neuroctl.sim_bridge.closed_loop import Trajectory, setpoint_schedule
from neuroctl.sim_bridge.faults import FaultInjector
from neuroctl.sim_bridge.plant import Plant

RETRY_S = 0.2             # re-publish y[k] after this long without u[k]
FIRST_REPLY_S = 60.0      # the controller may take this long to start (model checks, imports)
STEP_REPLY_S = 10.0       # after that, a silence this long means it is gone


_log = logging.getLogger("neuroctl.sim_bridge.bridge")


class BridgeError(RuntimeError):
    """The loop could not go on: no controller answered, or the caller asked to stop."""


@dataclass
class BridgeRun:
    """What one bridge run saw: the trajectory and how the transport carried it."""

    trajectory: Trajectory
    mode: str
    republished: int = 0       # lockstep: y[k] published again because u[k] was late
    stray_u: int = 0           # accepted u whose seq was not the one awaited (a late reply)
    wall_s: float = 0.0        # from the first u received to the last
    transport: dict = field(default_factory=dict)
    clamped: int = 0           # inputs from the wire outside the plant's bounds or u_limits, clamped
    stall: dict | None = None  # when the gateway hung (wall clock), see PlantBridge

    @property
    def steps(self) -> int:
        return self.trajectory.y.shape[0]

    @property
    def steps_per_s(self) -> float:
        return (self.steps - 1) / self.wall_s if self.wall_s > 0 and self.steps > 1 else 0.0

    def summary(self) -> dict:
        out = {"mode": self.mode, "steps": self.steps, "steps_per_s": round(self.steps_per_s, 1),
               "wall_s": round(self.wall_s, 4), "republished_y": self.republished, "stray_u": self.stray_u,
               "clamped_u": self.clamped, **self.transport}
        if self.stall is not None:
            out["stall"] = {k: v for k, v in self.stall.items() if not k.endswith("_wall")}
        return out


def transport_summary(transport: Transport) -> dict:
    """Counters of either transport as plain JSON: received, sent, rejected by reason, lost, ..."""
    c = transport.counters
    out = {"received": c.received, "sent": c.sent, "rejected": dict(c.rejected), "rejected_total": c.rejected_total}
    link = getattr(transport, "link", None)
    if link is not None:
        out.update(link.as_dict())
    return out


class PlantBridge:
    """One copy (batch 1) of ``plant`` behind ``transport`` (role 'plant', opened by the caller)."""

    def __init__(self, plant: Plant, transport: Transport, *, retry_s: float = RETRY_S,
                 first_reply_s: float = FIRST_REPLY_S, step_reply_s: float = STEP_REPLY_S,
                 should_stop: Callable[[], bool] | None = None, u_limits: tuple | None = None,
                 faults: FaultInjector | None = None, stall_pace_s: float | None = None) -> None:
        if plant.batch != 1:
            raise ValueError(f"the bridge steps one plant copy, got batch {plant.batch}")
        if transport.role != "plant":
            raise ValueError(f"the bridge needs a plant-role transport, got {transport.role!r}")
        self.plant, self.transport = plant, transport
        self.retry_s, self.first_reply_s, self.step_reply_s = retry_s, first_reply_s, step_reply_s
        # Polled while waiting, e.g. "the controller process has exited": fail fast, not at a timeout.
        self.should_stop = should_stop or (lambda: False)
        lo, hi = plant.u_min, plant.u_max
        if u_limits is not None:
            lo, hi = np.maximum(lo, u_limits[0]), np.minimum(hi, u_limits[1])
        self.u_lo, self.u_hi = np.asarray(lo, float), np.asarray(hi, float)
        self._bounds = list(zip(self.u_lo.tolist(), self.u_hi.tolist()))
        self.faults = faults
        if faults is not None:
            faults.attach(transport)
        self.stall_pace_s = plant.ts if stall_pace_s is None else stall_pace_s

    def _applied(self, u, run: BridgeRun) -> np.ndarray:
        """The input the actuator takes: within the plant's bounds and ``u_limits``."""
        # Python floats, as the runtime's limit_floats: a few inputs, every sample of a SIL run.
        vals = np.asarray(u, float).reshape(-1).tolist()
        clamped = [min(max(v, lo), hi) for v, (lo, hi) in zip(vals, self._bounds)]
        if clamped != vals:
            run.clamped += 1
        return np.array(clamped)

    def _stalled(self, k: int) -> bool:
        return self.faults is not None and self.faults.stalled(k)

    def _hang(self, k: int, run: BridgeRun) -> None:
        """One sample of a hung gateway: nothing sent, the wall clock runs on."""
        if run.stall is None:
            run.stall = {"from": k, "samples": 0, "start_wall": time.monotonic()}
        run.stall["samples"] += 1
        self.faults.count("stall")
        time.sleep(self.stall_pace_s)
        run.stall["end_wall"] = time.monotonic()

    def _await_controller(self, give_up: float) -> None:
        """Before y[0]: wait until a controller subscribes, where the transport can tell (Zenoh).

        A y[0] sent to nobody is lost and sent again only after ``retry_s``: a start-up measured
        in steps of 0.2 s.  Waiting for the subscription instead, y[0] goes out the moment the
        controller can take it.  (CAN cannot tell: the retries find it.)
        """
        matched = getattr(self.transport, "wait_for_subscribers", None)
        if matched is None:
            return
        while not matched("y", 0.05):
            if self.should_stop():
                raise BridgeError("stopped while waiting for a controller to subscribe")
            if time.monotonic() > give_up:
                raise BridgeError(f"no input u[0] from the controller within {self.first_reply_s:g} s "
                                  "(no controller subscribed to the plant's outputs)")

    def run_lockstep(self, steps: int, y0=None, y_sp=None,
                     before_step: Callable[[int], None] | None = None) -> BridgeRun:
        """``before_step(k)`` is called before y[k] is first published (``neuroctl sil --kill-runtime``)."""
        plant, tr = self.plant, self.transport
        ys, us = np.empty((steps, plant.n_y)), np.empty((steps, plant.n_u))
        y = plant.reset(y0)[0]
        u_rest = plant.u_rest[0].copy()
        run = BridgeRun(Trajectory(ys, us, setpoint_schedule(y_sp, steps, plant.n_y), u_rest), "lockstep")
        u_held = u_rest.copy()
        first_u_at = last_u_at = 0.0
        logged_restarts = getattr(getattr(tr, "link", None), "restarts", 0)
        for k in range(steps):
            if self._stalled(k):
                self._hang(k, run)
                ys[k], us[k] = y, u_held
                y = plant.step(u_held)[0]
                continue
            t = k * plant.ts  # the same expression as run_closed_loop's, so t is bit-identical
            if before_step is not None:
                before_step(k)
            give_up = time.monotonic() + (self.first_reply_s if k == 0 else self.step_reply_s)
            if k == 0:
                self._await_controller(give_up)
            tr.send("y", k, t, y, u_held)
            silent = 0
            while True:
                sample = tr.recv(self.retry_s)
                if sample is not None and sample.kind == "u" and sample.seq == k:
                    break
                if sample is not None:
                    run.stray_u += 1  # an answer to an earlier y: the controller is behind
                if self.should_stop():
                    raise BridgeError(f"stopped while waiting for u[{k}]")
                if time.monotonic() > give_up:
                    raise BridgeError(f"no input u[{k}] from the controller within "
                                      f"{self.first_reply_s if k == 0 else self.step_reply_s:g} s")
                if sample is None:
                    if silent == 0 and k > 0:
                        event(_log, logging.WARNING, "controller_silent", f"no u[{k}] within {self.retry_s:g} s: "
                              f"re-publishing y[{k}] and holding u {u_held.tolist()}", k=k)
                    silent += 1
                    tr.send("y", k, t, y, u_held)
                    run.republished += 1
            if silent and k > 0:
                event(_log, logging.INFO, "controller_back", f"u[{k}] came after {silent} re-publishes", k=k)
            restarts = getattr(getattr(tr, "link", None), "restarts", 0)
            if restarts != logged_restarts:
                event(_log, logging.WARNING, "stream_restart", f"the controller restarted its stream at step {k} "
                      f"({restarts} restarts so far)", k=k, restarts=restarts)
                logged_restarts = restarts
            last_u_at = time.perf_counter()
            if k == 0:
                first_u_at = last_u_at
                if self.faults is not None:
                    self.faults.arm()  # the link is up: from here on every fault meets a listener
            if run.stall is not None and "resumed_at" not in run.stall:
                run.stall["resumed_at"] = k  # the first sample answered after the hang
                run.stall["answered_wall"] = time.monotonic()
            # The trajectory keeps the input as received (so a controller's bound violation stays
            # visible to the scoring); the plant gets it clamped, and the readback says so.
            u_held = self._applied(sample.values, run)
            ys[k], us[k] = y, sample.values
            y = plant.step(u_held)[0]
        run.wall_s = last_u_at - first_u_at
        run.transport = transport_summary(tr)
        return run

    def run_realtime(self, steps: int | None, y0=None, y_sp=None, time_scale: float = 1.0,
                     stop: Callable[[], bool] | None = None) -> BridgeRun:
        """Step every ``ts * time_scale`` wall seconds until ``steps`` (None: until ``stop``)."""
        plant, tr = self.plant, self.transport
        stop = stop or (lambda: False)
        period = plant.ts * time_scale
        ys, us = [], []
        y = plant.reset(y0)[0]
        u_rest = plant.u_rest[0].copy()
        u = u_rest.copy()
        got_first = False
        first_u_at = last_u_at = 0.0
        start = time.monotonic()
        k = 0
        run = BridgeRun(Trajectory(np.empty((0, plant.n_y)), np.empty((0, plant.n_u)), np.empty((0, plant.n_y)),
                                   u_rest), "realtime")
        while (steps is None or k < steps) and not stop() and not self.should_stop():
            hung = self._stalled(k)
            if not hung:
                tr.send("y", k, time.time(), y, u)
            tick = start + (k + 1) * period
            while (remaining := tick - time.monotonic()) > 0:
                sample = tr.recv(min(remaining, 0.05))
                if sample is not None and sample.kind == "u" and not hung:
                    u = self._applied(sample.values, run)  # the transport refused older or repeated ones
                    last_u_at = time.perf_counter()
                    if not got_first:
                        got_first, first_u_at = True, last_u_at
                        if self.faults is not None:
                            self.faults.arm()
            ys.append(y)
            us.append(u.copy())
            y = plant.step(u)[0]
            k += 1
        n = len(ys)
        run.trajectory = Trajectory(np.array(ys).reshape(n, plant.n_y), np.array(us).reshape(n, plant.n_u),
                                    setpoint_schedule(y_sp, n, plant.n_y), u_rest)
        run.wall_s = last_u_at - first_u_at
        run.transport = transport_summary(tr)
        return run


def save_record(path: str, run: BridgeRun, *, plant_name: str, ts: float) -> None:
    """The run as .npz: y, u, y_sp (NaN if unknown), u_rest, and what made it."""
    traj = run.trajectory
    np.savez(path, y=traj.y, u=traj.u, y_sp=traj.y_sp, u_rest=traj.u_rest, ts=ts, plant=plant_name,
             mode=run.mode, steps_per_s=run.steps_per_s, republished=run.republished)


def load_record(path: str) -> Trajectory:
    with np.load(path) as f:
        return Trajectory(f["y"], f["u"], f["y_sp"], f["u_rest"])
