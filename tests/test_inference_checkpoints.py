"""Checkpoints: both shared formats load exactly, our own format round-trips, bad files get one sentence."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest
import torch

from inference.checkpoints import OWN_FORMAT, convert_checkpoint, load_model, read_checkpoint, save_checkpoint
from inference.errors import CheckpointError
from inference.meta import CITYSCAPES_CLASSES

ENET = "models/enet_cityscapes.pth"
LANENET = "models/lanenet_tusimple.pth"


@pytest.fixture(scope="module")
def enet_state(shared) -> dict[str, torch.Tensor]:
    return torch.load(shared / ENET, map_location="cpu", weights_only=True)


def _message(path: Path, **kwargs: object) -> str:
    with pytest.raises(CheckpointError) as info:
        load_model(path, **kwargs)  # type: ignore[arg-type]
    text = str(info.value)
    assert "\n" not in text and text.endswith("."), text
    return text


def test_shared_checkpoints_are_detected_and_loaded(shared) -> None:
    e = load_model(shared / ENET)
    assert e.meta.arch == "enet" and e.meta.source_format == "torch_semantic_segmentation/enet"
    assert e.meta.class_names == CITYSCAPES_CLASSES and e.meta.class_names[0] == "road"
    assert e.meta.preprocessing.input_size == (1024, 512) and e.meta.preprocessing.color_order == "rgb"
    lane = load_model(shared / LANENET, arch="lanenet")
    assert lane.meta.source_format == "lanenet_pytorch/lanenet"
    assert lane.meta.embedding_dim == 4 and lane.meta.preprocessing.color_order == "bgr"
    assert lane.meta.preprocessing.input_size == (512, 256)


def test_every_tensor_is_mapped_onto_the_model(shared, enet_state) -> None:
    model = load_model(shared / ENET).model
    ours = model.state_dict()
    assert len(ours) == len(enet_state)
    # spot checks of the renaming, including a transposed 1x1 conv of the upsampling block
    assert torch.equal(ours["stem.initial.conv.bias"], enet_state["init_block.conv.bias"])
    assert torch.equal(ours["branch.head.conv.weight"], enet_state["fullconv.weight"])
    assert torch.equal(
        ours["branch.stage4.up.reduce.conv.weight"],
        enet_state["bottleneck4_0.conv1.0.weight"].transpose(0, 1),
    )
    assert torch.equal(
        ours["stem.stage2.blocks.2.middle.second.act.weight"], enet_state["bottleneck2_3.conv2.4.weight"]
    )


def test_subnormal_weights_are_zeroed(shared) -> None:
    lane = load_model(shared / LANENET)
    assert lane.subnormals_zeroed > 0  # the shared LaneNet has many; they slow x86 CPUs ~3x
    tiny = torch.finfo(torch.float32).tiny
    for value in lane.model.state_dict().values():
        if value.is_floating_point():
            assert not ((value != 0) & (value.abs() < tiny)).any()


@pytest.mark.parametrize("name", [ENET, LANENET])
def test_conversion_to_our_format_gives_identical_outputs(shared, tmp_path: Path, name: str) -> None:
    original = load_model(shared / name)
    target = convert_checkpoint(shared / name, tmp_path / "converted.pth")
    raw = torch.load(target, map_location="cpu", weights_only=True)
    assert raw["format"] == OWN_FORMAT and raw["arch"] == original.meta.arch
    assert raw["input_size"] == list(original.meta.preprocessing.input_size)
    back = load_model(target)
    assert back.meta.source_format == OWN_FORMAT
    assert back.meta.variant == original.meta.variant and back.meta.class_names == original.meta.class_names
    assert back.meta.preprocessing == original.meta.preprocessing
    x = torch.randn(1, 3, 128, 256, generator=torch.Generator().manual_seed(1))
    with torch.inference_mode():
        a, b = original.model(x), back.model(x)
    for left, right in zip(
        a if isinstance(a, tuple) else (a,), b if isinstance(b, tuple) else (b,), strict=True
    ):
        assert torch.equal(left, right)


def test_wrapped_and_dataparallel_state_dicts_load(tmp_path: Path, enet_state) -> None:
    path = tmp_path / "wrapped.pth"
    torch.save({"state_dict": {f"module.{k}": v for k, v in enet_state.items()}, "epoch": 3}, path)
    assert load_model(path).meta.source_format == "torch_semantic_segmentation/enet"


# --- bad files ----------------------------------------------------------------------------------------------


def test_missing_file_and_directory(tmp_path: Path) -> None:
    assert "does not exist" in _message(tmp_path / "nope.pth")
    assert "is not a file" in _message(tmp_path)


@pytest.mark.parametrize("name", [ENET, LANENET], ids=["zip", "legacy"])
def test_truncated_file(shared, tmp_path: Path, name: str) -> None:
    data = (shared / name).read_bytes()
    path = tmp_path / "truncated.pth"
    path.write_bytes(data[: len(data) // 2])
    assert "not a readable PyTorch file" in _message(path)
    path.write_bytes(b"")
    assert "not a readable PyTorch file" in _message(path)


class _Payload:
    """A pickled object whose unpickling would run code: it must never be unpickled."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_file_needing_arbitrary_unpickling_is_refused(tmp_path: Path) -> None:
    marker = tmp_path / "executed"
    path = tmp_path / "evil.pth"
    with path.open("wb") as f:
        pickle.dump({"state_dict": _Payload(marker)}, f, protocol=2)
    text = _message(path)
    assert "needs arbitrary code to unpickle (it refers to io.open)" in text and "refused" in text
    assert not marker.exists()
    with path.open("wb") as f:  # the same with a newer pickle protocol: refused before any code runs
        pickle.dump({"state_dict": _Payload(marker)}, f, protocol=5)
    assert "refused: checkpoints are untrusted" in _message(path)
    assert not marker.exists()
    # a torch.save'd (zip) file holding an instance of a custom class is refused just the same
    custom = tmp_path / "custom.pth"
    torch.save({"model": _Holder(torch.zeros(2))}, custom)
    text = _message(custom)
    assert "needs arbitrary code to unpickle" in text and "_Holder" in text


