"""Where the networks run: device choice, precision and CPU threads, decided once and explicitly."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from inference.config import InferenceConfig
from inference.errors import ConfigError


def resolve_device(name: str) -> torch.device:
    """``"cpu"``, ``"cuda"`` (an error if CUDA is absent) or ``"auto"`` (CUDA when available)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError(
            "device 'cuda' was asked for, but this torch build or machine has no usable CUDA GPU."
        )
    if name not in ("cpu", "cuda"):
        raise ConfigError(f"unknown device {name!r}; use 'cpu', 'cuda' or 'auto'.")
    return torch.device(name)


def resolve_half(half: bool | None, device: torch.device) -> bool:
    """Half precision: default on for CUDA and off for CPU, where it is slow and not offered."""
    if half is None:
        return device.type == "cuda"
    if half and device.type != "cuda":
        raise ConfigError("half precision is only offered on CUDA; leave half unset or False on the CPU.")
    return half


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask, not the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def set_threads(threads: int | None) -> int:
    """Set torch's intra-op CPU threads (``None`` = all available cores) and return the number used.

    More threads than cores only makes OpenMP threads wait on each other, so the default is the
    affinity count; on a shared machine pass fewer.
    """
    count = available_cores() if threads is None else threads
    if torch.get_num_threads() != count:
        torch.set_num_threads(count)
    return count


@dataclass(frozen=True, slots=True)
class Placement:
    """Where and how a job's networks run, decided once from its ``InferenceConfig``: device, precision,
    CPU threads (set for the process) and frames per forward pass."""

    device: torch.device
    half: bool
    threads: int
    batch_size: int

    @property
    def dtype(self) -> torch.dtype:
        return torch.float16 if self.half else torch.float32

    @classmethod
    def resolve(cls, config: InferenceConfig) -> Placement:
        """``batch_size`` None means 1 on the CPU (fastest per frame there: ENet's activations stay in
        the caches) and 8 on CUDA."""
        device = resolve_device(config.device)
        return cls(
            device=device,
            half=resolve_half(config.half, device),
            threads=set_threads(config.threads),
            batch_size=config.batch_size or (8 if device.type == "cuda" else 1),
        )
