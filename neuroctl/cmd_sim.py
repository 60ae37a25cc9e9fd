"""neuroctl sim: the simulated plant as a plant gateway on Zenoh or CAN (software in the loop)."""

from __future__ import annotations

import argparse

HELP = "simulate a plant behind a transport: publish y, apply u, exactly like a real plant gateway"
DESCRIPTION = """\
Run a plant description as a plant gateway: it publishes the measured output y and applies the
input u it receives, over Zenoh or CAN, in the protocol of docs/protocol.md.  A controller
('neuroctl run') cannot tell it from a real plant.

  --lockstep  (default) deterministic: publish y[0] (seq 0, t = 0), wait for u with seq 0, step,
              publish y[1] (t = Ts), ...  If u[k] does not come within 0.2 s, y[k] is published
              again; the controller answers a repeat with the same u[k].  The run equals the
              in-process simulation ('neuroctl eval') bit for bit.  Pair it with a controller in
              timing mode 'lockstep'.
  --realtime  a plant that does not wait: every Ts x --time-scale wall seconds publish y[k]
              (t = wall clock) and apply the latest u (the resting input until one comes).
              Pair it with a controller in timing mode 'periodic'.

The plant starts at rest at --y0 (its resting input is the steady-state input for y0).
--gain-scale, --output-noise and --input-noise change the simulated plant only (the controller is
not told), as in 'neuroctl eval'.  --record saves y, u and the resting input as .npz.

Zenoh: by default it connects to tcp/127.0.0.1:7447 (a controller listening on this machine)
with multicast scouting off; --connect/--listen/--mode for other set-ups, --prefix for the loop.
CAN: CAN FD frames of runtime/neuroctl.dbc on --can-interface/--can-channel; the loop's IDs move
by 16 x --node-id.  (python-can's 'virtual' interface only reaches buses of the same process, so
across processes use socketcan; 'neuroctl sil --transport can' runs both ends in one process.)

examples:
  neuroctl run --config examples/deploy_siso_zenoh.yaml &          # a controller, then:
  neuroctl sim --plant siso --transport zenoh --prefix neuroctl/siso --realtime
  neuroctl sim --plant siso --transport zenoh --lockstep --steps 300 --record run.npz
  neuroctl sim --plant distillation --transport can --can-channel can0 --lockstep --steps 2000
  neuroctl sim --plant siso --transport zenoh --connect tcp/192.168.1.10:7447 --mode client --realtime \\
      --gain-scale 1.2 --output-noise 0.01 --seed 3
  neuroctl sim --plant siso --transport zenoh --prefix neuroctl/siso --link-key link.key --u-limits 0:90
  neuroctl sim --plant siso --transport zenoh --prefix neuroctl/siso --lockstep --faults drop=0.1,stall=20@100

Every input from the wire is clamped to the plant's input bounds (and --u-limits) before it is
applied, and each y carries the input really applied (the readback of docs/protocol.md).  A new
sender of u replaces the current one only as docs/protocol.md says ("Streams and takeover").

At the end it prints one JSON line: steps, steps per second, y re-published, and the transport's
counters (received, sent, rejected by reason, lost).
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    from neuroctl.plant_args import add_plant_argument, add_plant_variation_arguments
    from neuroctl.transport_args import add_transport_arguments

    add_plant_argument(p)
    add_transport_arguments(p)
    timing = p.add_mutually_exclusive_group()
    timing.add_argument("--lockstep", dest="realtime", action="store_false", help="step on each u (default)")
    timing.add_argument("--realtime", dest="realtime", action="store_true", help="step every Ts on the wall clock")
    p.set_defaults(realtime=False)
    p.add_argument("--steps", type=int, default=None,
                   help="samples to run (default: 1000 in lockstep, until Ctrl-C in realtime)")
    p.add_argument("--time-scale", type=float, default=1.0, metavar="S",
                   help="realtime: wall seconds per plant second (default 1; 0.01 runs 100x faster)")
    add_plant_variation_arguments(p)
    p.add_argument("--u-limits", default=None, metavar="LO:HI",
                   help="clamp every input from the wire to [LO, HI] as well as the plant's bounds "
                        "(comma tuples for several inputs, e.g. 0,0:90,80)")
    p.add_argument("--faults", default=None, metavar="SPEC",
                   help="inject faults on the link (drop=P,dup=P,reorder=P,delay=K,nan=P,garbage=P,"
                        "oversize=P,stall=K@STEP,spoof=P; docs/reliability.md), seeded by --seed")
    p.add_argument("--wait", type=float, default=60.0, metavar="S",
                   help="lockstep: how long to wait for the controller's first input (default 60 s)")
    p.add_argument("--record", default=None, metavar="FILE.npz", help="save the trajectory (y, u, u_rest)")
    from neuroctl.runtime.log import add_log_arguments

    add_log_arguments(p)


def parse_u_limits(text: str, spec):
    """``LO:HI`` (comma tuples for MIMO) -> (lo, hi) arrays inside the plant's input bounds."""
    import numpy as np

    from neuroctl.plant_args import parse_tuple
    from neuroctl.runtime.yamlconf import UserError

    lo_text, sep, hi_text = text.partition(":")
    if not sep:
        raise UserError(f"--u-limits {text!r}: expected LO:HI, e.g. 0:90 (comma tuples for several inputs)")
    lo = np.array(parse_tuple(lo_text, spec.n_u, "--u-limits low", "input"))
    hi = np.array(parse_tuple(hi_text, spec.n_u, "--u-limits high", "input"))
    if np.any(lo >= hi):
        raise UserError(f"--u-limits {text!r}: each LO must be below its HI")
    return lo, hi


