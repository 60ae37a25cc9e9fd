"""The one plant model that the MPC teacher, the DDPG environment, evaluation and the SIL bridge step.

Every description is turned into a discrete state-space model (input delays become shift-register
states), so stepping is two small matrix products whatever the source format, and ``batch`` copies
step at once for data generation and RL.  Sample convention, used everywhere in neuroctl:

    y[k] = C x[k] + v[k]                       measured output, read by the controller at k
    u[k] = controller(y[k], y_sp[k], ...)       applied over [k, k+1)
    x[k+1] = A x[k] + B (g * sat(u[k] + w[k]))  g = gain_scale, w = input noise, sat = actuator range

so ``reset()`` returns y[0] and each ``step(u[k])`` returns y[k+1].
"""

from __future__ import annotations

import numpy as np
from neuroctl.runtime.plant_spec import PlantSpec, TransferElement, load_plant_spec
from numpy.typing import ArrayLike


def _element_to_discrete_tf(el: TransferElement, ts: float, continuous: bool) -> tuple[np.ndarray, np.ndarray]:
    num, den = np.array(el.num), np.array(el.den)
    if continuous:
        import control  # python-control's zoh c2d: the reference discretisation

        g = control.c2d(control.tf(num, den), ts, method="zoh")
        num, den = np.array(g.num[0][0], dtype=float), np.array(g.den[0][0], dtype=float)
        num = np.trim_zeros(num, "f") if np.any(num) else np.zeros(1)
    # Input delay of d samples: multiply by z^-d, i.e. append d zeros to the denominator.
    den = np.concatenate([den, np.zeros(el.delay)])
    return num / den[0], den / den[0]


