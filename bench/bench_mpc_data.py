"""``neuroctl mpc-data`` against the bare OSQP update+solve loop over the very same QP sequence.

    .venv/bin/python bench/bench_mpc_data.py                      # paper_machine, jump, 100k samples
    .venv/bin/python bench/bench_mpc_data.py --samples 20000 --rounds 5

1. One untimed generation records the QP vectors (q, l, u) the teacher handed OSQP at every step.
2. "bare": a fresh OSQP problem, set up exactly as the teacher's, then per step only
   ``update(q=, l=, u=)`` and ``solve()`` over the recorded vectors: the least any OSQP-based
   teacher could spend (its warm starts follow the same sequence, so iteration counts match;
   the script checks the solutions are the same).
3. "full": ``trainer.mpc_data.generate`` (set points, plant, observer, QP, clipping, recording,
   progress bar) plus ``save_dataset``: what the command does after Python has started.

The two are run in alternating rounds in one process, so machine load (shared cores) inflates
both alike; the ratio of the fastest rounds is the figure to watch (goal <= 1.5).  Then per-step
medians in microseconds of one MPC ``update`` call, one bare update+solve and one plant step.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from neuroctl.runtime.plant_spec import load_plant_spec  # noqa: E402
from neuroctl.sim_bridge.plant import Plant  # noqa: E402
from neuroctl.trainer.mpc import MPC  # noqa: E402
from neuroctl.trainer.mpc_data import DEFAULT_OUTPUT_VARIANCE, generate, save_dataset  # noqa: E402


def record_qp_sequence(plant: str, profile: str, samples: int, seed: int) -> tuple[np.ndarray, ...]:
    """Run one generation with a recording wrapper around MPC.update; return q, l, u, first moves."""
    qs, ls, us, moves = [], [], [], []
    original = MPC.update

    def recording(self, y, y_sp, t=0.0):
        u_prev = self._uprev.copy()
        u = original(self, y, y_sp, t)
        q, lo, hi = self.qp_vectors()
        qs.append(q.copy())
        ls.append(lo.copy())
        us.append(hi.copy())
        moves.append(u - u_prev)
        return u

    MPC.update = recording
    try:
        data = generate(plant, profile, samples, seed)
    finally:
        MPC.update = original
    return np.array(qs), np.array(ls), np.array(us), np.array(moves), data


def bare_loop(spec, q: np.ndarray, lo: np.ndarray, hi: np.ndarray,
              extension: bool = False) -> tuple[tuple[float, float], np.ndarray]:
    """(wall s, CPU s) of the bare loop, and its solutions' first moves.

    ``extension``: call OSQP's compiled solver object directly, as the teacher does (no wrapper
    work per step: the least OSQP can be driven for from Python); else the public
    ``OSQP.update``/``solve`` (the issue's floor).
    """
    solver = MPC(spec).setup().solver  # same P, A and settings as the teacher's, fresh warm start
    n_u = spec.n_u
    first = np.empty((q.shape[0], n_u))
    t0, c0 = time.perf_counter(), time.process_time()
    if extension:
        ext = solver._solver
        update, solve = ext.update_data_vec, ext.solve
        for k in range(q.shape[0]):
            update(q=q[k], l=lo[k], u=hi[k])
            solve()
            first[k] = ext.solution.x[:n_u]
    else:
        update, solve = solver.update, solver.solve
        for k in range(q.shape[0]):
            update(q=q[k], l=lo[k], u=hi[k])
            first[k] = solve(raise_error=False).x[:n_u]
    return (time.perf_counter() - t0, time.process_time() - c0), first


def full_run(plant: str, profile: str, samples: int, seed: int, folder: Path) -> tuple[float, float]:
    """(wall s, CPU s) of generate + save, progress bar included (to stderr)."""
    t0, c0 = time.perf_counter(), time.process_time()
    data = generate(plant, profile, samples, seed, DEFAULT_OUTPUT_VARIANCE, progress=True)
    save_dataset(folder / "bench.npz", data)
    return time.perf_counter() - t0, time.process_time() - c0


def per_step_medians(plant: str, q, lo, hi, n: int = 20000) -> dict[str, float]:
    """Median microseconds of single calls, each timed on its own."""
    spec = load_plant_spec(plant)
    clock = time.perf_counter_ns
    sim = Plant(spec, seed=0, output_variance=DEFAULT_OUTPUT_VARIANCE)
    mpc = MPC(spec).setup()
    y = sim.reset()[0]
    mpc.reset(sim.u_rest[0])
    sp = np.repeat(np.random.default_rng(0).uniform(0.2, 3.0, n // 100 + 1), 100)[:n, None]
    t_mpc, t_plant = [], []
    for k in range(n):
        t0 = clock()
        u = mpc.update(y, sp[k], float(k))
        t1 = clock()
        y = sim.step(u)[0]
        t2 = clock()
        t_mpc.append(t1 - t0)
        t_plant.append(t2 - t1)
    solver = MPC(spec).setup().solver
    t_bare = []
    for k in range(min(n, q.shape[0])):
        t0 = clock()
        solver.update(q=q[k], l=lo[k], u=hi[k])
        solver.solve(raise_error=False)
        t_bare.append(clock() - t0)
    return {name: float(np.median(v)) / 1e3 for name, v in
            (("mpc_update", t_mpc), ("bare_update_solve", t_bare), ("plant_step", t_plant))}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--plant", default="paper_machine")
    p.add_argument("--profile", default="jump")
    p.add_argument("--samples", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rounds", type=int, default=3, help="alternating bare/full rounds (default 3)")
    args = p.parse_args()
    spec = load_plant_spec(args.plant)

    q, lo, hi, moves, data = record_qp_sequence(args.plant, args.profile, args.samples, args.seed)
    t_bare, t_full = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            tb, first = bare_loop(spec, q, lo, hi)
            if r == 0:
                # Same QP sequence, same warm starts: the same solutions (up to the final clip).
                dev = float(np.max(np.abs(first - moves)))
                assert dev < 1e-6, f"bare loop solutions differ from the teacher's moves by {dev}"
            t_bare.append(tb)
            t_full.append(full_run(args.plant, args.profile, args.samples, args.seed, Path(tmp)))
    med = per_step_medians(args.plant, q, lo, hi)

    n = args.samples
    wall_b, cpu_b = [t[0] for t in t_bare], [t[1] for t in t_bare]
    wall_f, cpu_f = [t[0] for t in t_full], [t[1] for t in t_full]
    print(f"\n{args.plant} / {args.profile} / {n} samples / seed {args.seed} / {args.rounds} rounds "
          f"(QP failures {data.meta['solver']['failed']}, inaccurate {data.meta['solver']['inaccurate']})")
    print(f"{'':<34}{'fastest s':>10}{'median s':>10}{'us/sample':>11}{'CPU s (fastest)':>17}")
    rows = (("bare OSQP update+solve loop", wall_b, cpu_b), ("full mpc-data (generate + save)", wall_f, cpu_f))
    for label, w, c in rows:
        print(f"{label:<34}{min(w):>10.2f}{float(np.median(w)):>10.2f}{min(w) / n * 1e6:>11.1f}{min(c):>17.2f}")
    print(f"ratio full / bare: {min(wall_f) / min(wall_b):.2f} (fastest rounds), "
          f"{float(np.median(wall_f)) / float(np.median(wall_b)):.2f} (medians), "
          f"{min(cpu_f) / min(cpu_b):.2f} (CPU time); goal <= 1.5")
    print(f"per-step medians: MPC update {med['mpc_update']:.1f} us, bare update+solve "
          f"{med['bare_update_solve']:.1f} us, plant step {med['plant_step']:.1f} us")
    print("(one process, shared CPU: absolute times are inflated by other load; compare the ratio)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
