"""The deploy file's ``transport:`` section -> a Transport (reference: docs/protocol.md, "Configuration").

    transport:                          transport:
      kind: zenoh                         kind: can
      prefix: neuroctl/siso               interface: socketcan      # or virtual (tests)
      mode: peer                          channel: can0
      listen: [tcp/127.0.0.1:7447]        node_id: 0                # IDs = DBC IDs + 16 * node_id
      connect: []                         bitrate: 500000           # where the interface sets it
      multicast_scouting: false           data_bitrate: 2000000
      zenoh_config: zenoh.json5 # TLS...  bitrate_switch: true
      auth: {key_file: link.key}          auth: {key_file: link.key}

Nothing is imported from zenoh or python-can here: the chosen transport imports its library when
it opens, so a CAN device needs no Zenoh and ``--check`` works before the bus is up.
"""

from __future__ import annotations

import re
from pathlib import Path

from neuroctl.runtime.transport.base import ROLES, Transport
from neuroctl.runtime.yamlconf import _MISSING, Section

KINDS = ("zenoh", "can")
ZENOH_KEYS = ("kind", "prefix", "mode", "listen", "connect", "multicast_scouting", "zenoh_config", "auth",
              "connect_timeout_s")
CAN_KEYS = ("kind", "interface", "channel", "node_id", "bitrate", "data_bitrate", "bitrate_switch", "auth", "fd",
            "options")
DEFAULT_CAN_INTERFACE, DEFAULT_CAN_CHANNEL = "socketcan", "can0"  # where neither we nor python-can are told
# Keys of the CAN section that python-can's own configuration (can.ini, CAN_* variables) may supply.
CAN_BUS_KEYS = ("interface", "channel", "bitrate", "data_bitrate", "fd")
ZENOH_MODES = ("peer", "client")
# <protocol>/<address>[#config]: tcp/127.0.0.1:7447, udp/[::1]:7447, tls/host:7447, unixsock-stream/path
_ENDPOINT = re.compile(r"^[a-z][a-z0-9-]*/\S+$")
# A key-expression prefix: chunks of plain characters separated by single '/', no wildcards.
_PREFIX = re.compile(r"^[^/*$?#\s]+(/[^/*$?#\s]+)*$")


def transport_from_config(section: Section, role: str, n_u: int, n_y: int, *,
                          silence_s: float | None = None) -> Transport:
    """Check ``section`` completely and build (not open) the transport for ``role``.

    ``silence_s``: how long (wall seconds) the current sender of a kind must be silent before a new
    stream may replace it at once; the controller passes its stale timeout.
    """
    from neuroctl.runtime.transport.sequence import DEFAULT_SILENCE_S

    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}, got {role!r}")
    kind = _kind(section)
    extra = {"key": _link_key(section), "silence_s": DEFAULT_SILENCE_S if silence_s is None else silence_s}
    if kind == "zenoh":
        return _zenoh(section, role, n_u, n_y, extra)
    return _can(section, role, n_u, n_y, extra)


def _relative(section: Section, value: str) -> Path:
    p = Path(value).expanduser()
    return p if p.is_absolute() or section.file.startswith("<") else Path(section.file).parent / p


def _link_key(section: Section) -> bytes | None:
    """``auth: {key_file: FILE}``: the loop's link key (32 bytes); relative to the deploy file."""
    from neuroctl.runtime.transport.auth import load_link_key

    if not section.has("auth"):
        return None
    auth = section.section("auth")
    auth.unknown_keys(("key_file",))
    name = auth.get_str("key_file")
    what = "--link-key" if section.file.startswith("<") else f"{section.file}: {auth.key('key_file')}"
    return load_link_key(_relative(section, name), what)


def _kind(section: Section) -> str:
    # 'kind' is the key (docs/deploy.md, examples/); 'type' is accepted as its synonym.
    if section.has("kind") and section.has("type"):
        raise section.error("type", section.raw("type"), "either 'kind' or 'type', not both")
    if not (section.has("kind") or section.has("type")):
        raise section.error("kind", _MISSING, "one of " + ", ".join(KINDS) + " (which transport to use)")
    name = "type" if section.has("type") else "kind"
    return section.get_str(name, choices=KINDS)


def _zenoh(section: Section, role: str, n_u: int, n_y: int, extra: dict) -> Transport:
    from neuroctl.runtime.transport.zenoh_transport import (
        DEFAULT_CONNECT_TIMEOUT_S,
        DEFAULT_ENDPOINT,
        DEFAULT_PREFIX,
        ZenohTransport,
    )

    section.unknown_keys(ZENOH_KEYS + ("type",))
    prefix = section.get_str("prefix", DEFAULT_PREFIX)
    if not _PREFIX.match(prefix):
        raise section.error("prefix", prefix, "a key-expression prefix like 'neuroctl/line1' "
                                              "(no wildcards * $ ? #, no empty chunks, no spaces)")
    mode = section.get_str("mode", "peer", choices=ZENOH_MODES)
    listen = _endpoints(section, "listen")
    connect = _endpoints(section, "connect")
    if listen is None and connect is None:
        # Defaults for one machine: the controller listens on loopback, the others connect to it.
        hub = role == "controller" and mode == "peer"
        listen, connect = ([DEFAULT_ENDPOINT], []) if hub else ([], [DEFAULT_ENDPOINT])
    listen, connect = listen or [], connect or []
    if mode == "client":
        if listen:
            raise section.error("listen", listen, "no listen endpoints in mode 'client' (a client only "
                                                  "connects; use mode 'peer' to listen)")
        if not connect:
            raise section.error("connect", connect, "at least one router endpoint in mode 'client'")
    if not listen and not connect:
        raise section.error("listen", listen, "at least one listen or connect endpoint")
    scouting = section.get_bool("multicast_scouting", False)
    config_file = None
    if section.has("zenoh_config"):
        name = section.get_str("zenoh_config")
        config_file = _relative(section, name)
        if not config_file.is_file():
            raise section.error("zenoh_config", name, f"an existing Zenoh JSON5 configuration file "
                                                      f"(looked for {config_file})")
    timeout = section.get_float("connect_timeout_s", DEFAULT_CONNECT_TIMEOUT_S, min=0.0)
    return ZenohTransport(role, prefix, n_u, n_y, listen=listen, connect=connect, mode=mode,
                          multicast_scouting=scouting, config_file=None if config_file is None else str(config_file),
                          connect_timeout_s=timeout, **extra)


