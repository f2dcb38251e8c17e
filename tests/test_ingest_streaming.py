"""Streaming: decoding runs ahead of the consumer through a bounded queue, and memory stays flat."""

from __future__ import annotations

import threading
import time
import tracemalloc

import pytest

from ingest import IngestConfig, open_drive
from ingest.prefetch import prefetch_batches
from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag, write_ros2_bag


def _wait_for(condition, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)
    return condition()


def _counted(produced: list[int], n: int = 100):
    """Items 0..n-1, each noted in ``produced`` as the decode thread makes it."""

    def items():
        for i in range(n):
            produced.append(i)
            yield i

    return items


def _decode_threads():
    return [t for t in threading.enumerate() if t.name == "ingest-decode"]


def test_decoding_runs_ahead_but_no_further_than_the_queue():
    produced: list[int] = []
    batches = prefetch_batches(_counted(produced), batch_size=4, depth=2)
    first = next(batches)
    assert first == [0, 1, 2, 3]
    # while the consumer holds batch 0, the thread fills the queue (2) and the next batch (1)
    bound = 4 * (1 + 2 + 1)
    assert _wait_for(lambda: len(produced) >= bound), len(produced)
    time.sleep(0.2)
    assert len(produced) == bound
    rest = [x for b in batches for x in b]
    assert first + rest == list(range(100))
    assert _wait_for(lambda: not _decode_threads())


def test_decoding_starts_when_the_batches_are_made_and_a_dropped_iterator_stops_it():
    """Not at the first ``next``: a job's first unit decodes while its networks compile."""
    produced: list[int] = []
    batches = prefetch_batches(_counted(produced), batch_size=4, depth=2)
    assert _wait_for(lambda: len(produced) >= 4 * 3), len(produced)  # the queue (2) and one more filled
    assert next(batches) == [0, 1, 2, 3]
    del batches  # left unfinished: its thread stops
    assert _wait_for(lambda: not _decode_threads())


def test_leaving_early_stops_the_thread_and_errors_reach_the_consumer():
    def endless():
        i = 0
        while True:
            yield i
            i += 1

    batches = prefetch_batches(endless, batch_size=3, depth=2)
    assert next(batches) == [0, 1, 2]
    batches.close()
    assert _wait_for(lambda: not _decode_threads())

    def failing():
        yield from range(5)
        raise RuntimeError("disk gone")

    batches = prefetch_batches(failing, batch_size=2, depth=1)
    assert next(batches) == [0, 1]
    with pytest.raises(RuntimeError, match="disk gone"):
        list(batches)


WRITERS = {
    "ros1": lambda path, stream: write_ros1_bag(path.with_suffix(".bag"), stream),
    "ros1-lz4": lambda path, stream: write_ros1_bag(path.with_suffix(".bag"), stream, compression="lz4"),
    "ros2-mcap": lambda path, stream: write_ros2_bag(path, stream, storage="mcap"),
}


@pytest.fixture(scope="module")
def clip(shared):
    return tusimple_clip(shared, size=(64, 48))


def _streaming_peak(path):
    """Peak Python/numpy memory while every frame of the bag passes through ``batches``."""
    with open_drive([path], IngestConfig(prefetch_batches=2)) as drive:
        total = drive.count()
        tracemalloc.start()
        base = tracemalloc.get_traced_memory()[0]
        seen = 0
        for batch in drive.batches(batch_size=8):
            seen += len(batch)
        peak = tracemalloc.get_traced_memory()[1] - base
        tracemalloc.stop()
    assert seen == total
    return peak, total


@pytest.mark.parametrize("container", WRITERS)
def test_memory_does_not_grow_with_the_length_of_the_drive(container, clip, tmp_path):
    """600 frames (several chunks) and 3000 frames of 64x48 bgr8 (27 MB) peak at the same memory."""
    write = WRITERS[container]
    short_peak, short_n = _streaming_peak(write(tmp_path / "short", ImageStream("/cam", (clip * 30)[:600])))
    long_peak, long_n = _streaming_peak(write(tmp_path / "long", ImageStream("/cam", clip * 150)))
    assert (short_n, long_n) == (600, 3000)
    assert long_peak < 1.1 * short_peak + 256_000, (short_peak, long_peak)
    assert long_peak < 0.25 * long_n * clip[0].nbytes  # nowhere near holding the drive's frames
