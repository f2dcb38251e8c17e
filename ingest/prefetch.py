"""Batches decoded ahead in a background thread, through a bounded queue.

Decoding (OpenCV, zlib, bz2 release the GIL) then overlaps whatever the consumer does with the
previous batch, and memory stays bounded: at most ``depth`` batches wait in the queue, one is being
filled and one is with the consumer.
"""

from __future__ import annotations

import contextlib
import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Generic, TypeVar

T = TypeVar("T")

_DONE = object()


class _Failure:
    def __init__(self, error: BaseException) -> None:
        self.error = error


class _Producer(Generic[T]):
    def __init__(self, make_items: Callable[[], Iterable[T]], batch_size: int, depth: int) -> None:
        self.queue: queue.Queue = queue.Queue(maxsize=depth)
        self.stop = threading.Event()
        self._make_items = make_items
        self._batch_size = batch_size
        self.thread = threading.Thread(target=self._run, name="ingest-decode", daemon=True)

    def _put(self, item: object) -> bool:
        while not self.stop.is_set():
            try:
                self.queue.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def _run(self) -> None:
        items = None
        try:
            items = iter(self._make_items())
            batch: list[T] = []
            for item in items:
                batch.append(item)
                if len(batch) == self._batch_size:
                    if not self._put(batch):
                        return
                    batch = []
            if batch and not self._put(batch):
                return
            self._put(_DONE)
        except BaseException as err:
            self._put(_Failure(err))
        finally:
            close = getattr(items, "close", None)
            if close is not None:
                close()


def prefetch_batches(make_items: Callable[[], Iterable[T]], batch_size: int, depth: int) -> Iterator[list[T]]:
    """Lists of up to ``batch_size`` items of ``make_items()``, produced ahead by a thread.

    ``make_items`` is called in the thread, so the iterator it returns lives there alone. Errors in
    the thread are raised here; leaving the loop early stops the thread.
    """
    producer = _Producer(make_items, batch_size, depth)
    producer.thread.start()
    try:
        while True:
            item = producer.queue.get()
            if item is _DONE:
                return
            if isinstance(item, _Failure):
                raise item.error
            yield item
    finally:
        producer.stop.set()
        while producer.thread.is_alive():
            with contextlib.suppress(queue.Empty):
                producer.queue.get(timeout=0.05)
        producer.thread.join()
