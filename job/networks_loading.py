"""A single job's networks, loaded on a thread of their own while the job gets ready.

Once the inputs and the output directory check out, the networks are described at once (the
checkpoints' metadata, from the model cache: what the job's fingerprint needs; a cold cache is built
here first) and compiled on a thread while this one goes on preparing the job (its identity, the
output directory, the merge's modules and files); the units wait for them (``runner``). OpenVINO
compiles with the GIL released, so the two overlap: start-up is the longer of them, not their sum.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping

from inference.errors import InferenceError
from inference.hardware import Placement
from inference.meta import ModelInfo
from inference.runner import NetworkRunner
from inference.runtimes import describe_network
from job.config import JobConfig
from job.result import JobError
from job.units import open_runner


class NetworksLoading:
    """``describe()`` starts the load and returns what the fingerprint needs; ``runner()`` waits for the
    networks; ``close()`` releases them if no one took them (a job that stopped before its units)."""

    def __init__(self, config: JobConfig) -> None:
        self.config = config
        self._thread: threading.Thread | None = None
        self._runner: NetworkRunner | None = None
        self._error: BaseException | None = None
        self._taken = False

    def describe(self) -> tuple[Mapping[str, ModelInfo], Placement]:
        """The networks' checkpoints and placement (``open_drive_job``'s ``networks``); the load begins."""
        inference = self.config.inference
        try:
            placement = Placement.resolve(inference)
            if placement.runtime != "openvino":  # torch reads each checkpoint once: described when loaded
                runner = self._load_now()
                return runner.models, runner.placement
            models = {
                "enet": describe_network(inference.enet_weights, "enet", placement),
                "lanenet": describe_network(inference.lanenet_weights, "lanenet", placement),
            }
        except InferenceError as exc:  # a bad checkpoint, a missing device
            raise JobError(str(exc)) from exc
        self._thread = threading.Thread(target=self._load, name="networks-loading", daemon=False)
        self._thread.start()
        return models, placement

    def _load_now(self) -> NetworkRunner:
        self._runner = open_runner(self.config)
        return self._runner

    def _load(self) -> None:
        try:
            self._load_now()
        except BaseException as exc:  # said by ``runner()``, in the job's thread
            self._error = exc

    def runner(self) -> NetworkRunner:
        """The networks, once loaded (raises ``JobError`` with one sentence when they could not be)."""
        if self._thread is not None:
            self._thread.join()
        if isinstance(self._error, InferenceError):  # a failed compile
            raise JobError(str(self._error)) from self._error
        if self._error is not None:
            raise self._error
        assert self._runner is not None, "describe() first"
        self._taken = True
        return self._runner

    def close(self) -> None:
        """Wait for a load in flight and release networks no one took."""
        if self._thread is not None:
            self._thread.join()
        if self._runner is not None and not self._taken:
            self._runner.close()
