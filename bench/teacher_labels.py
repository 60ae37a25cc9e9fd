"""A learned controller's moves against its MPC teacher's, along the controller's own closed loop.

DAgger's question, asked of a finished model: the model drives one noise-free copy of the plant
from rest at a constant set point, and an MPC teacher rides along, its observer kept on the
inputs the model applied (``MPC.applied``).  At chosen samples it prints what the model did and
what the teacher would have done from the same state.  A model that tracks too slowly or cycles
shows where its law departs from the teacher's (docs/generality.md uses it on the ill-conditioned
plants' weak direction and on the dead-time-8 limit cycle):

    .venv/bin/python bench/teacher_labels.py --plant suites/generality/mimo_ill_11_19.yaml \\
        --model out/suite/lstmsnn/mimo_ill_11_19_lstmsnn.onnx --setpoint 0.0605 -0.0359

``--json`` prints the rows as JSON instead of a table.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

DEFAULT_AT = (0, 1, 2, 5, 10, 20, 50, 100, 200, 400, 700, 999)


class RidingTeacher:
    """A controller that lets ``controller`` act and asks an MPC teacher, kept on the applied
    inputs (``MPC.applied``), what it would have done: a ``Controller`` for ``run_closed_loop``."""

    def __init__(self, controller, teacher) -> None:
        self.controller, self.teacher, self.teacher_u = controller, teacher, []

    def reset(self, u_rest: np.ndarray) -> None:
        self.controller.reset(u_rest.copy())
        self.teacher.reset(u_rest.copy())
        self.teacher_u = []

    def update(self, y: np.ndarray, y_sp: np.ndarray, t: float) -> np.ndarray:
        u = np.asarray(self.controller.update(y, y_sp, t), float)
        self.teacher_u.append(np.asarray(self.teacher.update(y, y_sp), float))
        self.teacher.applied(u)
        return u


def labels(plant_path: str, model: str, setpoint: list[float], steps: int, at: set[int]) -> list[dict]:
    """Rows {k, y, model_du, teacher_du} at the samples ``at`` of a ``steps``-sample run."""
    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.sim_bridge.closed_loop import run_closed_loop, setpoint_schedule
    from neuroctl.sim_bridge.plant import Plant
    from neuroctl.trainer.controllers import make_controller
    from neuroctl.trainer.mpc import MPC, MPCSettings

    spec = load_plant_spec(plant_path)
    riding = RidingTeacher(make_controller(model, spec), MPC(spec, MPCSettings()).setup())
    traj = run_closed_loop(Plant(spec, seed=0), riding, setpoint_schedule(setpoint, steps, spec.n_y))
    u_prev = np.vstack([traj.u_rest[None, :], traj.u[:-1]])
    return [{"k": k, "y": traj.y[k].tolist(), "model_du": (traj.u[k] - u_prev[k]).tolist(),
             "teacher_du": (riding.teacher_u[k] - u_prev[k]).tolist()} for k in sorted(at) if k < steps]


def _fmt(v: list[float]) -> str:
    return ", ".join(f"{x:.4g}" for x in v)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--plant", required=True, help="plant name or YAML path")
    p.add_argument("--model", required=True, help="ONNX model (with its manifest beside it)")
    p.add_argument("--setpoint", required=True, nargs="+", type=float, help="one value per output")
    p.add_argument("--steps", type=int, default=1000, help="samples to run (default 1000)")
    p.add_argument("--at", nargs="+", type=int, default=None, help=f"samples to print (default {DEFAULT_AT})")
    p.add_argument("--json", action="store_true", help="rows as JSON")
    args = p.parse_args(argv)
    at = set(args.at if args.at is not None else DEFAULT_AT)
    rows = labels(args.plant, args.model, args.setpoint, args.steps, at)
    if args.json:
        print(json.dumps(rows))
        return 0
    print("| k | y | model du | teacher du |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['k']} | {_fmt(r['y'])} | {_fmt(r['model_du'])} | {_fmt(r['teacher_du'])} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
