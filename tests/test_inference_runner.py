"""The batched runner: output contract, batching, horizon, clustering choice, bad frames, bad settings."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from inference.config import InferenceConfig
from inference.errors import CheckpointError, ConfigError, ImageError
from inference.runner import NetworkRunner
from ingest.frame import Frame

TUSIMPLE = "frames/tusimple/clip_0601_1494452927854312215/20.jpg"
SMALL = "frames/more/tusimple/small_512x288/clips/0313-1/8260/20.jpg"  # smaller than ENet's input


def _config(shared: Path, **kwargs: object) -> InferenceConfig:
    settings: dict[str, object] = {
        "enet_weights": shared / "models" / "enet_cityscapes.pth",
        "lanenet_weights": shared / "models" / "lanenet_tusimple.pth",
        "device": "cpu",
        **kwargs,
    }
    return InferenceConfig(**settings)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def runner(shared) -> NetworkRunner:
    return NetworkRunner(_config(shared, batch_size=2))


@pytest.fixture(scope="module")
def images(shared) -> list[np.ndarray]:
    return [cv2.imread(str(shared / TUSIMPLE)), cv2.imread(str(shared / SMALL))]


@pytest.fixture(scope="module")
def outputs(runner, images):
    return runner.run(images)


def test_output_contract(runner, images, outputs) -> None:
    assert len(outputs) == 2
    for image, out in zip(images, outputs, strict=True):
        assert out.image_size == (image.shape[1], image.shape[0])
        assert out.enet_trainids.shape == (512, 1024) and out.enet_trainids.dtype == np.uint8
        assert out.enet_trainids.max() < 19
        np.testing.assert_array_equal(out.enet_road, out.enet_trainids == 0)
        assert out.lanenet_binary.shape == (256, 512) and set(np.unique(out.lanenet_binary)) <= {0, 1}
        assert out.lanenet_embedding.shape == (4, 256, 512) and out.lanenet_embedding.dtype == np.float16
        assert out.lanenet_instances.shape == (256, 512) and out.lanenet_instances.dtype == np.uint8
        assert runner.horizon_rows == 50
        assert not out.lanenet_instances[:50].any()
        lanes = out.lanenet_instances > 0
        np.testing.assert_array_equal(lanes, (out.lanenet_binary == 1) & (np.arange(256) >= 50)[:, None])
        assert out.n_lanes == len(np.unique(out.lanenet_instances[lanes])) >= 1
        assert not out.cluster_capped
        assert out.timings.enet_ms > 0 and out.timings.lanenet_ms > 0 and out.timings.clustering_ms > 0
        assert set(out.timings_ms) == {"preprocess", "enet", "lanenet", "cluster"}
    assert runner.device == "cpu"
    assert set(runner.models) == {"enet", "lanenet"} and runner.models["enet"].path.is_file()


def test_batch_size_does_not_change_results(shared, images, outputs) -> None:
    one_by_one = NetworkRunner(_config(shared, batch_size=1)).run(images)
    for a, b in zip(outputs, one_by_one, strict=True):
        assert (a.enet_trainids == b.enet_trainids).mean() > 0.9999
        assert (a.lanenet_binary == b.lanenet_binary).mean() > 0.9999
        assert np.abs(a.lanenet_embedding.astype(np.float32) - b.lanenet_embedding).max() < 1e-2


def test_empty_lane_mask_gives_zero_lines(runner) -> None:
    embedding = np.random.default_rng(0).normal(size=(4, 256, 512)).astype(np.float32)
    instances, n_lanes, capped, _ = runner.cluster_lanes(embedding, np.zeros((256, 512), np.uint8))
    assert n_lanes == 0 and not capped and not instances.any()
    # lane pixels only above the horizon are cleared first: zero lines as well
    binary = np.zeros((256, 512), np.uint8)
    binary[:50] = 1
    assert runner.cluster_lanes(embedding, binary)[1] == 0


def test_cap_and_sklearn_reference_are_used(shared, outputs) -> None:
    capped = NetworkRunner(_config(shared, max_cluster_points=500, clustering="sklearn"))
    out = outputs[0]
    instances, n_lanes, was_capped, _ = capped.cluster_lanes(out.lanenet_embedding, out.lanenet_binary)
    assert was_capped
    np.testing.assert_array_equal(instances > 0, out.lanenet_instances > 0)
    assert abs(n_lanes - out.n_lanes) <= 1


def test_run_frames_keeps_bad_frames_as_records(runner, images) -> None:
    def frame(i: int, image: object, status: str = "ok", error: str = "") -> Frame:
        return Frame(
            source="drive.bag",
            topic="/cam",
            index=i,
            stamp_ns=i,
            log_time_ns=i,
            encoding="bgr8",
            image=image,
            status=status,
            error=error,  # type: ignore[arg-type]
        )

    frames = [
        frame(0, images[0]),
        frame(1, None, "decode_error", "JPEG data is truncated"),
        frame(2, np.zeros((4, 4, 3), np.float64)),
        frame(3, images[1]),
    ]
    records = runner.run_frames(frames)
    assert [r.status for r in records] == ["ok", "decode_error", "bad_image", "ok"]
    assert records[1].error == "JPEG data is truncated" and records[1].outputs is None
    assert "uint8" in records[2].error and records[2].outputs is None
    assert records[0].frame is frames[0] and records[3].outputs is not None
    assert records[3].outputs.image_size == (images[1].shape[1], images[1].shape[0])


def test_run_refuses_a_bad_image_with_one_sentence(runner) -> None:
    with pytest.raises(ImageError, match="image 0 has shape"):
        runner.run([np.zeros((8, 8), np.uint8)])


def test_a_lanenet_file_given_as_enet_is_refused(shared) -> None:
    with pytest.raises(CheckpointError, match="holds LaneNet weights, but ENet weights were expected"):
        NetworkRunner(_config(shared, enet_weights=shared / "models" / "lanenet_tusimple.pth"))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"device": "tpu"}, "device must be one of"),
        ({"precision": "fp16"}, "half precision is only offered on CUDA"),
        ({"batch_size": 0}, "batch_size"),
        ({"clustering": "dbscan"}, "clustering must be one of"),
    ],
)
def test_bad_settings(shared, kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        NetworkRunner(_config(shared, **kwargs))


def test_a_bad_horizon_is_refused(shared) -> None:
    with pytest.raises(ConfigError, match="horizon_fraction"):
        NetworkRunner(_config(shared), horizon_fraction=1.5)


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_cuda_asked_for_but_absent(shared) -> None:
    with pytest.raises(ConfigError, match="no usable CUDA"):
        NetworkRunner(_config(shared, device="cuda"))


def test_threads_are_set(shared) -> None:
    before = torch.get_num_threads()
    try:
        NetworkRunner(_config(shared, threads=1, runtime="torch"))
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
    runner = NetworkRunner(_config(shared, threads=1, runtime="openvino"))
    for network in (runner.segmenter, runner.lane_detector):
        assert network.compiled.get_property("INFERENCE_NUM_THREADS") == 1


def test_class_map_is_the_argmax_with_first_maximum_on_ties() -> None:
    from inference.torch_runtime import class_map

    for classes in (19, 2):  # ENet's; LaneNet's binary branch (a comparison of its two classes)
        logits = torch.randint(0, 3, (2, classes, 16, 32)).float()  # many ties
        np.testing.assert_array_equal(class_map(logits).numpy(), logits.argmax(dim=1).numpy())
        assert class_map(logits).dtype == torch.uint8


def test_the_kept_float16_embedding_is_numpys_rounding_to_the_bit(shared):
    """``as_float16`` (OpenCV's conversion) gives ``astype(np.float16)``'s bits: on a real embedding, on
    float32 values of every exponent and sign, infinities and zeros, and on tiny arrays."""
    from inference.runner import as_float16

    expected = shared / "models" / "expected" / "aveiro_street.lanenet_512x256_embedding_f16.npy"
    real = np.load(expected).astype(np.float32) * np.float32(1.0001)  # off the float16 grid
    rng = np.random.default_rng(7)
    spread = (rng.standard_normal((64, 4096)) * np.exp(rng.uniform(-25, 13, (64, 4096)))).astype(np.float32)
    spread[0, :6] = [np.inf, -np.inf, 0.0, -0.0, 65520.0, 6e-8]
    for values in (real, spread, spread[:3, :5], spread[0, :3], spread[:4, :1]):
        halved = as_float16(values)
        assert halved.dtype == np.float16 and halved.shape == values.shape
        with np.errstate(over="ignore"):  # 65520 rounds to infinity, as it should
            numpys = values.astype(np.float16)
        assert np.array_equal(halved.view(np.uint16), numpys.view(np.uint16))
