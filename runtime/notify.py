"""The systemd notify protocol (sd_notify), spoken directly: a service manager knows we are up and alive.

With ``Type=notify`` systemd passes ``$NOTIFY_SOCKET``, a Unix datagram socket (a path, or an
abstract name written with a leading ``@``), and with ``WatchdogSec=`` also ``$WATCHDOG_USEC``.
A datagram is newline-separated ``KEY=VALUE`` lines:

    READY=1            the loop runs (systemd considers the service started)
    WATCHDOG=1         the loop is alive; missing for WatchdogSec, systemd kills and restarts it
    STATUS=...         one line shown by ``systemctl status``
    STOPPING=1         a clean stop has begun

The loop thread itself sends WATCHDOG=1 (every half watchdog period), so a hung loop is noticed
even if other threads of the process still run.  Without ``$NOTIFY_SOCKET`` every call is a
no-op, and a failed send is ignored: supervision must never stop a control loop.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Mapping


class Notifier:
    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        addr = env.get("NOTIFY_SOCKET", "")
        self._addr: str | bytes | None = None
        if addr.startswith("@"):
            self._addr = b"\0" + addr[1:].encode()  # Linux abstract namespace
        elif addr.startswith("/"):
            self._addr = addr
        self._sock: socket.socket | None = None
        self.watchdog_s: float | None = None
        usec, pid = env.get("WATCHDOG_USEC", ""), env.get("WATCHDOG_PID", "")
        if usec.isdigit() and int(usec) > 0 and (not pid or pid == str(os.getpid())):
            self.watchdog_s = int(usec) / 1e6
        self._next_ping = 0.0

    @property
    def enabled(self) -> bool:
        return self._addr is not None

    def send(self, **fields: object) -> bool:
        """One datagram of KEY=VALUE lines; True if it was sent."""
        if self._addr is None:
            return False
        message = "\n".join(f"{k}={str(v).replace(chr(10), ' ')}" for k, v in fields.items()).encode()
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto(message, self._addr)
            return True
        except OSError:
            return False

    def ready(self, status: str = "") -> None:
        self.send(READY=1, **({"STATUS": status} if status else {}))
        self._next_ping = time.monotonic()
        self.ping()

    def status(self, text: str) -> None:
        self.send(STATUS=text)

    def ping(self, now: float | None = None) -> None:
        """WATCHDOG=1 if half the watchdog period has passed since the last one (cheap otherwise)."""
        if self.watchdog_s is None:
            return
        now = time.monotonic() if now is None else now
        if now >= self._next_ping:
            self.send(WATCHDOG=1)
            self._next_ping = now + self.watchdog_s / 2

    def stopping(self) -> None:
        self.send(STOPPING=1)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
