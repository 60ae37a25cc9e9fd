"""A bump test on the simulator: what a control engineer measures before tuning a loop.

From rest at the plant's ``y0``, each input in turn is stepped by a tenth of its range (towards
the side with more room) and held; the outputs are recorded until they settle.  From the
responses, per input/output pair:

    gain          steady change of the output / size of the step (the DC gain matrix K)
    dead time     samples after the step before the output has moved 0.1 % of its final change,
                  beyond the one sample every sampled loop has (0 for y[k+1] = a y[k] + b u[k];
                  the simulator is noise-free, so a small threshold sees the first movement)
    time constant samples from the end of the dead time to 63 % of the final change
    settling      samples from the step until the output stays within 2 % of its final change

Only the simulator is used (the plant as a black box, never its description's coefficients), so
the same numbers come out of a test on a real plant with a recorded step.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from neuroctl.runtime.plant_spec import PlantSpec
from neuroctl.sim_bridge.plant import Plant

BUMP_FRACTION = 0.1       # step size: a tenth of the input range
SETTLE_BAND = 0.02        # 2 % of the final change
MOVE_BAND = 1e-3          # the output has started to move
MAX_SAMPLES = 20_000


@dataclass(frozen=True)
class BumpTest:
    gain: np.ndarray            # (n_y, n_u)
    dead_time: np.ndarray       # (n_y, n_u) samples beyond the inherent one; -1 where no response
    time_constant: np.ndarray   # (n_y, n_u) samples
    settling: np.ndarray        # (n_y, n_u) samples
    samples: int                # length of the recorded responses

    @property
    def max_dead_time(self) -> int:
        return int(max(0, self.dead_time.max()))

    @property
    def max_settling(self) -> int:
        return int(self.settling.max())

    def to_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in asdict(self).items()}


def _settled_length(plant: Plant) -> int:
    """Record length: long enough for the slowest mode to decay below 1e-4 (capped)."""
    mags = np.abs(np.linalg.eigvals(plant.A)) if plant.n_x else np.zeros(1)
    slow = float(mags.max(initial=0.0))
    if slow >= 1.0:
        return MAX_SAMPLES  # not stable: the test records what it can and reports it as found
    delays = int(np.sum(mags < 1e-9))
    tail = np.log(1e-4) / np.log(slow) if slow > 1e-9 else 0.0
    return int(min(MAX_SAMPLES, max(50, np.ceil(2 * (delays + tail)))))


def bump_test(spec: PlantSpec | str) -> BumpTest:
    """Step each input by a tenth of its range from rest at y0; measure gain, dead time, time constant."""
    plant = Plant(spec, batch=1, seed=0, output_variance=0.0, input_variance=0.0)
    n_u, n_y = plant.n_u, plant.n_y
    y_rest = plant.reset()[0]
    u0 = plant.u_rest[0].copy()
    gain = np.zeros((n_y, n_u))
    dead = np.full((n_y, n_u), -1, dtype=int)
    tau = np.zeros((n_y, n_u))
    settle = np.zeros((n_y, n_u), dtype=int)
    n = 0
    for j in range(n_u):
        span = plant.u_max[j] - plant.u_min[j]
        up_room, down_room = plant.u_max[j] - u0[j], u0[j] - plant.u_min[j]
        step = BUMP_FRACTION * span * (1.0 if up_room >= down_room else -1.0)
        u1 = u0.copy()
        u1[j] += step
        n = _settled_length(plant)
        plant.reset()
        ys = np.array([plant.step(u1)[0] for _ in range(n)]) - y_rest   # ys[i] = y[i+1] - y_rest
        for i in range(n_y):
            dy = ys[:, i]
            final = dy[-1]
            gain[i, j] = final / step
            if abs(final) < 1e-12 * max(1.0, abs(step)):
                continue
            moved = np.flatnonzero(np.abs(dy) >= MOVE_BAND * abs(final))
            dead[i, j] = int(moved[0]) if moved.size else -1
            reach = np.flatnonzero(np.abs(dy) >= (1 - np.exp(-1)) * abs(final))
            tau[i, j] = float(reach[0] - max(dead[i, j], 0) + 1) if reach.size else float(n)
            outside = np.flatnonzero(np.abs(dy - final) > SETTLE_BAND * abs(final))
            settle[i, j] = int(outside[-1] + 2) if outside.size else 1
    return BumpTest(gain, dead, tau, settle, n)
