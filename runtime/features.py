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

    Preallocated and allocation-free per step.  The rows live in a buffer twice the window long
    and the window is a contiguous view into it that slides down one row per sample, so a push
    writes one row instead of shifting the whole window (an overlapping numpy copy costs more
    than the model call of a small network); once every ``window`` samples the last rows are
    moved back to the top.  Rows are built from plain floats: for the handful of values of a
    process loop that is several times cheaper than a numpy call per signal.  ``push`` returns
    the window to feed onnxruntime, ``buf`` is always the current one (``views[offset]``; a
    caller may bind every view once, as the controller core does).
    """

    def __init__(self, spec: FeatureSpec) -> None:
        self.spec = spec
        w = spec.window
        self._rows = np.zeros((2 * w, spec.width), dtype=np.float32)
        self.views = [self._rows[s:s + w][None] for s in range(w + 1)]  # one view per offset
        self._start = 0
        self.buf = self.views[0]
        self._signals = spec.signals
        self._need_e = any(s in ("e", "e_int") for s in spec.signals)
        self._lim = float(spec.e_int_limit) if spec.e_int_limit else 0.0
        self._e_int = [0.0] * spec.n_y
        self._filled = False

    def reset(self) -> None:
        self._filled = False
        self._start = 0
        self.buf = self.views[0]
        self._e_int = [0.0] * self.spec.n_y

    def push(self, y, y_sp, u_prev) -> np.ndarray:
        """Add sample k and return the (1, window, width) float32 model input (a view, reused)."""
        yl = y.tolist() if isinstance(y, np.ndarray) else list(y)
        spl = y_sp.tolist() if isinstance(y_sp, np.ndarray) else list(y_sp)
        e = [s - v for s, v in zip(spl, yl)] if self._need_e else None
        row: list[float] = []
        for name in self._signals:
            if name == "u_prev":
                row.extend(u_prev.tolist() if isinstance(u_prev, np.ndarray) else u_prev)
            elif name == "y":
                row.extend(yl)
            elif name == "y_sp":
                row.extend(spl)
            elif name == "e":
                row.extend(e)
            else:  # e_int, the same clipped sum as integrate_error
                lim, ts = self._lim, self.spec.ts
                self._e_int = [min(max(a + b * ts, -lim), lim) for a, b in zip(self._e_int, e)]
                row.extend(self._e_int)
        w, rows = self.spec.window, self._rows
        if not self._filled:
            rows[:w] = row
            self._start, self._filled = 0, True
        else:
            start = self._start + 1
            if start > w:  # the view would run off the end: move the newest w-1 rows to the top
                rows[:w - 1] = rows[start:start + w - 1]
                start = 0
            rows[start + w - 1] = row
            self._start = start
        self.buf = self.views[self._start]
        return self.buf

    @property
    def offset(self) -> int:
        """Index into ``views`` of the current window (``buf is views[offset]``)."""
        return self._start
