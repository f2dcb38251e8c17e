"""The runtimes a network runs on, and the one way to open a checkpoint on the placement's.

``open_network(path, arch, placement)`` gives the ``inference.network.Network`` of the placement's
runtime: ``openvino`` (``inference.openvino_runtime``, the CPU's) or ``torch``
(``inference.torch_runtime``, the reference and CUDA's). Each runtime is imported when it is first
asked for: a job on OpenVINO never imports torch once its models are built. ``describe_network`` says
what ``open_network`` would open, without opening it (a fleet's client).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from inference.hardware import Placement
from inference.meta import ModelInfo
from inference.network import Network

if TYPE_CHECKING:
    from inference.model_cache import CachedModel


def describe_network(path: Path | str, arch: str, placement: Placement) -> ModelInfo:
    """What ``open_network`` would open, without opening it (a fleet's client): for OpenVINO from the
    model cache (building the entry if it is not there yet), for torch from the checkpoint itself."""
    if placement.runtime == "openvino":
        from inference.model_cache import openvino_model

        return openvino_model(Path(path), arch).info
    from inference.checkpoints import load_model

    return load_model(path, arch=arch).info


def open_network(
    path: Path | str,
    arch: str,
    placement: Placement,
    compile: bool = False,
    cached: CachedModel | None = None,
) -> Network:
    """The checkpoint at ``path`` (of architecture ``arch``) on ``placement``'s runtime; a compiled torch
    network is compiled now (warmed up), so that a failing compiler is one sentence up front.
    ``cached``: its OpenVINO model-cache entry, where the caller has it already (checked once)."""
    if placement.runtime == "openvino":
        from inference.openvino_runtime import OpenVINONetwork

        network: Network = OpenVINONetwork(Path(path), arch, placement, cached)
    else:
        from inference.torch_runtime import TorchNetwork

        network = TorchNetwork(Path(path), arch, placement, compile)
        if compile:
            network.warm_up()
    return network
