"""The simulator's shared rules: the rest state and the set-point schedule, tested where defined."""

import numpy as np
import pytest
from neuroctl.sim_bridge.closed_loop import setpoint_schedule
from neuroctl.sim_bridge.plant import Plant, rest_state


@pytest.mark.parametrize("name", ["siso", "paper_machine", "distillation"])
def test_rest_state_is_a_fixed_point_for_one_input_and_a_batch(name):
    p = Plant(name)
    rng = np.random.default_rng(0)
    u = rng.uniform(p.u_min, p.u_max, (5, p.n_u))
    x = rest_state(p.A, p.B, u)
    np.testing.assert_allclose(x, x @ p.A.T + u @ p.B.T, atol=1e-9)
    np.testing.assert_array_equal(rest_state(p.A, p.B, u[2]), np.linalg.solve(np.eye(p.n_x) - p.A, p.B @ u[2]))
    # The plant settles on it: every step from rest under the same input stays there.
    q = Plant(name, batch=5)
    q.settle(u)
    y0 = q.output()
    for _ in range(20):
        np.testing.assert_allclose(q.step(u), y0, atol=1e-9)


def test_setpoint_schedule():
    assert setpoint_schedule(2.0, 3, 1).tolist() == [[2.0]] * 3
    assert setpoint_schedule([1.0, 2.0], 2, 2).tolist() == [[1.0, 2.0]] * 2
    assert np.isnan(setpoint_schedule(None, 4, 2)).all() and setpoint_schedule(None, 4, 2).shape == (4, 2)
    explicit = np.arange(6.0).reshape(3, 2)
    assert setpoint_schedule(explicit, 3, 2).tolist() == explicit.tolist()
    with pytest.raises(ValueError, match=r"\(4, 2\)"):
        setpoint_schedule(explicit, 4, 2)
