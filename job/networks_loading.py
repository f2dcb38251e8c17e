"""A single job's networks, loaded on a thread of their own while the job gets ready.

The load starts as early as it can without doing anything a refused job would have to undo: as soon
as the command line is parsed (``start_early``), when the runtime is OpenVINO and both models are
already sound in the model cache, so that compiling them overlaps the job's own imports and checks.
Otherwise it starts once the inputs and the output directory check out: the networks are described
(the checkpoints' metadata, from the model cache: what the job's fingerprint needs; a cold cache is
built here first) and compiled on a thread while this one goes on preparing the job (its identity,
the output directory, the merge's modules and files). Either way a checkpoint's error is said when
the job asks for the networks (``describe``), after its inputs' own, and the units wait for them
(``runner``). OpenVINO compiles with the GIL released, so the two overlap: start-up is the longer of
them, not their sum.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from inference.config import naming_weights_env
from inference.errors import InferenceError
from inference.hardware import Placement
from inference.meta import ENET, LANENET, ModelInfo
from inference.runner import NetworkRunner
from job.build_notice import building_notice
from job.config import JobConfig
from job.result import JobError

if TYPE_CHECKING:
    from inference.model_cache import CachedModel

#: The checkpoints of a job's networks, by name, as its ``InferenceConfig`` names their fields.
_WEIGHTS = {ENET: "enet_weights", LANENET: "lanenet_weights"}
_NAMES = {ENET: "ENet", LANENET: "LaneNet"}


def open_runner(
    config: JobConfig, cached: Mapping[str, CachedModel] | None = None, placement: Placement | None = None
) -> NetworkRunner:
    """The networks of a job (raises ``InferenceError`` with one sentence); ``cached``: their OpenVINO
    model-cache entries, where they were just checked; ``placement``: where they run, resolved."""
    return NetworkRunner(
        config.inference,
        horizon_fraction=config.postproc.horizon_fraction,
        cached=cached,
        placement=placement,
    )


class NetworksLoading:
    """``start_early()`` may begin the load at once; ``describe()`` begins it otherwise and returns what
    the fingerprint needs; ``runner()`` waits for the networks; ``close()`` releases them if no one took
    them (a job that stopped before its units)."""

    def __init__(self, config: JobConfig) -> None:
        self.config = config
        self._thread: threading.Thread | None = None
        self._described = threading.Event()
        self._description: tuple[Mapping[str, ModelInfo], Placement] | None = None
        #: The model-cache entries checked for the description: the compile uses them as they are.
        self._cached: dict[str, CachedModel] = {}
        self._runner: NetworkRunner | None = None
        self._error: BaseException | None = None
        self._taken = False
        self._resolved: Placement | None = None

    def _placement(self) -> Placement:
        """Where the job's networks run, resolved once (the loading thread's and the job's the same)."""
        if self._resolved is None:
            self._resolved = Placement.resolve(self.config.inference)
        return self._resolved

    def start_early(self) -> None:
        """Begin describing and compiling now, on the thread, if the models need no building (a warm
        OpenVINO cache); ``describe`` does the rest either way."""
        self._thread = threading.Thread(target=self._early, name="networks-loading", daemon=False)
        self._thread.start()
        # Until the compile begins the loading thread needs the GIL (imports, the cache's check), and
        # it is the start-up's longer path: this thread's own imports wait, then overlap the compile.
        self._described.wait()

    def _early(self) -> None:
        try:
            from inference.model_cache import openvino_model_if_cached

            placement = self._placement()
            if placement.runtime != "openvino":
                return
            for arch, field in _WEIGHTS.items():
                cached = openvino_model_if_cached(getattr(self.config.inference, field), arch)
                if cached is None:  # a cold cache is built once the job has checked its inputs
                    self._cached = {}
                    return
                self._cached[arch] = cached
            import inference.openvino_runtime  # noqa: F401  (what the compile imports: before the job's own)

            self._description = {arch: c.info for arch, c in self._cached.items()}, placement
        except BaseException as exc:  # said by ``describe()``, after the inputs' own errors
            self._error = exc
            return
        finally:
            self._described.set()
        self._load()

    def describe(self) -> tuple[Mapping[str, ModelInfo], Placement]:
        """The networks' checkpoints and placement (``open_drive_job``'s ``networks``); the load begins
        unless it began early."""
        if self._thread is not None:
            self._described.wait()
            self._raise_error()
            if self._description is not None:
                return self._description
            self._thread.join()  # early, it found a model to build: that is done as before
        inference = self.config.inference
        try:
            placement = self._placement()
            if placement.runtime != "openvino":  # torch reads each checkpoint once: described when loaded
                runner = self._load_now()
                return runner.models, runner.placement
            self._cached = {
                arch: self._built(arch, Path(getattr(inference, f))) for arch, f in _WEIGHTS.items()
            }
            models = {arch: cached.info for arch, cached in self._cached.items()}
        except InferenceError as exc:  # a bad checkpoint, a missing device
            raise JobError(naming_weights_env(str(exc), inference)) from exc
        self._thread = threading.Thread(target=self._load, name="networks-loading", daemon=False)
        self._thread.start()
        return models, placement

    def _built(self, arch: str, checkpoint: Path) -> CachedModel:
        """The checkpoint's model from the cache, built first where it is not there (said on the
        terminal while it is, once the file proved a checkpoint: ``job.build_notice``)."""
        from inference.model_cache import openvino_model

        quiet = self.config.progress == "quiet"
        return openvino_model(
            checkpoint, arch, announce=lambda: building_notice(_NAMES[arch], checkpoint, quiet)
        )

    def _load_now(self) -> NetworkRunner:
        self._runner = open_runner(self.config, self._cached, self._placement())
        return self._runner

    def _load(self) -> None:
        try:
            self._load_now()
        except BaseException as exc:  # said by ``runner()``, in the job's thread
            self._error = exc

    def _raise_error(self) -> None:
        if isinstance(self._error, InferenceError):  # a bad checkpoint, a failed compile
            raise JobError(naming_weights_env(str(self._error), self.config.inference)) from self._error
        if self._error is not None:
            raise self._error

    def runner(self) -> NetworkRunner:
        """The networks, once loaded (raises ``JobError`` with one sentence when they could not be)."""
        if self._thread is not None:
            self._thread.join()
        self._raise_error()
        assert self._runner is not None, "describe() first"
        self._taken = True
        return self._runner

    def close(self) -> None:
        """Wait for a load in flight and release networks no one took."""
        if self._thread is not None:
            self._thread.join()
        if self._runner is not None and not self._taken:
            self._runner.close()