def _siso_ss(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Controllable canonical form of a strictly proper num/den (descending powers of z)."""
    n = den.size - 1
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    c = np.zeros((1, n))
    c[0, n - num.size:] = num  # strictly proper: num has at most n coefficients
    return a, b, c


def discrete_model(spec: PlantSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nominal (gain 1) discrete state-space ``A, B, C`` of a plant description, delays included."""
    if spec.model_type == "state_space":
        m = spec.matrices
        assert m is not None
        a, b, c = m["A"], m["B"], m["C"]
        if spec.continuous:
            import control

            sysd = control.c2d(control.ss(a, b, c, np.zeros((c.shape[0], b.shape[1]))), spec.ts, method="zoh")
            a, b, c = np.asarray(sysd.A), np.asarray(sysd.B), np.asarray(sysd.C)
        return np.array(a, float), np.array(b, float), np.array(c, float)

    # Transfer-function matrix: one realisation per non-zero element, stacked.  Not minimal for a
    # MIMO plant, but exact, and the MPC's open-loop observer does not need minimality.
    assert spec.elements is not None
    blocks = []
    for i, row in enumerate(spec.elements):
        for j, el in enumerate(row):
            if not any(el.num):
                continue
            num, den = _element_to_discrete_tf(el, spec.ts, spec.continuous)
            if not any(num):
                continue
            blocks.append((i, j, *_siso_ss(num, den)))
    n_x = sum(blk[2].shape[0] for blk in blocks)
    a = np.zeros((n_x, n_x))
    b = np.zeros((n_x, spec.n_u))
    c = np.zeros((spec.n_y, n_x))
    at = 0
    for i, j, ai, bi, ci in blocks:
        n = ai.shape[0]
        a[at:at + n, at:at + n] = ai
        b[at:at + n, j] = bi[:, 0]
        c[i, at:at + n] = ci[0]
        at += n
    return a, b, c


def rest_state(A: np.ndarray, B: np.ndarray, u: ArrayLike) -> np.ndarray:
    """The state at rest under a constant input: x = A x + B u, so x = (I - A)^-1 B u.

    ``u`` is (n_u,) or (batch, n_u); the result has the same leading shape.  The one formula for
    the simulator, the training environment and the MPC teacher's observer.
    """
    u = np.asarray(u, float)
    i_a = np.eye(len(A)) - A
    return np.linalg.solve(i_a, B @ u) if u.ndim == 1 else np.linalg.solve(i_a, B @ u.T).T


class Plant:
    """``batch`` copies of one plant, stepped together.

    Arguments override the description's gain scale and noise (for mismatch and robustness
    tests).  ``seed`` fixes the noise sequence, so two runs with the same seed are identical.
    """

    def __init__(
        self,
        spec: PlantSpec | str,
        *,
        batch: int = 1,
        seed: int | None = 0,
        gain_scale: ArrayLike | None = None,
        output_variance: ArrayLike | None = None,
        input_variance: ArrayLike | None = None,
    ) -> None:
        self.spec = load_plant_spec(spec) if isinstance(spec, str) else spec
        self.batch = batch
        self.A, self.B, self.C = discrete_model(self.spec)
        self.n_x, self.n_u, self.n_y = self.A.shape[0], self.spec.n_u, self.spec.n_y
        self.ts = self.spec.ts
        self.u_min, self.u_max, self.du_max = self.spec.u_min, self.spec.u_max, self.spec.du_max
        gain = self.spec.gain_scale if gain_scale is None else gain_scale
        self.gain = np.broadcast_to(np.asarray(gain, float), (self.n_u,)).copy()
        out_var = self.spec.output_variance if output_variance is None else output_variance
        in_var = self.spec.input_variance if input_variance is None else input_variance
        self.output_std = np.sqrt(np.broadcast_to(np.asarray(out_var, float), (self.n_y,)))
        self.input_std = np.sqrt(np.broadcast_to(np.asarray(in_var, float), (self.n_u,)))
        self._noisy_out, self._noisy_in = bool(self.output_std.any()), bool(self.input_std.any())
        self.rng = np.random.default_rng(seed)
        # Transposed, gain-scaled copies so one step is x @ At + u @ Bgt.
        self._At = self.A.T.copy()
        self._Bgt = (self.B * self.gain).T.copy()
        self._Ct = self.C.T.copy()
        self.x = np.zeros((batch, self.n_x))
        self.u_rest = np.zeros((batch, self.n_u))

    # -- steady state -----------------------------------------------------------------------
    def dc_gain(self, nominal: bool = False) -> np.ndarray:
        """Steady-state gain matrix K (n_y x n_u): y_ss = K u_ss."""
        k = self.C @ np.linalg.solve(np.eye(self.n_x) - self.A, self.B)
        return k if nominal else k * self.gain

    def steady_input(self, y: ArrayLike) -> np.ndarray:
        """Input that holds the (true, gain-scaled) plant at output ``y`` (least squares if not square)."""
        y = np.atleast_2d(np.asarray(y, float))
        return np.linalg.lstsq(self.dc_gain(), y.T, rcond=None)[0].T

    # -- stepping ---------------------------------------------------------------------------
    def reset(self, y0: ArrayLike | None = None) -> np.ndarray:
        """Put every copy at rest at output ``y0`` (default: the description's) and return y[0]."""
        y0 = self.spec.y0 if y0 is None else y0
        y0 = np.broadcast_to(np.asarray(y0, float), (self.batch, self.n_y))
        self.settle(self.steady_input(y0))
        return self.output()

    def settle(self, u_rest: np.ndarray, idx: np.ndarray | slice = slice(None)) -> None:
        """Put copies ``idx`` (default all) at rest under ``u_rest`` (one row per copy)."""
        self.u_rest[idx] = u_rest
        self.x[idx] = rest_state(self.A, self.B * self.gain, u_rest)

    def output(self) -> np.ndarray:
        """Measured output of the present state, (batch, n_y), noise included."""
        y = self.x @ self._Ct
        if self._noisy_out:
            y = y + self.rng.normal(size=y.shape) * self.output_std
        return y

    def step(self, u: ArrayLike) -> np.ndarray:
        """Apply ``u`` (batch, n_u) or (n_u,) for one sample; return the next measured output."""
        u = np.asarray(u, float)
        if self._noisy_in:
            u = u + self.rng.normal(size=(self.batch, self.n_u)) * self.input_std
        # Actuators saturate at their physical range; a controller's violation is still counted
        # by evaluation, which looks at the commanded input.  (minimum/maximum, not np.clip:
        # same result, ~2 us less per step, which is a tenth of an MPC data-generation step.)
        u = np.minimum(np.maximum(u, self.u_min), self.u_max)
        self.x = self.x @ self._At + u @ self._Bgt
        return self.output()

    def step_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(At, Bgt, Ct)`` of ``step`` and ``output``: x[k+1] = x[k] @ At + sat(u[k]) @ Bgt, y = x @ Ct
        (+ noise), for a copy of the plant in another array library (``trainer.imitation.refine``)."""
        return self._At.copy(), self._Bgt.copy(), self._Ct.copy()
