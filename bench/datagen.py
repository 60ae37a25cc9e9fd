"""Data generation (``neuroctl mpc-data``) against the bare OSQP loop over the same QP sequence.

The measurement is ``bench_mpc_data.py``'s (its docstring says how the floor is built); here at
a size fit for ``neuroctl bench``: 100k samples x 3 rounds, or 5k x 2 with --quick.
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
    bare, full = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            tb, first = bare_loop(spec, q, lo, hi)
            if r == 0 and float(np.max(np.abs(first - moves))) > 1e-6:
                raise RuntimeError("the bare loop's solutions differ from the teacher's moves")
            bare.append(tb[0])
            full.append(_quiet(full_run, plant, profile, samples, seed, Path(tmp))[0])
    return {"plant": plant, "samples": samples, "rounds": rounds, "bare_s": min(bare), "full_s": min(full),
            "ratio": min(full) / min(bare)}


def _quiet(fn, *args):
    import contextlib
    import io

    with contextlib.redirect_stderr(io.StringIO()):  # the progress bar of mpc-data
        return fn(*args)