class _Holder:
    def __init__(self, tensor: torch.Tensor) -> None:
        self.tensor = tensor


def test_a_file_that_is_no_pickle_at_all(shared) -> None:
    assert "is not a PyTorch file (one is a zip archive or a pickle; this one begins b'#" in _message(
        shared / "README.md"
    )


def test_other_architecture_is_refused(shared) -> None:
    text = _message(shared / LANENET, arch="enet")
    assert "holds LaneNet weights" in text and "ENet weights were expected" in text
    assert "holds ENet weights" in _message(shared / ENET, arch="lanenet")


def test_wrong_number_of_classes(tmp_path: Path, enet_state) -> None:
    state = dict(enet_state)
    state["fullconv.weight"] = torch.zeros(20, 16, 3, 3)
    state["fullconv.bias"] = torch.zeros(20)
    path = tmp_path / "enet20.pth"
    torch.save(state, path)
    assert "20 output classes" in _message(path)


def test_wrong_number_of_classes_in_our_format(shared, tmp_path: Path) -> None:
    target = convert_checkpoint(shared / ENET, tmp_path / "ours.pth")
    raw = torch.load(target, weights_only=True)
    raw["class_names"] = raw["class_names"][:18]
    torch.save(raw, target)
    text = _message(target)
    assert "'branch.head.conv.weight'" in text and "[19, 16, 3, 3]" in text and "[18, 16, 3, 3]" in text


def test_missing_extra_and_misshapen_tensors_are_named(tmp_path: Path, enet_state) -> None:
    path = tmp_path / "edited.pth"
    missing = {k: v for k, v in enet_state.items() if k != "bottleneck2_3.conv2.2.weight"}
    torch.save(missing, path)
    assert "lacks the tensor 'bottleneck2_3.conv2.2.weight'" in _message(path)
    torch.save({**enet_state, "extra.weight": torch.zeros(1)}, path)
    assert "the first being 'extra.weight'" in _message(path)
    torch.save({**enet_state, "bottleneck3_5.conv2.0.weight": torch.zeros(32, 32, 5, 5)}, path)
    text = _message(path)
    assert "'bottleneck3_5.conv2.0.weight' has shape [32, 32, 5, 5]" in text and "[32, 32, 3, 3]" in text


def test_unknown_contents(tmp_path: Path) -> None:
    path = tmp_path / "other.pth"
    torch.save({"encoder.weight": torch.zeros(3)}, path)
    assert "not a checkpoint of a known format" in _message(path)
    torch.save(torch.zeros(3), path)
    assert "not a state dict" in _message(path)


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        ({"format": "roadconf/v9"}, "this version reads 'roadconf/v1'"),
        ({"arch": "resnet"}, "unknown architecture 'resnet'"),
        ({"input_size": [1000, 500]}, "not a positive multiple of 8"),
        ({"color_order": "yuv"}, "colour order 'yuv'"),
        ({"variant": {"initial_pool": "max2x2"}}, "missing field"),
    ],
)
def test_malformed_own_format(shared, tmp_path: Path, edit: dict[str, object], expected: str) -> None:
    target = convert_checkpoint(shared / ENET, tmp_path / "ours.pth")
    raw = torch.load(target, weights_only=True)
    raw.update(edit)
    torch.save(raw, target)
    assert expected in _message(target)


def test_read_checkpoint_uses_weights_only(tmp_path: Path) -> None:
    path = tmp_path / "plain.pth"
    torch.save({"a": torch.ones(2), "b": [1, 2.0, "x"]}, path)
    assert read_checkpoint(path)["b"] == [1, 2.0, "x"]


def test_save_checkpoint_holds_only_plain_types(shared, tmp_path: Path) -> None:
    loaded = load_model(shared / LANENET)
    path = save_checkpoint(tmp_path / "lane.pth", loaded.model, loaded.meta)
    raw = torch.load(path, weights_only=True)
    plain = (str, int, float, bool, list, dict, type(None))
    assert all(isinstance(v, plain) for k, v in raw.items() if k != "state_dict")
    assert raw["embedding_dim"] == 4 and raw["color_order"] == "bgr"
    assert raw["normalisation"] == {"scale": 1 / 127.5, "mean": [1.0, 1.0, 1.0], "std": [1.0, 1.0, 1.0]}
