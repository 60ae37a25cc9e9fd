"""A SIL loop with a monitor, as separate processes: ``neuroctl run`` (periodic), ``neuroctl sim
--realtime`` and ``neuroctl monitor --config`` on loopback, all on fast time (``TIME_SCALE`` wall
seconds per plant second), on a link with a link key."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path

import yaml
from neuroctl.runtime.trust import write_link_key
from transport_helpers import free_endpoint, until

ROOT = Path(__file__).resolve().parents[1]
TIME_SCALE = 0.02           # 20 ms per plant second: 50 samples per wall second
SETPOINT = {"min": [0.0], "max": [10.0], "max_rate": [2.0], "initial": [2.0]}


def write_sil_deploy(folder: Path, endpoint: str, prefix: str, link_key: Path) -> Path:
    data = {
        "model": str(ROOT / "exported_models" / "siso_ddpg.onnx"),
        "plant": "siso",
        # a keyed link: every frame, the monitor's set points included, carries the MAC
        "transport": {"kind": "zenoh", "prefix": prefix, "listen": [endpoint], "auth": {"key_file": str(link_key)}},
        "bounds": {"u_min": [0.0], "u_max": [90.0], "du_max": [20.0]},
        "setpoint": SETPOINT,
        # generous: a loaded CI machine must not drop the loop into fallback
        "fallback": {"mode": "hold", "stale_timeout_s": 50.0},
        "timing": {"mode": "periodic", "ts": 1.0, "time_scale": TIME_SCALE},
        "initial_u": [0.0],
        "status": {"period_s": 1.0},    # one record per sample: every sample on the trends
    }
    path = folder / "deploy_sil.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


class SilWithMonitor:
    def __init__(self, folder: Path) -> None:
        self.endpoint = free_endpoint()
        self.prefix = f"neuroctl-test/mon{uuid.uuid4().hex[:8]}"
        self.link_key = write_link_key(folder / "link.key")
        self.deploy = write_sil_deploy(folder, self.endpoint, self.prefix, self.link_key)
        self.procs: dict[str, subprocess.Popen] = {}
        self.stderr: dict[str, list[str]] = {}
        self.url = ""

    def spawn(self) -> None:
        """Start the three processes (returns at once; ``wait_ready`` waits for them)."""
        self._spawn("run", "run", "--config", str(self.deploy))
        self._spawn("sim", "sim", "--plant", "siso", "--transport", "zenoh", "--prefix", self.prefix,
                    "--connect", self.endpoint, "--link-key", str(self.link_key), "--realtime",
                    "--time-scale", str(TIME_SCALE))
        self._spawn("monitor", "monitor", "--config", str(self.deploy), "--listen", "127.0.0.1:0")

    def wait_ready(self) -> SilWithMonitor:

        def served():
            self._check_alive()
            for line in self.stderr["monitor"]:
                m = re.search(r"serving (http://127\.0\.0\.1:\d+/)", line)
                if m:
                    return m.group(1)
            return None

        self.url = until(served, 60, "neuroctl monitor to serve its page")
        until(lambda: (self.api_status().get("status") or {}).get("steps", 0) > 5, 60,
              "the monitor to receive status records of a stepping loop")
        return self

    def _spawn(self, name: str, *args: str) -> None:
        proc = subprocess.Popen([sys.executable, "-m", "neuroctl", *args], cwd=ROOT, text=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        self.procs[name], self.stderr[name] = proc, []
        threading.Thread(target=self._drain, args=(proc, self.stderr[name]), daemon=True).start()

    @staticmethod
    def _drain(proc: subprocess.Popen, lines: list[str]) -> None:
        for line in proc.stderr:
            lines.append(line)

    def _check_alive(self) -> None:
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                err = "".join(self.stderr[name])[-2000:]
                raise AssertionError(f"neuroctl {name} exited with {proc.returncode}: {err}")

    def api_status(self) -> dict:
        with urllib.request.urlopen(self.url + "api/status", timeout=10) as r:
            return json.loads(r.read())

    def post(self, path: str, body: bytes, headers: dict) -> tuple[int, dict | str]:
        req = urllib.request.Request(self.url + path.lstrip("/"), data=body, headers=headers, method="POST")
        try:
            with urllib.request.urlopen(req, timeout=20) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as exc:
            text = exc.read().decode()
            try:
                return exc.code, json.loads(text)
            except ValueError:
                return exc.code, text

    def stop(self) -> None:
        for name in ("monitor", "sim", "run"):
            proc = self.procs.get(name)
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 20
        for proc in self.procs.values():
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
