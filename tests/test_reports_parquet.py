"""frames.parquet: written in row groups from records built on the real frames and real network outputs,
read back with pyarrow and DuckDB; the stored masks decode to exactly what was written."""

from __future__ import annotations

import cv2
import duckdb
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from reports.config import ReportsConfig
from reports.errors import OutputReadError, ReportsError
from reports.image_codec import confidence_to_u8, decode_image, encode_png
from reports.parquet_reader import iter_masks, open_frames, read_scalars
from reports.parquet_schema import FRAMES_SCHEMA
from reports.parquet_writer import ParquetFramesWriter
from testkit.recordmaker import CLIP_EXPECTED, HOSTILE_TOPIC, clip_drive

# The required columns of issue 5's table, with their types.
REQUIRED = {
    "source": pa.string(),
    "topic": pa.string(),
    "frame_index": pa.int64(),
    "stamp_ns": pa.int64(),
    "log_time_ns": pa.int64(),
    "width": pa.int32(),
    "height": pa.int32(),
    "file": pa.string(),
    "status": pa.string(),
    "error": pa.string(),
    "enet_road_png": pa.binary(),
    "lanenet_binary_png": pa.binary(),
    "lanenet_instances_png": pa.binary(),
    "confidence_png": pa.binary(),
    "enet_regions": pa.int32(),
    "lanenet_lines": pa.int32(),
    "lanenet_lanes": pa.int32(),
}
ROW_GROUP = 8


@pytest.fixture(scope="module")
def drive(shared):
    return clip_drive(shared)


@pytest.fixture(scope="module")
def written(drive, tmp_path_factory):
    path = tmp_path_factory.mktemp("parquet") / "frames.parquet"
    with ParquetFramesWriter(path, ReportsConfig(row_group_rows=ROW_GROUP)) as writer:
        for rec in drive:
            writer.write(rec)
    return path


def test_schema_has_the_required_columns_and_types(written):
    schema = pq.read_schema(written)
    for name, kind in REQUIRED.items():
        assert schema.field(name).type == kind, name
    for name in ("region_source", "region_solidity", "region_weight"):
        assert pa.types.is_list(schema.field(name).type)
    assert schema.remove_metadata().equals(FRAMES_SCHEMA.remove_metadata())
    # 2: the warm_up column; 3: source_bytes; 4: ego_lane, line fits, tracks and the temporal map;
    # 5: regions per algorithm and the algorithms' agreement; 6: lanes_held; 7: file (issue 39)
    assert schema.metadata[b"roadconf.schema_version"] == b"7"