def main(args: argparse.Namespace) -> int:
    import json
    import sys
    import threading

    from neuroctl.plant_args import plant_options
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.sim_bridge.bridge import BridgeError, PlantBridge, save_record
    from neuroctl.stopping import stop_on_signals
    from neuroctl.transport_args import make_transport

    if args.steps is not None and args.steps < 1:
        raise UserError(f"--steps must be at least 1, got {args.steps}")
    if not args.time_scale > 0:
        raise UserError(f"--time-scale must be > 0, got {args.time_scale}")
    opts = plant_options(args)
    spec, plant, y0 = opts.spec, opts.plant(), opts.y0
    u_limits = parse_u_limits(args.u_limits, spec) if args.u_limits else None
    transport = make_transport(args, "plant", spec.n_u, spec.n_y)
    injector = None
    if args.faults:
        from neuroctl.sim_bridge.faults import FaultInjector, parse_faults

        injector = FaultInjector(parse_faults(args.faults), args.seed, forged_y=spec.y_max, forged_u=spec.u_max)

    stop = threading.Event()
    if args.realtime:
        # Ctrl-C / SIGTERM end a realtime run cleanly, so its record is still written.
        stop_on_signals(stop, "neuroctl sim")
    transport.open()
    try:
        bridge = PlantBridge(plant, transport, first_reply_s=args.wait, u_limits=u_limits, faults=injector,
                             stall_pace_s=spec.ts * args.time_scale)
        if args.realtime:
            print(f"neuroctl sim: {spec.name} running in real time, one sample every {spec.ts * args.time_scale:g} s; "
                  "Ctrl-C or SIGTERM stops it" + (f" and writes {args.record}" if args.record else ""),
                  file=sys.stderr, flush=True)
            run = bridge.run_realtime(args.steps, y0, time_scale=args.time_scale, stop=stop.is_set)
        else:
            run = bridge.run_lockstep(args.steps or 1000, y0)
    except BridgeError as exc:
        raise UserError(f"{exc} (is a controller running with the same transport settings, "
                        "in timing mode lockstep?)") from None
    finally:
        transport.close()
    if args.record:
        save_record(args.record, run, plant_name=spec.name, ts=spec.ts)
    print(json.dumps({"plant": spec.name, "transport": args.transport, **run.summary(),
                      **({"faults": injector.summary()} if injector is not None else {}),
                      **({"record": args.record} if args.record else {})}))
    return 0
