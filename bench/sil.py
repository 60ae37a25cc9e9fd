"""SIL throughput: lockstep over a transport against a bare round trip of the same payload.

Zenoh: ``neuroctl sil`` 's lockstep run (the runtime a child process, ``neuroctl run`` on a
generated deploy file; the plant bridge here), in steps per second from the first u to the last,
against a bare ping-pong between this process and a child echo (``bench.echo``): the same session
configuration, publisher options and wire frame (one y frame each way), blocking receives, no
checks.  CAN: the same lockstep over an in-process python-can ``virtual`` bus (runtime loop in a
thread, as ``neuroctl sil --transport can`` runs it) against a bare python-can round trip of the
same 64-byte frame on the same kind of bus between two threads.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "exported_models" / "siso_ddpg.onnx"


def lockstep(transport: str, steps: int) -> dict:
    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.sim_bridge.sil import run_sil

    spec = load_plant_spec("siso")
    res = run_sil(spec, "siso", MODEL, transport, [[5.0]], steps, None, None)
    fig = res.report["transport"]
    return {"steps_per_s": fig["steps_per_s"][0], "republished": fig["republished"], "rejected": fig["rejected"]}


def zenoh_pingpong(n: int) -> dict:
    import zenoh
    from neuroctl.runtime import wire
    from neuroctl.runtime.transport.zenoh_transport import zenoh_config
    from neuroctl.sim_bridge.sil import _free_port
    from zenoh.handlers import FifoChannel

    endpoint, prefix = f"tcp/127.0.0.1:{_free_port()}", f"neuroctl/bench/{os.getpid()}"
    child = subprocess.Popen([sys.executable, "-m", "neuroctl.bench.echo", "zenoh", endpoint, prefix],
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        child.stdout.readline()  # "ready"
        payload = wire.encode("y", 1, 1.0, np.array([0.5]), 7)
        with zenoh.open(zenoh_config([], [endpoint])) as session:
            sub = session.declare_subscriber(f"{prefix}/pong", FifoChannel(1024))
            pub = session.declare_publisher(f"{prefix}/ping", express=True, priority=zenoh.Priority.REAL_TIME,
                                            congestion_control=zenoh.CongestionControl.BLOCK)
            deadline = time.monotonic() + 30
            while not getattr(pub.matching_status, "matching", False) and time.monotonic() < deadline:
                time.sleep(0.01)
            for _ in range(200):  # warm-up
                pub.put(payload)
                sub.recv()
            t0 = time.perf_counter()
            for _ in range(n):
                pub.put(payload)
                sub.recv()
            wall = time.perf_counter() - t0
    finally:
        from neuroctl.bench.realtime import _stop

        _stop(child)
    return {"round_trips_per_s": n / wall, "payload_bytes": len(payload)}


def can_pingpong(n: int) -> dict:
    import can
    from neuroctl.runtime.transport.can_transport import pack_sample

    channel = f"neuroctl-bench-{os.getpid()}"
    data = pack_sample(0x101, 0, 1, 7, 1.0, [0.5])  # a real y frame of the protocol's layout
    a = can.Bus(interface="virtual", channel=channel, fd=True, receive_own_messages=False)
    b = can.Bus(interface="virtual", channel=channel, fd=True, receive_own_messages=False)
    msg = can.Message(arbitration_id=0x101, data=data, is_extended_id=False, is_fd=True, bitrate_switch=True)
    stop = threading.Event()

    def echo() -> None:
        while not stop.is_set():
            m = b.recv(0.05)
            if m is not None:
                b.send(m)

    th = threading.Thread(target=echo, daemon=True)
    th.start()
    try:
        for _ in range(200):
            a.send(msg)
            a.recv(1.0)
        t0 = time.perf_counter()
        for _ in range(n):
            a.send(msg)
            a.recv(1.0)
        wall = time.perf_counter() - t0
    finally:
        stop.set()
        th.join(2)
        a.shutdown()
        b.shutdown()
    return {"round_trips_per_s": n / wall, "payload_bytes": len(data)}


def run(quick: bool) -> dict:
    steps = 1000 if quick else 10000
    out = {}
    for kind, floor in (("zenoh", zenoh_pingpong), ("can", can_pingpong)):
        lock = lockstep(kind, steps)
        raw = floor(steps)
        out[kind] = {"lockstep": lock, "raw": raw, "ratio": lock["steps_per_s"] / raw["round_trips_per_s"]}
    return out
