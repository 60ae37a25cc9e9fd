"""Operating-system settings that make a periodic loop wake on time (docs/performance.md, "Real time").

Applied once when the loop starts, each only if the deploy file asks and the OS permits; what was
applied (or why not) goes into the status record under ``realtime``, so an operator can see it:

- timer slack 1 ns (always; unprivileged): Linux otherwise lets a timed wait of a normal thread
  wake up to 50 us late so that wake-ups can be merged;
- ``timing.sched_fifo_priority``: SCHED_FIFO at that priority (1..99; needs CAP_SYS_NICE or an
  rtprio limit): the loop pre-empts every normal process;
- ``timing.cpu_affinity``: pin the process to these CPUs (pair it with ``isolcpus=`` on the kernel
  command line, so nothing else runs there);
- ``timing.lock_memory``: ``mlockall`` (current and future pages), so no page fault stalls a tick;
- always, when the loop is built (``freeze_heap``; a full collection of a large process takes
  a while, so not on the clock): ``gc.collect()`` then ``gc.freeze()``, so the collector never
  walks the objects made at start-up (model, session, buffers) and its passes stay short.

The thread settings are per thread on Linux: ``apply`` runs in the thread that runs the loop.
"""

from __future__ import annotations

import ctypes
import gc
import os
import sys

PR_SET_TIMERSLACK, PR_GET_TIMERSLACK = 29, 30
MCL_CURRENT, MCL_FUTURE = 1, 2


def _libc():
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None


_LIBC = _libc()  # at import, not on the loop's clock: dlopen in a large process takes tens of ms


def apply(priority: int | None = None, cpus: tuple[int, ...] | None = None, lock_memory: bool = False) -> dict:
    """Apply what is asked where permitted; return {setting: value applied, or 'refused: why'}."""
    done: dict = {}
    libc = _LIBC
    if libc is not None:
        # prctl takes unsigned longs: pass them as such, or the upper half of the register is garbage.
        args = [ctypes.c_ulong(0)] * 4
        ok = libc.prctl(ctypes.c_int(PR_SET_TIMERSLACK), ctypes.c_ulong(1), *args[1:]) == 0
        done["timer_slack_ns"] = libc.prctl(ctypes.c_int(PR_GET_TIMERSLACK), *args) if ok else "refused"
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
            done["cpu_affinity"] = sorted(os.sched_getaffinity(0))
        except (OSError, AttributeError, ValueError) as exc:
            done["cpu_affinity"] = f"refused: {exc}"
    if priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            done["sched_fifo_priority"] = priority
        except (OSError, AttributeError) as exc:
            done["sched_fifo_priority"] = f"refused: {exc} (needs CAP_SYS_NICE or 'ulimit -r {priority}')"
    if lock_memory:
        if libc is not None and libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            done["lock_memory"] = True
        else:
            err = ctypes.get_errno() if libc is not None else 0
            done["lock_memory"] = f"refused: {os.strerror(err) if err else 'not supported here'}"
    done["gc_frozen"] = _frozen  # not gc.get_freeze_count(): it walks the whole frozen list
    return done


_frozen = False


def freeze_heap() -> None:
    """Collect once, then move every object alive into the permanent generation."""
    global _frozen
    gc.collect()
    gc.freeze()
    _frozen = True
