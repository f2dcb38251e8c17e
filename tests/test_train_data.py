"""Training data: the Cityscapes and TuSimple layout adapters, the masks drawn from polylines,
the augmentation and the step batches."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from training import augment
from training.batches import StepBatches
from training.cityscapes_data import CityscapesSource
from training.config import TrainConfig
from training.errors import TrainError
from training.tusimple_data import TusimpleSource, draw_lanes, line_thickness

# --- Cityscapes -------------------------------------------------------------------------------------


def test_cityscapes_label_ids_become_the_official_train_ids(shared: Path) -> None:
    root = shared / "frames" / "cityscapes"
    source = CityscapesSource(root, "val")
    assert len(source) == 1
    image, train_ids = source.load(0, (256, 128))
    gt = root / "gtFine" / "val"
    label_ids = cv2.imread(str(next(gt.glob("*/*_gtFine_labelIds.png"))), cv2.IMREAD_UNCHANGED)
    official = cv2.imread(str(next(gt.glob("*/*_gtFine_labelTrainIds.png"))), cv2.IMREAD_UNCHANGED)
    assert image.shape == (128, 256, 3) and image.dtype == np.uint8
    # the official table, pixel by pixel: road 7 -> 0, sidewalk 8 -> 1, building 11 -> 2, person 24 -> 11,
    # car 26 -> 13, ego vehicle 1 and static 4 -> 255 (not evaluated)
    for label_id, train_id in ((7, 0), (8, 1), (11, 2), (24, 11), (26, 13), (1, 255), (4, 255)):
        assert (label_ids == label_id).any()
        assert (train_ids[label_ids == label_id] == train_id).all()
    # Cityscapes' own labelTrainIds of this frame agree except on 77 edge pixels: this downscaled sample's
    # two files were each resized on their own
    assert np.count_nonzero(train_ids != official) <= 80
    # resized for the network: nearest neighbour, so still train ids only
    _, small = source.load(0, (128, 64))
    assert small.shape == (64, 128) and set(np.unique(small).tolist()) <= set(np.unique(train_ids).tolist())


def test_cityscapes_layout_errors_are_one_sentence(tmp_path: Path, shared: Path) -> None:
    with pytest.raises(TrainError, match="not in Cityscapes' layout"):
        CityscapesSource(tmp_path, "train")
    src = shared / "frames" / "cityscapes" / "leftImg8bit" / "val" / "frankfurt"
    city = tmp_path / "leftImg8bit" / "train" / "frankfurt"
    city.mkdir(parents=True)
    for image in src.glob("*.png"):
        shutil.copy(image, city / image.name)
    with pytest.raises(TrainError, match=r"1 of 1 images .* have no ground truth"):
        CityscapesSource(tmp_path, "train")


# --- TuSimple ---------------------------------------------------------------------------------------


def test_tusimple_masks_equal_lanenet_reference_masks(shared: Path) -> None:
    """At 1280x720 and 5 px the drawn masks are exactly MaybeShewill-CV's gt_binary / gt_instance images."""
    root = shared / "frames" / "tusimple" / "train_examples"
    source = TusimpleSource(root)  # labels.json; images found through the maybeshewill_image field
    assert len(source) == 6 and source.images[0].parent.name == "image"
    for index in range(len(source)):
        image, instances = source.load(index, (1280, 720))
        name = source.images[index].name
        binary = cv2.imread(str(root / "gt_binary_image" / name), cv2.IMREAD_GRAYSCALE)
        reference = cv2.imread(str(root / "gt_instance_image" / name), cv2.IMREAD_GRAYSCALE)
        np.testing.assert_array_equal(instances > 0, binary > 0)
        # their instance k is drawn as 20 + 50 (k - 1)
        np.testing.assert_array_equal(
            np.where(instances > 0, 20 + 50 * (instances.astype(int) - 1), 0), reference
        )
        assert image.shape == (720, 1280, 3)


