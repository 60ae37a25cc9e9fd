"""Model input features: one definition for training (offline, whole arrays) and the runtime (online).

A model sees a window of ``window`` rows, oldest first, the last row being the present sample k.
Each row j concatenates the manifest's ``signals`` in order:

    y       measured output y[j]                          (n_y values)
    y_sp    set point y_sp[j]                             (n_y values)
    u_prev  input applied over [j-1, j), i.e. u[j-1]      (n_u values)
    e       tracking error y_sp[j] - y[j]                 (n_y values)
    e_int   clipped running sum of e * ts up to j         (n_y values; needs ``e_int_limit``)

Before enough samples exist the window is filled by repeating the first row, which is what a
plant at rest looks like.  ``windows_from_log`` (training) and ``History`` (runtime) produce the
same numbers for the same trajectory; a test holds them to that.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SIGNALS = ("y", "y_sp", "u_prev", "e", "e_int")


@dataclass(frozen=True)
class FeatureSpec:
    signals: tuple[str, ...]
    window: int
    n_u: int
    n_y: int
    ts: float = 1.0
    e_int_limit: float | None = None

    def __post_init__(self) -> None:
        unknown = [s for s in self.signals if s not in SIGNALS]
        if unknown:
            raise ValueError(f"unknown feature signals {unknown}; known: {SIGNALS}")
        if self.window < 1:
            raise ValueError(f"window must be >= 1, got {self.window}")
        if "e_int" in self.signals and not (self.e_int_limit and self.e_int_limit > 0):
            raise ValueError("signal 'e_int' needs a positive e_int_limit")

    def width_of(self, signal: str) -> int:
        return self.n_u if signal == "u_prev" else self.n_y

    @property
    def width(self) -> int:
        return sum(self.width_of(s) for s in self.signals)

    def to_dict(self) -> dict:
        d = {"signals": list(self.signals), "window": self.window, "width": self.width}
        if self.e_int_limit is not None:
            d["e_int_limit"] = self.e_int_limit
        return d


def integrate_error(e: np.ndarray, ts: float, limit: float) -> np.ndarray:
    """Clipped running sum along axis 0 (time): s[j] = clip(s[j-1] + e[j] ts, -limit, limit)."""
    out = np.empty_like(e)
    acc = np.zeros(e.shape[1:])
    for j in range(e.shape[0]):
        acc = np.clip(acc + e[j] * ts, -limit, limit)
        out[j] = acc
    return out


def rows_from_log(spec: FeatureSpec, u: np.ndarray, y: np.ndarray, y_sp: np.ndarray, u_init: np.ndarray) -> np.ndarray:
    """Per-sample feature rows (T, width) of one trajectory: y[k], y_sp[k], u[k] applied at k.

    ``u_init`` is the input applied before the first sample (the plant's resting input).
    """
    u, y, y_sp = (np.asarray(a, float).reshape(len(a), -1) for a in (u, y, y_sp))
    u_prev = np.vstack([np.asarray(u_init, float).reshape(1, -1), u[:-1]])
    e = y_sp - y
    parts = {"y": y, "y_sp": y_sp, "u_prev": u_prev, "e": e}
    if "e_int" in spec.signals:
        parts["e_int"] = integrate_error(e, spec.ts, float(spec.e_int_limit))
    return np.hstack([parts[s] for s in spec.signals])


def windows_from_rows(rows: np.ndarray, window: int) -> np.ndarray:
    """(T, width) rows -> (T, window, width) windows, oldest first, padded by the first row."""
    padded = np.vstack([np.repeat(rows[:1], window - 1, axis=0), rows])
    idx = np.arange(rows.shape[0])[:, None] + np.arange(window)[None, :]
    return padded[idx]


def windows_from_log(spec: FeatureSpec, u, y, y_sp, u_init) -> np.ndarray:
    return windows_from_rows(rows_from_log(spec, u, y, y_sp, u_init), spec.window)


class History:
    """Online twin of ``windows_from_log``: push one sample, read the model input.

    Preallocated; ``push`` writes in place so the control loop allocates nothing per step.
    """

    def __init__(self, spec: FeatureSpec) -> None:
        self.spec = spec
        self.buf = np.zeros((1, spec.window, spec.width), dtype=np.float32)
        self._row = np.zeros(spec.width)
        self._e_int = np.zeros(spec.n_y)
        self._filled = False
        slices, at = {}, 0
        for s in spec.signals:
            w = spec.width_of(s)
            slices[s] = slice(at, at + w)
            at += w
        self._slices = slices

    def reset(self) -> None:
        self._filled = False
        self._e_int[:] = 0.0

    def push(self, y: np.ndarray, y_sp: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """Add sample k and return the (1, window, width) float32 model input (a view, reused)."""
        row, sl = self._row, self._slices
        e = y_sp - y
        for name, s in sl.items():
            if name == "y":
                row[s] = y
            elif name == "y_sp":
                row[s] = y_sp
            elif name == "u_prev":
                row[s] = u_prev
            elif name == "e":
                row[s] = e
            else:  # e_int
                lim = self.spec.e_int_limit
                np.clip(self._e_int + e * self.spec.ts, -lim, lim, out=self._e_int)
                row[s] = self._e_int
        buf = self.buf[0]
        if not self._filled:
            buf[:] = row
            self._filled = True
        else:
            buf[:-1] = buf[1:]
            buf[-1] = row
        return self.buf

    def peek_e_int(self) -> np.ndarray:
        return self._e_int.copy()
