"""A lane cluster that holds more than one line, split into its lines.

Mean shift on LaneNet's embedding sometimes puts two lines far apart into one cluster (the far-left
and far-right lines of the TuSimple clip, frames 9 and 20). Along the rows, a line is a chain of
pixel runs whose x moves smoothly; two lines of one cluster are two chains. Each cluster's runs are
chained bottom to top (a run joins the chain whose x, extrapolated along its slope, lies within
``tolerance`` of it, across gaps of up to ``max_gap`` rows: dashed markings), and every chain becomes
an instance of its own. Chains too small or too short to be lines (``SplitSettings.is_line``) stay
with the largest chain of their cluster, so no pixel is lost. Shared by the robust lane method of
post-processing and the TuSimple evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common.pixels import nonzero_pixels


@dataclass(frozen=True, slots=True)
class SplitSettings:
    """How far apart two runs on nearby rows may be and still be one line, as fractions of the map.

    ``tolerance``: of the width (0.03: 15 px at 512 wide; lane lines of one road are 50+ px apart
    there below the horizon); ``max_gap``: of the height (0.12: 30 rows at 256, a dash's gap);
    ``min_pixels``: fewest pixels of a line of its own (25); ``min_rows``: fewest rows a line of its
    own spans, as a fraction of the height (0.08: 20 rows at 256; on the real clips, stray pieces
    between the ego lines span 3-13 rows and the shortest real far line 33).
    """

    tolerance: float = 0.03
    max_gap: float = 0.12
    min_pixels: int = 25
    min_rows: float = 0.08

    def is_line(self, pixels: int, rows: float, height: int) -> bool:
        """Whether a piece of ``pixels`` spanning ``rows`` rows of a map ``height`` tall is a line."""
        return pixels >= self.min_pixels and rows >= self.min_rows * height


DEFAULT_SPLIT = SplitSettings()


@dataclass(slots=True)
class _Chain:
    rows: list[int] = field(default_factory=list)
    xs: list[float] = field(default_factory=list)
    runs: list[tuple[int, int, int]] = field(default_factory=list)  # (row, start, stop)
    pixels: int = 0

    def predict(self, row: int) -> float:
        """x at ``row`` along the chain's recent slope (its last rows, up to 6 back)."""
        back = max(0, len(self.rows) - 6)
        if len(self.rows) - back < 2 or self.rows[-1] == self.rows[back]:
            return self.xs[-1]
        slope = (self.xs[-1] - self.xs[back]) / (self.rows[-1] - self.rows[back])
        return self.xs[-1] + slope * (row - self.rows[-1])

    def add(self, row: int, start: int, stop: int) -> None:
        self.rows.append(row)
        self.xs.append((start + stop - 1) / 2)
        self.runs.append((row, start, stop))
        self.pixels += stop - start


def _runs(instances: np.ndarray) -> tuple[np.ndarray, ...]:
    """Every horizontal run of one non-zero id: (row, start, stop, id) arrays, rows ascending."""
    lit = instances != 0
    first = lit.copy()  # a run starts where its id differs from the pixel on its left
    first[:, 1:] &= instances[:, 1:] != instances[:, :-1]
    last = lit  # and ends where it differs from the pixel on its right
    last[:, :-1] &= instances[:, :-1] != instances[:, 1:]
    rows, starts = nonzero_pixels(first)
    _, ends = nonzero_pixels(last)  # row-major both: the k-th end closes the k-th start
    return rows, starts, ends + 1, instances[rows, starts]


def _row_spans(
    rows: np.ndarray, starts: np.ndarray, stops: np.ndarray, tolerance: float
) -> tuple[np.ndarray, np.ndarray]:
    """Rows and centres of a cluster's runs (bottom first, as given) with the runs of one row that lie
    within ``tolerance`` of each other taken as one (a thick line's pixels broken by holes)."""
    order = np.lexsort((starts, rows))
    rows, starts, stops = rows[order], starts[order], stops[order]
    new = np.ones(rows.size, bool)
    new[1:] = (rows[1:] != rows[:-1]) | (starts[1:] - stops[:-1] > tolerance)
    heads = np.flatnonzero(new)
    first, last = np.minimum.reduceat(starts, heads), np.maximum.reduceat(stops, heads)
    return rows[heads][::-1], ((first + last - 1) / 2)[::-1]


def _one_line(rows: np.ndarray, centres: np.ndarray, tolerance: float, max_gap: int) -> bool:
    """Whether a cluster's runs (bottom first) are one line at a glance: one run a row, each row's x
    within ``tolerance`` of the line through the two rows below it, no gap over ``max_gap`` rows (what
    chaining would find; anything else is chained run by run)."""
    if rows.size < 3:
        return rows.size <= 1 or bool(rows[1] < rows[0] and abs(centres[1] - centres[0]) <= tolerance)
    steps = -np.diff(rows)
    if np.any(steps <= 0) or np.any(steps > max_gap):
        return False
    slope = (centres[1:-1] - centres[:-2]) / (rows[1:-1] - rows[:-2])
    predicted = centres[1:-1] + slope * (rows[2:] - rows[1:-1])
    smooth = np.all(np.abs(centres[2:] - predicted) <= tolerance)
    return bool(smooth and abs(centres[1] - centres[0]) <= tolerance)


def _chain_cluster(runs: list[tuple[int, int, int]], tolerance: float, max_gap: int) -> list[_Chain]:
    """The chains of one cluster's runs (given bottom row first)."""
    chains: list[_Chain] = []
    index = 0
    while index < len(runs):
        row = runs[index][0]
        stop = index
        while stop < len(runs) and runs[stop][0] == row:
            stop += 1
        pairs = []
        for k in range(index, stop):
            centre = (runs[k][1] + runs[k][2] - 1) / 2
            for c, chain in enumerate(chains):
                if chain.rows[-1] - row > max_gap:
                    continue
                distance = abs(centre - chain.predict(row))
                if distance <= tolerance:
                    pairs.append((distance, k, c))
        taken_runs: set[int] = set()
        taken_chains: set[int] = set()
        for _, k, c in sorted(pairs):
            if k not in taken_runs and c not in taken_chains:
                chains[c].add(*runs[k])
                taken_runs.add(k)
                taken_chains.add(c)
        for k in range(index, stop):
            if k not in taken_runs:
                chain = _Chain()
                chain.add(*runs[k])
                chains.append(chain)
        index = stop
    return chains


def split_lines(instances: np.ndarray, settings: SplitSettings = DEFAULT_SPLIT) -> np.ndarray:
    """``instances`` (uint8, 0 = none, k = cluster) with every cluster's separate lines as instances of
    their own (ids renumbered 1.., by cluster then by where the line starts at the bottom); a map whose
    clusters each hold one line keeps its lines (with ids renumbered in the order of the old ones)."""
    instances = np.asarray(instances)
    height, width = instances.shape
    rows, starts, stops, ids = _runs(instances)
    tolerance = max(2.0, settings.tolerance * width)
    max_gap = max(2, round(settings.max_gap * height))
    out = np.zeros_like(instances, dtype=np.uint8)
    next_id = 1
    for cluster in np.unique(ids):
        sel = np.nonzero(ids == cluster)[0][::-1]  # bottom row first
        if _one_line(*_row_spans(rows[sel], starts[sel], stops[sel], tolerance), tolerance, max_gap):
            if next_id <= 255:
                out[instances == cluster] = next_id
            next_id += 1
            continue
        runs = [(int(rows[i]), int(starts[i]), int(stops[i])) for i in sel]
        chains = _chain_cluster(runs, tolerance, max_gap)
        main = max(chains, key=lambda chain: chain.pixels)
        lines = [
            c for c in chains if c is main or settings.is_line(c.pixels, c.rows[0] - c.rows[-1] + 1, height)
        ]
        lines.sort(key=lambda chain: (-chain.rows[0], chain.xs[0]))
        if next_id + len(lines) > 256:  # uint8 ids run out: the cluster stays one
            lines = [main]
        labels = {id(c): min(next_id + i, 255) for i, c in enumerate(lines)}
        for chain in chains:
            label = labels.get(id(chain), labels[id(main)])
            for row, start, stop in chain.runs:
                out[row, start:stop] = label
        next_id += len(lines)
    return out
