"""Data generation (``neuroctl mpc-data``) against the bare OSQP loop over the same QP sequence.

The measurement is ``bench_mpc_data.py``'s (its docstring says how the floor is built); here at
a size fit for ``neuroctl bench``: 100k samples x 3 rounds, or 5k x 2 with --quick.  Two floors:
the public ``OSQP.update``/``solve`` loop (the goal's, ``ratio``) and the same loop on OSQP's
compiled solver object, which the teacher itself calls (``ratio_vs_ext``: the stricter one).
"""

from __future__ import annotations

import tempfile
from pathlib import Path


def run(quick: bool) -> dict:
    import numpy as np
    from neuroctl.bench.bench_mpc_data import bare_loop, full_run, record_qp_sequence
    from neuroctl.runtime.plant_spec import load_plant_spec

    plant, profile, seed = "paper_machine", "jump", 0
    samples, rounds = (5000, 2) if quick else (100_000, 3)
    spec = load_plant_spec(plant)
    q, lo, hi, moves, _ = record_qp_sequence(plant, profile, samples, seed)
    bare, bare_ext, full = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            for times, extension in ((bare, False), (bare_ext, True)):
                tb, first = bare_loop(spec, q, lo, hi, extension=extension)
                if r == 0 and float(np.max(np.abs(first - moves))) > 1e-6:
                    raise RuntimeError("the bare loop's solutions differ from the teacher's moves")
                times.append(tb[0])
            full.append(_quiet(full_run, plant, profile, samples, seed, Path(tmp))[0])
    return {"plant": plant, "samples": samples, "rounds": rounds, "bare_s": min(bare), "full_s": min(full),
            "ratio": min(full) / min(bare), "bare_ext_s": min(bare_ext), "ratio_vs_ext": min(full) / min(bare_ext)}


def _quiet(fn, *args):
    import contextlib
    import io

    with contextlib.redirect_stderr(io.StringIO()):  # the progress bar of mpc-data
        return fn(*args)
