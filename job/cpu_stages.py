"""The CPU stages after the networks (post-processing, fusion, PNG/JPEG encoding), in this process or in
worker processes.

``cpu_workers = 0`` (the default with the networks on the CPU, which keep every core busy): fusion on
the job's thread, encoding on the outputs' writer thread. ``cpu_workers = N``: both in a pool of N
worker processes (``concurrent.futures``, spawned, one OpenCV and one BLAS thread each, so the cores
are not oversubscribed), the network process only sending records and appending the encoded rows and
messages: what a GPU host needs, whose network leaves a few milliseconds of wall time per frame for
everything else. Frames come out in the order they went in.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import Executor, Future
from dataclasses import replace

from fusion import RoadAlgorithm
from fusion.config import FusionConfig
from job.frames import fuse_and_encode, fused_record
from job.result import JobError
from reports.config import ReportsConfig
from reports.encoding import EncodedFrame
from reports.records import FrameRecord

Finished = FrameRecord | EncodedFrame


def _one_thread_each() -> None:
    import cv2
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)
    threadpool_limits(1)


def _worker_pool(workers: int) -> Executor:
    import multiprocessing  # only for workers: none on the CPU by default
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(workers, multiprocessing.get_context("spawn"), initializer=_one_thread_each)


def check_picklable(algorithms: Sequence[RoadAlgorithm]) -> None:
    """Raise ``JobError`` (one sentence) for an algorithm that cannot be sent to a worker process."""
    import pickle

    for algorithm in algorithms:
        try:
            pickle.dumps(algorithm)
        except Exception as exc:  # a plug-in holding a lock, a file, a lambda: what pickle says of it
            why = f"{type(exc).__name__}: {exc}"
            raise JobError(
                f"the algorithm {algorithm.name!r} cannot go to the --cpu-workers processes: it "
                f"does not pickle ({why}); run without --cpu-workers"
            ) from None


class CpuStages:
    """``submit(record)``, then ``ready()``: the finished frames, in order, as they are done."""

    def __init__(
        self,
        algorithms: Sequence[RoadAlgorithm],
        fusion: FusionConfig,
        reports: ReportsConfig,
        workers: int = 0,
    ) -> None:
        self.algorithms, self.fusion, self.reports = list(algorithms), fusion, reports
        self.workers = workers
        self._need_pixels = any("image" in a.needs for a in self.algorithms)
        self._done: deque[Finished] = deque()
        self._futures: deque[Future[EncodedFrame]] = deque()
        if workers:
            check_picklable(self.algorithms)
        self._pool = _worker_pool(workers) if workers else None

    def submit(self, record: FrameRecord) -> None:
        if self._pool is None:
            self._done.append(fused_record(record, self.algorithms, self.fusion))
            return
        if record.jpeg is not None and not self._need_pixels:
            record = replace(record, image=None)  # its JPEG stands for it: 30x less to send
        work = (fuse_and_encode, record, self.algorithms, self.fusion, self.reports)
        self._futures.append(self._pool.submit(*work))

    def ready(self, wait: bool = False) -> Iterator[Finished]:
        """The frames finished so far, in order (all of them with ``wait``); a bounded number stays in
        flight, so that memory does not grow with a slow writer."""
        while self._done:
            yield self._done.popleft()
        while self._futures and (wait or self._futures[0].done() or len(self._futures) > 4 * self.workers):
            yield self._futures.popleft().result()

    def close(self) -> None:
        if self._pool is not None:
            for future in self._futures:
                future.cancel()
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
