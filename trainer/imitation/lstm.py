"""LSTM-only baseline [ADCHEM 2018]: a 2-layer LSTM over the last 5 samples, faithful to the paper.

Input: a window of 5 rows ``[u_prev, y, y_sp]`` (oldest first), i.e. the paper's
``[u, y, y_sp]`` sequence; layers of 20 and 50 units; a linear read-out of the last step gives
``u[k]`` (an absolute action).  Normalisation: inputs and output standardised with the training
set's mean and standard deviation, as buffers, so the ONNX graph works in engineering units.

Like the paper's, it sees absolute levels through tanh gates, so it cannot extrapolate beyond the
training range and has no integral action; docs/imitation.md measures that.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

ARCH = "lstm"
SIGNALS = ("u_prev", "y", "y_sp")
WINDOW = 5
ACTION_KIND = "absolute"
HIDDEN = (20, 50)


class LSTMPolicy(nn.Module):
    def __init__(self, width: int = len(SIGNALS), n_u: int = 1, hidden: tuple[int, int] = HIDDEN) -> None:
        super().__init__()
        self.register_buffer("x_mean", torch.zeros(width))
        self.register_buffer("x_std", torch.ones(width))
        self.register_buffer("a_mean", torch.zeros(n_u))
        self.register_buffer("a_std", torch.ones(n_u))
        # Two stacked single-layer LSTMs because the paper's layers have different widths.
        self.lstm1 = nn.LSTM(width, hidden[0], batch_first=True)
        self.lstm2 = nn.LSTM(hidden[0], hidden[1], batch_first=True)
        self.head = nn.Linear(hidden[1], n_u)

    def fit_normalisation(self, windows: np.ndarray, actions: np.ndarray) -> None:
        x = windows.reshape(-1, windows.shape[-1])
        self.x_mean.copy_(torch.as_tensor(x.mean(0)))
        self.x_std.copy_(torch.as_tensor(x.std(0) + 1e-6))
        self.a_mean.copy_(torch.as_tensor(actions.mean(0)))
        self.a_std.copy_(torch.as_tensor(actions.std(0) + 1e-6))

    def normalised_action(self, actions: torch.Tensor) -> torch.Tensor:
        return (actions - self.a_mean) / self.a_std

    def forward_normalised(self, x: torch.Tensor) -> torch.Tensor:
        h, _ = self.lstm1((x - self.x_mean) / self.x_std)
        h, _ = self.lstm2(h)
        return self.head(h[:, -1, :])  # output from the last step, as in the paper

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, 5, width) window in engineering units -> (batch, n_u) u[k]."""
        return self.forward_normalised(x) * self.a_std + self.a_mean

    # -- the two halves the stateful export composes (trainer.imitation.stateful) ---------------
    lstm_steps = 5  # set per instance in build(): the window length

    def lstm_rows(self, x: torch.Tensor) -> torch.Tensor:
        """The LSTM's input rows: each window row standardised on its own."""
        return (x - self.x_mean) / self.x_std

    @torch.no_grad()
    def stateful_parts(self) -> dict:
        """The windowed computation as matrices, for ``trainer.imitation.stateful.build_graph``."""
        steps = int(self.lstm_steps)
        return {"row_width": self.x_mean.numel(), "rows_offset": self.x_mean.repeat(steps).numpy(),
                "rows_scale": self.x_std.repeat(steps).numpy(), "head": self.head.weight.T.numpy(),
                "head_bias": self.head.bias.numpy(), "out_scale": self.a_std.numpy(),
                "out_offset": self.a_mean.numpy()}

    def describe_normalisation(self) -> str:
        return ("inputs [u_prev, y, y_sp] standardised with the training set's mean/std "
                f"(mean {self.x_mean.tolist()}, std {self.x_std.tolist()}); output u = net * "
                f"{self.a_std.tolist()} + {self.a_mean.tolist()}")


def build(n_u: int = 1, n_y: int = 1, window: int = WINDOW) -> LSTMPolicy:
    policy = LSTMPolicy(width=n_u + 2 * n_y, n_u=n_u)
    policy.lstm_steps = window
    return policy
