"""Pre-processing as each checkpoint expects it: resize, colour order, normalisation, done once per batch.

Each frame is resized with ``cv2.resize(INTER_LINEAR)`` to the network's size (the way the expected
outputs were made; a smaller or odd-sized image is scaled, never cropped), the batch is stacked once,
and colour order + normalisation are one vectorised multiply-add on the whole batch, on the device.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from inference.errors import CheckpointError, ImageError

if TYPE_CHECKING:  # torch is needed by the torch runtime only (``normalise``)
    import torch

COLOR_ORDERS = ("rgb", "bgr")


@dataclass(frozen=True, slots=True)
class Preprocessing:
    """What a network expects: ``input_size`` (width, height), channel order, and per-channel normalisation.

    A pixel value ``x`` (0-255, in ``color_order``) becomes ``(x * scale - mean[c]) / std[c]``.
    """

    input_size: tuple[int, int]
    color_order: str
    scale: float
    mean: tuple[float, float, float]
    std: tuple[float, float, float]

    def to_dict(self) -> dict[str, object]:
        """Plain types, for a checkpoint that loads with ``weights_only=True``."""
        return {
            "input_size": list(self.input_size),
            "color_order": self.color_order,
            "normalisation": {"scale": self.scale, "mean": list(self.mean), "std": list(self.std)},
        }

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> Preprocessing:
        """Rebuild from the checkpoint fields; anything malformed is a ``CheckpointError``."""
        try:
            width, height = (int(v) for v in data["input_size"])  # type: ignore[union-attr]
            norm = data["normalisation"]
            spec = cls(
                (width, height),
                str(data["color_order"]),
                float(norm["scale"]),  # type: ignore[index]
                tuple(float(v) for v in norm["mean"]),  # type: ignore[index]
                tuple(float(v) for v in norm["std"]),  # type: ignore[index]
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(
                f"the checkpoint's pre-processing fields are malformed ({exc!r})."
            ) from None
        spec.check()
        return spec

    def check(self) -> None:
        """Raise ``CheckpointError`` unless this describes a usable pre-processing."""
        width, height = self.input_size
        if width <= 0 or height <= 0 or width % 8 or height % 8:
            raise CheckpointError(
                f"the checkpoint's input size {width}x{height} is not a positive multiple of 8 "
                "in both directions."
            )
        if self.color_order not in COLOR_ORDERS:
            raise CheckpointError(
                f"the checkpoint's colour order {self.color_order!r} is not 'rgb' or 'bgr'."
            )
        if len(self.mean) != 3 or len(self.std) != 3 or any(s == 0 for s in self.std):
            raise CheckpointError("the checkpoint's normalisation needs 3 means and 3 non-zero stds.")
        values = {"scale": (self.scale,), "mean": self.mean, "std": self.std}
        for name, numbers in values.items():
            if not all(math.isfinite(v) for v in numbers):
                raise CheckpointError(
                    f"the checkpoint's normalisation {name} {list(numbers)} is not finite; refused."
                )
        if self.scale <= 0:
            raise CheckpointError(f"the checkpoint's normalisation scale {self.scale} is not positive.")


#: ImageNet statistics on RGB in [0, 1], as the Cityscapes ENet was trained.
ENET_CITYSCAPES_PREPROCESSING = Preprocessing(
    (1024, 512), "rgb", 1.0 / 255.0, (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)
)
#: BGR, ``x / 127.5 - 1``, as the TuSimple LaneNet was trained.
LANENET_TUSIMPLE_PREPROCESSING = Preprocessing(
    (512, 256), "bgr", 1.0 / 127.5, (1.0, 1.0, 1.0), (1.0, 1.0, 1.0)
)


def check_image(image: object, index: int = 0) -> np.ndarray:
    """Return ``image`` if it is a non-empty HxWx3 uint8 array, else raise ``ImageError`` naming ``index``."""
    if not isinstance(image, np.ndarray):
        raise ImageError(f"image {index} is a {type(image).__name__}, not a numpy array.")
    if image.ndim != 3 or image.shape[2] != 3:
        raise ImageError(f"image {index} has shape {image.shape}; the networks need an HxWx3 BGR image.")
    if image.dtype != np.uint8:
        raise ImageError(f"image {index} has dtype {image.dtype}; the networks need uint8.")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ImageError(f"image {index} is empty ({image.shape[1]}x{image.shape[0]}).")
    return image


def resize_batch(images: Sequence[np.ndarray], size: tuple[int, int]) -> np.ndarray:
    """Stack BGR uint8 images of any sizes into one (N, H, W, 3) uint8 array at ``size`` (width, height)."""
    width, height = size
    out = np.empty((len(images), height, width, 3), dtype=np.uint8)
    for i, image in enumerate(images):
        image = check_image(image, i)
        if image.shape[:2] == (height, width):
            out[i] = image
        else:
            cv2.resize(
                np.ascontiguousarray(image), (width, height), dst=out[i], interpolation=cv2.INTER_LINEAR
            )
    return out


def normalise(
    batch: np.ndarray | torch.Tensor,
    spec: Preprocessing,
    device: torch.device | str = "cpu",
    dtype: torch.dtype | None = None,
) -> torch.Tensor:
    """(N, H, W, 3) BGR uint8 at the network size -> normalised (N, 3, H, W) tensor on ``device``
    (float32 unless ``dtype`` says otherwise).

    The uint8 batch is moved first (4x less to copy to a GPU); channel order and normalisation are
    then one fused multiply-add over the batch.
    """
    import torch

    pixels = torch.as_tensor(batch).to(device)
    if spec.color_order == "rgb":
        pixels = pixels.flip(-1)
    pixels = pixels.permute(0, 3, 1, 2)
    std = torch.tensor(spec.std, dtype=torch.float32, device=pixels.device).view(1, 3, 1, 1)
    mean = torch.tensor(spec.mean, dtype=torch.float32, device=pixels.device).view(1, 3, 1, 1)
    out = torch.empty(pixels.shape, dtype=torch.float32, device=pixels.device)
    torch.addcmul(-mean / std, pixels, spec.scale / std, out=out)
    return out if dtype in (None, torch.float32) else out.to(dtype)


def preprocess(
    images: Sequence[np.ndarray],
    spec: Preprocessing,
    device: torch.device | str = "cpu",
    dtype: torch.dtype | None = None,
) -> torch.Tensor:
    """BGR uint8 images of any sizes -> one normalised (N, 3, H, W) batch as ``spec`` says."""
    return normalise(resize_batch(images, spec.input_size), spec, device, dtype)
