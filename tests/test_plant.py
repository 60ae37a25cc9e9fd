"""The one Plant against python-control: exact responses, batch = copies, seeded noise, rest at y0."""

from __future__ import annotations

import control
import numpy as np
import pytest
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.sim_bridge.plant import Plant, discrete_model


def simulate(plant: Plant, u: np.ndarray) -> np.ndarray:
    """y[0..T-1] of one copy from rest under inputs u[0..T-1] (the sample convention)."""
    ys = [plant.reset()[0]]
    for k in range(len(u) - 1):
        ys.append(plant.step(u[k])[0])
    return np.array(ys)


def test_paper_machine_matches_python_control_tf():
    # G(z) = 0.05 z^-4 / (1 - 0.6 z^-1) = 0.05 / (z^4 (z - 0.6)) ... in descending powers of z.
    ref = control.tf([0.05], [1, -0.6, 0, 0, 0], dt=1)
    t = np.arange(200)
    step = np.ones((200, 1))
    y_ref = control.forced_response(ref, T=t, U=step[:, 0]).outputs
    np.testing.assert_allclose(simulate(Plant("paper_machine"), step)[:, 0], y_ref, rtol=0, atol=1e-12)
    # A rich input as well (within the bounds, so saturation plays no part).
    u = np.random.default_rng(3).uniform(-90, 90, size=(200, 1))
    y_ref = control.forced_response(ref, T=t, U=u[:, 0]).outputs
    y = simulate(Plant("paper_machine"), u)[:, 0]
    np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-12)
    assert y[3] == 0.0 and y[4] != 0.0  # the first input shows up 4 samples later


def test_distillation_matches_per_element_c2d():
    spec = load_plant_spec("distillation")
    gains = [[0.878, -0.864], [1.0819, -1.0958]]
    u = np.random.default_rng(4).uniform(0, 50, size=(300, 2))
    t = np.arange(300)
    y_ref = np.zeros((300, 2))
    for i in range(2):
        for j in range(2):
            gd = control.c2d(control.tf([gains[i][j]], [75, 1]), 1.0, method="zoh")
            y_ref[:, i] += control.forced_response(gd, T=t, U=u[:, j]).outputs
    y = simulate(Plant(spec), u)
    np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-10)
    # DC gain of the realisation is the published matrix.
    a, b, c = discrete_model(spec)
    np.testing.assert_allclose(c @ np.linalg.solve(np.eye(a.shape[0]) - a, b), gains, atol=1e-12)


def test_batch_steps_like_independent_copies():
    rng = np.random.default_rng(5)
    u = rng.uniform(0, 50, size=(100, 3, 2))
    y0 = np.array([[1.0, 1.2], [2.5, 2.0], [3.0, 3.0]])
    batch = Plant("distillation", batch=3)
    yb = [batch.reset(y0)]
    for k in range(99):
        yb.append(batch.step(u[k]))
    yb = np.stack(yb)
    for i in range(3):
        one = Plant("distillation")
        ys = [one.reset(y0[i])[0]]
        for k in range(99):
            ys.append(one.step(u[k, i])[0])
        np.testing.assert_allclose(yb[:, i], np.array(ys), rtol=0, atol=1e-12)


def test_seeded_noise_is_reproducible():
    def run(seed: int) -> np.ndarray:
        p = Plant("siso", seed=seed, output_variance=0.1, input_variance=0.1)
        return simulate(p, np.full((50, 1), 40.0))

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    # Variance as documented: the output noise has about the variance asked for.
    p = Plant("siso", seed=1, output_variance=0.1)
    p.reset(5.0)
    samples = np.array([p.output()[0, 0] for _ in range(4000)]) - 5.0
    assert abs(samples.var() - 0.1) < 0.01


@pytest.mark.parametrize(("plant", "y0", "gain"), [
    ("paper_machine", [3.0], 1.0), ("paper_machine", [-2.0], 1.2), ("siso", [6.0], 0.8),
    ("distillation", [2.5, 2.0], 1.0),
])
def test_reset_at_y0_is_at_rest(plant, y0, gain):
    p = Plant(plant, gain_scale=gain)
    y = p.reset(y0)[0]
    np.testing.assert_allclose(y, y0, atol=1e-12)
    for _ in range(50):
        y = p.step(p.u_rest[0])[0]
    np.testing.assert_allclose(y, y0, atol=1e-10)


def test_actuators_saturate_at_the_input_bounds():
    a, b = Plant("siso"), Plant("siso")
    a.reset(), b.reset()
    for _ in range(20):
        ya, yb = a.step([500.0]), b.step([100.0])
    np.testing.assert_array_equal(ya, yb)
