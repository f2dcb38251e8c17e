"""The fast mean shift against sklearn's and against the original LaneNet outputs in ../shared."""

from __future__ import annotations

import json
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from sklearn.cluster import MeanShift
from sklearn.metrics import adjusted_rand_score

import inference.meanshift as meanshift_module
from inference.errors import InferenceError
from inference.meanshift import (
    MAX_CLUSTERS,
    ClusterResult,
    MeanShiftError,
    cluster_lane_pixels,
    mean_shift,
    sklearn_mean_shift,
)

FRAMES = ("aveiro_street", "clip_0601_1494452927854312215_20")
HORIZON_ROWS = 50  # rows 0-49 of 256 are cleared before clustering, as in the original code


def _sklearn(points: np.ndarray, bandwidth: float, **kwargs) -> tuple[np.ndarray, np.ndarray]:
    """sklearn's MeanShift with any options, straight, for the corner cases the wrapper doesn't expose."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model = MeanShift(bandwidth=bandwidth, **kwargs).fit(points.astype(np.float32))
    return model.labels_, model.cluster_centers_


def _blobs(rng: np.random.Generator, sizes: list[int], dim: int, spread: float, sep: float):
    """Gaussian blobs whose closest centres are ``sep`` apart, shuffled; points and true labels."""
    centres = rng.normal(size=(len(sizes), dim))
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=-1)[np.triu_indices(len(sizes), 1)]
    centres *= sep / gaps.min()
    parts = [c + spread * rng.normal(size=(n, dim)) for c, n in zip(centres, sizes, strict=True)]
    points = np.concatenate(parts)
    truth = np.repeat(np.arange(len(sizes)), sizes)
    order = rng.permutation(len(truth))
    return points[order].astype(np.float32), truth[order]


@pytest.fixture(scope="module")
def expected(shared: Path) -> dict[str, dict]:
    """For each reference frame: the raw embedding, the lane mask (rows cleared), the original instances."""
    folder = shared / "models" / "expected"
    summary = json.loads((folder / "summary.json").read_text())
    frames = {}
    for name in FRAMES:
        binary = cv2.imread(str(folder / f"{name}.lanenet_512x256_binary.png"), cv2.IMREAD_UNCHANGED)
        mask = binary.astype(bool)
        mask[:HORIZON_ROWS] = False
        frames[name] = {
            "embedding": np.load(folder / f"{name}.lanenet_512x256_embedding_f16.npy"),
            "mask": mask,
            "instances": cv2.imread(
                str(folder / f"{name}.lanenet_512x256_instances.png"), cv2.IMREAD_UNCHANGED
            ),
            "summary": summary[name]["lanenet_512x256"],
        }
    return frames


@pytest.fixture(scope="module")
def clustered(expected: dict[str, dict]) -> dict[str, tuple[ClusterResult, ClusterResult]]:
    """Fast and sklearn results for each reference frame, computed once."""
    return {
        name: (
            cluster_lane_pixels(f["embedding"], f["mask"], method="fast"),
            cluster_lane_pixels(f["embedding"], f["mask"], method="sklearn"),
        )
        for name, f in expected.items()
    }


# --- the real frames --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", FRAMES)
def test_real_frame_matches_sklearn_and_the_original(name, expected, clustered):
    frame = expected[name]
    fast, ref = clustered[name]
    mask = frame["mask"]
    assert fast.instances.shape == mask.shape and fast.instances.dtype == np.uint8
    assert not fast.instances[~mask].any(), "only lane pixels get an instance"
    assert (fast.instances[mask] > 0).all(), "every lane pixel gets an instance"
    assert fast.n_points == fast.n_clustered == frame["summary"]["lane_pixels_rows50_cleared"]
    assert not fast.capped
    assert fast.n_clusters == ref.n_clusters == frame["summary"]["meanshift_clusters"]
    assert adjusted_rand_score(ref.instances[mask], fast.instances[mask]) >= 0.99
    assert adjusted_rand_score(frame["instances"][mask], fast.instances[mask]) >= 0.99
    # Same numbering as sklearn (by intensity of the mode), not just the same partition.
    assert np.mean(fast.instances[mask] == ref.instances[mask]) >= 0.99
    np.testing.assert_allclose(fast.centers, ref.centers, atol=1e-3)
    sizes = np.bincount(fast.instances[mask])[1:]
    np.testing.assert_allclose(sorted(sizes, reverse=True), frame["summary"]["cluster_sizes"], rtol=0.01)


@pytest.mark.parametrize("name", FRAMES)
def test_float16_and_float32_embeddings_give_the_same_instances(name, expected, clustered):
    frame = expected[name]
    as_f32 = cluster_lane_pixels(frame["embedding"].astype(np.float32), frame["mask"])
    np.testing.assert_array_equal(as_f32.instances, clustered[name][0].instances)


def test_cap_samples_then_assigns_every_pixel(expected, clustered):
    name = FRAMES[1]
    frame, full = expected[name], clustered[name][0]
    mask = frame["mask"]
    capped = cluster_lane_pixels(frame["embedding"], mask, max_points=2000, seed=0)
    assert capped.capped and capped.n_clustered == 2000 and capped.n_points == full.n_points
    assert (capped.instances[mask] > 0).all() and not capped.instances[~mask].any()
    assert capped.n_clusters == full.n_clusters
    assert adjusted_rand_score(full.instances[mask], capped.instances[mask]) >= 0.98
    # The reference method takes the same sample, so it finds the same clusters.
    ref = cluster_lane_pixels(frame["embedding"], mask, method="sklearn", max_points=2000, seed=0)
    assert ref.capped and ref.n_clustered == 2000
    assert adjusted_rand_score(ref.instances[mask], capped.instances[mask]) >= 0.99


def test_no_cap_when_the_frame_is_under_it(expected, clustered):
    name = FRAMES[0]
    frame = expected[name]
    result = cluster_lane_pixels(frame["embedding"], frame["mask"], max_points=frame["mask"].sum())
    assert not result.capped and result.n_clustered == result.n_points
    np.testing.assert_array_equal(result.instances, clustered[name][0].instances)


def test_a_frame_of_all_lane_pixels_is_bounded_by_the_cap(expected):
    embedding = expected[FRAMES[0]]["embedding"]
    mask = np.ones(embedding.shape[1:], dtype=bool)
    mask[:HORIZON_ROWS] = False
    result = cluster_lane_pixels(embedding, mask, max_points=3000, seed=7)
    assert result.capped and result.n_clustered == 3000 and result.n_points == int(mask.sum())
    assert (result.instances[mask] > 0).all() and not result.instances[~mask].any()
    assert result.instances.max() == result.n_clusters


def test_deterministic_for_a_seed(expected):
    frame = expected[FRAMES[1]]
    runs = [cluster_lane_pixels(frame["embedding"], frame["mask"], max_points=1500, seed=3) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].instances, runs[1].instances)
    np.testing.assert_array_equal(runs[0].centers, runs[1].centers)
    other = cluster_lane_pixels(frame["embedding"], frame["mask"], max_points=1500, seed=4)
    assert not np.array_equal(other.centers, runs[0].centers), "another seed draws another sample"
    assert adjusted_rand_score(other.instances[frame["mask"]], runs[0].instances[frame["mask"]]) >= 0.98


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_cuda_gives_the_cpu_clusters(expected, clustered):
    for name in FRAMES:
        frame = expected[name]
        gpu = cluster_lane_pixels(frame["embedding"], frame["mask"], device="cuda")
        mask = frame["mask"]
        assert gpu.n_clusters == clustered[name][0].n_clusters
        assert adjusted_rand_score(clustered[name][0].instances[mask], gpu.instances[mask]) >= 0.99


# --- synthetic points -------------------------------------------------------------------------------


def test_gaussian_blobs_recovered_in_population_order():
    rng = np.random.default_rng(0)
    sizes = [1500, 1100, 700, 400, 200]
    points, truth = _blobs(rng, sizes, dim=4, spread=0.3, sep=6.0)
    labels, centers = mean_shift(points, 1.5)
    assert labels.shape == (len(points),) and centers.shape == (5, 4) and centers.dtype == np.float32
    assert adjusted_rand_score(truth, labels) >= 0.99
    # Cluster k is the k-th most populous blob: label k should mostly be true blob k.
    assert np.mean(labels == truth) >= 0.99
    ref_labels, ref_centers = sklearn_mean_shift(points, 1.5)
    assert adjusted_rand_score(ref_labels, labels) >= 0.99
    np.testing.assert_allclose(centers, ref_centers, atol=1e-3)


@pytest.mark.parametrize(
    ("seed", "dim", "bandwidth", "spread"),
    [(1, 2, 1.0, 0.4), (2, 3, 1.5, 0.5), (3, 4, 1.5, 0.6), (4, 4, 0.7, 0.25), (5, 8, 2.0, 0.5)],
)
def test_random_blobs_match_sklearn(seed, dim, bandwidth, spread):
    rng = np.random.default_rng(seed)
    sizes = list(rng.integers(50, 400, size=int(rng.integers(2, 7))))
    points, _ = _blobs(rng, sizes, dim=dim, spread=spread, sep=4 * bandwidth)
    labels, centers = mean_shift(points, bandwidth)
    ref_labels, ref_centers = _sklearn(points, bandwidth, bin_seeding=True)
    assert len(centers) == len(ref_centers)
    assert adjusted_rand_score(ref_labels, labels) >= 0.99
    assert np.mean(ref_labels == labels) >= 0.99
    np.testing.assert_allclose(centers, ref_centers, atol=1e-3)


def test_without_bin_seeding_every_point_seeds_like_sklearn():
    rng = np.random.default_rng(11)
    points, _ = _blobs(rng, [120, 80, 40], dim=3, spread=0.4, sep=5.0)
    labels, centers = mean_shift(points, 1.5, bin_seeding=False)
    ref_labels, ref_centers = _sklearn(points, 1.5, bin_seeding=False)
    np.testing.assert_array_equal(labels, ref_labels)
    np.testing.assert_allclose(centers, ref_centers, atol=1e-4)


@pytest.mark.parametrize("max_iter", [0, 1, 2])
def test_max_iter_counts_like_sklearn(max_iter):
    # Wide blobs so that seeds are still far from their modes after a step or two.
    rng = np.random.default_rng(5)
    points, _ = _blobs(rng, [300, 200], dim=2, spread=1.2, sep=8.0)
    labels, centers = mean_shift(points, 1.5, max_iter=max_iter)
    ref_labels, ref_centers = _sklearn(points, 1.5, bin_seeding=True, max_iter=max_iter)
    assert len(centers) == len(ref_centers)
    np.testing.assert_allclose(centers, ref_centers, atol=1e-4)
    assert adjusted_rand_score(ref_labels, labels) >= 0.99
    # And the cut-off matters: more iterations move the modes.
    if max_iter == 0:
        _, converged = mean_shift(points, 1.5)
        assert len(converged) != len(centers) or not np.allclose(converged, centers, atol=1e-3)


def test_points_in_bins_of_their_own_become_the_seeds():
    # Points 2 apart with bandwidth 1.5: every bin holds one point, so sklearn seeds with the points.
    points = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [2.0, 2.0], [2.0, 2.1]], dtype=np.float32)
    labels, centers = mean_shift(points, 1.5)
    ref_labels, ref_centers = _sklearn(points, 1.5, bin_seeding=True)
    np.testing.assert_array_equal(labels, ref_labels)
    np.testing.assert_allclose(centers, ref_centers, atol=1e-6)


def test_seeds_in_blocks_give_the_same_result(monkeypatch):
    # Every point a seed: 1200 seeds, then blocks of 100 seeds (a tiny memory bound) must not matter.
    rng = np.random.default_rng(21)
    points, _ = _blobs(rng, [500, 400, 300], dim=4, spread=0.4, sep=5.0)
    labels, centers = mean_shift(points, 1.5, bin_seeding=False)
    monkeypatch.setattr(meanshift_module, "_BLOCK_ELEMENTS", 100 * len(points))
    blocked_labels, blocked_centers = mean_shift(points, 1.5, bin_seeding=False)
    np.testing.assert_array_equal(blocked_labels, labels)
    np.testing.assert_array_equal(blocked_centers, centers)


@pytest.mark.parametrize(("dim", "spread"), [(2, 3.0), (4, 1.0), (8, 5.0)])
def test_first_point_of_every_bin_as_a_python_dict_finds_it(dim, spread):
    # Small grids take the dense path, wide 8-D ones the sorting path; both must match a dict.
    rng = np.random.default_rng(dim)
    binned = np.round(rng.normal(scale=spread, size=(dim, 3000))).astype(np.float32)
    first_seen: dict[tuple, int] = {}
    for i, column in enumerate(binned.T):
        first_seen.setdefault(tuple(column), i)
    np.testing.assert_array_equal(meanshift_module._first_in_bins(binned), sorted(first_seen.values()))


def test_the_callers_torch_thread_count_is_restored():
    # Clustering runs with one torch thread on CPU; the caller's setting must survive, also when
    # several Python threads cluster at once.
    rng = np.random.default_rng(8)
    points, _ = _blobs(rng, [300, 200], dim=4, spread=0.3, sep=5.0)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        expected_labels, _ = mean_shift(points)
        assert torch.get_num_threads() == 2
        with ThreadPoolExecutor(4) as pool:
            results = list(pool.map(lambda _: mean_shift(points)[0], range(8)))
        assert torch.get_num_threads() == 2
        for labels in results:
            np.testing.assert_array_equal(labels, expected_labels)
    finally:
        torch.set_num_threads(before)


def test_empty_points_and_empty_mask_give_no_lines():
    labels, centers = mean_shift(np.zeros((0, 4), dtype=np.float32))
    assert labels.shape == (0,) and centers.shape == (0, 4)
    embedding = np.random.default_rng(0).normal(size=(4, 32, 64)).astype(np.float16)
    mask = np.zeros((32, 64), dtype=bool)
    for method in ("fast", "sklearn"):
        result = cluster_lane_pixels(embedding, mask, method=method, max_points=10)
        assert result.n_points == result.n_clustered == result.n_clusters == 0 and not result.capped
        assert result.instances.shape == (32, 64) and result.instances.dtype == np.uint8
        assert not result.instances.any() and result.centers.shape == (0, 4)


def test_a_single_lane_pixel_is_one_line():
    embedding = np.random.default_rng(1).normal(size=(4, 8, 8)).astype(np.float32)
    mask = np.zeros((8, 8), dtype=bool)
    mask[5, 3] = True
    for method in ("fast", "sklearn"):
        result = cluster_lane_pixels(embedding, mask, method=method)
        assert result.n_points == 1 and result.n_clusters == 1
        assert result.instances[5, 3] == 1 and result.instances.sum() == 1
        np.testing.assert_allclose(result.centers[0], embedding[:, 5, 3], rtol=1e-6)


def test_integer_mask_counts_nonzero_as_lane():
    rng = np.random.default_rng(2)
    embedding = rng.normal(size=(4, 16, 16)).astype(np.float32)
    mask = rng.random((16, 16)) < 0.3
    as_bool = cluster_lane_pixels(embedding, mask)
    as_png = cluster_lane_pixels(embedding, mask.astype(np.uint8) * 255)
    np.testing.assert_array_equal(as_bool.instances, as_png.instances)


def _grid_embedding(n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """An embedding whose lane pixels sit on a 4-D grid of step 2: every pixel is its own cluster."""
    grid = np.stack(np.meshgrid(*[np.arange(4)] * 4, indexing="ij"), -1).reshape(-1, 4) * 2.0
    embedding = np.zeros((4, 16, 16), dtype=np.float32)
    embedding[:] = grid.T.reshape(4, 16, 16)
    mask = np.zeros(256, dtype=bool)
    mask[:n_points] = True
    return embedding, mask.reshape(16, 16)


def test_255_clusters_fit_and_256_are_refused():
    embedding, mask = _grid_embedding(MAX_CLUSTERS)
    result = cluster_lane_pixels(embedding, mask)
    assert result.n_clusters == MAX_CLUSTERS and result.instances.max() == MAX_CLUSTERS
    assert len(np.unique(result.instances[mask])) == MAX_CLUSTERS
    embedding, mask = _grid_embedding(MAX_CLUSTERS + 1)
    with pytest.raises(MeanShiftError, match="256 lane clusters"):
        cluster_lane_pixels(embedding, mask)


_EMB = np.zeros((4, 8, 8), np.float32)
_ALL = np.ones((8, 8), bool)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"embedding": np.zeros((4, 8)), "lane_mask": np.zeros((8, 8), bool)}, "must be \\(C, H, W\\)"),
        ({"embedding": _EMB, "lane_mask": np.zeros((8, 9), bool)}, "lane mask must be"),
        ({"embedding": _EMB, "lane_mask": np.zeros((8, 8))}, "must be boolean"),
        ({"embedding": _EMB.astype(np.int32), "lane_mask": _ALL}, "floating point"),
        ({"embedding": np.full((4, 8, 8), np.nan), "lane_mask": _ALL}, "NaN"),
        ({"embedding": _EMB, "lane_mask": _ALL, "method": "dbscan"}, "unknown"),
        ({"embedding": _EMB, "lane_mask": _ALL, "bandwidth": 0.0}, "positive"),
        ({"embedding": _EMB, "lane_mask": _ALL, "max_points": 0}, "at least 1"),
    ],
)
def test_bad_input_is_one_clear_error(kwargs, message):
    with pytest.raises(MeanShiftError, match=message) as info:
        cluster_lane_pixels(**kwargs)
    text = str(info.value)
    assert text.endswith(".") and "\n" not in text
    assert isinstance(info.value, InferenceError) and isinstance(info.value, ValueError)


def test_a_device_that_cannot_run_is_one_clear_error():
    points = np.zeros((5, 2), np.float32)
    with pytest.raises(MeanShiftError, match="not a torch device"):
        mean_shift(points, device="gpu0")
    if not torch.cuda.is_available():
        with pytest.raises(MeanShiftError, match="CUDA is not available"):
            mean_shift(points, device="cuda")


def test_bad_points_for_mean_shift():
    with pytest.raises(MeanShiftError, match="\\(N, D\\)"):
        mean_shift(np.zeros(5))
    with pytest.raises(MeanShiftError, match="max_iter"):
        mean_shift(np.zeros((5, 2)), max_iter=-1)
    with pytest.raises(MeanShiftError, match="NaN"):
        sklearn_mean_shift(np.array([[0.0, np.inf]]))
