"""neuroctl router: Zenoh's own router, in this process, loopback by default."""

from __future__ import annotations

import argparse

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"

HELP = "run a Zenoh router (the library's router mode) for controllers, gateways and operators"
DESCRIPTION = f"""\
Run Zenoh's own router (zenoh.open in mode 'router': the library's router, not a relay of ours),
so an edge site needs no separate zenohd install.  Controllers, plant gateways and operators then
connect to it with 'mode: client' and 'connect: [ENDPOINT]' (docs/protocol.md, docs/deploy.md).

It listens on {DEFAULT_LISTEN} unless --listen says otherwise (repeatable), never scouts by
multicast, and runs until Ctrl-C or SIGTERM.  --config FILE.json5 is a Zenoh configuration file
(Zenoh 1.x keys): TLS and mutual TLS (transport.link.tls.*), access control (access_control),
user/password authentication.  It is read first and our keys are set on top: mode, listen
endpoints and multicast scouting are always the command line's.  docs/deploy.md has a complete
mutual-TLS and access-control set-up with three roles.

examples:
  neuroctl router                                           # loopback, plain TCP
  neuroctl router --listen tcp/192.168.1.10:7447            # the plant network's address, never 0.0.0.0
  neuroctl router --listen tls/192.168.1.10:7447 --config router.json5    # mutual TLS + access control
  neuroctl router --config router.json5 --check             # check the file, start nothing
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help=f"endpoint to listen on, repeatable (default {DEFAULT_LISTEN})")
    p.add_argument("--config", default=None, metavar="FILE.json5", help="Zenoh configuration file (TLS, ACL)")
    p.add_argument("--check", action="store_true", help="build the configuration and exit")


def router_config(listen: list[str], config_file: str | None):
    """The router's ``zenoh.Config``: the file's settings under ours (mode, listen, no scouting)."""
    import json

    import zenoh

    cfg = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    cfg.insert_json5("mode", json.dumps("router"))
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")  # tell nobody about anybody
    return cfg


def main(args: argparse.Namespace) -> int:
    import sys
    import threading
    from pathlib import Path

    from neuroctl.runtime.transport.config import _ENDPOINT
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.stopping import stop_on_signals

    listen = args.listen or [DEFAULT_LISTEN]
    for ep in listen:
        if not _ENDPOINT.match(ep):
            raise UserError(f"--listen {ep!r}: expected a Zenoh endpoint <protocol>/<address>, e.g. {DEFAULT_LISTEN}")
    if args.config and not Path(args.config).is_file():
        raise UserError(f"--config {args.config!r}: expected an existing Zenoh JSON5 configuration file")
    import zenoh

    try:
        cfg = router_config(listen, args.config)
    except (zenoh.ZError, ValueError) as exc:
        raise UserError(f"--config {args.config!r}: Zenoh refuses it: {exc}") from None
    if args.check:
        print(f"neuroctl router: configuration OK (listen {listen}, config {args.config or 'none'})", file=sys.stderr)
        return 0
    stop = threading.Event()
    stop_on_signals(stop, "neuroctl router")
    try:
        session = zenoh.open(cfg)
    except zenoh.ZError as exc:
        raise UserError(f"cannot start the Zenoh router on {listen}: {exc}") from None
    try:
        print(f"neuroctl router: Zenoh router {session.zid()} listening on {', '.join(listen)}", file=sys.stderr,
              flush=True)
        while not stop.wait(0.5):
            pass
    finally:
        session.close()
    print("neuroctl router: stopped", file=sys.stderr)
    return 0
