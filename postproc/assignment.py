"""The least-cost assignment of rows to columns, for the few lines and tracks of one frame.

The same answer as ``scipy.optimize.linear_sum_assignment`` (each row of the smaller side paired with
a distinct column so that the total cost is least), by the shortest augmenting paths of the Hungarian
method with potentials, O(n²m). Ours because a frame has a handful of lines: importing
``scipy.optimize`` costs a large share of a job's start-up (benchmarks/RESULTS.md), its work here
microseconds.
"""

from __future__ import annotations

import math

import numpy as np


def least_cost_assignment(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the least-cost pairing of a finite (n, m) ``cost``: ``min(n, m)``
    pairs, rows ascending (as ``scipy.optimize.linear_sum_assignment`` gives them)."""
    cost = np.asarray(cost, dtype=np.float64)
    if cost.ndim != 2:
        raise ValueError(f"a cost matrix is 2-d, not {cost.ndim}-d")
    if not np.isfinite(cost).all():
        raise ValueError("a cost matrix holds finite costs only")
    transposed = cost.shape[0] > cost.shape[1]
    rows, cols = _assign((cost.T if transposed else cost).tolist())
    if transposed:
        rows, cols = cols, rows
    order = np.argsort(rows, kind="stable")
    return np.asarray(rows, dtype=np.intp)[order], np.asarray(cols, dtype=np.intp)[order]


def _assign(a: list[list[float]]) -> tuple[list[int], list[int]]:
    """Pairs of an n x m cost (n <= m): each row in turn joins by the shortest augmenting path, the
    potentials ``u``/``v`` keeping every reduced cost non-negative."""
    n, m = len(a), len(a[0]) if a else 0
    u, v = [0.0] * (n + 1), [0.0] * (m + 1)
    owner = [0] * (m + 1)  # owner[j]: the row (1-based) column j is given to; 0: free; column 0: the root
    for i in range(1, n + 1):
        owner[0] = i
        j0 = 0
        least = [math.inf] * (m + 1)
        came_from = [0] * (m + 1)
        used = [False] * (m + 1)
        while owner[j0] != 0:
            used[j0] = True
            i0, delta, j1 = owner[j0], math.inf, 0
            row = a[i0 - 1]
            for j in range(1, m + 1):
                if used[j]:
                    continue
                reduced = row[j - 1] - u[i0] - v[j]
                if reduced < least[j]:
                    least[j], came_from[j] = reduced, j0
                if least[j] < delta:
                    delta, j1 = least[j], j
            for j in range(m + 1):
                if used[j]:
                    u[owner[j]] += delta
                    v[j] -= delta
                else:
                    least[j] -= delta
            j0 = j1
        while j0:
            j1 = came_from[j0]
            owner[j0] = owner[j1]
            j0 = j1
    pairs = sorted((owner[j] - 1, j - 1) for j in range(1, m + 1) if owner[j])
    return [r for r, _ in pairs], [c for _, c in pairs]
