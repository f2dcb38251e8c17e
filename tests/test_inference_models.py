"""ENet / LaneNet modules: the blocks' layout, the exportable max unpooling, input-size checks."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from inference.enet import enet
from inference.lanenet import lanenet
from inference.pooling import max_pool2x2_with_indices, max_unpool2x2
from inference.variant import CITYSCAPES_ENET, TUSIMPLE_LANENET, ENetVariant


@pytest.mark.parametrize("quantise", [False, True], ids=["distinct", "many-ties"])
def test_pooling_equals_maxpool2d_and_maxunpool2d(quantise: bool) -> None:
    g = torch.Generator().manual_seed(0)
    x = torch.randn(3, 5, 16, 24, generator=g)
    if quantise:  # ties in most windows: the first maximum (row-major) must win, as in MaxPool2d
        x = torch.round(x).clamp(-1, 1)
    y = torch.randn(3, 5, 8, 12, generator=g)
    pooled, indices = max_pool2x2_with_indices(x)
    ref_pooled, ref_indices = F.max_pool2d(x, 2, stride=2, return_indices=True)
    assert torch.equal(pooled, ref_pooled)
    assert torch.equal(indices, ref_indices)
    ref_unpooled = F.max_unpool2d(y, ref_indices, 2, stride=2, output_size=x.shape[-2:])
    assert torch.equal(max_unpool2x2(y, indices), ref_unpooled)


def test_pooling_takes_maxpool2d_place_in_every_window_of_three_levels() -> None:
    # Every 2x2 window of values in {-1, 0, 1} (81, side by side, in 3 channels and 2 rows of windows):
    # each tie between any of the four places goes where MaxPool2d puts it.
    levels = torch.tensor([-1.0, 0.0, 1.0])
    windows = torch.cartesian_prod(levels, levels, levels, levels)  # (81, 4): tl, tr, bl, br
    x = windows.view(81, 2, 2).permute(1, 0, 2).reshape(1, 1, 2, 162).repeat(1, 3, 2, 1)
    x[:, 1] = -x[:, 1]
    pooled, indices = max_pool2x2_with_indices(x)
    ref_pooled, ref_indices = F.max_pool2d(x, 2, stride=2, return_indices=True)
    assert torch.equal(pooled, ref_pooled) and torch.equal(indices, ref_indices)
    y = torch.arange(pooled.numel(), dtype=torch.float32).view(pooled.shape) + 1
    assert torch.equal(max_unpool2x2(y, indices), F.max_unpool2d(y, ref_indices, 2, stride=2))


def test_unpool_round_trip_places_values_at_the_maxima() -> None:
    x = torch.zeros(1, 1, 4, 4)
    x[0, 0, 1, 0] = 5.0  # bottom-left of the first window
    x[0, 0, 0, 3] = 7.0  # top-right of the second
    pooled, indices = max_pool2x2_with_indices(x)
    assert pooled[0, 0].tolist() == [[5.0, 7.0], [0.0, 0.0]]
    assert indices[0, 0].tolist() == [[4, 3], [8, 10]]  # ties (all zeros) take the window's first pixel
    assert torch.equal(max_unpool2x2(pooled, indices), x)


def _float_count(module: torch.nn.Module) -> int:
    return sum(v.numel() for v in module.state_dict().values() if v.is_floating_point())


def test_parameter_counts_match_the_shared_checkpoints() -> None:
    # ../shared/README.md: 366,689 and 538,766 float parameters (running stats included).
    assert _float_count(enet(19)) == 366_689
    assert _float_count(lanenet(4)) == 538_766


def test_output_shapes_at_a_small_size() -> None:
    x = torch.randn(2, 3, 64, 128)
    with torch.inference_mode():
        logits = enet(19)(x)
        binary, embedding = lanenet(4)(x)
    assert logits.shape == (2, 19, 64, 128)
    assert binary.shape == (2, 2, 64, 128)
    assert embedding.shape == (2, 4, 64, 128)


def test_the_two_layouts_differ_where_the_readme_says() -> None:
    e, lane = enet(), lanenet()
    assert e.stem.initial.conv.bias is not None and lane.stem.initial.conv.bias is None
    assert e.stem.initial.pool.kernel_size == 2 and lane.stem.initial.pool.kernel_size == 3
    asym_e, asym_l = e.stem.stage2.blocks[2].middle, lane.stem.stage2.blocks[2].middle
    assert asym_e.first.conv.kernel_size == (1, 5) and asym_l.first.conv.kernel_size == (5, 1)
    assert isinstance(asym_e.first.act, torch.nn.Identity) and isinstance(asym_l.first.act, torch.nn.PReLU)
    assert isinstance(e.stem.stage1.blocks[0].expand.act, torch.nn.Identity)
    assert isinstance(lane.stem.stage1.blocks[0].expand.act, torch.nn.PReLU)
    assert isinstance(lane.binary.stage4.blocks[0].out_act, torch.nn.ReLU)
    assert e.branch.stage4.up.middle.conv.kernel_size == (3, 3)
    assert lane.binary.stage4.up.middle.conv.kernel_size == (2, 2)
    dilations = [b.middle.conv.dilation[0] for b in e.branch.stage3 if hasattr(b.middle, "conv")]
    assert dilations == [1, 2, 4, 1, 8, 16]


@pytest.mark.parametrize("size", [(60, 128), (64, 100)])
def test_input_not_a_multiple_of_8_is_refused(size: tuple[int, int]) -> None:
    with pytest.raises(ValueError, match="multiples of 8"):
        enet()(torch.zeros(1, 3, *size))


def test_variant_round_trips_and_rejects_bad_fields() -> None:
    for variant in (CITYSCAPES_ENET, TUSIMPLE_LANENET):
        assert ENetVariant.from_dict(variant.to_dict()) == variant
    with pytest.raises(ValueError, match="initial_pool"):
        ENetVariant(**{**TUSIMPLE_LANENET.to_dict(), "initial_pool": "avg"})
