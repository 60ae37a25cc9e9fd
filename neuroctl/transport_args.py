"""Command-line transport options shared by ``neuroctl sim`` and ``neuroctl setpoint``.

The options are turned into the same mapping a deploy file's ``transport:`` section holds and
checked by ``runtime.transport.config``, so the command line and the deploy file accept exactly
the same values.  Only the standard library is imported at module level.
"""

from __future__ import annotations

import argparse

# deploy-file key -> the option that sets it here (for error messages)
FLAGS = {"kind": "--transport", "type": "--transport", "prefix": "--prefix", "listen": "--listen",
         "connect": "--connect", "mode": "--mode", "interface": "--can-interface", "channel": "--can-channel",
         "bitrate": "--can-bitrate", "fd": "--classic-can", "node_id": "--node-id", "zenoh_config": "--zenoh-config",
         "auth.key_file": "--link-key"}


def add_transport_arguments(p: argparse.ArgumentParser, *, default: str | None = None,
                            zenoh_listen_flag: str = "--listen") -> None:
    """The transport options; ``zenoh_listen_flag`` renames Zenoh's --listen where a command needs that name."""
    p.add_argument("--transport", choices=("zenoh", "can"), default=default, required=default is None,
                   help="how samples travel" + (f" (default {default})" if default else ""))
    z = p.add_argument_group("Zenoh (docs/protocol.md)")
    z.add_argument("--prefix", default="neuroctl", help="key-expression prefix of the loop (default neuroctl)")
    z.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="endpoint to connect to, repeatable (default tcp/127.0.0.1:7447, the local controller)")
    z.add_argument(zenoh_listen_flag, dest="listen", action="append", default=None, metavar="ENDPOINT",
                   help="endpoint to listen on, repeatable (default: none)")
    p.set_defaults(_zenoh_listen_flag=zenoh_listen_flag)
    z.add_argument("--mode", choices=("peer", "client"), default="peer",
                   help="Zenoh session mode; 'client' with --connect to a router (default peer)")
    z.add_argument("--zenoh-config", default=None, metavar="FILE.json5",
                   help="Zenoh's own settings (TLS, access control) under ours (docs/deploy.md)")
    c = p.add_argument_group("CAN (docs/protocol.md)")
    c.add_argument("--can-interface", default=None, metavar="NAME",
                   help="any python-can interface: socketcan, pcan, kvaser, slcan, gs_usb, virtual, ... (default: "
                        "python-can's configuration, CAN_INTERFACE or ~/.canrc, else socketcan)")
    c.add_argument("--can-channel", default=None, help="CAN channel (default: python-can's configuration, else can0)")
    c.add_argument("--can-bitrate", type=int, default=None, metavar="BIT/S",
                   help="bit rate, where the interface sets it")
    c.add_argument("--classic-can", action="store_true",
                   help="classic 8-byte frames (runtime/neuroctl_classic.dbc) instead of CAN FD")
    c.add_argument("--node-id", type=int, default=0, help="the loop's node id: frame IDs + 16 x node id (default 0)")
    p.add_argument("--link-key", default=None, metavar="FILE",
                   help="the loop's link key (32 bytes, 'neuroctl keygen --link FILE'): every frame is "
                        "authenticated (HMAC-SHA256); the controller's deploy file names the same key")


def transport_section(args: argparse.Namespace) -> dict:
    """The options as a deploy-file ``transport:`` mapping."""
    if args.transport == "zenoh":
        data: dict = {"kind": "zenoh", "prefix": args.prefix, "mode": args.mode}
        if args.connect is not None:
            data["connect"] = args.connect
        if args.listen is not None:
            data["listen"] = args.listen
        if getattr(args, "zenoh_config", None):
            data["zenoh_config"] = args.zenoh_config
    else:
        data = {"kind": "can", "node_id": args.node_id}
        for key, value in (("interface", args.can_interface), ("channel", args.can_channel),
                           ("bitrate", getattr(args, "can_bitrate", None))):
            if value is not None:
                data[key] = value
        if getattr(args, "classic_can", False):
            data["fd"] = False
    if getattr(args, "link_key", None):
        data["auth"] = {"key_file": args.link_key}
    return data


def make_transport(args: argparse.Namespace, role: str, n_u: int, n_y: int):
    """A checked, not yet opened transport for ``role``; a bad option is one ``UserError`` line."""
    from neuroctl.runtime.transport.config import transport_from_config
    from neuroctl.runtime.yamlconf import ConfigError, Section, UserError

    try:
        return transport_from_config(Section(transport_section(args), "<command line>"), role, n_u, n_y)
    except ConfigError as exc:
        flag = getattr(args, "_zenoh_listen_flag", "--listen") if exc.key == "listen" else FLAGS.get(exc.key, exc.key)
        raise UserError(f"{flag} {exc.value!r}: expected {exc.expected}") from None
