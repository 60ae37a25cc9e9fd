"""The operator role, shared by ``neuroctl setpoint`` and ``neuroctl monitor``: check a set point, send it.

    values = parse_values("2.5,2")                       # finite numbers, one per output
    refusal = check_setpoint(values, limits, names)      # the loop's own rule, as one line, or None
    sender = SetpointSender(transport)                   # an opened operator transport
    sender.send(values, timeout_s=5.0)                   # waits for a controller; NoController if none

The range rule is the loop's (``SetpointLimits.refusal``), so a set point refused here is one the
controller would refuse too; the rate is not a refusal (the loop ramps towards the new set point at
``setpoint.max_rate``), so ``ramp_time`` says how long that will take instead.  Only the standard
library and numpy are imported here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from neuroctl.runtime.deploy import DeployConfig, SetpointLimits
    from neuroctl.runtime.transport.base import Transport

# Zenoh may report a matching subscriber a moment before the route carries data.
ROUTE_SETTLE_S = 0.1


class NoController(Exception):
    """No controller subscribed to the set-point key within the timeout: nothing was sent."""


def parse_values(text: str) -> list[float]:
    """``"2.5,2"`` -> ``[2.5, 2.0]``; anything else is a one-line ``UserError``."""
    from neuroctl.runtime.yamlconf import UserError

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UserError(f"set point {text!r} is not a number or a comma-separated tuple of numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise UserError(f"set point {text!r} must be finite")
    return values


def check_setpoint(values: Sequence[float], limits: SetpointLimits, names: Sequence[str] | None = None) -> str | None:
    """Why the controller would refuse ``values`` (its counter name and the numbers), or None."""
    import numpy as np

    arr = np.asarray(values, float).reshape(-1)
    reason = limits.refusal(arr)
    if reason is None:
        return None
    n_y = limits.y_min.size
    names = list(names) if names is not None and len(names) == n_y else [f"y{i + 1}" for i in range(n_y)]
    if reason == "setpoint_length":
        return f"{reason}: {arr.size} value(s) given, the loop has {n_y} output(s) ({', '.join(names)})"
    if reason == "setpoint_nonfinite":
        return f"{reason}: every value must be a finite number"
    outside = [f"{n} = {v:g} outside [{lo:g}, {hi:g}]"
               for n, v, lo, hi in zip(names, arr, limits.y_min, limits.y_max) if not lo <= v <= hi]
    return f"{reason}: " + "; ".join(outside)


def ramp_time(values: Sequence[float], current: Sequence[float] | None, limits: SetpointLimits) -> float:
    """Process seconds the loop needs to ramp from ``current`` to ``values`` (0: at once)."""
    if current is None or len(current) != len(values):
        return 0.0  # the first set point is in force at once
    times = [abs(v - c) / r for v, c, r in zip(values, current, limits.max_rate) if math.isfinite(r) and r > 0]
    return max(times, default=0.0)


def operator_transport(cfg: DeployConfig) -> Transport:
    """The operator-role transport for the loop a deploy file describes (checked, not opened).

    The file holds the controller's endpoints, so on Zenoh the operator connects where the
    controller listens (an unspecified address such as 0.0.0.0 becomes loopback: this machine),
    or to the same routers/peers the controller connects to.  Every other key (prefix, mode, keys
    added later) is kept as written.
    """
    from neuroctl.runtime.transport.config import transport_from_config
    from neuroctl.runtime.yamlconf import Section

    data = dict(cfg.transport.data)
    kind = data.get("kind", data.get("type"))
    if kind == "zenoh" and "listen" in data:
        listen = data.pop("listen")
        listen = [listen] if isinstance(listen, str) else listen
        if not data.get("connect") and isinstance(listen, list):
            data["connect"] = [_reachable(e) if isinstance(e, str) else e for e in listen]
    section = Section(data, cfg.transport.file, cfg.transport.prefix)
    return transport_from_config(section, "operator", cfg.n_u, cfg.n_y)


def _reachable(endpoint: str) -> str:
    """A listen endpoint as a client on this machine reaches it: tcp/0.0.0.0:7447 -> tcp/127.0.0.1:7447."""
    for anywhere, local in (("/0.0.0.0:", "/127.0.0.1:"), ("/[::]:", "/[::1]:")):
        endpoint = endpoint.replace(anywhere, local)
    return endpoint


class SetpointSender:
    """Sends set points on an opened operator transport, each as one ``neuroctl setpoint`` would.

    A controller that already hears another operator adopts a new stream only after ADOPT_AFTER
    consecutive in-order frames, and never again hears a stream it has left behind
    (docs/protocol.md, "Streams and takeover").  So each set point goes out on a stream of its own,
    ADOPT_AFTER times in order: a controller that took the first frame takes the others as the same
    set point again, one that hears another operator adopts it on the last.
    """

    FRAME_GAP_S = 0.01

    def __init__(self, transport: Transport) -> None:
        self.transport = transport
        self._routed = False
        self._sent_before = False   # the transport's own stream serves the first set point

    def send(self, values: Sequence[float], timeout_s: float) -> None:
        """Wait (up to ``timeout_s``) for a controller on the set-point key, then send ``values``."""
        from neuroctl.runtime.transport.sequence import ADOPT_AFTER, new_stream_id

        wait = getattr(self.transport, "wait_for_subscribers", None)
        if wait is not None:  # Zenoh; on CAN the frame goes onto the bus either way
            if not wait("setpoint", timeout_s):
                key = f"{getattr(self.transport, 'prefix', '<prefix>')}/setpoint"
                raise NoController(f"no controller subscribed to {key} within {timeout_s:g} s; nothing sent")
            if not self._routed:
                time.sleep(ROUTE_SETTLE_S)
                self._routed = True
        if self._sent_before:
            self.transport.stream = new_stream_id()
        self._sent_before = True
        for seq in range(ADOPT_AFTER):
            self.transport.send("setpoint", seq, time.time(), list(values))
            time.sleep(self.FRAME_GAP_S)
