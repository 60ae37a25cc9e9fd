"""The learned policy's step against the MPC teacher's step, side by side in one run.

    .venv/bin/python bench/bench_policy_vs_mpc.py
    .venv/bin/python bench/bench_policy_vs_mpc.py --model exported_models/paper_machine_nn.onnx --steps 5000

Both controllers close the loop on the same plant (paper_machine, from rest, set point 5) and
each ``update`` call is timed on its own, alternating controller by controller in rounds so that
both see the same load on this shared machine.  Reported: median and p99 per step, the ratio of
medians (MPC / policy: how many times cheaper the deployed model is than the online QP), and
the two runs' MSE, which should agree (the policy imitates the teacher).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from neuroctl.runtime.controller import ControllerCore
from neuroctl.sim_bridge.closed_loop import setpoint_schedule
from neuroctl.sim_bridge.plant import Plant
from neuroctl.trainer.mpc import MPC


def timed_run(plant: Plant, controller, y_sp: np.ndarray) -> tuple[np.ndarray, float]:
    """One closed loop; per-step controller times in us and the run's MSE."""
    steps = y_sp.shape[0]
    times = np.empty(steps)
    err = np.empty(steps)
    y = plant.reset()[0]
    controller.reset(plant.u_rest[0])
    clock = time.perf_counter_ns
    for k in range(steps):
        t0 = clock()
        u = controller.update(y, y_sp[k], float(k))
        times[k] = (clock() - t0) / 1e3
        err[k] = y[0] - y_sp[k, 0]
        y = plant.step(u)[0]
    return times, float(np.mean(err**2))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="exported_models/paper_machine_lstmsnn.onnx")
    ap.add_argument("--plant", default="paper_machine")
    ap.add_argument("--setpoint", type=float, default=5.0)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()

    plant = Plant(args.plant, seed=0)
    policy = ControllerCore.from_manifest(args.model, plant.spec)
    mpc = MPC(plant.spec).setup()
    y_sp = setpoint_schedule(args.setpoint, args.steps, plant.n_y)
    times = {"policy": [], "mpc": []}
    mse = {}
    for _ in range(args.rounds):
        for name, ctrl in (("policy", policy), ("mpc", mpc)):
            t, mse[name] = timed_run(plant, ctrl, y_sp)
            times[name].append(t[10:])  # the first samples include cache warm-up
    stats = {k: (np.median(np.concatenate(v)), np.percentile(np.concatenate(v), 99)) for k, v in times.items()}
    print(f"{args.plant}, set point {args.setpoint:g}, {args.steps} steps x {args.rounds} rounds, alternating")
    rows = [("policy " + args.model.split("/")[-1], "policy"), ("MPC teacher (OSQP, N=20, M=10)", "mpc")]
    print(f"{'controller':<46}{'median us':>10}{'p99 us':>10}{'MSE':>10}")
    for label, key in rows:
        print(f"{label:<46}{stats[key][0]:>10.1f}{stats[key][1]:>10.1f}{mse[key]:>10.4f}")
    print(f"ratio of medians MPC / policy: {stats['mpc'][0] / stats['policy'][0]:.2f}")
    print("(one thread each; absolute times move with the machine's load, the ratio much less)")


if __name__ == "__main__":
    main()
