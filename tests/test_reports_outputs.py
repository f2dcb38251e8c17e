"""DriveOutputs: the writer thread gives the same files as writing in line, and its errors surface."""

from __future__ import annotations

import errno

import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

from reports.errors import ReportsError
from reports.mcap_writer import McapAnnotatedWriter
from reports.outputs import ANNOTATED_MCAP, FRAMES_PARQUET, DriveOutputs
from testkit.recordmaker import clip_drive


@pytest.fixture(scope="module")
def drive(shared):
    return clip_drive(shared)[:10]


def _messages(path):
    with open(path, "rb") as f:
        return [(c.topic, m.sequence, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]


def test_background_and_inline_writing_give_the_same_outputs(tmp_path, drive):
    paths = {}
    for background in (True, False):
        out = tmp_path / f"bg{background}"
        with DriveOutputs(out, background=background, queue_size=2) as outputs:
            for rec in drive:
                outputs.write(rec)
        paths[background] = out
        assert outputs.status_counts == {"ok": 9, "decode_error": 1}
        assert sorted(p.name for p in out.iterdir()) == [ANNOTATED_MCAP, FRAMES_PARQUET]
    bg, inline = (pq.read_table(paths[b] / FRAMES_PARQUET) for b in (True, False))
    assert bg.equals(inline) and bg.num_rows == len(drive)
    assert _messages(paths[True] / ANNOTATED_MCAP) == _messages(paths[False] / ANNOTATED_MCAP)


def test_an_error_on_the_writer_thread_surfaces_as_one_sentence(tmp_path, drive, monkeypatch):
    calls = {"n": 0}
    real_write = McapAnnotatedWriter.write_messages

    def disk_fills_up(self, messages):  # the third frame hits a full disk
        calls["n"] += 1
        if calls["n"] == 3:
            raise ReportsError(f"cannot write {self.partial_path}: {errno.errorcode[errno.ENOSPC]}")
        real_write(self, messages)

    monkeypatch.setattr(McapAnnotatedWriter, "write_messages", disk_fills_up)
    outputs = DriveOutputs(tmp_path, background=True)
    with pytest.raises(ReportsError, match="ENOSPC"):
        for rec in drive:
            outputs.write(rec)
        outputs.close()
    with pytest.raises(ReportsError, match="ENOSPC"):  # and it stays failed: no frame is silently dropped
        outputs.write(drive[-1])
    assert calls["n"] == 3
    outputs.abort()
    assert not (tmp_path / FRAMES_PARQUET).exists()  # neither file takes its final name
    assert (tmp_path / (FRAMES_PARQUET + ".partial")).exists()
    assert (tmp_path / (ANNOTATED_MCAP + ".partial")).exists()
    good = DriveOutputs(tmp_path / "other", background=False)
    good.close()
    with pytest.raises(ReportsError, match="already closed"):
        good.write(drive[0])
