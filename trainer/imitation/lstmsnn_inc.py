"""LSTMSNN whose LSTM reads per-sample increments: the same function windowed or one step per sample.

The shipped LSTMSNN (``lstmsnn``) makes every row of its window relative to the present sample
(``u[j-1] - u[k-1]``, ``y[j] - y[k]``, ...), so each new sample changes every row the LSTM has
read and the whole window must be rerun.  Here the LSTM's row j depends on rows j and j-1 only:

    [u[j-1] - u[j-2],  y[j] - y[j-1],  y_sp[j] - y_sp[j-1],  y_sp[j] - y[j]]

which carries the same information (the relative rows are running sums of these increments) and
keeps the LSTMSNN's properties: shift-invariant (the same numbers at SP 2 and SP 10 at rest), and
zero at rest on the set point, so bias-free layers still give du = 0 there exactly.  A window of
``window`` samples yields ``window - 1`` increment rows (default 6 samples: the paper's LSTM
length of 5).  The NN branch and the ridge-initialised linear path are the LSTMSNN's, the linear
path over the increment rows.

Because a row never changes once read, the windowed model's LSTM over the last L rows from zero
state can be computed with one cell step per sample on L staggered states
(``trainer.imitation.stateful``); both exports are the same function of the input sequence.
"""

from __future__ import annotations

import torch
from neuroctl.trainer.imitation.lstmsnn import LSTM_HIDDEN, NN_HIDDEN, LSTMSNNPolicy
from torch import nn

ARCH = "lstmsnn_inc"
SIGNALS = ("u_prev", "y", "y_sp")
WINDOW = 6
ACTION_KIND = "increment"


class LSTMSNNIncPolicy(LSTMSNNPolicy):
    def __init__(self, n_u: int = 1, n_y: int = 1, window: int = WINDOW,
                 lstm_hidden: tuple[int, int] = LSTM_HIDDEN, nn_hidden: tuple[int, int] = NN_HIDDEN) -> None:
        if window < 2:
            raise ValueError("lstmsnn_inc needs a window of at least 2 samples (one increment row)")
        super().__init__(n_u, n_y, window, lstm_hidden, nn_hidden)
        self.lstm_steps = window - 1
        self.n_lin = self.lstm_steps * (n_u + 3 * n_y)
        self.linear_path = nn.Linear(self.n_lin, n_u, bias=False)
        with torch.no_grad():
            self.linear_path.weight.zero_()

    def features(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Engineering-unit window (B, W, n_u + 2 n_y) -> increment rows (B, W-1, .) and present features."""
        nu, ny = self.n_u, self.n_y
        u, y, sp = x[..., :nu], x[..., nu:nu + ny], x[..., nu + ny:nu + 2 * ny]
        seq = torch.cat([u[:, 1:] - u[:, :-1], y[:, 1:] - y[:, :-1], sp[:, 1:] - sp[:, :-1],
                         sp[:, 1:] - y[:, 1:]], dim=-1)
        now = torch.cat([sp[:, -1] - y[:, -1], y[:, -1] - y[:, -2], sp[:, -1] - sp[:, -2]], dim=-1)
        return seq, now

    # -- the two halves the stateful export composes (trainer.imitation.stateful) ---------------
    def lstm_rows(self, x: torch.Tensor) -> torch.Tensor:
        """The LSTM's normalised input rows (B, W-1, n_feat); row j uses window rows j and j+1 only."""
        return self.features(x)[0] / self.z_std

    @torch.no_grad()
    def stateful_parts(self) -> dict:
        """The windowed computation as matrices, for ``trainer.imitation.stateful.build_graph``.

        ``rows_select`` / ``now_select`` are the +-1 matrices that take the differences of
        ``features`` from the flattened window (read off ``features`` itself on unit windows).
        """
        w, width = self.window, self.n_u + 2 * self.n_y
        eye = torch.eye(w * width).reshape(-1, w, width)
        seq, now = self.features(eye)
        return {"row_width": seq.shape[-1], "rows_select": seq.flatten(1).numpy(),
                "rows_scale": self.z_std.repeat(self.lstm_steps).numpy(),
                "now_select": now.numpy(), "now_scale": self.now_std.numpy(),
                "nn": [self.nn[0].weight.T.numpy(), self.nn[2].weight.T.numpy()],
                "head": self.combine.weight.T.numpy(), "linear": self.linear_path.weight.T.numpy(),
                "out_scale": self.a_std.numpy()}


def build(n_u: int = 1, n_y: int = 1, window: int = WINDOW) -> LSTMSNNIncPolicy:
    return LSTMSNNIncPolicy(n_u=n_u, n_y=n_y, window=window)
