"""The MPC teacher: offset-free linear MPC on a plant's discrete model, one OSQP problem reused.

Formulation (docs/plants.md, section "MPC teacher"), with N = horizon and M = control_horizon:

    min over dU = (du[k], ..., du[k+M-1]):
        sum_{i=1..N} w_y |y_sp[k] - yhat[k+i]|^2  +  sum_{j=0..M-1} w_du |du[k+j]|^2
    s.t.  u_min <= u[k-1] + du[k] + ... + du[k+j] <= u_max,   |du[k+j]| <= du_max
          u[k+j] = u[k+M-1] for j >= M  (the input is held after the control horizon)

    yhat[k+i] = C xhat[k+i] + d[k],   xhat driven by the inputs through the nominal model,
    d[k] = y[k] - C xhat[k]           the output-disturbance estimate, held over the horizon.

The observer is the open-loop model (xhat[k+1] = A xhat[k] + B u[k] with the input actually
applied), so whatever the model misses (a constant output disturbance, a gain error) shows up in
d; at steady state the prediction equals the measurement and the QP drives it to the set point,
which is the offset-free property of a toolbox MPC.  It needs a stable plant model (all three
shipped plants are).

Condensed in dU the QP is ``min 1/2 dU' P dU + q' dU, l <= A dU <= u`` with P and A fixed, so
OSQP is set up once; each step only ``q``, ``l`` and ``u`` change (``update(q=, l=, u=)``, then a
warm-started ``solve()``).  ``q`` is one matrix-vector product of a precomputed gain with the
vector ``[xhat, u[k-1], y_sp - y]``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from neuroctl.runtime.limits import Limits, limit_floats
from neuroctl.runtime.plant_spec import PlantSpec, load_plant_spec
from neuroctl.sim_bridge.plant import discrete_model, rest_state
from numpy.typing import ArrayLike


@dataclass
class MPCSettings:
    """Tuning of the teacher.  Bounds left ``None`` come from the plant description.

    The published work gives horizons 20 / 10 and the cost form but no weights; with w_y = 1 and
    w_du = 0.1 the paper machine is within 1 % of a new set point 15 samples after the step (4 of
    them dead time) with under 0.1 % overshoot, and the moves stay well inside the rate limit.
    """

    horizon: int = 20
    control_horizon: int = 10
    w_y: float | list[float] = 1.0     # per output, or one value for all
    w_du: float | list[float] = 0.1    # per input, or one value for all
    u_min: list[float] | None = None
    u_max: list[float] | None = None
    du_max: list[float] | None = None
    # Tight tolerances: the teacher's moves are training targets, and at steady state a loose
    # solve would leave a visible offset.  Warm starting makes them cheap (a few iterations).
    eps_abs: float = 1e-7
    eps_rel: float = 1e-7
    max_iter: int = 4000
    polishing: bool = False
    extra_osqp: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.horizon < 1 or not 1 <= self.control_horizon <= self.horizon:
            raise ValueError(f"MPC horizons need 1 <= control_horizon <= horizon, got control_horizon "
                             f"{self.control_horizon} and horizon {self.horizon}")
        if np.any(np.asarray(self.w_y) < 0) or np.any(np.asarray(self.w_du) <= 0):
            raise ValueError(f"MPC weights need w_y >= 0 and w_du > 0 (w_du > 0 keeps the QP strictly convex), "
                             f"got w_y {self.w_y} and w_du {self.w_du}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for k in ("u_min", "u_max", "du_max"):
            if d[k] is not None:
                d[k] = [float(v) for v in np.atleast_1d(d[k])]
        return d


def prediction_matrices(a: np.ndarray, b: np.ndarray, c: np.ndarray, horizon: int,
                        control_horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stacked predictions ``Y = Phi x + Gam u_prev + Theta dU`` over i = 1..horizon.

    Y is (N n_y,), x the state at k, u_prev = u[k-1] and dU the M moves (M n_u,).
    """
    n_x, n_u = b.shape
    n_y = c.shape[0]
    n, m = horizon, control_horizon
    # Markov parameters of the step response: S[i] = sum_{j<i} C A^j B (effect on y[k+i] of a
    # unit input held from k on).
    ca = [c]
    for _ in range(n):
        ca.append(ca[-1] @ a)
    markov = [ca[j] @ b for j in range(n)]
    step = np.cumsum(np.stack(markov), axis=0)  # step[i-1] = S[i]
    phi = np.vstack([ca[i] for i in range(1, n + 1)])
    gam = np.vstack([step[i - 1] for i in range(1, n + 1)])
    theta = np.zeros((n * n_y, m * n_u))
    for i in range(1, n + 1):
        for j in range(min(i, m)):
            # du[k+j] is held from k+j on, so it moves y[k+i] by S[i-j].
            theta[(i - 1) * n_y:i * n_y, j * n_u:(j + 1) * n_u] = step[i - j - 1]
    return phi, gam, theta


