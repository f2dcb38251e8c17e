"""Mean shift for LaneNet's pixel embeddings: a vectorised version and sklearn's as reference.

The fast version mirrors ``sklearn.cluster.MeanShift(bandwidth, bin_seeding=True)`` step by step
(bin seeds on a grid of step ``bandwidth``, flat kernel, stop at a shift <= 1e-3 x bandwidth or after
``max_iter``, near-duplicate modes removed in intensity order, every point to its nearest mode) but
moves all seeds at once with matrix products and drops converged seeds from the active set. The
same code runs on the CPU in numpy (one BLAS thread: no torch needed) and on CUDA in torch, through
``_ArrayOps``. Internally points are columns, (D, N), so that every reduction runs along contiguous
memory. ``cluster_lane_pixels`` turns a lane mask and an embedding into an instance
map, with an optional cap on the points clustered so that a pathological frame stays bounded.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import ThreadpoolController

from common.pixels import flat_nonzero
from inference.errors import InferenceError

#: Instance ids are uint8 with 0 = background, so at most this many clusters fit.
MAX_CLUSTERS = 255
#: The clustering methods of ``cluster_lane_pixels``.
METHODS = ("fast", "sklearn")
#: Upper bound on the elements of one (points x seeds) block, to bound memory.
_BLOCK_ELEMENTS = 1 << 22
#: Bin grids of up to max(this, 4 N) cells are indexed densely (no sort of the points).
_DENSE_BINS = 1 << 12
#: Counts are float32 sums of ones: exact below 2**24 points.
_MAX_POINTS = 1 << 24


class MeanShiftError(InferenceError, ValueError):
    """Bad input to the lane clustering, or a result that cannot be represented; one clear sentence."""


@dataclass(frozen=True)
class ClusterResult:
    """Lane instances of one frame and what it took to get them."""

    instances: np.ndarray  # (H, W) uint8, 0 = not a lane pixel, k+1 = cluster k
    n_points: int  # lane pixels considered
    n_clustered: int  # points actually run through mean shift (< n_points when capped)
    capped: bool
    centers: np.ndarray  # (K, C) float32 cluster modes

    @property
    def n_clusters(self) -> int:
        return int(self.centers.shape[0])


# --- where the products run ------------------------------------------------------------------------


_BLAS: list[ThreadpoolController] = []


def _one_blas_thread() -> Any:
    """A context with one BLAS thread (the controller that finds the BLAS libraries is made once)."""
    if not _BLAS:
        _BLAS.append(ThreadpoolController())
    return _BLAS[0].limit(limits=1, user_api="blas")


class _ArrayOps:
    """Numpy on the CPU. A frame's clustering is ~1 ms of small products: extra BLAS threads gain
    nothing, and on a busy 2-core machine every parallel region waits for a descheduled thread, 10-100x
    slower, so the calls run with one BLAS thread (``_one_blas_thread``)."""

    def to_device(self, a: np.ndarray) -> Any:
        return a

    def to_host(self, a: Any) -> np.ndarray:
        return a

    def cat(self, parts: list[Any], axis: int) -> Any:
        return np.concatenate(parts, axis)

    def contiguous(self, a: Any) -> Any:
        return np.ascontiguousarray(a)

    def as_float(self, mask: Any) -> Any:
        return mask.astype(np.float64)

    def sums(self, columns: np.ndarray) -> Any:
        """``[x; 1]`` for the sums: float64, so that a column's sums do not depend on how many
        columns one product has (BLAS blocks float32 sums differently by shape)."""
        return np.concatenate([columns, np.ones((1, columns.shape[1]), np.float32)], 0).astype(np.float64)


class _TorchOps(_ArrayOps):
    """The same products in torch on a CUDA device."""

    def __init__(self, device: Any) -> None:
        import torch

        self.torch, self.device = torch, device

    def to_device(self, a: np.ndarray) -> Any:
        return self.torch.from_numpy(np.ascontiguousarray(a)).to(self.device)

    def to_host(self, a: Any) -> np.ndarray:
        return a.cpu().numpy()

    def cat(self, parts: list[Any], axis: int) -> Any:
        return self.torch.cat(parts, axis)

    def contiguous(self, a: Any) -> Any:
        return a.contiguous()

    def as_float(self, mask: Any) -> Any:
        return mask.to(self.torch.float32)

    def sums(self, columns: np.ndarray) -> Any:
        return self.to_device(np.concatenate([columns, np.ones((1, columns.shape[1]), np.float32)], 0))


# --- checks -----------------------------------------------------------------------------------------


def _ops_for(device: Any) -> _ArrayOps:
    """``None`` (or "cpu") means numpy on the host: the problem is milliseconds there; a CUDA device
    (a name or a ``torch.device``) runs the products in torch."""
    name = "cpu" if device is None else str(device)
    if name == "cpu":
        return _ArrayOps()
    kind = name.split(":")[0]
    if kind not in ("cpu", "cuda") or not kind:
        raise MeanShiftError(f"{device!r} is not a torch device (use 'cpu' or 'cuda').")
    import torch

    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError):
        raise MeanShiftError(f"{device!r} is not a torch device (use 'cpu' or 'cuda').") from None
    if not torch.cuda.is_available():
        raise MeanShiftError(f"clustering on {dev} was asked for, but CUDA is not available here.")
    return _TorchOps(dev)


def _check_bandwidth(bandwidth: float) -> float:
    if not (isinstance(bandwidth, int | float | np.number) and np.isfinite(bandwidth) and bandwidth > 0):
        raise MeanShiftError(f"the mean shift bandwidth must be a positive number, got {bandwidth!r}.")
    return float(bandwidth)


def _check_finite(columns: np.ndarray) -> None:
    if not np.isfinite(columns).all():
        raise MeanShiftError("the points to cluster contain NaN or infinite values.")


def _points_as_columns(points: np.ndarray) -> np.ndarray:
    """Validate (N, D) real points; return them as contiguous float32 columns (D, N)."""
    arr = np.asarray(points)
    if arr.ndim != 2:
        raise MeanShiftError(f"mean shift needs an (N, D) array of points, got shape {arr.shape}.")
    if arr.shape[1] == 0:
        raise MeanShiftError("mean shift needs points with at least one coordinate, got D = 0.")
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise MeanShiftError(f"mean shift needs real-valued points, got dtype {arr.dtype}.")
    columns = np.ascontiguousarray(arr.T, dtype=np.float32)
    _check_finite(columns)
    return columns


# --- the steps of sklearn's algorithm, vectorised -------------------------------------------------


def _first_in_bins(binned: np.ndarray) -> np.ndarray:
    """Index of the first point of every occupied bin, ascending; ``binned`` (D, N) is integer-valued."""
    n = binned.shape[1]
    lo = binned.min(1, keepdims=True)
    spans = binned.max(1) - lo[:, 0] + 1
    cells = float(np.prod(spans, dtype=np.float64))
    if cells <= max(_DENSE_BINS, 4 * n):  # dense grid: one key per point, no sort of the points
        strides = np.cumprod(np.concatenate([[1.0], spans[:-1]]))
        keys = (strides @ (binned - lo)).astype(np.int64)
        first = np.full(int(cells), n, dtype=np.int64)
        np.minimum.at(first, keys, np.arange(n, dtype=np.int64))
        return np.sort(first[first < n])
    _, first = np.unique(binned.T, axis=0, return_index=True)
    return np.sort(first)


def _bin_seeds(columns: np.ndarray, bandwidth: float) -> np.ndarray:
    """sklearn's bin seeding: points rounded to a grid of step ``bandwidth``, one seed per occupied bin.

    Seeds (D, M) come in order of the first point of each bin (sklearn's dict order). As in sklearn,
    when every point has a bin of its own the points themselves are the seeds.
    """
    binned = np.round(columns / bandwidth)  # float32, round half to even: sklearn's exact arithmetic
    first = _first_in_bins(binned)
    if first.size == columns.shape[1]:
        return columns
    return binned[:, first] * bandwidth


def _climb(
    ops: _ArrayOps, columns: np.ndarray, seeds: np.ndarray, bandwidth: float, max_iter: int
) -> tuple[np.ndarray, np.ndarray]:
    """Move every seed (column of ``seeds``) to its mode with a flat kernel: modes (D, M), intensities (M,).

    Intensity is the number of points within ``bandwidth`` of the last position, as in sklearn; it is
    0 for a seed that found no point (sklearn drops those). A seed stops when its shift is at most
    1e-3 x bandwidth or after ``max_iter + 1`` updates (sklearn's count). Per step and block of seeds
    there are two matrix products where ``ops`` runs them: ``[-2x, |x|^2, 1] @ [s; 1; |s|^2 - h^2]``
    is ``|x - s|^2 - h^2``, turned into a 0/1 mask, and ``[x; 1] @ mask`` gives the sums and counts of
    the points within. The few seeds' bookkeeping is done on the host in numpy (cheaper than a dozen
    tiny device ops). Distances use data centred on the mean (less float32 cancellation).
    """
    dim, n = columns.shape
    centre = columns.mean(1, keepdims=True)
    xc = ops.to_device(columns - centre)
    ones = ops.to_device(np.ones((1, n), np.float32))
    dist_lhs = ops.contiguous(ops.cat([-2.0 * xc, (xc * xc).sum(0)[None, :], ones], 0).T)  # (N, D+2)
    sum_lhs = ops.sums(columns)  # (D+1, N)
    bw2 = np.float32(bandwidth * bandwidth)
    stop = 1e-3 * bandwidth
    modes = seeds.copy()
    intensity = np.zeros(seeds.shape[1], dtype=np.int64)
    ids = np.arange(seeds.shape[1])  # seeds still moving ...
    cur = seeds.copy()  # ... and where they are (D, A)
    block = min(seeds.shape[1], max(1, _BLOCK_ELEMENTS // n))
    iteration = 0
    while ids.size > 0:
        centred = cur - centre
        norms = (centred * centred).sum(0, keepdims=True) - bw2
        rhs = np.concatenate([centred, np.ones_like(norms), norms])  # (D+2, A)
        parts = []
        for start in range(0, ids.size, block):
            part = ops.to_device(np.ascontiguousarray(rhs[:, start : start + block]))
            mask = ops.as_float(dist_lhs @ part <= 0.0)  # |x-s|^2 <= h^2
            parts.append(sum_lhs @ mask)  # sums of x, then the count
        moved = ops.to_host(parts[0] if len(parts) == 1 else ops.cat(parts, 1)).astype(np.float32)
        count = moved[dim]
        new = moved[:dim] / np.maximum(count, 1.0)
        empty = count == 0
        done = empty | (np.linalg.norm(new - cur, axis=0) <= stop)
        if iteration == max_iter:
            done[:] = True
        if done.any():
            fin = ids[done]
            modes[:, fin] = np.where(empty[done], cur[:, done], new[:, done])
            intensity[fin] = count[done]
            ids, cur = ids[~done], new[:, ~done]
        else:
            cur = new
        iteration += 1
    return modes, intensity


def _merge_modes(modes: np.ndarray, intensity: np.ndarray, bandwidth: float) -> np.ndarray:
    """sklearn's post-processing of modes (M, D): drop empty seeds, merge equal modes, suppress near ones.

    Equal modes keep the intensity of the last seed (sklearn's dict). Modes are sorted by
    (intensity, coordinates) descending; walking that order, a kept mode suppresses every mode within
    ``bandwidth``. Returns the kept modes (K, D) float32 in that order: cluster k is row k.
    """
    keep = intensity > 0
    modes, intensity = modes[keep], intensity[keep]
    if modes.shape[0] == 0:
        raise MeanShiftError(f"no point lies within bandwidth {bandwidth} of any mean shift seed.")
    _, first_from_end = np.unique(modes[::-1], axis=0, return_index=True)
    last = modes.shape[0] - 1 - first_from_end
    modes, intensity = modes[last], intensity[last]
    order = np.lexsort([*modes.T[::-1], intensity])[::-1]
    ordered = modes[order]
    wide = ordered.astype(np.float64)
    unique = np.ones(ordered.shape[0], dtype=bool)
    for i in range(ordered.shape[0]):  # distances only from kept modes: memory O(M), not O(M^2)
        if unique[i]:
            unique[np.sqrt(((wide - wide[i]) ** 2).sum(1)) <= bandwidth] = False
            unique[i] = True
    return np.ascontiguousarray(ordered[unique], dtype=np.float32)


def _nearest(ops: _ArrayOps, columns: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Index of the nearest centre (K, D) for every point (column of ``columns``), in blocks of points.

    ``|c|^2 - 2 c.x`` orders the centres like the squared distance does: one product per block.
    """
    c = ops.to_device(centers)
    c_sq = (c * c).sum(1)[:, None]
    block = max(1, _BLOCK_ELEMENTS // max(1, centers.shape[0]))
    parts = [
        ops.to_host((c_sq - 2.0 * (c @ ops.to_device(columns[:, s : s + block]))).argmin(0))
        for s in range(0, columns.shape[1], block)
    ]
    return np.concatenate(parts).astype(np.int64, copy=False)


def _fast_mean_shift(
    ops: _ArrayOps, columns: np.ndarray, bandwidth: float, bin_seeding: bool, max_iter: int
) -> np.ndarray:
    """Mean shift of float32 columns (D, N), N > 0: the centres (K, D)."""
    if columns.shape[1] >= _MAX_POINTS:
        raise MeanShiftError(
            f"{columns.shape[1]} points are too many for float32 counts; cluster a sample (max_points)."
        )
    seeds = _bin_seeds(columns, bandwidth) if bin_seeding else columns
    modes, intensity = _climb(ops, columns, seeds, bandwidth, max_iter)
    return _merge_modes(np.ascontiguousarray(modes.T), intensity, bandwidth)


# --- public ----------------------------------------------------------------------------------------


def mean_shift(
    points: np.ndarray,
    bandwidth: float = 1.5,
    *,
    bin_seeding: bool = True,
    max_iter: int = 300,
    device: Any = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Flat-kernel mean shift of (N, D) points, vectorised over seeds; sklearn's clusters, much faster.

    Returns ``labels`` (N,) int64 and ``centers`` (K, D) float32, cluster 0 the mode with the most
    points around it (sklearn's order). Without ``bin_seeding`` every point is a seed. Runs in float32
    on ``device`` (the CPU when ``None``, with one BLAS thread; see ``_ArrayOps``). Zero points give
    zero clusters.
    """
    bandwidth = _check_bandwidth(bandwidth)
    if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 0:
        raise MeanShiftError(f"max_iter must be a whole number, zero or more, got {max_iter!r}.")
    columns = _points_as_columns(points)
    if columns.shape[1] == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, columns.shape[0]), dtype=np.float32)
    ops = _ops_for(device)
    with _one_blas_thread():
        centers = _fast_mean_shift(ops, columns, bandwidth, bin_seeding, int(max_iter))
        return _nearest(ops, columns, centers), centers


def sklearn_mean_shift(points: np.ndarray, bandwidth: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """The reference: ``sklearn.cluster.MeanShift(bandwidth, bin_seeding=True)`` on float32 points.

    This is what the original LaneNet code runs; same return as ``mean_shift``.
    """
    from sklearn.cluster import MeanShift

    bandwidth = _check_bandwidth(bandwidth)
    columns = _points_as_columns(points)
    if columns.shape[1] == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, columns.shape[0]), dtype=np.float32)
    with warnings.catch_warnings():
        # "Binning data failed ... using data points as seeds" is expected for tiny inputs.
        warnings.simplefilter("ignore", UserWarning)
        try:
            model = MeanShift(bandwidth=bandwidth, bin_seeding=True).fit(columns.T)
        except ValueError as exc:
            raise MeanShiftError(f"sklearn mean shift failed: {exc}") from None
    return model.labels_.astype(np.int64), np.asarray(model.cluster_centers_, dtype=np.float32)


def _check_lane_inputs(embedding: np.ndarray, lane_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Check shapes and kinds; return the embedding and the mask as bool (integer masks: nonzero = lane)."""
    emb = np.asarray(embedding)
    mask = np.asarray(lane_mask)
    if emb.ndim != 3:
        raise MeanShiftError(f"the embedding must be (C, H, W), got shape {emb.shape}.")
    if mask.ndim != 2 or mask.shape != emb.shape[1:]:
        raise MeanShiftError(
            f"the lane mask must be (H, W) = {emb.shape[1:]} like the embedding, got shape {mask.shape}."
        )
    if not (mask.dtype == np.bool_ or np.issubdtype(mask.dtype, np.integer)):
        raise MeanShiftError(f"the lane mask must be boolean (or integer, nonzero = lane), got {mask.dtype}.")
    if not np.issubdtype(emb.dtype, np.floating):
        raise MeanShiftError(f"the embedding must be floating point, got dtype {emb.dtype}.")
    if emb.shape[0] == 0:
        raise MeanShiftError("the embedding has no channels (C = 0).")
    return emb, mask != 0


def cluster_lane_pixels(
    embedding: np.ndarray,
    lane_mask: np.ndarray,
    *,
    bandwidth: float = 1.5,
    method: str = "fast",
    max_points: int | None = None,
    seed: int = 0,
    device: Any = None,
) -> ClusterResult:
    """Cluster the embeddings of the lane pixels into lane instances (one per line).

    ``embedding`` is (C, H, W) float16/float32, ``lane_mask`` (H, W) bool (rows above the horizon
    already cleared; an integer mask counts nonzero as lane). Pixels are taken in row-major order,
    as ``embedding[:, lane_mask]`` in the original code, so seeds come in the same order. ``method``
    is "fast" (``mean_shift``, on ``device``) or "sklearn" (the reference). With ``max_points`` set
    and more lane pixels than that, a seeded random sample of ``max_points`` pixels is clustered and
    every pixel goes to its nearest mode (``capped``), which bounds a pathological frame. An empty
    mask gives zero clusters and an all-zero instance map. Raises ``MeanShiftError`` on bad input
    or more than 255 clusters (ids are uint8).
    """
    if method not in METHODS:
        raise MeanShiftError(f"unknown clustering method {method!r}; use one of {', '.join(METHODS)}.")
    if max_points is not None and (isinstance(max_points, bool) or max_points < 1):
        raise MeanShiftError(f"max_points must be at least 1 (or None for no cap), got {max_points!r}.")
    bandwidth = _check_bandwidth(bandwidth)
    emb, mask = _check_lane_inputs(embedding, lane_mask)
    instances = np.zeros(mask.shape, dtype=np.uint8)
    flat = flat_nonzero(mask)  # row-major, the order of emb[:, mask] in the original code
    n = int(flat.size)
    if n == 0:
        return ClusterResult(instances, 0, 0, False, np.zeros((0, emb.shape[0]), dtype=np.float32))
    columns = np.ascontiguousarray(emb.reshape(emb.shape[0], -1)[:, flat], dtype=np.float32)  # (C, N)
    _check_finite(columns)
    capped = max_points is not None and n > max_points
    sample = columns
    if capped:
        picked = np.sort(np.random.default_rng(seed).choice(n, size=max_points, replace=False))
        sample = np.ascontiguousarray(columns[:, picked])
    if method == "fast":
        ops = _ops_for(device)
        with _one_blas_thread():
            centers = _fast_mean_shift(ops, sample, bandwidth, True, 300)
            labels = _nearest(ops, columns, centers)
    else:
        labels, centers = sklearn_mean_shift(sample.T, bandwidth)
        if capped:
            from sklearn.metrics import pairwise_distances_argmin

            labels = pairwise_distances_argmin(columns.T, centers)
    if centers.shape[0] > MAX_CLUSTERS:
        raise MeanShiftError(
            f"mean shift found {centers.shape[0]} lane clusters, more than the {MAX_CLUSTERS} an instance "
            "map can hold; the embedding is not a lane embedding or the bandwidth is far too small."
        )
    instances.reshape(-1)[flat] = (labels + 1).astype(np.uint8)
    return ClusterResult(instances, n, int(sample.shape[1]), capped, centers)
