"""LSTMSNN [ADCHEM 2018], restructured so that it extrapolates and has integral action.

The paper's model is kept recognisable: an LSTM branch (2 layers, 20 and 50 units) reads the
window of the last 5 samples, an NN branch (2 layers, 20 and 40 units) reads the present output
and target, and a learned linear layer over the concatenated branch outputs combines them.  What
we changed, and why (docs/imitation.md measures each point):

1. **Increment action** (``action.kind: increment``): the model predicts du[k] = u[k] - u[k-1]
   and the runtime integrates it.  Together with point 3 this is integral action: the loop can
   only come to rest where du = 0, and by construction that is only where the error is zero, so
   the output settles on the set point even when the plant's gain is 20 % off (the paper's
   absolute-u networks have an offset there: they learned u_ss = 8 y_sp for the nominal gain).
2. **Shift-invariant features.**  Trained on set points in [-3, 3], a network that sees absolute
   levels must extrapolate to u = 40 and 80 at SP 5 and 10 through tanh/sigmoid gates, and
   saturates.  The du[k] of the MPC teacher does not depend on the levels, only on how the
   signals move and on the error, so each row of the window is turned inside the graph into
   ``[u[j-1] - u[k-1], y[j] - y[k], y_sp[j] - y_sp[k], y_sp[j] - y[j]]``: the same numbers at
   SP 2 and at SP 10 once the loop is at rest.  The NN branch reads the present output and target
   as the error and their last changes: ``[e[k], y[k] - y[k-1], y_sp[k] - y_sp[k-1]]``.
3. **Rest maps to zero.**  No layer has a bias, and every activation maps 0 to 0 (an LSTM with
   zero input, zero bias and zero initial state outputs exactly 0; tanh(0) = 0).  At rest on the
   set point every feature is 0, so du is exactly 0 there, in floating point, in torch and ONNX
   alike: no bias can make the loop drift or settle off the set point.  (Subtracting g(0) from
   g(z) instead left a 5e-7 residue from batch-size-dependent kernels.)
4. **A linear path** (the normalised feature window itself) is a third input of the combining
   layer, initialised by ridge regression on the training data before gradient training.  Near
   its operating point the MPC teacher is a linear law (its constraints are inactive on this
   plant), so the linear path does the bulk of the work and extrapolates exactly; the LSTM and NN
   branches learn the residual.  tanh branches saturate for the large errors of a jump to 10
   (never seen in training), so the residual they contribute stays bounded instead of growing.

5. **Loss weighting** lives in the trainer (``Hyperparameters.sample_weighting = "action2"``): the
   noisy past outputs in the window stand in for the teacher's noise-free model state, and plain
   MSE shrinks the fit towards a timid controller; weighting samples by 1 + (du / rms du)^2 puts
   the loss on the set-point changes that decide the closed loop.

6. **Bound indicators** (optional, ``bounds`` given; the trainer's ``Hyperparameters.bound_features``).
   Shift-invariance hides where the input is, and on an ill-conditioned 2x2 plant that decides
   the move: with one input at its bound, the teacher rests with the other where the error left
   over is orthogonal to its column (du = 0 with e != 0), while with both inputs free the same
   weak-direction error makes it creep towards the set point.  The model cannot tell the two
   apart from differences and averages them into a creep far slower than the teacher's.  So each
   input gets two indicators of u[k-1] lying within ``BOUND_BAND`` of the range from its upper or
   lower bound (0 away from it, 1 on it), and the NN branch and the linear path also read the
   present features multiplied by each indicator.  The products are zero wherever the present
   features are, so rest on the set point still gives du = 0 exactly.

Normalisation (buffers, so the exported graph takes engineering units): each feature is divided by
its training-set root mean square (no centring, which keeps rest at zero), and du is rescaled by
its root mean square.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

ARCH = "lstmsnn"
SIGNALS = ("u_prev", "y", "y_sp")  # the window the paper's LSTM reads; features are derived inside
WINDOW = 5
ACTION_KIND = "increment"
LSTM_HIDDEN = (20, 50)
NN_HIDDEN = (20, 40)
RIDGE = 1e-7  # only regularises the exact collinearity e[j] = e[k] + dsp[j] - dy[j]; 1e-3 attenuated the fit (docs)
# Where an input counts as at its bound (point 6): the teacher rests exactly on it, and approaches it
# at up to its rate limit, so the band needs only to be wide enough to ramp, not to anticipate.
BOUND_BAND = 0.05


class LSTMSNNPolicy(nn.Module):
    def __init__(self, n_u: int = 1, n_y: int = 1, window: int = WINDOW,
                 lstm_hidden: tuple[int, int] = LSTM_HIDDEN, nn_hidden: tuple[int, int] = NN_HIDDEN,
                 bounds: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        super().__init__()
        if window < 2:
            raise ValueError("LSTMSNN needs a window of at least 2 samples (its features are differences)")
        self.n_u, self.n_y, self.window = n_u, n_y, window
        n_feat = n_u + 3 * n_y                 # per row: du, dy, dsp, e
        n_now = 3 * n_y                        # NN branch: e[k], dy[k], dsp[k]
        self.register_buffer("z_std", torch.ones(n_feat))
        self.register_buffer("now_std", torch.ones(n_now))
        self.register_buffer("a_std", torch.ones(n_u))
        self.bound_features = bounds is not None
        n_gated = 2 * n_u * n_now if self.bound_features else 0  # present features x indicators (point 6)
        if self.bound_features:
            lo, hi = (torch.as_tensor(np.asarray(b, float).reshape(n_u), dtype=torch.float32) for b in bounds)
            if not torch.all(hi > lo):
                raise ValueError(f"bound features need u_max > u_min for every input, got {lo.tolist()}, {hi.tolist()}")
            self.register_buffer("u_lo", lo)
            self.register_buffer("u_hi", hi)
            self.register_buffer("u_band", BOUND_BAND * (hi - lo))
        # LSTM branch: past actions and outputs over the window (the paper's "trend of the past
        # control actions").  Two single-layer LSTMs because the layers have different widths.
        # bias=False everywhere: zero features in, exactly zero out (docstring, point 3).
        self.lstm1 = nn.LSTM(n_feat, lstm_hidden[0], batch_first=True, bias=False)
        self.lstm2 = nn.LSTM(lstm_hidden[0], lstm_hidden[1], batch_first=True, bias=False)
        # NN branch: present output and target.
        self.nn = nn.Sequential(nn.Linear(n_now + n_gated, nn_hidden[0], bias=False), nn.Tanh(),
                                nn.Linear(nn_hidden[0], nn_hidden[1], bias=False), nn.Tanh())
        # Learned combination: one linear layer over [LSTM branch, NN branch, linear path], held
        # as two blocks of its weight matrix so that the linear-path block, which starts at its
        # ridge-regression optimum, can be given a smaller learning rate (the trainer's
        # ``linear_path_lr_scale``).
        self.n_lin = window * n_feat + n_gated
        self.combine = nn.Linear(lstm_hidden[1] + nn_hidden[1], n_u, bias=False)
        self.linear_path = nn.Linear(self.n_lin, n_u, bias=False)
        with torch.no_grad():  # start from the linear path alone; init_linear_path sets it
            self.combine.weight.zero_()
            self.linear_path.weight.zero_()

    # -- features ---------------------------------------------------------------------------
    def features(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Engineering-unit window (B, W, n_u + 2 n_y) -> shift-invariant (sequence, present) features."""
        nu, ny = self.n_u, self.n_y
        u, y, sp = x[..., :nu], x[..., nu:nu + ny], x[..., nu + ny:nu + 2 * ny]
        seq = torch.cat([u - u[:, -1:], y - y[:, -1:], sp - sp[:, -1:], sp - y], dim=-1)
        now = torch.cat([sp[:, -1] - y[:, -1], y[:, -1] - y[:, -2], sp[:, -1] - sp[:, -2]], dim=-1)
        return seq, now

    def at_bounds(self, u_prev: torch.Tensor) -> torch.Tensor:
        """(B, n_u) input u[k-1] -> (B, 2 n_u): per input 1 on its upper (then lower) bound, 0 beyond the band."""
        upper = torch.clamp(1.0 - (self.u_hi - u_prev) / self.u_band, 0.0, 1.0)
        lower = torch.clamp(1.0 - (u_prev - self.u_lo) / self.u_band, 0.0, 1.0)
        return torch.cat([upper, lower], dim=-1)

    def _inputs(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Normalised (LSTM rows, NN-branch input, linear-path input) of an engineering-unit window."""
        seq, now = self.features(x)
        z, now = seq / self.z_std, now / self.now_std
        lin = z.flatten(1)
        if self.bound_features:
            gated = (now[:, :, None] * self.at_bounds(x[:, -1, :self.n_u])[:, None, :]).flatten(1)
            now, lin = torch.cat([now, gated], dim=-1), torch.cat([lin, gated], dim=-1)
        return z, now, lin

    def _branches(self, z: torch.Tensor, now: torch.Tensor, lin: torch.Tensor) -> torch.Tensor:
        h, _ = self.lstm1(z)
        h, _ = self.lstm2(h)
        branches = torch.cat([h[:, -1, :], self.nn(now)], dim=-1)
        return self.combine(branches) + self.linear_path(lin)

    def forward_normalised(self, x: torch.Tensor) -> torch.Tensor:
        return self._branches(*self._inputs(x))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, W, width) window in engineering units -> (batch, n_u) du[k]."""
        return self.forward_normalised(x) * self.a_std

    def normalised_action(self, actions: torch.Tensor) -> torch.Tensor:
        return actions / self.a_std

    # -- data-dependent set-up --------------------------------------------------------------
    @torch.no_grad()
    def fit_normalisation(self, windows: np.ndarray, actions: np.ndarray) -> None:
        """Feature and action scales from the training set (windows (N, W, width), du (N, n_u))."""
        seq, now = self.features(torch.as_tensor(windows, dtype=torch.float32))
        # Root mean square rather than std: no centring, so rest stays at zero.
        self.z_std.copy_(seq.reshape(-1, seq.shape[-1]).pow(2).mean(0).sqrt() + 1e-6)
        self.now_std.copy_(now.pow(2).mean(0).sqrt() + 1e-6)
        self.a_std.copy_(torch.as_tensor(np.sqrt(np.mean(actions**2, axis=0)) + 1e-6))

    @torch.no_grad()
    def init_linear_path(self, windows: np.ndarray, actions: np.ndarray, weights: np.ndarray | None = None,
                         limit_signs: np.ndarray | None = None) -> float:
        """Weighted ridge regression of du on the normalised feature window; returns its weighted R^2.

        Gradient descent would find this too, but slowly (the features are strongly correlated);
        a closed-form start makes training converge in a few epochs.  Where the teacher's move was
        censored by a limit (``limit_signs`` +1/-1, see the trainer's loss), the fit is repeated a few
        times with those targets moved to the fit's own prediction whenever it lies beyond them
        (a censored least-squares fit: beyond the limit the runtime clips, so any such value is right).
        """
        z = self._inputs(torch.as_tensor(windows, dtype=torch.float32))[2].double()
        t = torch.as_tensor(actions, dtype=torch.float64) / self.a_std.double()
        wt = torch.ones(len(z), 1, dtype=torch.float64) if weights is None else \
            torch.as_tensor(weights, dtype=torch.float64).reshape(-1, 1) / float(np.mean(weights))
        gram = (z * wt).T @ z / len(z) + RIDGE * torch.eye(z.shape[1], dtype=torch.float64)
        t_fit = t
        sign = None if limit_signs is None or not np.any(limit_signs) else torch.as_tensor(limit_signs).double()
        for _ in range(1 if sign is None else 8):
            w = torch.linalg.solve(gram, (z * wt).T @ t_fit / len(z))      # (n_lin, n_u)
            if sign is not None:
                pred = z @ w
                t_fit = torch.where(sign > 0, torch.maximum(t, pred), torch.where(sign < 0, torch.minimum(t, pred), t))
        self.linear_path.weight.copy_(w.T.float())
        resid = t_fit - z @ w
        return float(1 - (wt * resid.pow(2)).mean() / (wt * t.pow(2)).mean())

    def describe_normalisation(self) -> str:
        text = ("shift-invariant features computed inside the graph from the engineering-unit window "
                "(u[j-1]-u[k-1], y[j]-y[k], y_sp[j]-y_sp[k], y_sp[j]-y[j]) and divided by their training-set "
                f"RMS {self.z_std.tolist()}; NN-branch features (e[k], dy[k], dsp[k]) by {self.now_std.tolist()}; "
                f"output du = net * {self.a_std.tolist()}")
        if self.bound_features:
            text += (f"; bound indicators of u[k-1] within {BOUND_BAND:g} of the range of u_max {self.u_hi.tolist()} "
                     f"and u_min {self.u_lo.tolist()} multiply the normalised NN-branch features")
        return text


def build(n_u: int = 1, n_y: int = 1, window: int = WINDOW,
          bounds: tuple[np.ndarray, np.ndarray] | None = None) -> LSTMSNNPolicy:
    return LSTMSNNPolicy(n_u=n_u, n_y=n_y, window=window, bounds=bounds)
