"""Where and how the networks run: device, runtime, precision, CPU threads and frames in flight,
decided once and explicitly (``Placement.resolve``).

Deciding needs no torch on a machine without an NVIDIA device: torch is imported only to ask it about
CUDA, or to set its threads when it is the runtime.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from inference.config import InferenceConfig
from inference.errors import ConfigError


def cuda_available() -> bool:
    """Whether torch sees a CUDA GPU; answered without importing torch where no NVIDIA device exists."""
    if not any(Path("/dev").glob("nvidia*")) and not os.environ.get("CUDA_VISIBLE_DEVICES"):
        return False
    import torch

    return bool(torch.cuda.is_available())


def resolve_device(name: str) -> str:
    """``"cpu"``, ``"cuda"`` (an error if CUDA is absent) or ``"auto"`` (CUDA when available)."""
    if name == "auto":
        return "cuda" if cuda_available() else "cpu"
    if name == "cuda" and not cuda_available():
        raise ConfigError(
            "device 'cuda' was asked for, but this torch build or machine has no usable CUDA GPU."
        )
    if name not in ("cpu", "cuda"):
        raise ConfigError(f"unknown device {name!r}; use 'cpu', 'cuda' or 'auto'.")
    return name


#: The CPU flags (Linux ``/proc/cpuinfo``) of units that compute bf16: AVX-512 BF16 and AMX.
BF16_FLAGS = frozenset({"avx512_bf16", "amx_bf16"})


def cpu_has_bf16(cpuinfo: str | None = None) -> bool:
    """Whether the CPU has bf16 units (``BF16_FLAGS``), from ``/proc/cpuinfo`` (or the given text of
    it); without one, bf16 is emulated in fp32 and is no faster. Unknown (no ``/proc``): assumed not."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
        except OSError:
            return False
    for line in cpuinfo.splitlines():
        if line.startswith("flags"):
            return bool(BF16_FLAGS & set(line.partition(":")[2].split()))
    return False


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
    import torch

    count = available_cores() if threads is None else threads
    if torch.get_num_threads() != count:
        torch.set_num_threads(count)
    return count


def openvino_streams(threads: int) -> int:
    """Frames OpenVINO keeps in flight per network: one stream per core pair, two at least from two
    cores (measured on 2 cores: 2 streams of 1 thread each run 15-20 % more frames than 1 of 2)."""
    return 1 if threads < 2 else max(2, min(8, threads // 2))


@dataclass(frozen=True, slots=True)
class Placement:
    """Where and how a job's networks run (see the module docstring).

    ``device`` is "cpu" or "cuda"; ``runtime`` "openvino" or "torch"; ``precision`` "fp32", "bf16" or
    "fp16"; ``threads`` the CPU threads the networks use; ``batch_size`` the frames per submission.
    """

    device: str
    runtime: str
    precision: str
    threads: int
    batch_size: int
    #: The precision asked for, where another one runs (bf16 on a CPU without bf16 units runs fp32).
    asked_precision: str | None = None

    @property
    def warnings(self) -> list[str]:
        """What the user should be told about the placement (one line each)."""
        if self.asked_precision is None:
            return []
        return [
            f"--precision {self.asked_precision} runs {self.precision} here: this CPU has no bf16 units "
            "(AVX-512 BF16 or AMX), where bf16 would be emulated and no faster"
        ]

    @property
    def exact(self) -> bool:
        """fp32: the mode whose stored masks equal the original implementations'."""
        return self.precision == "fp32"

    @classmethod
    def resolve(cls, config: InferenceConfig) -> Placement:
        device = resolve_device(config.device)
        runtime = config.runtime
        if runtime == "auto":
            runtime = "torch" if device == "cuda" or config.compile else "openvino"
        if runtime == "openvino" and device == "cuda":
            raise ConfigError("the openvino runtime runs on the CPU here; use --runtime torch with cuda.")
        if config.precision == "fp16" and device != "cuda":
            raise ConfigError("fp16: half precision is only offered on CUDA; on the CPU use fp32 or bf16.")
        precision, asked = config.precision, None
        if precision == "bf16" and device == "cpu" and not cpu_has_bf16():
            precision, asked = "fp32", "bf16"
        threads = set_threads(config.threads) if runtime == "torch" else config.threads or available_cores()
        batch = config.batch_size
        if batch is None:
            batch = openvino_streams(threads) if runtime == "openvino" else 8 if device == "cuda" else 1
        return cls(device, runtime, precision, threads, batch, asked)
