"""Per-frame statistics gathered one batch of rows at a time, in memory that does not grow with the drive.

``Envelope`` keeps a per-frame series as at most ``2 * max_points`` bins, each the minimum and maximum of
the frames it covers: a short drive keeps every frame (a bin per frame), a long one is drawn as an
envelope, which shows every spike a plot of every point would (and a downsampled mean would hide).
``Times`` keeps a stage's times as a count, a sum and a log-spaced histogram, plus the values themselves
while there are few: exact mean always, exact median and 95th percentile up to ``EXACT_VALUES`` values,
within 0.3 % beyond.
"""

from __future__ import annotations

import numpy as np

#: Bins of a ``Times`` histogram: log-spaced from 1 µs to 10,000 s (0.58 % wide).
_EDGES_MS = np.geomspace(1e-3, 1e7, 4001)
#: Up to this many values per stage, the median and percentiles are exact.
EXACT_VALUES = 20_000


class Envelope:
    """A per-frame series (NaN where a frame has no value) as min/max bins; see the module docstring."""

    def __init__(self, max_points: int = 2000) -> None:
        self.max_points = max_points
        self.frames = 0
        self.bin_frames = 1
        self._low = np.zeros(0)
        self._high = np.zeros(0)
        self._missing = np.zeros(0, np.int64)

    def extend(self, values: np.ndarray) -> None:
        """Add the next frames' values."""
        values = np.asarray(values, np.float64)
        if not values.size:
            return
        bins = (self.frames + np.arange(values.size)) // self.bin_frames
        grow = int(bins[-1]) + 1 - self._low.size
        if grow > 0:
            self._low = np.concatenate([self._low, np.full(grow, np.inf)])
            self._high = np.concatenate([self._high, np.full(grow, -np.inf)])
            self._missing = np.concatenate([self._missing, np.zeros(grow, np.int64)])
        np.fmin.at(self._low, bins, values)  # fmin/fmax leave NaN out
        np.fmax.at(self._high, bins, values)
        np.add.at(self._missing, bins, np.isnan(values))
        self.frames += values.size
        while self._low.size > 2 * self.max_points:
            self._halve()

    def _halve(self) -> None:
        """Merge bins pairwise: twice the frames per bin."""
        if self._low.size % 2:
            self._low = np.append(self._low, np.inf)
            self._high = np.append(self._high, -np.inf)
            self._missing = np.append(self._missing, 0)
        self._low = np.fmin(self._low[0::2], self._low[1::2])
        self._high = np.fmax(self._high[0::2], self._high[1::2])
        self._missing = self._missing[0::2] + self._missing[1::2]
        self.bin_frames *= 2

    @property
    def starts(self) -> np.ndarray:
        """The first frame number of each bin."""
        return np.arange(self._low.size) * self.bin_frames

    @property
    def low(self) -> np.ndarray:
        """Each bin's minimum (NaN for a bin without values)."""
        return np.where(np.isfinite(self._low), self._low, np.nan)

    @property
    def high(self) -> np.ndarray:
        """Each bin's maximum (NaN for a bin without values)."""
        return np.where(np.isfinite(self._high), self._high, np.nan)

    @property
    def missing(self) -> np.ndarray:
        """How many frames of each bin had no value."""
        return self._missing.copy()


class Times:
    """One stage's times in milliseconds; see the module docstring."""

    def __init__(self) -> None:
        self.count = 0
        self.total_ms = 0.0
        self._histogram = np.zeros(_EDGES_MS.size + 1, np.int64)
        self._values: list[np.ndarray] | None = []

    def extend(self, values_ms: np.ndarray) -> None:
        """Add times (NaN ones, a stage that did not run, are left out)."""
        values = np.asarray(values_ms, np.float64)
        values = values[np.isfinite(values)]
        if not values.size:
            return
        self.count += values.size
        self.total_ms += float(values.sum())
        self._histogram += np.bincount(np.searchsorted(_EDGES_MS, values), minlength=self._histogram.size)
        if self._values is not None:
            self._values.append(values)
            if self.count > EXACT_VALUES:
                self._values = None

    @property
    def mean_ms(self) -> float:
        return self.total_ms / self.count if self.count else float("nan")

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile (0-100): numpy's exactly while few, else its histogram bin's centre."""
        if not self.count:
            return float("nan")
        if self._values is not None:
            return float(np.percentile(np.concatenate(self._values), q))
        rank = q / 100.0 * (self.count - 1)
        where = int(np.searchsorted(np.cumsum(self._histogram), rank, side="right"))
        if where == 0:
            return 0.0
        if where > _EDGES_MS.size - 1:
            return float(_EDGES_MS[-1])
        return float(np.sqrt(_EDGES_MS[where - 1] * _EDGES_MS[where]))
