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

With --config DEPLOY.yaml the transport, the number of outputs and the set-point limits come from
the controller's deploy file: a set point outside setpoint.min/max is refused here with the reason
(exit 2, nothing sent), by the very rule the controller applies ('neuroctl monitor' uses the same
check for its page).

examples:
  neuroctl setpoint --config examples/deploy_siso_zenoh.yaml 5   # checked against the deploy file
  neuroctl setpoint 5                                        # the local controller, prefix neuroctl
  neuroctl setpoint --prefix neuroctl/siso --status 5
  neuroctl setpoint --prefix plant/line1 --mode client --connect tcp/192.168.1.10:7447 2.5,2
  neuroctl setpoint --transport can --can-channel can0 --node-id 1 4.5
  neuroctl setpoint -1.5,0.5                                 # values of any sign
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    from neuroctl.transport_args import add_transport_arguments

    p.add_argument("value", metavar="VALUE[,VALUE]", help="the set point: one number per output, comma-separated")
    p.add_argument("--config", default=None, metavar="DEPLOY.yaml",
                   help="the controller's deploy file: transport, outputs and set-point limits from it "
                        "(the transport options are then not used)")
    add_transport_arguments(p, default="zenoh")
    p.add_argument("--status", action="store_true", help="print the controller's next status record (JSON)")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S",
                   help="how long to wait for a controller / a status record (default 5 s)")


def main(args: argparse.Namespace) -> int:
    import json
    import sys

    from neuroctl.console import say
    from neuroctl.operator import NoController, SetpointSender, check_setpoint, parse_values
    from neuroctl.runtime.yamlconf import UserError

    values = parse_values(args.value)
    if not args.timeout > 0:
        raise UserError(f"--timeout must be > 0, got {args.timeout}")
    if args.config is not None:
        from neuroctl.operator import operator_transport
        from neuroctl.runtime.deploy import load_deploy

        cfg = load_deploy(args.config, verify_model=False)
        refusal = check_setpoint(values, cfg.setpoint, cfg.plant.outputs if cfg.plant else cfg.manifest.outputs)
        if refusal is not None:
            raise UserError(f"set point {values} refused by {args.config}'s setpoint section: {refusal}")
        transport = operator_transport(cfg)
        where = _where(transport)
    else:
        from neuroctl.transport_args import make_transport

        # The operator does not know the plant: n_y is what it was given; the controller checks it.
        transport = make_transport(args, "operator", 1, len(values))
        where = _where(transport)
    transport.open()
    try:
        try:
            SetpointSender(transport).send(values, args.timeout)
        except NoController as exc:
            print(f"neuroctl setpoint: {exc}", file=sys.stderr)
            return 1
        say(args, f"sent set point {values} on {where}")
        if args.status:
            record = transport.recv_status(args.timeout)
            if record is None:
                print(f"neuroctl setpoint: no status record within {args.timeout:g} s", file=sys.stderr)
                return 1
            print(json.dumps(record))
    finally:
        transport.close()
    return 0


def _where(transport) -> str:
    prefix = getattr(transport, "prefix", None)
    if prefix is not None:
        return f"{prefix}/setpoint"
    return f"{transport.channel} node {transport.node_id}"