class MPC:
    """Offset-free linear MPC of one plant; the interface of ``sim_bridge.closed_loop.Controller``.

    >>> mpc = MPC("paper_machine"); mpc.setup(); mpc.reset(np.zeros(1))
    >>> u = mpc.update(y, y_sp, t)   # each sample
    """

    def __init__(self, spec: PlantSpec | str, settings: MPCSettings | None = None) -> None:
        self.spec = load_plant_spec(spec) if isinstance(spec, str) else spec
        self.settings = settings or MPCSettings()
        s = self.settings
        n_u, n_y = self.spec.n_u, self.spec.n_y
        self.u_min = _vec(s.u_min, self.spec.u_min, n_u)
        self.u_max = _vec(s.u_max, self.spec.u_max, n_u)
        self.du_max = _vec(s.du_max, self.spec.du_max, n_u)
        self.w_y = _vec(s.w_y, None, n_y)
        self.w_du = _vec(s.w_du, None, n_u)
        Limits.of(self.u_min, self.u_max, self.du_max, n_u)  # the runtime's checks: u_min < u_max, du_max > 0
        self.solver = None
        self._ext = None  # OSQP's compiled solver, when reachable (see _extension_solver)
        self.n_steps = 0
        self.n_failed = 0        # solves that gave no usable answer: the last input was held
        self.n_inaccurate = 0    # solved only to reduced accuracy (answer used)
        self.last_status = ""

    # -- construction -----------------------------------------------------------------------
    def setup(self) -> MPC:
        """Build the condensed QP and set OSQP up once.  Returns self."""
        import osqp
        import scipy.sparse as sparse

        s = self.settings
        a, b, c = discrete_model(self.spec)
        if np.max(np.abs(np.linalg.eigvals(a)), initial=0.0) >= 1.0:
            raise ValueError(f"plant {self.spec.name}: the open-loop observer needs a stable model")
        n_x, n_u, n_y = a.shape[0], self.spec.n_u, self.spec.n_y
        n, m = s.horizon, s.control_horizon
        self.A, self.B, self.C = a, b, c
        self.n_x, self.n_u, self.n_y, self.M = n_x, n_u, n_y, m
        phi, gam, theta = prediction_matrices(a, b, c, n, m)
        wy = np.tile(self.w_y, n)                      # diagonal of W_y over the horizon
        wdu = np.tile(self.w_du, m)
        tw = theta.T * wy                              # Theta' W_y
        p = 2.0 * (tw @ theta + np.diag(wdu))
        # q = -2 Theta' W_y (Ysp - Phi xhat - Gam u_prev - 1 d), with d = y - C xhat and the set
        # point held over the horizon: linear in [xhat, u_prev, y_sp - y].
        ones = np.tile(np.eye(n_y), (n, 1))            # (N n_y, n_y): repeats a vector over the horizon
        g_e = -2.0 * tw @ ones
        g_x = 2.0 * tw @ phi + g_e @ c                 # from -Phi xhat and from d = y - C xhat
        g_u = 2.0 * tw @ gam
        self._gain = np.hstack([g_x, g_u, g_e])        # q = gain @ [xhat[k], u[k-1], y_sp - y]
        # One matrix-vector product per step gives both the observer's state and q:
        #   xhat[k] = A xhat[k-1] + B u[k-1],   q = G_x xhat[k] + G_u u[k-1] + G_e (y_sp - y),
        # so with w = [xhat[k-1], u[k-1], y_sp[k] - y[k]]:  [q; xhat[k]] = H w.
        n_dec = m * n_u
        h = np.zeros((n_dec + n_x, n_x + n_u + n_y))
        h[:n_dec, :n_x] = g_x @ a
        h[:n_dec, n_x:n_x + n_u] = g_x @ b + g_u
        h[:n_dec, n_x + n_u:] = g_e
        h[n_dec:, :n_x] = a
        h[n_dec:, n_x:n_x + n_u] = b
        self._h = h
        self._v = np.zeros(n_dec + n_x)
        self._q, self._xnow = self._v[:n_dec], self._v[n_dec:]   # views: q and xhat[k]
        self._w = np.zeros(n_x + n_u + n_y)
        self._xprev = self._w[:n_x]                      # xhat[k-1]
        self._uprev = self._w[n_x:n_x + n_u]             # u[k-1]
        self._err = self._w[n_x + n_u:]                  # y_sp[k] - y[k]
        # Constraints: cumulative sums of moves (input bounds), then the moves themselves (rates).
        cum = np.kron(np.tril(np.ones((m, m))), np.eye(n_u))
        a_con = np.vstack([cum, np.eye(n_dec)])
        # l and u are the two rows of one buffer, so the input-bound rows of both (the only
        # part that depends on u[k-1]) are rewritten by a single subtraction each step.
        self._lu = np.concatenate([
            np.concatenate([np.tile(self.u_min, m), np.tile(-self.du_max, m)])[None, :],
            np.concatenate([np.tile(self.u_max, m), np.tile(self.du_max, m)])[None, :],
        ])
        self._l, self._u = self._lu[0], self._lu[1]
        self._lu_base = np.stack([np.tile(self.u_min, (m, 1)), np.tile(self.u_max, (m, 1))])
        self._lu_in = self._lu[:, :n_dec].reshape(2, m, n_u)   # a view into both rows
        self._l_in, self._u_in = self._lu[0, :n_dec], self._lu[1, :n_dec]   # the same, per row
        self._limits = (self.u_min.tolist(), self.u_max.tolist(), self.du_max.tolist())
        self._one = n_u == 1
        self._lim1 = (-float(self.du_max[0]), float(self.du_max[0]), float(self.u_min[0]), float(self.u_max[0]))

        # OSQP treats |bounds| >= OSQP_INFTY as infinite, and its Python wrapper clamps l and u to
        # that at every update; clamping the bound data once here gives the very same vectors.
        inf = float(osqp.OSQP().constant("OSQP_INFTY"))
        np.clip(self._lu, -inf, inf, out=self._lu)
        np.clip(self._lu_base, -inf, inf, out=self._lu_base)
        lo1, hi1 = min(max(self._lim1[2], -inf), inf), min(max(self._lim1[3], -inf), inf)
        self._lim1 = (self._lim1[0], self._lim1[1], lo1, hi1)
        self.solver = osqp.OSQP()
        self.solver.setup(
            sparse.triu(sparse.csc_matrix(p), format="csc"), self._q, sparse.csc_matrix(a_con),
            self._l, self._u, eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=s.max_iter,
            polishing=s.polishing, warm_starting=True, verbose=False, **s.extra_osqp,
        )
        self._solved = int(osqp.SolverStatus.OSQP_SOLVED)
        # Max-iter and inaccurate answers still satisfy the constraints to about eps after the
        # clip below, so they are used (and counted) rather than thrown away.
        self._usable = {int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE),
                        int(osqp.SolverStatus.OSQP_MAX_ITER_REACHED)}
        # OSQP catches SIGINT during a solve and returns this status instead of letting Python
        # see it: Ctrl-C must stop the run, not become a failed QP in the data.
        self._interrupted = int(osqp.SolverStatus.OSQP_SIGINT)
        self._ext = _extension_solver(self.solver)
        self.reset(np.clip(np.zeros(n_u), self.u_min, self.u_max))
        return self

    # -- the controller interface -----------------------------------------------------------
    def reset(self, u0: ArrayLike) -> None:
        """Start from rest on input ``u0``: the observer state is the model's steady state for it."""
        if self.solver is None:
            self.setup()
        u0 = np.broadcast_to(np.asarray(u0, float), (self.n_u,))
        self._uprev[:] = u0
        self._up1 = float(u0[0])
        # At rest xhat[k-1] = xhat[k] = the steady state of u0.
        self._xprev[:] = rest_state(self.A, self.B, u0)
        self.n_steps = self.n_failed = self.n_inaccurate = 0

    def update(self, y: ArrayLike, y_sp: ArrayLike, t: float = 0.0) -> np.ndarray:
        """Read y[k] and y_sp[k]; return u[k] (within bounds and rate limits)."""
        # Every array op below writes into a preallocated buffer: at a few tens of microseconds
        # per solve, numpy's allocation and dispatch would otherwise be a visible share.
        np.subtract(y_sp, y, out=self._err)
        np.dot(self._h, self._w, out=self._v)            # q and xhat[k]
        if self._one:
            # One input: the bound rows are all u_min - u[k-1] (u_max - u[k-1]); fill() costs a
            # fraction of a broadcast subtraction into a strided view.
            _, _, lo, hi = self._lim1
            self._l_in.fill(lo - self._up1)
            self._u_in.fill(hi - self._up1)
        else:
            np.subtract(self._lu_base, self._uprev, out=self._lu_in)
        ext = self._ext
        if ext is not None:
            ext.update_data_vec(q=self._q, l=self._l, u=self._u)
            ext.solve()
            info, x = ext.info, ext.solution.x
        else:
            self.solver.update(q=self._q, l=self._l, u=self._u)
            res = self.solver.solve(raise_error=False)
            info, x = res.info, res.x
        status = info.status_val
        if status == self._interrupted:
            raise KeyboardInterrupt
        self.n_steps += 1
        if status == self._solved:
            dx = x
        elif status in self._usable and np.all(np.isfinite(x)):
            self.n_inaccurate += 1
            dx = x
        else:
            # No usable answer (e.g. infeasible because the plant rests outside the bounds):
            # hold the last input, moved only into the bounds by the clip below.
            self.n_failed += 1
            self.last_status = str(info.status)
            dx = np.zeros(self.n_u)
        # The QP meets its constraints only to within eps; the runtime's limit rule (rate, then
        # range) makes sure the commanded input never breaks a bound (evaluation counts
        # violations with a 1e-9 tolerance).  Plain floats: for a handful of inputs several times
        # cheaper than numpy calls.
        if self._one:
            (u1,), _, _ = limit_floats([self._up1 + float(dx[0])], [self._up1], *self._limits)
            self._up1 = u1
            self._uprev[0] = u1
            u = np.array((u1,))
        else:
            prev = self._uprev.tolist()
            cmd = [up + d for up, d in zip(prev, dx[:self.n_u].tolist())]
            u = np.array(limit_floats(cmd, prev, *self._limits)[0])
            self._uprev[:] = u
        self._xprev[:] = self._xnow
        return u

    def applied(self, u: ArrayLike) -> None:
        """The input actually applied at k was ``u``, not the one ``update`` returned: the observer
        and the next rate and bound rows follow it.  (A teacher in the loop of another controller,
        labelling what it would do from there: trainer.imitation.dagger.)"""
        self._uprev[:] = np.broadcast_to(np.asarray(u, float), (self.n_u,))
        self._up1 = float(self._uprev[0])

    # -- introspection ----------------------------------------------------------------------
    def observer_state(self) -> np.ndarray:
        """The model state the next prediction starts from, xhat[k] = A xhat[k-1] + B u[k-1]."""
        return self.A @ self._xprev + self.B @ self._uprev

    def qp_vectors(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ``q, l, u`` of the last solve (live buffers: copy them to keep them)."""
        return self._q, self._l, self._u

    def stats(self) -> dict:
        return {"steps": self.n_steps, "failed": self.n_failed, "inaccurate": self.n_inaccurate}

    def describe(self) -> dict:
        """Settings as resolved for this plant (bounds filled in), for data-set metadata."""
        d = self.settings.to_dict()
        d.update(u_min=self.u_min.tolist(), u_max=self.u_max.tolist(), du_max=self.du_max.tolist(),
                 w_y=self.w_y.tolist(), w_du=self.w_du.tolist())
        return d


def _vec(value, default, n: int) -> np.ndarray:
    v = default if value is None else value
    return np.broadcast_to(np.asarray(v, float).reshape(-1), (n,)).copy()


def _extension_solver(solver):
    """OSQP's compiled solver object behind the Python ``OSQP`` wrapper, or None (then the wrapper).

    Per step the wrapper's ``update``/``solve`` re-clamp the bounds, look a constant up through
    ``importlib`` twice and build a results namespace of every info field: measured here, more
    than the solve itself for this small QP (5,000 update+solve: 0.83 s through the wrapper,
    0.35 s on the extension object, the same solutions bit for bit).  The bounds are clamped
    once in ``setup``, so the same vectors reach the same C calls.  ``_solver`` is not public
    API: where a future osqp lacks it, the wrapper is used.
    """
    ext = getattr(solver, "_solver", None)
    if ext is None or not all(hasattr(ext, a) for a in ("update_data_vec", "solve", "info", "solution")):
        return None
    return ext