def _endpoints(section: Section, name: str) -> list[str] | None:
    if not section.has(name):
        return None
    value = section.raw(name)
    if isinstance(value, str):
        value = [value]  # one endpoint need not be written as a list
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise section.error(name, value, "a list of Zenoh endpoints like tcp/127.0.0.1:7447")
    for v in value:
        if not _ENDPOINT.match(v):
            raise section.error(name, v, "a Zenoh endpoint <protocol>/<address>, e.g. tcp/127.0.0.1:7447")
    return list(value)


def _can(section: Section, role: str, n_u: int, n_y: int, extra: dict) -> Transport:
    from neuroctl.runtime.transport.can_classic import CLASSIC_MAX_NODE_ID
    from neuroctl.runtime.transport.can_transport import MAX_NODE_ID, MAX_VALUES, MAX_VALUES_KEYED, CanTransport

    section.unknown_keys(CAN_KEYS + ("type",))
    capacity = MAX_VALUES if extra["key"] is None else MAX_VALUES_KEYED
    if max(n_u, n_y) > capacity:
        name = "type" if section.has("type") else "kind"
        keyed = " with a link key (the MAC takes two values' room)" if extra["key"] else ""
        raise section.error(name, "can", f"a loop of at most {capacity} inputs and outputs for CAN{keyed} "
                                         f"(this model has n_u={n_u}, n_y={n_y}); use kind: zenoh")
    bus = _python_can_config(section)
    fd = bool(bus.get("fd", True))
    node_id = section.get_int("node_id", 0, min=0)
    max_node = MAX_NODE_ID if fd else CLASSIC_MAX_NODE_ID
    if node_id > max_node:
        raise section.error("node_id", node_id, f"an integer 0..{max_node}" + ("" if fd else " on classic CAN"))
    brs = section.get_bool("bitrate_switch", True)
    return CanTransport(role, n_u, n_y, interface=bus["interface"], channel=bus.get("channel"), node_id=node_id,
                        bitrate=bus.get("bitrate"), data_bitrate=bus.get("data_bitrate"), bitrate_switch=brs,
                        fd=fd, bus_options=bus["options"], **extra)


def _python_can_config(section: Section) -> dict:
    """interface, channel, bitrate, data_bitrate, fd from the section, the rest from python-can's sources.

    A key the deploy file leaves out is looked up where python-can looks (``can.util.load_config``:
    can.rc, the CAN_INTERFACE / CAN_CHANNEL / CAN_BITRATE variables, ~/.canrc, /etc/can.conf);
    where none names an interface, socketcan on can0.
    ``options`` is a mapping passed to ``can.Bus`` as further keywords (pcan's timing, gs_usb's
    serial, ...).  python-can is imported here, not at module level, so a Zenoh device needs none.
    """
    import can

    given: dict = {}
    if section.has("interface"):
        given["interface"] = section.get_str("interface")
    if section.has("channel"):
        channel = section.raw("channel")
        if isinstance(channel, bool) or not isinstance(channel, (str, int)) or channel == "":
            raise section.error("channel", channel, "a CAN channel such as can0, PCAN_USBBUS1 or 0")
        given["channel"] = channel
    for name in ("bitrate", "data_bitrate"):
        rate = _optional_rate(section, name)
        if rate is not None:
            given[name] = rate
    if section.has("fd"):
        given["fd"] = section.get_bool("fd")
    options = section.raw("options", {})
    if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
        raise section.error("options", options, "a mapping of further python-can keywords (can.Bus(**options))")
    clash = sorted(set(options) & set(CAN_BUS_KEYS + ("can_filters", "receive_own_messages")))
    if clash:
        raise section.error(f"options.{clash[0]}", options[clash[0]], f"no '{clash[0]}' here: it is a key of its "
                            "own in the CAN section (or set by neuroctl)")
    try:
        bus = can.util.load_config(config=given)
    except can.CanInterfaceNotImplementedError:
        bus = {}  # python-can says so both for an unknown name and for none found anywhere
        if "interface" in given:
            raise section.error("interface", given["interface"], "a python-can interface: "
                                + ", ".join(sorted(can.VALID_INTERFACES))) from None
    if not bus.get("interface"):  # nothing anywhere: a Linux device's usual bus
        bus = {**bus, "interface": DEFAULT_CAN_INTERFACE, "channel": bus.get("channel") or DEFAULT_CAN_CHANNEL}
    return {**{k: bus.get(k) for k in CAN_BUS_KEYS if bus.get(k) is not None}, "interface": bus["interface"],
            "options": dict(options)}


def _optional_rate(section: Section, name: str) -> int | None:
    if section.raw(name, None) is None:
        return None
    return section.get_int(name, min=1)
