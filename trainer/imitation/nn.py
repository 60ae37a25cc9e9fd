"""NN-only baseline [ADCHEM 2018]: a memory-less feed-forward network, faithful to the paper.

Input: the present row ``[u_prev, y, y_sp]`` = ``[u[k-1], y[k], y_sp[k]]`` (window 1).
Two hidden layers of 20 and 40 units, output ``u[k]`` (an absolute action).  The paper gives no
activation; ReLU is our choice (the common default for dense layers).  Normalisation: inputs and
output standardised with the training set's mean and standard deviation, stored as buffers so the
exported ONNX graph takes and returns engineering units.

No structure for extrapolation or integral action, on purpose: this is the baseline the paper's
table compares against, and docs/imitation.md shows what that costs.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

ARCH = "nn"
SIGNALS = ("u_prev", "y", "y_sp")  # row layout of runtime.features, in this order
WINDOW = 1
ACTION_KIND = "absolute"
HIDDEN = (20, 40)


class NNPolicy(nn.Module):
    def __init__(self, width: int = len(SIGNALS), n_u: int = 1, hidden: tuple[int, int] = HIDDEN) -> None:
        super().__init__()
        self.register_buffer("x_mean", torch.zeros(width))
        self.register_buffer("x_std", torch.ones(width))
        self.register_buffer("a_mean", torch.zeros(n_u))
        self.register_buffer("a_std", torch.ones(n_u))
        self.net = nn.Sequential(
            nn.Linear(width, hidden[0]), nn.ReLU(),
            nn.Linear(hidden[0], hidden[1]), nn.ReLU(),
            nn.Linear(hidden[1], n_u),
        )

    def fit_normalisation(self, windows: np.ndarray, actions: np.ndarray) -> None:
        """Mean and standard deviation of the training set (windows (N, 1, width), actions (N, n_u))."""
        x = windows.reshape(-1, windows.shape[-1])
        self.x_mean.copy_(torch.as_tensor(x.mean(0)))
        self.x_std.copy_(torch.as_tensor(x.std(0) + 1e-6))
        self.a_mean.copy_(torch.as_tensor(actions.mean(0)))
        self.a_std.copy_(torch.as_tensor(actions.std(0) + 1e-6))

    def normalised_action(self, actions: torch.Tensor) -> torch.Tensor:
        """The training target in the network's own units (the loss is computed there)."""
        return (actions - self.a_mean) / self.a_std

    def forward_normalised(self, x: torch.Tensor) -> torch.Tensor:
        return self.net((x[:, -1, :] - self.x_mean) / self.x_std)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, 1, width) window in engineering units -> (batch, n_u) u[k]."""
        return self.forward_normalised(x) * self.a_std + self.a_mean

    def describe_normalisation(self) -> str:
        return ("inputs [u_prev, y, y_sp] standardised with the training set's mean/std "
                f"(mean {self.x_mean.tolist()}, std {self.x_std.tolist()}); output u = net * "
                f"{self.a_std.tolist()} + {self.a_mean.tolist()}")


def build(n_u: int = 1, n_y: int = 1, window: int = WINDOW) -> NNPolicy:
    return NNPolicy(width=n_u + 2 * n_y, n_u=n_u)
