"""The far end of the bare ping-pong floors: echo every payload back, nothing else.

    python -m neuroctl.bench.echo zenoh ENDPOINT PREFIX     (a second process, as the runtime is)

Zenoh: a peer session listening on ENDPOINT (the same configuration the transport uses: explicit
endpoints, no scouting), a subscriber on PREFIX/ping whose FIFO channel is read on the main
thread with a blocking ``recv``, and an express REAL_TIME publisher on PREFIX/pong.  The parent
terminates it.
"""

from __future__ import annotations

import sys


def zenoh_echo(endpoint: str, prefix: str) -> None:
    import zenoh
    from neuroctl.runtime.transport.zenoh_transport import zenoh_config
    from zenoh.handlers import FifoChannel

    with zenoh.open(zenoh_config([endpoint], [])) as session:
        pub = session.declare_publisher(f"{prefix}/pong", express=True, priority=zenoh.Priority.REAL_TIME,
                                        congestion_control=zenoh.CongestionControl.BLOCK)
        sub = session.declare_subscriber(f"{prefix}/ping", FifoChannel(1024))
        print("ready", flush=True)
        while True:
            pub.put(sub.recv().payload.to_bytes())


if __name__ == "__main__":
    if len(sys.argv) != 4 or sys.argv[1] != "zenoh":
        sys.exit("usage: python -m neuroctl.bench.echo zenoh ENDPOINT PREFIX")
    zenoh_echo(sys.argv[2], sys.argv[3])
