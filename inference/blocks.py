"""ENet's building blocks (Paszke et al. 2016): initial block and the three kinds of bottleneck.

The blocks take their layout choices as plain arguments (see ``inference.variant``). Sub-modules are
named for what they do (``reduce`` -> ``middle`` -> ``expand`` on the extension branch) so that a
checkpoint format is a simple renaming onto them (``inference.formats``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from inference.pooling import max_pool2x2_with_indices, max_unpool2x2


def activation(kind: str | None) -> nn.Module:
    """``"prelu"`` (one learned slope, as in both checkpoints), ``"relu"``, or ``None`` for identity."""
    if kind is None:
        return nn.Identity()
    if kind == "prelu":
        return nn.PReLU()
    if kind == "relu":
        return nn.ReLU()
    raise ValueError(f"unknown activation {kind!r}")


class ConvBNAct(nn.Module):
    """Conv (no bias) -> batch norm -> activation (or none)."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: int | tuple[int, int],
        *,
        stride: int = 1,
        padding: int | tuple[int, int] = 0,
        dilation: int = 1,
        act: str | None = None,
    ) -> None:
        super().__init__()
        self.conv = nn.Conv2d(
            in_channels,
            out_channels,
            kernel_size,
            stride=stride,
            padding=padding,
            dilation=dilation,
            bias=False,
        )
        self.bn = nn.BatchNorm2d(out_channels)
        self.act = activation(act)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))


class TransposedConvBNAct(nn.Module):
    """Stride-2 transposed conv (no bias) that exactly doubles H and W -> batch norm -> activation.

    ``kind`` is ``"tconv3x3"`` (kernel 3, padding 1, output padding 1) or ``"tconv2x2"`` (kernel 2).
    """

    def __init__(self, channels: int, kind: str, act: str | None) -> None:
        super().__init__()
        if kind == "tconv3x3":
            self.conv = nn.ConvTranspose2d(
                channels, channels, 3, stride=2, padding=1, output_padding=1, bias=False
            )
        elif kind == "tconv2x2":
            self.conv = nn.ConvTranspose2d(channels, channels, 2, stride=2, bias=False)
        else:
            raise ValueError(f"unknown upsampling layer {kind!r}")
        self.bn = nn.BatchNorm2d(channels)
        self.act = activation(act)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))


class AsymmetricConv(nn.Module):
    """A 5x5 receptive field as two 1-D convs (1x5 and 5x1, in the order the layout says)."""

    def __init__(self, channels: int, *, first: str, inner_activation: bool, act: str) -> None:
        super().__init__()
        row = {"kernel_size": (1, 5), "padding": (0, 2)}
        column = {"kernel_size": (5, 1), "padding": (2, 0)}
        first_kw, second_kw = (row, column) if first == "1x5" else (column, row)
        self.first = ConvBNAct(channels, channels, act=act if inner_activation else None, **first_kw)
        self.second = ConvBNAct(channels, channels, act=act, **second_kw)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.second(self.first(x))


class InitialBlock(nn.Module):
    """A 3x3 stride-2 conv beside a max pooling of the input, concatenated -> batch norm -> activation."""

    def __init__(self, in_channels: int, out_channels: int, *, conv_bias: bool, pool: str, act: str) -> None:
        super().__init__()
        self.conv = nn.Conv2d(in_channels, out_channels - in_channels, 3, stride=2, padding=1, bias=conv_bias)
        if pool == "max2x2":
            self.pool = nn.MaxPool2d(2, stride=2)
        elif pool == "max3x3":
            self.pool = nn.MaxPool2d(3, stride=2, padding=1)
        else:
            raise ValueError(f"unknown initial pooling {pool!r}")
        self.bn = nn.BatchNorm2d(out_channels)
        self.act = activation(act)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(torch.cat((self.conv(x), self.pool(x)), dim=1)))


class RegularBottleneck(nn.Module):
    """1x1 reduce -> 3x3 (dilated) or asymmetric 5 conv -> 1x1 expand -> dropout, plus the input."""

    def __init__(
        self,
        channels: int,
        *,
        act: str,
        expand_activation: bool,
        dilation: int = 1,
        asymmetric: bool = False,
        asymmetric_first: str = "1x5",
        asymmetric_inner_activation: bool = False,
        dropout: float = 0.1,
    ) -> None:
        super().__init__()
        width = channels // 4
        self.reduce = ConvBNAct(channels, width, 1, act=act)
        if asymmetric:
            self.middle: nn.Module = AsymmetricConv(
                width, first=asymmetric_first, inner_activation=asymmetric_inner_activation, act=act
            )
        else:
            self.middle = ConvBNAct(width, width, 3, padding=dilation, dilation=dilation, act=act)
        self.expand = ConvBNAct(width, channels, 1, act=act if expand_activation else None)
        self.dropout = nn.Dropout2d(dropout)
        self.out_act = activation(act)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out_act(x + self.dropout(self.expand(self.middle(self.reduce(x)))))


class DownsamplingBottleneck(nn.Module):
    """2x2 stride-2 reduce -> 3x3 -> 1x1 expand, plus the 2x2 max-pooled input zero-padded in channels.

    Returns the output and the pooling indices for the matching upsampling bottleneck.
    """

    def __init__(
        self, in_channels: int, out_channels: int, *, act: str, expand_activation: bool, dropout: float
    ) -> None:
        super().__init__()
        width = in_channels // 4
        self.extra_channels = out_channels - in_channels
        self.reduce = ConvBNAct(in_channels, width, 2, stride=2, act=act)
        self.middle = ConvBNAct(width, width, 3, padding=1, act=act)
        self.expand = ConvBNAct(width, out_channels, 1, act=act if expand_activation else None)
        self.dropout = nn.Dropout2d(dropout)
        self.out_act = activation(act)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        main, indices = max_pool2x2_with_indices(x)
        main = F.pad(main, (0, 0, 0, 0, 0, self.extra_channels))
        ext = self.dropout(self.expand(self.middle(self.reduce(x))))
        return self.out_act(main + ext), indices


class UpsamplingBottleneck(nn.Module):
    """1x1 reduce -> stride-2 transposed conv -> 1x1 expand, plus the 1x1-projected input max-unpooled."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        *,
        act: str,
        expand_activation: bool,
        middle: str,
        dropout: float = 0.1,
    ) -> None:
        super().__init__()
        width = in_channels // 4
        self.shortcut = ConvBNAct(in_channels, out_channels, 1)
        self.reduce = ConvBNAct(in_channels, width, 1, act=act)
        self.middle = TransposedConvBNAct(width, middle, act)
        self.expand = ConvBNAct(width, out_channels, 1, act=act if expand_activation else None)
        self.dropout = nn.Dropout2d(dropout)
        self.out_act = activation(act)

    def forward(self, x: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
        main = max_unpool2x2(self.shortcut(x), indices)
        ext = self.dropout(self.expand(self.middle(self.reduce(x))))
        return self.out_act(main + ext)
