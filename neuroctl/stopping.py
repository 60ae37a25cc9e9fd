"""How the long-running commands (run, sim --realtime, router) stop on Ctrl-C and SIGTERM.

Standard library only: ``neuroctl run`` imports it on a device with the ``runtime`` extra alone.
"""

from __future__ import annotations

import threading

# After a stop signal, the longest the process may take to end (closing the transport, printing
# the final status, interpreter shutdown): normally well under a second.  Shorter than the
# TimeoutStopSec of docs/deploy.md's unit, so the journal gets the stacks before systemd's SIGKILL.
STOP_GRACE_S = 5.0
STOP_SIGNALS = ("SIGINT", "SIGTERM")


def stop_on_signals(stop: threading.Event, command: str) -> None:
    """Ctrl-C and SIGTERM set ``stop``; the calling thread never runs a signal handler.

    CPython 3.11's ``queue.SimpleQueue.get(timeout)``, which the Zenoh transport waits in, never
    returns when a signal handler interrupts it and outlasts the timeout: it then waits with a
    negative timeout, forever (a 0.1 s handler during ``get(timeout=0.05)`` hangs; queue.Queue
    returns).  With a silent peer nothing ever wakes it, and SIGTERM is printed, the stop set,
    and the process runs on: an orphaned SIL runtime did, for 1 h 40 min.  So the calling thread
    blocks both signals (threads it starts afterwards inherit that) and one thread of their own
    takes them with sigwait.  The handler stays installed for a thread started before, which may
    still be handed one: it then runs between two waits of the caller, not inside one.

    Call it before the transport starts its threads.  ``command`` names the process in the
    stop message ("neuroctl run: SIGTERM, stopping").
    """
    import faulthandler
    import signal
    import sys

    signals = {getattr(signal, name) for name in STOP_SIGNALS}

    def stopping(signum: int) -> None:
        print(f"{command}: {signal.Signals(signum).name}, stopping", file=sys.stderr, flush=True)
        # A stop must end the process even when a native library hangs in it (a transport's close,
        # interpreter shutdown), or an orphaned process keeps its port and its plant.  faulthandler's
        # own thread needs no GIL: past the grace it writes where each thread is and exits (1: a bug).
        faulthandler.dump_traceback_later(STOP_GRACE_S, exit=True)
        stop.set()

    for sig in signals:
        signal.signal(sig, lambda signum, _frame: stopping(signum))
    signal.pthread_sigmask(signal.SIG_BLOCK, signals)

    def take() -> None:
        while True:
            stopping(signal.sigwait(signals))

    threading.Thread(target=take, name="neuroctl-signals", daemon=True).start()
