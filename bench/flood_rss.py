"""A flood of 1 MiB payloads on a controller's y key: RSS and the receive loop's longest wait.

    python bench/flood_rss.py [--payloads 21382] [--size 1048576]

A controller-role ZenohTransport runs in a child process on loopback, receiving in a loop and
reporting its RSS (from /proc) before, at the peak of and after the flood; this process floods
its y key through a bare Zenoh session. Oversize payloads must be dropped and counted before they
are copied out of Zenoh (``oversize``), queues must stay bounded, and RSS must come back.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

CHILD = r"""
import json, sys, threading, time
from neuroctl.runtime.transport.zenoh_transport import ZenohTransport

def rss_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024

ep = sys.argv[1]
ctrl = ZenohTransport("controller", "bench/flood", 1, 1, listen=[ep])
ctrl.open()
print(json.dumps({"rss_mb": rss_mb(), "phase": "ready"}), flush=True)
stop = threading.Event()
threading.Thread(target=lambda: (sys.stdin.readline(), stop.set()), daemon=True).start()
peak, longest = rss_mb(), 0.0
while not stop.is_set():
    t0 = time.perf_counter()
    ctrl.recv(0.05)
    longest = max(longest, time.perf_counter() - t0 - 0.05)
    peak = max(peak, rss_mb())
print(json.dumps({"rss_mb": rss_mb(), "peak_mb": peak, "longest_extra_wait_ms": round(longest * 1e3, 1),
                  "rejected": ctrl.counters.rejected, "received": ctrl.counters.received, "phase": "after"}),
      flush=True)
ctrl.close()
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--payloads", type=int, default=21382)
    ap.add_argument("--size", type=int, default=1 << 20)
    ap.add_argument("--settle", type=float, default=5.0, help="seconds to keep receiving after the flood")
    args = ap.parse_args()
    import socket

    import zenoh
    from neuroctl.runtime.transport.zenoh_transport import zenoh_config

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    child = subprocess.Popen([sys.executable, "-c", CHILD, ep], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             text=True)
    ready = json.loads(child.stdout.readline())
    session = zenoh.open(zenoh_config([], [ep]))
    pub = session.declare_publisher("bench/flood/y")
    payload = b"NC" + bytes(args.size - 2)
    t0 = time.monotonic()
    for _ in range(args.payloads):
        pub.put(payload)
    flood_s = time.monotonic() - t0
    time.sleep(args.settle)
    pub.undeclare()
    session.close()
    out, _ = child.communicate("stop\n", timeout=60)
    after = json.loads(out.strip().splitlines()[-1])
    print(json.dumps({"payloads": args.payloads, "size": args.size, "flood_s": round(flood_s, 1),
                      "rss_before_mb": round(ready["rss_mb"], 1), "rss_peak_mb": round(after["peak_mb"], 1),
                      "rss_after_mb": round(after["rss_mb"], 1),
                      "longest_extra_wait_ms": after["longest_extra_wait_ms"],
                      "received": after["received"], "rejected": after["rejected"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