def test_one_row_per_record_in_order_and_in_row_groups(written, drive):
    pf = pq.ParquetFile(written)
    assert pf.metadata.num_rows == len(drive) == 23
    assert pf.metadata.num_row_groups == -(-len(drive) // ROW_GROUP)
    assert [pf.metadata.row_group(i).num_rows for i in range(pf.metadata.num_row_groups)] == [8, 8, 7]
    table = read_scalars(written)
    assert table.column("frame_index").to_pylist() == [r.index for r in drive]
    assert table.column("topic").to_pylist() == [r.topic for r in drive]
    assert table.column("stamp_ns").to_pylist() == [r.stamp_ns for r in drive]
    assert table.column("lanenet_lanes").to_pylist() == [r.lanenet_lanes if r.ok else None for r in drive]
    assert table.column("region_solidity").to_pylist()[0] == list(drive[0].region_solidity)
    assert table.column("t_enet_ms").to_pylist()[0] == drive[0].timings_ms["enet"]


def test_failed_rows_have_their_error_and_null_results(written, drive):
    table = read_scalars(written).to_pylist()
    failed = [(row, rec) for row, rec in zip(table, drive, strict=True) if not rec.ok]
    assert [row["status"] for row, _ in failed] == ["decode_error", "bad_jpeg"]
    for row, rec in failed:
        assert row["error"] == rec.error
        assert row["enet_regions"] is None and row["region_source"] is None and row["has_map"] is None
        assert row["t_decode_ms"] == 0.7 and row["t_enet_ms"] is None


def test_duckdb_reads_and_queries_the_file(written, drive):
    path = str(written).replace("'", "''")
    rel = duckdb.sql(f"select * from '{path}'")
    types = dict(zip(rel.columns, (str(t) for t in rel.types), strict=True))
    assert types["frame_index"] == "BIGINT" and types["width"] == "INTEGER"
    assert types["confidence_png"] == "BLOB" and types["region_weight"] == "DOUBLE[]"
    by_status = dict(duckdb.sql(f"select status, count(*) from '{path}' group by status").fetchall())
    assert by_status == {"ok": 21, "decode_error": 1, "bad_jpeg": 1}
    query = "select count(*), sum(lanenet_lanes), count(*) filter (where has_map) from '{}' where status='ok'"
    [(n, lanes, maps)] = duckdb.sql(query.format(path)).fetchall()
    assert n == 21
    assert lanes == sum(r.lanenet_lanes for r in drive if r.ok)
    assert maps == sum(r.has_map for r in drive if r.ok) == 20
    [(hostile,)] = duckdb.sql(f"select topic from '{path}' where topic like '/cam2/%'").fetchall()
    assert hostile == HOSTILE_TOPIC
    [(png,)] = duckdb.sql(
        f"select enet_road_png from '{path}' where frame_index = 3 and topic not like '/cam2/%'"
    ).fetchall()
    assert png[24] == 1  # a 1-bit PNG: its IHDR bit depth
    assert np.array_equal(decode_image(png) != 0, drive[3].enet_road)


def test_stored_masks_decode_exactly(written, drive):
    stored = list(iter_masks(written, batch_rows=5))
    assert len(stored) == len(drive)
    for got, rec in zip(stored, drive, strict=True):
        assert (got.source, got.topic, got.index, got.status) == (
            rec.source,
            rec.topic,
            rec.index,
            rec.status,
        )
        if not rec.ok:
            assert got.enet_road is None and got.confidence_u8 is None
            continue
        assert got.enet_road.dtype == bool and np.array_equal(got.enet_road, rec.enet_road)
        assert np.array_equal(got.lanenet_binary, rec.lanenet_binary)
        assert np.array_equal(got.lanenet_instances, rec.lanenet_instances)
        assert np.array_equal(got.confidence_u8, confidence_to_u8(rec.confidence))
        assert np.abs(got.confidence - rec.confidence).max() <= 0.5 / 255 + 1e-6


def test_stored_masks_match_the_expected_network_outputs(written, shared):
    """The masks in the Parquet are the real ones in models/expected, bit for bit."""
    base = shared / "models" / "expected"
    trainids = cv2.imread(str(base / f"{CLIP_EXPECTED}.enet_1024x512_trainids.png"), cv2.IMREAD_UNCHANGED)
    binary = cv2.imread(str(base / f"{CLIP_EXPECTED}.lanenet_512x256_binary.png"), cv2.IMREAD_UNCHANGED)
    instances = cv2.imread(str(base / f"{CLIP_EXPECTED}.lanenet_512x256_instances.png"), cv2.IMREAD_UNCHANGED)
    first = next(iter_masks(written))
    assert first.enet_road.shape == (512, 1024) and first.lanenet_binary.shape == (256, 512)
    assert np.array_equal(first.enet_road, trainids == 0)
    assert np.array_equal(first.lanenet_binary, binary)
    # Rows 0-49 are cleared before clustering; expected/ was made after that clearing too.
    assert np.array_equal(first.lanenet_instances, instances)


def test_file_appears_under_its_name_only_when_closed(tmp_path, drive):
    path = tmp_path / "out" / "frames.parquet"
    writer = ParquetFramesWriter(path, ReportsConfig(row_group_rows=4))
    for rec in drive[:5]:
        writer.write(rec)
    assert not path.exists() and writer.partial_path.exists()
    assert writer.rows_written == 4  # one row group is on disk; one row is buffered
    writer.close()
    assert path.exists() and not writer.partial_path.exists()
    assert pq.ParquetFile(path).metadata.num_rows == 5


def test_an_error_inside_with_leaves_a_readable_partial_file(tmp_path, drive):
    path = tmp_path / "frames.parquet"
    with pytest.raises(RuntimeError), ParquetFramesWriter(path) as writer:
        for rec in drive[:3]:
            writer.write(rec)
        raise RuntimeError("the pipeline died")
    assert not path.exists()
    assert pq.ParquetFile(writer.partial_path).metadata.num_rows == 3
    with pytest.raises(ReportsError, match="already closed"):
        writer.write(drive[0])


def test_unreadable_files_are_reported_in_one_sentence(tmp_path):
    with pytest.raises(OutputReadError, match="does not exist"):
        open_frames(tmp_path / "missing.parquet")
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"not parquet at all")
    with pytest.raises(OutputReadError, match="not a readable Parquet"):
        open_frames(junk)
    other = tmp_path / "other.parquet"
    pq.write_table(pa.table({"x": [1, 2]}), other)
    with pytest.raises(OutputReadError, match="schema version"):
        read_scalars(other)


def test_writing_into_an_unwritable_place_is_one_sentence(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ReportsError, match="cannot write"):
        ParquetFramesWriter(blocker / "frames.parquet")


@settings(max_examples=40, deadline=None)
@given(hnp.arrays(np.uint8, hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=40)))
def test_png_round_trip_is_exact_for_any_uint8_mask(mask):
    assert np.array_equal(decode_image(encode_png(mask)), mask)


@settings(max_examples=40, deadline=None)
@given(hnp.arrays(np.float32, (6, 9), elements=st.floats(0, 1, width=32)))
def test_confidence_quantisation_is_round_255c(conf):
    u8 = confidence_to_u8(conf)
    assert np.array_equal(u8, np.rint(conf.astype(np.float64) * 255).astype(np.uint8))
