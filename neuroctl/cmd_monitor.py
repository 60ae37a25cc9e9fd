"""neuroctl monitor: watch and steer a running loop in a browser (neuroctl/monitor/)."""

from __future__ import annotations

import argparse

HELP = "watch a running loop in a browser: live trends of y, u and set points, status, set-point entry"
DESCRIPTION = """\
Join a running controller as an operator (docs/protocol.md) and serve a local web page with:

  - live trends per signal: y with its set point in force (dashed) and target, u as the
    zero-order-hold steps the plant saw with its bounds, and the input moves against the rate limit;
    fallback periods shaded; signal names and units from the plant description;
  - the mode (model or fallback, and why), stale flag, deadline misses, jitter, step time, rejected
    frames by reason, link losses and restarts;
  - a set-point entry checked by the same rule as 'neuroctl setpoint' (the controller's own); a
    refusal says why on the page, an accepted one shows how long its ramp takes.

The page needs no internet (its scripts ship in the package) and is updated by push (WebSocket).
It listens on loopback only unless --listen says otherwise: whoever reaches the page can move the
plant.  GET /api/status returns the latest status record and the trend buffers as JSON.

The trends have one point per status record: set the deploy file's status.period_s to the sample
time (or below) to see every sample.  Over CAN the status frame carries no y or u: the page then
shows the status counters only.

With --config the transport, the names, units and all limits come from the controller's deploy
file (the monitor connects where the controller listens).  Without it, give the transport options
of 'neuroctl setpoint'; the limits then come from the status records and --plant names the signals.

examples:
  neuroctl monitor --config examples/deploy_siso_zenoh.yaml          # then open http://127.0.0.1:8050/
  neuroctl monitor --prefix neuroctl/siso --connect tcp/127.0.0.1:7447 --plant siso
  neuroctl monitor --config deploy.yaml --listen 127.0.0.1:0         # any free port (printed)
  curl -s http://127.0.0.1:8050/api/status | python -m json.tool     # the same data for scripts
  curl -s -H 'Content-Type: application/json' -d '{"values": [5]}' http://127.0.0.1:8050/api/setpoint
"""

DEFAULT_LISTEN = "127.0.0.1:8050"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from neuroctl.transport_args import add_transport_arguments

    p.add_argument("--config", default=None, metavar="DEPLOY.yaml",
                   help="the controller's deploy file: transport, names, units and limits from it")
    p.add_argument("--listen", dest="serve", default=DEFAULT_LISTEN, metavar="HOST:PORT",
                   help=f"where the page is served (default {DEFAULT_LISTEN}, loopback; port 0: any free port)")
    p.add_argument("--plant", default=None,
                   help="without --config: the plant description that names the signals and their units")
    p.add_argument("--window", type=float, default=300.0, metavar="S",
                   help="trend window shown at first, in the loop's seconds (the page can change it; default 300)")
    p.add_argument("--history", type=int, default=20000, metavar="N",
                   help="status records kept for the trends (default 20000)")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S",
                   help="how long a set point waits for a controller, then for its answer (default 5 s)")
    add_transport_arguments(p, default="zenoh", zenoh_listen_flag="--zenoh-listen")


def parse_listen(text: str) -> tuple[str, int]:
    from neuroctl.runtime.yamlconf import UserError

    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise UserError(f"--listen {text!r}: expected HOST:PORT, e.g. {DEFAULT_LISTEN}")
    return host, int(port)


def main(args: argparse.Namespace) -> int:
    import sys

    from neuroctl.runtime.yamlconf import UserError

    host, port = parse_listen(args.serve)
    for flag, value in (("--window", args.window), ("--timeout", args.timeout)):
        if not value > 0:
            raise UserError(f"{flag} must be > 0, got {value}")
    if args.history < 10:
        raise UserError(f"--history must be at least 10 records, got {args.history}")
    info, transport = _loop(args)
    try:
        from neuroctl.monitor.server import LOOPBACK, serve
    except ModuleNotFoundError as exc:
        if exc.name != "aiohttp":
            raise
        raise UserError("neuroctl monitor needs aiohttp; install it with: pip install 'neuroctl[monitor]'") from None

    if host not in LOOPBACK:
        print(f"neuroctl monitor: serving on {host}, not loopback: whoever reaches this port can send set points",
              file=sys.stderr)

    def announce(url: str) -> None:
        print(f"neuroctl monitor: serving {url} (Ctrl-C stops); joined {info.transport}", file=sys.stderr,
              flush=True)

    serve(info, transport, host, port, capacity=args.history, window_s=args.window, send_timeout_s=args.timeout,
          confirm_timeout_s=args.timeout, announce=announce)
    return 0


def _loop(args: argparse.Namespace):
    """The loop info and the (not opened) operator transport that --config or the options describe."""
    from neuroctl.monitor.loopinfo import LoopInfo

    if args.config is not None:
        from neuroctl.operator import operator_transport
        from neuroctl.runtime.deploy import load_deploy

        cfg = load_deploy(args.config, verify_model=False)
        transport = operator_transport(cfg)
        return LoopInfo.from_deploy(cfg, _describe(transport)), transport
    from neuroctl.transport_args import make_transport

    plant = None
    if args.plant is not None:
        from neuroctl.runtime.plant_spec import load_plant_spec

        plant = load_plant_spec(args.plant)
    # n_u/n_y only size the samples an operator receives, and it receives none (status only).
    n_y = plant.n_y if plant is not None else 1
    transport = make_transport(args, "operator", plant.n_u if plant is not None else 1, n_y)
    return LoopInfo.from_plant(plant, _describe(transport)), transport


def _describe(transport) -> str:
    prefix = getattr(transport, "prefix", None)
    if prefix is not None:
        return f"Zenoh {prefix}/* via {', '.join(transport.connect or transport.listen)}"
    return f"CAN {transport.channel} node {transport.node_id}"
