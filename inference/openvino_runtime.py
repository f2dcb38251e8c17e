"""The OpenVINO runtime: the CPU runtime of the batch job.

Each network is a compiled model with ``placement.batch_size`` streams (frames in flight, each its own
inference request); ``submit`` starts one request per frame and returns at once, so the caller's
other work (the previous batch's clustering and fusion) runs while the networks do. Precision:
``fp32`` (exact) or ``bf16`` (the CPU's AMX / AVX-512 BF16 units). Normalisation is part of the
model (``inference.model_cache``), which takes the checkpoint's colour order: an RGB one's frames have
their channels swapped here.

``close`` waits for the requests in flight and releases the compiled model; every network still open
when the interpreter exits is closed first (``atexit``), so OpenVINO is never torn down by the
interpreter's finalisation, in whatever order it frees objects, while its threads run.
"""

from __future__ import annotations

import atexit
import contextlib
import weakref
from pathlib import Path

import cv2
import numpy as np

from inference.errors import ConfigError, InferenceError
from inference.hardware import Placement, openvino_streams
from inference.model_cache import CachedModel, check_kernels, openvino_model, record_kernels
from inference.network import BatchOutputs, Network, Pending
from inference.openvino_import import ov

PRECISION_HINTS = {"fp32": "f32", "bf16": "bf16"}


class OpenVINONetwork(Network):
    """A checkpoint's cached OpenVINO model compiled for the CPU (see the module docstring)."""

    def __init__(
        self, path: Path, arch: str, placement: Placement, cached: CachedModel | None = None
    ) -> None:
        """``cached``: the checkpoint's entry, where the caller has just found it sound (not checked
        twice); otherwise it is looked up (and built) here."""
        if placement.precision not in PRECISION_HINTS:
            raise ConfigError(f"the openvino runtime runs fp32 or bf16, not {placement.precision}.")
        cached = cached or openvino_model(path, arch)
        self.info = cached.info
        self.placement = placement
        self.warnings = cached.warnings
        streams = openvino_streams(placement.threads)
        core = ov.Core()
        if cached.compiled_dir is not None:
            check_kernels(cached.compiled_dir)
            core.set_property({"CACHE_DIR": str(cached.compiled_dir)})
        config = {
            "INFERENCE_PRECISION_HINT": PRECISION_HINTS[placement.precision],
            "INFERENCE_NUM_THREADS": placement.threads,
            "NUM_STREAMS": streams,
            "PERFORMANCE_HINT": "THROUGHPUT" if streams > 1 else "LATENCY",
            # OpenVINO pins each stream's thread to a core, counting from the first core the process
            # may use; it knows nothing of other processes, so every job or fleet worker on a machine
            # pinned its streams to the same first cores (two one-thread jobs at once ran 0.89-0.95x as
            # fast as one after the other, 1.21-1.41x unpinned: ``benchmarks/bench_shared_machine.py``).
            # The kernel's scheduler spreads them instead.
            "ENABLE_CPU_PINNING": False,
        }
        try:
            self.compiled = core.compile_model(str(cached.xml), "CPU", config)
        except RuntimeError as exc:
            why = str(exc).splitlines()[0]
            raise InferenceError(f"OpenVINO could not compile {path.name}: {why}") from None
        if cached.compiled_dir is not None:
            record_kernels(cached.compiled_dir)
        # two batches' worth of the streams (the next batch is submitted before the previous one is
        # collected); a batch of more frames makes its further requests as it comes, so that what they
        # hold grows with the frames actually in flight, never with ``--batch-size`` alone
        ready = 2 * min(placement.batch_size, streams)
        self._free = [self.compiled.create_infer_request() for _ in range(ready)]
        self._in_flight: list = []
        _open_networks.add(self)

    def _submit(self, pixels: np.ndarray, preprocess_ms: float) -> Pending:
        if self.compiled is None:
            raise InferenceError(f"the OpenVINO model of {self.info.path.name} is closed")
        n = pixels.shape[0]
        while len(self._free) < n:  # more in flight than two batches: one more request
            self._free.append(self.compiled.create_infer_request())
        requests = [self._free.pop() for _ in range(n)]
        if self.spec.color_order == "rgb":  # the batch is this network's own (resized): swap in place
            for frame in pixels:
                cv2.cvtColor(frame, cv2.COLOR_BGR2RGB, dst=frame)
        self._in_flight.extend((request, pixels) for request in requests)
        for request, frame in zip(requests, pixels, strict=True):
            # OpenVINO reads the frame where it is (no copy): ``_in_flight`` holds the pixels until
            # the request is collected or the network closed, whatever becomes of the batch
            request.start_async({0: frame[None]}, share_inputs=True)
        return _Requests(self, requests, pixels, preprocess_ms)

    def _release(self, requests: list) -> None:
        self._in_flight = [(r, p) for r, p in self._in_flight if all(r is not q for q in requests)]
        self._free.extend(requests)

    def close(self) -> None:
        """Wait for the requests in flight, then release the requests and the compiled model."""
        for request, _pixels in self._in_flight:
            with contextlib.suppress(RuntimeError):  # a failed request is not running: all we need
                request.wait()
        self._in_flight, self._free = [], []
        self.compiled = None
        _open_networks.discard(self)


_open_networks: weakref.WeakSet[OpenVINONetwork] = weakref.WeakSet()


@atexit.register
def _close_open_networks() -> None:
    for network in list(_open_networks):
        network.close()


class _Requests:
    """One submitted batch: its requests, and the pixels they read (kept alive until they finish)."""

    def __init__(self, network: OpenVINONetwork, requests: list, pixels: np.ndarray, preprocess_ms: float):
        self.network, self.requests, self.pixels = network, requests, pixels
        self.preprocess_ms = preprocess_ms

    def result(self) -> BatchOutputs:
        try:
            for request in self.requests:
                request.wait()
            n_out = len(self.network.compiled.outputs)
            arrays = tuple(
                np.concatenate([r.get_output_tensor(i).data.copy() for r in self.requests])
                for i in range(n_out)
            )
            forward_ms = float(np.mean([r.latency for r in self.requests]))
        except RuntimeError as exc:
            raise InferenceError(f"OpenVINO failed on this batch: {str(exc).splitlines()[0]}") from None
        finally:
            self.network._release(self.requests)
        return BatchOutputs(arrays, self.preprocess_ms, forward_ms)
