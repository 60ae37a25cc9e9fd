"""Shared pieces of the transport, bridge and SIL tests: loopback endpoints, raw injectors, models."""

from __future__ import annotations

import functools
import socket
import tempfile
import time
from pathlib import Path

import numpy as np


def free_endpoint() -> str:
    """A Zenoh TCP endpoint on a loopback port nobody listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def until(predicate, timeout_s: float = 10.0, what: str = "condition"):
    """Poll ``predicate`` until it returns something truthy; fail the test after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        got = predicate()
        if got:
            return got
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def deliver(send, recv, timeout_s: float = 10.0):
    """Send (again) until the receiver has one sample: the first puts may precede the route."""
    def attempt():
        send()
        return recv(0.1)
    return until(attempt, timeout_s, "the first sample to arrive")


class Frames:
    """wire.encode with a rolling frame counter per (kind, stream), as an honest sender keeps it."""

    def __init__(self) -> None:
        self.counters: dict[tuple[str, int], int] = {}

    def __call__(self, kind: str, seq: int, t: float, values, stream: int, **kwargs) -> bytes:
        from neuroctl.runtime import wire

        c = self.counters.get((kind, stream), -1) + 1
        self.counters[(kind, stream)] = c
        return wire.encode(kind, seq, t, values, stream, counter=c, **kwargs)


class RawZenoh:
    """A bare Zenoh session publishing arbitrary bytes on any key: the misbehaving third party."""

    def __init__(self, endpoint: str) -> None:
        import zenoh
        from neuroctl.runtime.transport.zenoh_transport import zenoh_config

        self.session = zenoh.open(zenoh_config([], [endpoint]))
        self.publishers: dict[str, object] = {}

    def put(self, key: str, data: bytes) -> None:
        if key not in self.publishers:
            self.publishers[key] = self.session.declare_publisher(key)
        self.publishers[key].put(data)

    def close(self) -> None:
        for p in self.publishers.values():
            p.undeclare()
        self.session.close()


@functools.cache
def small_model(plant: str = "siso") -> Path:
    """Export (once per test process) a small non-linear ONNX policy with trainer.export.

    du = 0.4 K^+ (y_sp - y) + 0.05 tanh(MLP(window)): integral action towards the set point plus
    a non-linear term, so a parity test exercises a real graph, not an affine map.
    """
    import torch
    from neuroctl.runtime.features import FeatureSpec
    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.trainer.export import ExportRecord, export_policy

    torch.set_num_threads(1)  # 2 shared cores; a tiny graph gains nothing from threads
    spec = load_plant_spec(plant)
    n_u, n_y = spec.n_u, spec.n_y
    features = FeatureSpec(("y", "y_sp", "u_prev", "e"), 4, n_u, n_y, spec.ts)
    torch.manual_seed(0)

    class Policy(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.hidden = torch.nn.Linear(features.width * features.window, 16)
            self.out = torch.nn.Linear(16, n_u)
            # Integral action through the e columns: du = K e with K ~ a fraction of the inverse gain.
            k = np.linalg.pinv(_dc_gain(plant)) * 0.4
            self.register_buffer("k", torch.tensor(k, dtype=torch.float32))

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            e = x[:, -1, -n_y:]
            wiggle = 0.05 * torch.tanh(self.out(torch.tanh(self.hidden(x.flatten(1) / 10.0))))
            return e @ self.k.T + wiggle

    out = Path(tempfile.mkdtemp(prefix="neuroctl-transport-models-")) / f"{plant}_small.onnx"
    export_policy(Policy(), out, plant=spec, features=features, action_kind="increment",
                  record=ExportRecord(algorithm="test", command="pytest", seed=0, duration_s=0.0),
                  normalisation="none: engineering units throughout")
    return out


def _dc_gain(plant: str) -> np.ndarray:
    from neuroctl.sim_bridge.plant import Plant

    return Plant(plant).dc_gain()
