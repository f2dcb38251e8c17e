"""ENet's stages, shared by ENet and LaneNet: the stem (initial block, stages 1-2) and a branch (3-5 + head).

ENet is one stem and one branch; LaneNet (Neven et al. 2018) is one stem and two branches (binary
segmentation and pixel embedding) that start at stage 3.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from inference.blocks import DownsamplingBottleneck, InitialBlock, RegularBottleneck, UpsamplingBottleneck
from inference.variant import ENetVariant

#: Stages 2 and 3: the middle conv of each of the 8 regular bottlenecks: dilation, or 0 for asymmetric 5.
DILATION_PATTERN = (1, 2, 0, 4, 1, 8, 0, 16)
#: The input's height and width must be multiples of this (three stride-2 steps before stage 2's end).
SIZE_MULTIPLE = 8


def dilated_stage(channels: int, variant: ENetVariant, dropout: float) -> nn.Sequential:
    """Regular, dilated 2, asymmetric 5, dilated 4, regular, dilated 8, asymmetric 5, dilated 16."""
    return nn.Sequential(
        *(
            RegularBottleneck(
                channels,
                act=variant.encoder_activation,
                expand_activation=variant.expand_activation,
                dilation=max(dilation, 1),
                asymmetric=dilation == 0,
                asymmetric_first=variant.asymmetric_first,
                asymmetric_inner_activation=variant.asymmetric_inner_activation,
                dropout=dropout,
            )
            for dilation in DILATION_PATTERN
        )
    )


class DownStage(nn.Module):
    """A downsampling bottleneck followed by regular ones; returns the pooling indices too."""

    def __init__(self, down: DownsamplingBottleneck, blocks: nn.Sequential) -> None:
        super().__init__()
        self.down = down
        self.blocks = blocks

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x, indices = self.down(x)
        return self.blocks(x), indices


class UpStage(nn.Module):
    """An upsampling bottleneck (fed the matching indices) followed by regular ones."""

    def __init__(self, up: UpsamplingBottleneck, blocks: nn.Sequential) -> None:
        super().__init__()
        self.up = up
        self.blocks = blocks

    def forward(self, x: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
        return self.blocks(self.up(x, indices))


class Head(nn.Module):
    """Full-resolution outputs from stage 5's 16 channels, as the layout says (see ``ENetVariant.head``)."""

    def __init__(self, in_channels: int, out_channels: int, kind: str) -> None:
        super().__init__()
        self.kind = kind
        if kind == "conv3x3_bilinear":
            self.conv: nn.Module = nn.Conv2d(in_channels, out_channels, 3, padding=1, bias=True)
        elif kind == "tconv3x3":
            self.conv = nn.ConvTranspose2d(
                in_channels, out_channels, 3, stride=2, padding=1, output_padding=1, bias=False
            )
        else:
            raise ValueError(f"unknown head {kind!r}")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv(x)
        if self.kind == "conv3x3_bilinear":
            y = F.interpolate(y, scale_factor=2.0, mode="bilinear", align_corners=True)
        return y


class ENetStem(nn.Module):
    """Initial block, stage 1 (16 -> 64 channels, 1/4 size) and stage 2 (-> 128 channels, 1/8 size)."""

    def __init__(self, variant: ENetVariant, in_channels: int = 3) -> None:
        super().__init__()
        act, expand = variant.encoder_activation, variant.expand_activation
        self.initial = InitialBlock(
            in_channels, 16, conv_bias=variant.initial_conv_bias, pool=variant.initial_pool, act=act
        )
        self.stage1 = DownStage(
            DownsamplingBottleneck(16, 64, act=act, expand_activation=expand, dropout=0.01),
            nn.Sequential(
                *(RegularBottleneck(64, act=act, expand_activation=expand, dropout=0.01) for _ in range(4))
            ),
        )
        self.stage2 = DownStage(
            DownsamplingBottleneck(64, 128, act=act, expand_activation=expand, dropout=0.1),
            dilated_stage(128, variant, dropout=0.1),
        )

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        height, width = x.shape[-2:]
        if height % SIZE_MULTIPLE or width % SIZE_MULTIPLE:
            raise ValueError(
                f"ENet needs an input whose height and width are multiples of {SIZE_MULTIPLE}, "
                f"got {width}x{height}."
            )
        x = self.initial(x)
        x, indices1 = self.stage1(x)
        x, indices2 = self.stage2(x)
        return x, indices1, indices2


class ENetBranch(nn.Module):
    """Stage 3 (128 channels), stage 4 (-> 64, 1/4 size), stage 5 (-> 16, 1/2 size) and the head."""

    def __init__(self, out_channels: int, variant: ENetVariant) -> None:
        super().__init__()
        act, expand = variant.decoder_activation, variant.expand_activation
        self.stage3 = dilated_stage(128, variant, dropout=0.1)
        self.stage4 = UpStage(
            UpsamplingBottleneck(128, 64, act=act, expand_activation=expand, middle=variant.upsample_middle),
            nn.Sequential(*(RegularBottleneck(64, act=act, expand_activation=expand) for _ in range(2))),
        )
        self.stage5 = UpStage(
            UpsamplingBottleneck(64, 16, act=act, expand_activation=expand, middle=variant.upsample_middle),
            nn.Sequential(RegularBottleneck(16, act=act, expand_activation=expand)),
        )
        self.head = Head(16, out_channels, variant.head)

    def forward(self, x: torch.Tensor, indices1: torch.Tensor, indices2: torch.Tensor) -> torch.Tensor:
        x = self.stage3(x)
        x = self.stage4(x, indices2)
        x = self.stage5(x, indices1)
        return self.head(x)
