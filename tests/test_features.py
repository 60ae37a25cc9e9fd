"""The runtime's online History must produce exactly the windows training used (windows_from_log)."""

import numpy as np
import pytest
from neuroctl.runtime.features import FeatureSpec, History, windows_from_log


@pytest.mark.parametrize("signals", [("u_prev", "y", "y_sp"), ("y", "e", "e_int", "u_prev"), ("e",)])
@pytest.mark.parametrize("window", [1, 5])
def test_online_history_equals_offline_windows(signals, window):
    rng = np.random.default_rng(1)
    n_u, n_y, steps = 2, 2, 40
    spec = FeatureSpec(signals=signals, window=window, n_u=n_u, n_y=n_y, ts=0.5, e_int_limit=3.0)
    u, y, y_sp = rng.normal(size=(steps, n_u)), rng.normal(size=(steps, n_y)), rng.normal(size=(steps, n_y))
    u_init = rng.normal(size=n_u)
    offline = windows_from_log(spec, u, y, y_sp, u_init)
    assert offline.shape == (steps, window, spec.width)

    hist = History(spec)
    u_prev = u_init
    for k in range(steps):
        online = hist.push(y[k], y_sp[k], u_prev)
        np.testing.assert_allclose(online[0], offline[k], rtol=1e-6, atol=1e-6)  # float32 buffer
        u_prev = u[k]


def test_window_is_padded_with_the_first_row_and_ordered_oldest_first():
    spec = FeatureSpec(signals=("y",), window=3, n_u=1, n_y=1)
    y = np.array([[1.0], [2.0], [3.0], [4.0]])
    w = windows_from_log(spec, np.zeros((4, 1)), y, np.zeros((4, 1)), np.zeros(1))
    assert w[0, :, 0].tolist() == [1.0, 1.0, 1.0]
    assert w[1, :, 0].tolist() == [1.0, 1.0, 2.0]
    assert w[3, :, 0].tolist() == [2.0, 3.0, 4.0]


def test_error_integral_is_clipped():
    spec = FeatureSpec(signals=("e_int",), window=1, n_u=1, n_y=1, ts=1.0, e_int_limit=2.5)
    w = windows_from_log(spec, np.zeros((5, 1)), np.zeros((5, 1)), np.ones((5, 1)), np.zeros(1))
    assert w[:, 0, 0].tolist() == [1.0, 2.0, 2.5, 2.5, 2.5]


def test_bad_feature_specs_are_refused():
    with pytest.raises(ValueError, match="unknown feature signals"):
        FeatureSpec(signals=("y", "dy"), window=2, n_u=1, n_y=1)
    with pytest.raises(ValueError, match="e_int_limit"):
        FeatureSpec(signals=("e_int",), window=2, n_u=1, n_y=1)
    with pytest.raises(ValueError, match="window"):
        FeatureSpec(signals=("y",), window=0, n_u=1, n_y=1)
