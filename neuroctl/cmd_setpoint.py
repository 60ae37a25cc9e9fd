"""neuroctl setpoint: send a set point to a running controller from an operator's shell."""

from __future__ import annotations

import argparse

HELP = "send a set point to a running controller (and optionally show its next status record)"
DESCRIPTION = """\
Send one set point, as the operator role of docs/protocol.md: a 'setpoint' sample on
<prefix>/setpoint (Zenoh) or an NC_SETPOINT frame (CAN).  The controller checks it against its
deploy file's setpoint.min/max (a rejected set point is counted in its status, not answered) and
ramps to it at setpoint.max_rate.

VALUE is one number per plant output, comma-separated for several outputs (2.5,2 on the
distillation column).

On Zenoh it first waits (up to --timeout) until a controller subscribes to the set-point key, so a
set point is not sent into the void; with --status it then prints the controller's next status
record as JSON (Zenoh: the full record; CAN: the NC_STATUS summary).  Exit status 1 when no
controller or no status record was seen within --timeout.

examples:
  neuroctl setpoint 5                                        # the local controller, prefix neuroctl
  neuroctl setpoint --prefix neuroctl/siso --status 5
  neuroctl setpoint --prefix plant/line1 --mode client --connect tcp/192.168.1.10:7447 2.5,2
  neuroctl setpoint --transport can --can-channel can0 --node-id 1 4.5
  neuroctl setpoint -- -1.5                                  # a negative value after '--'
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    from neuroctl.transport_args import add_transport_arguments

    p.add_argument("value", metavar="VALUE[,VALUE]", help="the set point: one number per output, comma-separated")
    add_transport_arguments(p, default="zenoh")
    p.add_argument("--status", action="store_true", help="print the controller's next status record (JSON)")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S",
                   help="how long to wait for a controller / a status record (default 5 s)")


def parse_values(text: str) -> list[float]:
    import math

    from neuroctl.runtime.yamlconf import UserError

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UserError(f"set point {text!r} is not a number or a comma-separated tuple of numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise UserError(f"set point {text!r} must be finite")
    return values


def main(args: argparse.Namespace) -> int:
    import json
    import sys
    import time

    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.transport_args import make_transport

    values = parse_values(args.value)
    if not args.timeout > 0:
        raise UserError(f"--timeout must be > 0, got {args.timeout}")
    # The operator does not know the plant: n_y is what it was given; the controller checks it.
    transport = make_transport(args, "operator", 1, len(values))
    transport.open()
    try:
        wait = getattr(transport, "wait_for_subscribers", None)
        if wait is not None:
            if not wait("setpoint", args.timeout):
                print(f"neuroctl setpoint: no controller subscribed to {args.prefix}/setpoint within "
                      f"{args.timeout:g} s; nothing sent", file=sys.stderr)
                return 1
            time.sleep(0.1)  # Zenoh may report the match a moment before the route carries data
        # A controller that already hears another operator adopts a new stream only after a few
        # consecutive in-order frames (docs/protocol.md, "Streams and takeover"): send the same
        # set point that many times; a controller that took the first takes the others as repeats.
        from neuroctl.runtime.transport.sequence import ADOPT_AFTER

        for seq in range(ADOPT_AFTER):
            transport.send("setpoint", seq, time.time(), values)
            time.sleep(0.01)
        where = f"{args.prefix}/setpoint" if args.transport == "zenoh" else f"{args.can_channel} node {args.node_id}"
        print(f"sent set point {values} on {where}", file=sys.stderr)
        if args.status:
            record = transport.recv_status(args.timeout)
            if record is None:
                print(f"neuroctl setpoint: no status record within {args.timeout:g} s", file=sys.stderr)
                return 1
            print(json.dumps(record))
    finally:
        transport.close()
    return 0
