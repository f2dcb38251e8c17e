"""The ENet block layouts: what the papers leave open and each public implementation decided differently.

ENet (Paszke et al. 2016) fixes the stages and the bottleneck shape; the details below vary between
implementations, and a checkpoint only runs exactly on the layout it was trained with. One frozen
``ENetVariant`` describes a layout; ``CITYSCAPES_ENET`` and ``TUSIMPLE_LANENET`` are the two our shared
checkpoints need (see ``../shared/README.md``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from inference.errors import CheckpointError

POOLS = ("max2x2", "max3x3")
ASYMMETRIC_FIRST = ("1x5", "5x1")
UPSAMPLE_MIDDLE = ("tconv3x3", "tconv2x2")
ACTIVATIONS = ("prelu", "relu")
HEADS = ("conv3x3_bilinear", "tconv3x3")


@dataclass(frozen=True, slots=True)
class ENetVariant:
    """One ENet block layout.

    - ``initial_conv_bias``: bias on the initial block's 3x3 stride-2 conv.
    - ``initial_pool``: the initial block's pooling beside that conv: ``"max2x2"`` (kernel 2,
      stride 2) or ``"max3x3"`` (kernel 3, stride 2, padding 1).
    - ``expand_activation``: activation after the last 1x1 conv + BN of every bottleneck (the
      paper's figure has none; many ports add one).
    - ``asymmetric_first``: which half of the asymmetric 5x5 conv runs first, ``"1x5"`` or ``"5x1"``.
    - ``asymmetric_inner_activation``: activation (after BN) between the two halves.
    - ``upsample_middle``: the upsampling bottleneck's middle layer: ``"tconv3x3"`` (3x3 transposed
      conv, stride 2, padding 1, output padding 1) or ``"tconv2x2"`` (2x2, stride 2).
    - ``encoder_activation`` / ``decoder_activation``: ``"prelu"`` (one shared slope) or ``"relu"``
      for the initial block and stages 1-3 / stages 4-5.
    - ``head``: ``"conv3x3_bilinear"`` (3x3 conv with bias at half resolution, then bilinear x2 with
      ``align_corners=True``) or ``"tconv3x3"`` (3x3 transposed conv, stride 2, no bias).
    """

    initial_conv_bias: bool
    initial_pool: str
    expand_activation: bool
    asymmetric_first: str
    asymmetric_inner_activation: bool
    upsample_middle: str
    encoder_activation: str
    decoder_activation: str
    head: str

    def __post_init__(self) -> None:
        for name, allowed in (
            ("initial_pool", POOLS),
            ("asymmetric_first", ASYMMETRIC_FIRST),
            ("upsample_middle", UPSAMPLE_MIDDLE),
            ("encoder_activation", ACTIVATIONS),
            ("decoder_activation", ACTIVATIONS),
            ("head", HEADS),
        ):
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(
                    f"ENet variant field {name} must be one of {', '.join(allowed)}, got {value!r}."
                )

    def to_dict(self) -> dict[str, bool | str]:
        """Plain types only, so a checkpoint holding it loads with ``weights_only=True``."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: object) -> ENetVariant:
        """Rebuild from ``to_dict`` output; a missing, unknown or invalid field is a ``CheckpointError``."""
        if not isinstance(data, dict):
            raise CheckpointError(f"the ENet variant must be a dict, got {type(data).__name__}.")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        missing = sorted(names - set(data))
        if unknown or missing:
            what = f"unknown field {unknown[0]!r}" if unknown else f"missing field {missing[0]!r}"
            raise CheckpointError(f"the ENet variant in the checkpoint has an {what}.")
        try:
            return cls(**data)
        except (TypeError, ValueError) as exc:
            raise CheckpointError(f"the ENet variant in the checkpoint is invalid: {exc}") from None


#: bernardomig/torch_semantic_segmentation's ENet (Cityscapes checkpoint): the paper's block layout.
CITYSCAPES_ENET = ENetVariant(
    initial_conv_bias=True,
    initial_pool="max2x2",
    expand_activation=False,
    asymmetric_first="1x5",
    asymmetric_inner_activation=False,
    upsample_middle="tconv3x3",
    encoder_activation="prelu",
    decoder_activation="prelu",
    head="conv3x3_bilinear",
)

#: ms5898/LaneNet-PyTorch's ENet blocks (the common davidtvs/PyTorch-ENet layout).
TUSIMPLE_LANENET = ENetVariant(
    initial_conv_bias=False,
    initial_pool="max3x3",
    expand_activation=True,
    asymmetric_first="5x1",
    asymmetric_inner_activation=True,
    upsample_middle="tconv2x2",
    encoder_activation="prelu",
    decoder_activation="relu",
    head="tconv3x3",
)
