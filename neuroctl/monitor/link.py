"""The monitor's operator link: one thread owns the transport (send and receive from one thread).

It opens an operator-role transport, hands every status record to ``on_status`` and sends the
set points queued with ``submit``; ``on_status``/``done`` run on this thread, so the web server
passes them on to its event loop with ``call_soon_threadsafe``.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from neuroctl.operator import NoController, SetpointSender

if TYPE_CHECKING:
    from neuroctl.runtime.transport.base import Transport

POLL_S = 0.05  # longest wait for a status record before the queue is looked at again


class OperatorLink:
    def __init__(self, transport: Transport, on_status: Callable[[dict], None], *,
                 send_timeout_s: float = 5.0) -> None:
        self.transport = transport
        self.on_status = on_status
        self.send_timeout_s = send_timeout_s
        self.error: str | None = None          # why the link could not open, for the page
        self._requests: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._opened = threading.Event()
        self._thread = threading.Thread(target=self._run, name="monitor-operator-link", daemon=True)

    def start(self, open_timeout_s: float = 30.0) -> None:
        """Start the thread and wait until the transport is open (or failed: ``error`` says why)."""
        self._thread.start()
        self._opened.wait(open_timeout_s)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def submit(self, values: Sequence[float], done: Callable[[str | None], None]) -> None:
        """Send ``values`` as a set point; ``done(None)`` once sent, ``done(why)`` if it could not be."""
        self._requests.put((list(values), done))

    def _run(self) -> None:
        try:
            self.transport.open()
        except Exception as exc:  # a transport that cannot open is shown on the page, not a traceback
            self.error = f"cannot open the operator transport: {exc}"
            self._opened.set()
            self._fail_requests()
            return
        self._opened.set()
        sender = SetpointSender(self.transport)
        try:
            while not self._stop.is_set():
                self._send_queued(sender)
                record = self.transport.recv_status(POLL_S)
                if record is not None:
                    self.on_status(record)
        finally:
            self.transport.close()

    def _send_queued(self, sender: SetpointSender) -> None:
        while True:
            try:
                values, done = self._requests.get_nowait()
            except queue.Empty:
                return
            try:
                sender.send(values, self.send_timeout_s)
            except NoController as exc:
                done(str(exc))
            except Exception as exc:  # e.g. a bus error: the operator sees it, the link keeps running
                done(f"could not send: {exc}")
            else:
                done(None)

    def _fail_requests(self) -> None:
        while not self._stop.wait(POLL_S):
            try:
                _, done = self._requests.get_nowait()
            except queue.Empty:
                continue
            done(self.error)
