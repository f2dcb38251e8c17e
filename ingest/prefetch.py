"""Batches decoded ahead in a background thread, through a bounded queue.

Decoding (OpenCV, zlib, bz2 release the GIL) then overlaps whatever the consumer does with the
previous batch, and memory stays bounded: at most ``depth`` batches wait in the queue, one is being
filled and one is with the consumer.
"""

from __future__ import annotations

import contextlib
import queue
import threading
from collections.abc import Callable, Iterable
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


class Prefetched(Generic[T]):
    """The batches of ``prefetch_batches``: an iterator whose thread decodes from the moment it is made
    (so a unit's first frames can be ready before its consumer is: the job's while its networks
    compile). ``close`` stops the thread; an iterator dropped unfinished is closed too."""

    def __init__(self, make_items: Callable[[], Iterable[T]], batch_size: int, depth: int) -> None:
        self._closed = True  # until its thread runs: nothing to stop
        self._producer: _Producer[T] = _Producer(make_items, batch_size, depth)
        self._producer.thread.start()
        self._closed = False

    def __iter__(self) -> Prefetched[T]:
        return self

    def __next__(self) -> list[T]:
        if self._closed:
            raise StopIteration
        item = self._producer.queue.get()
        if item is _DONE:
            self.close()
            raise StopIteration
        if isinstance(item, _Failure):
            self.close()
            raise item.error
        return item

    def close(self) -> None:
        """Stop the thread (it leaves the source closed) and wait for it."""
        if self._closed:
            return
        self._closed = True
        producer = self._producer
        producer.stop.set()
        if producer.thread is threading.current_thread():  # dropped by its own thread: it ends by itself
            return
        while producer.thread.is_alive():
            with contextlib.suppress(queue.Empty):
                producer.queue.get(timeout=0.05)
        producer.thread.join()

    def __del__(self) -> None:
        self.close()


def prefetch_batches(make_items: Callable[[], Iterable[T]], batch_size: int, depth: int) -> Prefetched[T]:
    """Lists of up to ``batch_size`` items of ``make_items()``, produced ahead by a thread that starts now.

    ``make_items`` is called in the thread, so the iterator it returns lives there alone. Errors in
    the thread are raised here; leaving the loop early (``close``, or dropping the iterator) stops the
    thread.
    """
    return Prefetched(make_items, batch_size, depth)
