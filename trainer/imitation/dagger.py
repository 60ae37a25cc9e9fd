"""DAgger for the imitation trainer: the student drives the plant, the teacher labels what it sees.

Behaviour cloning fits the teacher on the teacher's own trajectories.  In closed loop the
student's small errors take it to states the teacher never visited (a slower transient, a small
oscillation), where nothing in the data says what to do; a plant with long dead time or a tight
rate limit turns them into a limit cycle.  DAgger [Ross, Gordon and Bagnell, AISTATS 2011] closes
that gap, one round at a time:

    1. run the current student in closed loop on the simulated plant (``ROLLOUTS`` copies, noise
       free, each from rest at y0 along its own seeded ``jump`` profile: the first hold is a
       start-up step with the set point away from the output, the later ones are steps in service);
    2. at every sample ask the MPC teacher what it would do from there: one teacher per copy, in
       the loop but not in charge, its observer following the inputs the student applied
       (``MPC.applied``);
    3. add those windows, the teacher's moves as targets and their limit signs, to the training
       set, and train on.

Scenarios come from the training distribution (the profiles of ``trainer.setpoints``, seeded by
the trainer's seed), never from an evaluation's set points.  The student acts exactly as the
runtime would: the same windows (padded with the first row at start-up, as ``History``), the
model's du added to u[k-1] and limited by ``runtime.limits.limit``.
"""

from __future__ import annotations

import numpy as np
import torch
from neuroctl.runtime.features import FeatureSpec, History, windows_from_log
from neuroctl.runtime.limits import limit
from neuroctl.runtime.plant_spec import PlantSpec
from neuroctl.trainer.imitation.train import signs_at_limits

ROLLOUTS = 8              # plant copies per round, one batch through the student
MIN_ROLLOUT = 2000        # samples per copy, at least; else three of the shortest holds


def rollout_length(plant: PlantSpec) -> int:
    from neuroctl.trainer.setpoints import hold_range

    return max(MIN_ROLLOUT, 3 * hold_range(plant)[0])


@torch.no_grad()
def collect(policy: torch.nn.Module, plant: PlantSpec, spec: FeatureSpec, seed: int,
            bounds: tuple[np.ndarray, np.ndarray, np.ndarray],
            dither: float = 0.0, levels: str = "diagonal") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One round: windows the student met (N, W, width), the teacher's du there (N, n_u), and
    where the teacher's move sat at a limit (N, n_u; +1/-1/0, as ``limit_signs``).

    ``bounds``: the teacher's ``u_min, u_max, du_max`` (the data sets' ``meta.mpc``).
    ``dither``: each applied move gets Gaussian noise of this standard deviation, as a fraction
    of the plant's rate limit, before it is limited.  The student's own rollouts are smooth, so
    the windows hold little fast input motion, and nothing tells the model how little to react
    to it; a model that over-reacts there cycles at high frequency on a plant with long dead
    time.  Dithered rollouts put such motion in its windows, with the teacher's answer to it.
    ``levels``: how the rollouts' jump set points are drawn (``trainer.setpoints``), as the data's.
    """
    from neuroctl.sim_bridge.plant import Plant
    from neuroctl.trainer.mpc import MPC, MPCSettings
    from neuroctl.trainer.setpoints import make_profile

    steps, n_u = rollout_length(plant), plant.n_u
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence([seed, 0xDA66E2]).spawn(ROLLOUTS)]
    y_sp = np.stack([make_profile("jump", steps, r, plant, levels) for r in rngs], axis=1)      # (T, R, n_y)
    u_min, u_max, du_max = bounds
    settings = MPCSettings(u_min=u_min.tolist(), u_max=u_max.tolist(), du_max=du_max.tolist())
    kick = np.random.default_rng([seed, 0xD1]).standard_normal((steps, ROLLOUTS, n_u)) * dither * plant.du_max
    sim = Plant(plant, batch=ROLLOUTS, seed=0)
    y = sim.reset()
    u_prev = sim.u_rest.copy()
    teachers = [MPC(plant, settings).setup() for _ in range(ROLLOUTS)]
    for t, u0 in zip(teachers, u_prev):
        t.reset(u0)
    policy.eval()
    device = next(policy.parameters()).device
    histories = [History(spec) for _ in range(ROLLOUTS)]       # the runtime's own window, per copy
    ys, us, targets = (np.empty((steps, ROLLOUTS, n)) for n in (plant.n_y, n_u, n_u))
    for k in range(steps):
        rows = np.concatenate([h.push(y[i], y_sp[k, i], u_prev[i]) for i, h in enumerate(histories)])
        du = policy(torch.from_numpy(rows).to(device)).cpu().numpy().astype(float)
        u = limit(u_prev + du + kick[k], u_prev, plant.u_min, plant.u_max, plant.du_max)
        for i, teacher in enumerate(teachers):
            targets[k, i] = teacher.update(y[i], y_sp[k, i])
            teacher.applied(u[i])
        ys[k], us[k] = y, u
        y = sim.step(u)
        u_prev = u
    windows, moves, signs = [], [], []
    for i in range(ROLLOUTS):
        windows.append(windows_from_log(spec, us[:, i], ys[:, i], y_sp[:, i], sim.u_rest[i]))
        prev = np.vstack([sim.u_rest[i][None, :], us[:-1, i]])
        moves.append(targets[:, i] - prev)
        signs.append(signs_at_limits(targets[:, i], prev, u_min, u_max, du_max))
    return np.concatenate(windows), np.concatenate(moves), np.concatenate(signs)

