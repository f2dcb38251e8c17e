"""ROS1 bags cut short (power loss, ``.bag.active``): the complete prefix comes back, and the job goes on."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from rosbags.rosbag1 import Reader as Reader1

from common import status
from ingest import IngestError, open_drive
from ingest.cli import main
from testkit.bagmaker import ImageStream, imu_records, truncated_copy, tusimple_clip, write_ros1_bag

N = 40
MSG_HEADER_BYTES = 4 + 38 + 4  # header length, op/conn/time fields, data length: fixed by the format


@pytest.fixture(scope="module")
def clip(shared):
    return tusimple_clip(shared, size=(64, 36))


@pytest.fixture(scope="module", params=[None, "bz2", "lz4"])
def full_bag(request, clip, tmp_path_factory):
    """A finished bag with many small chunks: 40 camera frames, 2 topics, and IMU messages between."""
    frames = (clip * 2)[:N]
    cam = ImageStream("/top_right_camera/image_raw", frames, "bgr8")
    gray = ImageStream(
        "/top_left_camera/image_mono", frames[::2], "mono8", stamps_ns=[s + 7 for s in cam.stamps[::2]]
    )
    path = tmp_path_factory.mktemp("bags") / f"full_{request.param}.bag"
    write_ros1_bag(
        path,
        [cam, gray],
        compression=request.param,
        extra=imu_records(300, ros1=True),
        chunk_threshold=20_000,
    )
    with open_drive([path]) as drive:
        reference = list(drive.frames())
    sizes = {
        (s.topic, i): len(data) for s in (cam, gray) for i, (_, data) in enumerate(s.serialized(ros1=True))
    }
    return path, request.param, reference, _layout(path, sizes)


def _layout(path, sizes):
    """Per image message in file order: (topic, index, chunk data start, end, offset in chunk, size)."""
    out = []
    with Reader1(path) as reader:
        image_conns = {c.id: c.topic for c in reader.connections if "Image" in c.msgtype}
        entries = sorted(
            (e.chunk_pos, e.offset, e.time, cid) for cid in image_conns for e in reader.indexes[cid]
        )
        counters = dict.fromkeys(image_conns.values(), 0)
        for chunk_pos, offset, _, cid in entries:
            topic = image_conns[cid]
            chunk = reader.chunks[chunk_pos]
            start, end = chunk.datapos, chunk.datapos + chunk.datasize
            out.append((topic, counters[topic], start, end, offset, sizes[topic, counters[topic]]))
            counters[topic] += 1
    return out


def _cut_points(path, layout):
    size = path.stat().st_size
    first_chunk_end = layout[0][3]
    last_data_end = max(m[3] for m in layout)
    mid = layout[len(layout) // 2]
    return {
        "inside the first chunk": first_chunk_end - 50,
        "middle of a chunk": (mid[2] + mid[3]) // 2,
        "at the end of a chunk": mid[3],
        "before the index": last_data_end,
        "inside the index": (last_data_end + size) // 2,
    }


def _recovered(path, cut, tmp_path, name="cut.bag"):
    cut_path = truncated_copy(path, tmp_path / name, cut)
    with open_drive([cut_path]) as drive:
        frames = list(drive.frames())
        assert drive.count() == len(frames)
        return cut_path, drive, frames


@pytest.mark.parametrize(
    "where",
    [
        "inside the first chunk",
        "middle of a chunk",
        "at the end of a chunk",
        "before the index",
        "inside the index",
    ],
)
def test_a_cut_bag_gives_back_its_complete_prefix(full_bag, where, tmp_path):
    path, compression, reference, layout = full_bag
    cut = _cut_points(path, layout)[where]
    if compression and where == "inside the first chunk":  # nothing of it decompresses: nothing to read
        with pytest.raises(IngestError, match="no complete connection record"):
            _recovered(path, cut, tmp_path)
        return
    cut_path, drive, frames = _recovered(path, cut, tmp_path)
    assert drive.source_kind(str(cut_path)) == "ros1_recovered"
    assert all(f.ok for f in frames)
    # what comes back is exactly the start of the recording, pixels, stamps and all
    expected = reference[: len(frames)]
    assert [(f.topic, f.index, f.stamp_ns, f.log_time_ns) for f in frames] == [
        (f.topic, f.index, f.stamp_ns, f.log_time_ns) for f in expected
    ]
    for got, want in zip(frames, expected, strict=True):
        np.testing.assert_array_equal(got.image, want.image)
    # every message of a chunk that ends before the cut is there
    in_whole_chunks = sum(1 for m in layout if m[3] <= cut)
    assert len(frames) >= in_whole_chunks
    if compression is None:  # uncompressed: every message whose record ends before the cut
        complete = [m for m in layout if m[2] + m[4] + MSG_HEADER_BYTES + m[5] <= cut]
        assert len(frames) == len(complete)
    if where in ("before the index", "inside the index"):
        assert len(frames) == len(reference)
    (warning,) = drive.warnings
    assert (
        str(cut_path) in warning
        and f"recovered {drive.recovered[str(cut_path)]} complete messages" in warning
    )
    assert drive.recovered[str(cut_path)] >= len(frames)


def test_an_active_bag_as_rosbag_leaves_it(full_bag, tmp_path):
    """While recording, rosbag keeps index_pos 0 and the open chunk's length 0 until they are rewritten."""
    path, _, reference, layout = full_bag
    mid = layout[len(layout) // 2]
    data = bytearray(path.read_bytes()[: (mid[2] + mid[3]) // 2])
    pos = data.index(b"index_pos=") + len(b"index_pos=")
    data[pos : pos + 8] = bytes(8)
    chunk_start = _chunk_record_start(path, mid[2])
    (hlen,) = struct.unpack_from("<I", data, chunk_start)
    struct.pack_into("<I", data, chunk_start + 4 + hlen, 0)  # the data length, not yet written
    active = tmp_path / "drive_3.bag.active"
    active.write_bytes(bytes(data))
    with open_drive([active]) as drive:
        frames = list(drive.frames())
    assert drive.source_kind(str(active)) == "ros1_recovered"
    assert "not indexed" in drive.warnings[0]
    assert 0 < len(frames) < len(reference)
    assert len(frames) >= sum(1 for m in layout if m[3] <= mid[2])
    assert [(f.topic, f.index) for f in frames] == [(f.topic, f.index) for f in reference[: len(frames)]]


def _chunk_record_start(path, datapos):
    with Reader1(path) as reader:
        return next(info.pos for info in reader.chunk_infos if reader.chunks[info.pos].datapos == datapos)


def test_the_job_exits_0_and_says_how_many_were_recovered(full_bag, tmp_path, capsys):
    path, _, _, layout = full_bag
    cut = truncated_copy(path, tmp_path / "power_loss.bag", _cut_points(path, layout)["middle of a chunk"])
    assert main([str(cut), "--decode"]) == 0
    out = capsys.readouterr()
    assert "recovered" in out.err and str(cut) in out.err and "Traceback" not in out.err
    assert " ok" in out.out and "decode_error" not in out.out


def test_a_bag_cut_before_any_message_is_a_clear_error(full_bag, tmp_path):
    path, *_ = full_bag
    cut = truncated_copy(path, tmp_path / "early.bag", 200)
    with pytest.raises(IngestError, match="no complete connection record") as err:
        open_drive([cut])
    assert str(cut) in str(err.value)


def test_a_corrupt_chunk_in_an_indexed_bag_is_accounted_for(full_bag, tmp_path):
    """The index lists the messages a broken chunk held: they come out as read_error records, and
    reading goes on after them."""
    path, compression, reference, layout = full_bag
    mid = layout[len(layout) // 2]
    data = bytearray(path.read_bytes())
    # compressed: garble the compressed stream; uncompressed: garble a message record's header
    at = mid[2] + 20 if compression else mid[2] + mid[4]
    data[at : at + 380] = b"\xff" * 380
    broken = tmp_path / "broken.bag"
    broken.write_bytes(bytes(data))
    with open_drive([broken]) as drive:
        assert drive.source_kind(str(broken)) == "ros1"
        frames = list(drive.frames())
        assert len(frames) == drive.count() == len(reference)
    assert sorted((f.topic, f.index) for f in frames) == sorted((f.topic, f.index) for f in reference)
    bad = [f for f in frames if not f.ok]
    assert bad and all(f.status == status.READ_ERROR and f.image is None for f in bad)
    # exactly what the damage reached is lost: the chunk's messages, or the one garbled record
    lost = {(m[0], m[1]) for m in layout if m[2] == mid[2]} if compression else {(mid[0], mid[1])}
    assert {(f.topic, f.index) for f in bad} == lost
    assert all(f.ok for f in frames if (f.topic, f.index) not in lost)
    assert any("could not be read" in w for w in drive.warnings)


def test_messages_of_a_cut_lz4_chunk_are_recovered_block_by_block(shared, tmp_path):
    """LZ4 chunks stream in 64 KiB blocks: messages in the complete blocks of a cut chunk come back."""
    frames = tusimple_clip(shared, size=(160, 90)) * 4
    cam = ImageStream("/cam", frames, "bgr8")
    path = write_ros1_bag(tmp_path / "big.bag", cam, compression="lz4", chunk_threshold=1_500_000)
    sizes = {(cam.topic, i): len(data) for i, (_, data) in enumerate(cam.serialized(ros1=True))}
    layout = _layout(path, sizes)
    mid = layout[len(layout) // 2]
    cut = (mid[2] + mid[3]) // 2
    *_, got = _recovered(path, cut, tmp_path)
    whole = sum(1 for m in layout if m[3] <= cut)
    assert whole < len(got) < whole + sum(1 for m in layout if m[2] == mid[2])
    assert [f.index for f in got] == list(range(len(got)))
    for frame in got:
        np.testing.assert_array_equal(frame.image, frames[frame.index])