def test_tusimple_lanes_are_drawn_at_their_rows_after_resizing(shared: Path) -> None:
    root = shared / "frames" / "more" / "tusimple" / "small_512x288"
    source = TusimpleSource(root)  # label_data.json, raw_file under clips/
    assert len(source) == 10
    size = (256, 144)  # half of 512x288
    for index in range(len(source)):
        label = source.labels[index]
        image, instances = source.load(index, size)
        assert image.shape == (144, 256, 3) and instances.shape == (144, 256)
        ys = (np.asarray(label.h_samples) + 0.5) * 0.5 - 0.5
        top = min(ys[np.asarray(lane) >= 0].min() for lane in label.lanes if max(lane) >= 0)
        assert not instances[: int(np.floor(top)) - 1].any()  # nothing above the highest labelled row
        for k, lane in enumerate(label.lanes):
            xs = np.asarray(lane)
            rows = np.flatnonzero(xs >= 0)
            for i in rows[len(rows) // 2 :]:  # the lower half, where lanes no longer touch each other
                x, y = round((xs[i] + 0.5) * 0.5 - 0.5), round(ys[i])
                if 0 <= x < 256:
                    assert instances[y, x] == k + 1, (index, k, i)
    assert line_thickness(144, 5.0) == 1 and line_thickness(720, 5.0) == 5


def test_draw_lanes_keeps_gaps_and_draws_later_lanes_on_top() -> None:
    rows = [10, 20, 30, 40, 50]
    lanes = [[5, 5, -2, 5, 5], [-2, -2, -2, -2, -2], [5, 5, 5, 5, 5]]
    mask = draw_lanes(lanes[:1], rows, (64, 64), (64, 64), 1)
    assert mask[15, 5] == 1 and mask[45, 5] == 1
    assert not mask[22:38].any()  # the label's gap between rows 20 and 40 is not bridged
    assert not mask[:9].any() and not mask[52:].any()
    both = draw_lanes(lanes, rows, (64, 64), (64, 64), 1)
    assert set(np.unique(both).tolist()) == {0, 3}  # lane 3 over lane 1; the empty lane 2 draws nothing


def test_tusimple_layout_errors_are_one_sentence(tmp_path: Path) -> None:
    with pytest.raises(TrainError, match="no TuSimple label file"):
        TusimpleSource(tmp_path)
    line = {"lanes": [[1, 2]], "h_samples": [10, 20], "raw_file": "clips/a/1.jpg"}
    (tmp_path / "label_data_0313.json").write_text(json.dumps(line) + "\n")
    with pytest.raises(TrainError, match="1 of 1 label lines name an image that is not under"):
        TusimpleSource(tmp_path)
    (tmp_path / "label_data_0313.json").write_text('{"lanes": [[1, 2]], "h_samples": [10]}\n')
    with pytest.raises(TrainError, match="lacks 'raw_file'"):
        TusimpleSource(tmp_path)


# --- augmentation -----------------------------------------------------------------------------------


def test_progressive_crops_grow_from_256_to_784_in_stages() -> None:
    sizes = [augment.crop_size_at(step, 1000, 256, 784, 5) for step in range(1000)]
    assert sizes[0] == 256 and sizes[-1] == 784
    assert sizes == sorted(sizes) and len(set(sizes)) == 5
    assert all(s % 8 == 0 for s in sizes)
    assert sizes.count(256) == 200  # equal stages


def test_identity_warp_and_padded_crop() -> None:
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (64, 128, 3), dtype=np.uint8)
    label = rng.integers(0, 19, (64, 128), dtype=np.uint8)
    matrix = augment.random_affine(rng, (128, 64), (128, 64), (1.0, 1.0), 0.0)
    out_image, out_label = augment.warp_pair(image, label, matrix, (128, 64), 255)
    np.testing.assert_array_equal(out_image, image)
    np.testing.assert_array_equal(out_label, label)
    # a 256x256 crop of a 128x64 image: the image lies inside it whole, the rest is ignore / black
    matrix = augment.random_affine(rng, (128, 64), (256, 256), (1.0, 1.0), 0.0)
    big_image, big_label = augment.warp_pair(image, label, matrix, (256, 256), 255)
    assert big_label.shape == (256, 256)
    assert np.count_nonzero(big_label != 255) == 128 * 64
    assert big_image[big_label == 255].max() == 0


def test_rotation_and_scaling_keep_labels_labels() -> None:
    rng = np.random.default_rng(1)
    label = np.zeros((128, 256), np.uint8)
    label[64:] = 7
    label[:, 100:120] = 13
    image = np.full((128, 256, 3), 100, np.uint8)
    for _ in range(5):
        matrix = augment.random_affine(rng, (256, 128), (128, 128), (0.5, 2.0), 10.0)
        _, out = augment.warp_pair(image, label, matrix, (128, 128), 255)
        assert set(np.unique(out).tolist()) <= {0, 7, 13, 255}


def test_colour_jitter_and_dimming() -> None:
    rng = np.random.default_rng(2)
    image = rng.integers(0, 256, (32, 32, 3), dtype=np.uint8)
    np.testing.assert_array_equal(augment.colour_jitter(rng, image, 0, 0, 0, 0), image)
    half = augment.dim(rng, image, (0.5, 0.5))
    np.testing.assert_allclose(half.astype(float), image / 2.0, atol=0.51)
    jittered = augment.colour_jitter(rng, image, 0.3, 0.3, 0.3, 10)
    assert (
        jittered.shape == image.shape and jittered.dtype == np.uint8 and not np.array_equal(jittered, image)
    )


# --- batches ----------------------------------------------------------------------------------------


def test_step_batches_are_a_pure_function_of_seed_and_step(shared: Path, tmp_path: Path) -> None:
    source = TusimpleSource(shared / "frames" / "more" / "tusimple" / "small_512x288")
    config = TrainConfig(
        task="lanenet", out_dir=tmp_path, steps=10, batch_size=4, input_size=(128, 64), seed=3
    )
    first, second = StepBatches(source, config), StepBatches(source, config)
    for step in (7, 2):
        a, b = first[step], second[step]
        assert a["image"].shape == (4, 64, 128, 3) and a["label"].shape == (4, 64, 128)
        assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)
    # one epoch of 10 samples covers each once; the next epoch is another order
    order = [i for step in range(5) for i in first.indices(step)]
    assert sorted(order[:10]) == list(range(10)) and sorted(order[10:20]) == list(range(10))
    assert order[:10] != order[10:20]
    reseeded = StepBatches(
        source, TrainConfig(task="lanenet", out_dir=tmp_path, steps=10, batch_size=4, seed=4)
    )
    assert reseeded.indices(0) != first.indices(0)
    with pytest.raises(TrainError, match="enet trains on segmentation samples"):
        StepBatches(source, TrainConfig(task="enet", out_dir=tmp_path))
