"""annotated.mcap: written from records on the real frames, read back with the Python ``mcap`` reader (and
the protobufs decoded both with the generated classes and from the file's own descriptors) and with
Foxglove's TypeScript reader ``@mcap/core`` under Node."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from reports.config import ReportsConfig
from reports.errors import ReportsError
from reports.image_codec import colorize_confidence, confidence_to_u8
from reports.mcap_messages import STATS_JSON_SCHEMA, frame_id_for, message_time_ns
from reports.mcap_writer import McapAnnotatedWriter
from reports.records import FrameRecord
from testkit.recordmaker import HOSTILE_TOPIC, clip_drive
from tests.externals import read_mcap_with_node

TOPIC = "/camera/front/image_raw"
EXPECTED_SCHEMAS = {
    "/image": ("foxglove.CompressedImage", "protobuf", "protobuf"),
    "/confidence": ("foxglove.CompressedImage", "protobuf", "protobuf"),
    "/annotations": ("foxglove.ImageAnnotations", "protobuf", "protobuf"),
    "/confidence/annotations": ("foxglove.ImageAnnotations", "protobuf", "protobuf"),
    "/stats": ("roadconf.FrameStats", "jsonschema", "json"),
}


@pytest.fixture(scope="module")
def drive(shared):
    return clip_drive(shared, topic=TOPIC)


def _write(path: Path, records, **config) -> Path:
    with McapAnnotatedWriter(path, ReportsConfig(**config)) as writer:
        for rec in records:
            writer.write(rec)
    return path


@pytest.fixture(scope="module")
def mcap_file(drive, tmp_path_factory):
    # A small chunk size so the drive spans several chunks, as a long one does.
    return _write(tmp_path_factory.mktemp("mcap") / "annotated.mcap", drive, mcap_chunk_bytes=256 * 1024)


def _read_all(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(schema, channel, message) for schema, channel, message in reader.iter_messages()]
    return summary, messages


def _expected_counts(drive) -> Counter:
    counts: Counter = Counter()
    for rec in drive:
        counts[rec.topic + "/stats"] += 1
        if rec.image is not None:
            counts[rec.topic + "/image"] += 1
            counts[rec.topic + "/annotations"] += 1
        if rec.confidence is not None:
            counts[rec.topic + "/confidence"] += 1
            counts[rec.topic + "/confidence/annotations"] += 1
    return counts


def test_schemas_channels_and_one_message_per_frame_and_topic(mcap_file, drive):
    summary, messages = _read_all(mcap_file)
    assert len(summary.chunk_indexes) > 1
    assert {c.compression for c in summary.chunk_indexes} == {"lz4"}
    for channel in summary.channels.values():
        base = TOPIC if channel.topic.startswith(TOPIC) else HOSTILE_TOPIC
        schema = summary.schemas[channel.schema_id]
        assert (schema.name, schema.encoding, channel.message_encoding) == EXPECTED_SCHEMAS[
            channel.topic[len(base) :]
        ]
    counts = Counter(channel.topic for _, channel, _ in messages)
    assert counts == _expected_counts(drive)
    assert counts[TOPIC + "/stats"] == 22 and counts[TOPIC + "/image"] == 20
    # Exactly one message per (topic, frame): the sequence is the frame index, the time its stamp.
    by_frame = Counter(
        (channel.topic, message.sequence, message.log_time) for _, channel, message in messages
    )
    assert set(by_frame.values()) == {1}
    for rec in drive:
        assert (rec.topic + "/stats", rec.index, rec.stamp_ns) in by_frame
    assert all(m.publish_time == m.log_time for _, _, m in messages)


def test_images_confidence_and_annotations_match_the_records(mcap_file, drive):
    _, messages = _read_all(mcap_file)
    found = {(c.topic, m.sequence): m.data for _, c, m in messages}
    for rec in drive:
        if rec.image is None:
            assert (rec.topic + "/image", rec.index) not in found
            continue
        image = CompressedImage.FromString(found[(rec.topic + "/image", rec.index)])
        assert image.format == "jpeg" and image.frame_id == frame_id_for(rec.topic)
        assert image.timestamp.ToNanoseconds() == rec.stamp_ns
        decoded = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_COLOR)
        assert decoded.shape == rec.image.shape
        assert cv2.PSNR(decoded, rec.image) > 30

        conf = CompressedImage.FromString(found[(rec.topic + "/confidence", rec.index)])
        assert conf.format == "png"
        picture = cv2.imdecode(np.frombuffer(conf.data, np.uint8), cv2.IMREAD_COLOR)
        assert np.array_equal(picture, colorize_confidence(confidence_to_u8(rec.confidence)))
        assert not picture[rec.confidence == 0].any()

        ann = ImageAnnotations.FromString(found[(rec.topic + "/annotations", rec.index)])
        loops = [p for p in ann.points if p.type == PointsAnnotation.LINE_LOOP]
        strips = [p for p in ann.points if p.type == PointsAnnotation.LINE_STRIP]
        road_outlines, lane_polygons = rec.outlines["enet"], rec.outlines["lanenet"]
        lane_lines = rec.lines["lanenet"]
        assert len(loops) == len(road_outlines) + len(lane_polygons)
        assert len(strips) == len(lane_lines) == rec.lanenet_lines
        expected = [*road_outlines, *lane_polygons]
        for got, want in zip([*loops, *strips], [*expected, *lane_lines], strict=True):
            pts = np.array([[p.x, p.y] for p in got.points])
            assert np.array_equal(pts, want)
            assert got.timestamp.ToNanoseconds() == rec.stamp_ns
        (text,) = ann.texts
        assert f"ENet {rec.enet_regions} region(s)" in text.text
        assert f"{rec.lanenet_lanes} lane(s)" in text.text


def _check_json(value, schema) -> None:
    """The subset of JSON schema used by STATS_JSON_SCHEMA: type (lists), properties, required, items."""
    kinds = schema.get("type")
    if kinds is not None:
        kinds = kinds if isinstance(kinds, list) else [kinds]
        python = {
            "object": dict,
            "array": list,
            "string": str,
            "integer": int,
            "number": (int, float),
            "boolean": bool,
            "null": type(None),
        }
        assert any(
            isinstance(value, python[k]) and not (k in ("integer", "number") and isinstance(value, bool))
            for k in kinds
        ), (value, kinds)
    if "enum" in schema:
        assert value in schema["enum"]
    if isinstance(value, dict):
        for key in schema.get("required", []):
            assert key in value, key
        for key, sub in schema.get("properties", {}).items():
            if key in value:
                _check_json(value[key], sub)
        assert set(value) <= set(schema.get("properties", value)), set(value) - set(schema["properties"])
    if isinstance(value, list) and "items" in schema:
        for item in value:
            _check_json(item, schema["items"])


def test_stats_are_strict_json_following_their_schema(mcap_file, drive):
    summary, messages = _read_all(mcap_file)
    stats_schema = next(s for s in summary.schemas.values() if s.name == "roadconf.FrameStats")
    assert json.loads(stats_schema.data) == STATS_JSON_SCHEMA
    stats = {
        (c.topic[: -len("/stats")], m.sequence): json.loads(m.data)
        for _, c, m in messages
        if c.topic.endswith("/stats")
    }
    for rec in drive:
        obj = stats[(rec.topic, rec.index)]
        _check_json(obj, STATS_JSON_SCHEMA)
        assert obj["status"] == rec.status and obj["error"] == rec.error
        assert obj["stamp"] == {"sec": rec.stamp_ns // 10**9, "nsec": rec.stamp_ns % 10**9}
        if rec.ok:
            assert [r["source"] for r in obj["regions"]] == list(rec.region_source)
            assert [r["weight"] for r in obj["regions"]] == list(rec.region_weight)
            assert obj["lanenet_lanes"] == rec.lanenet_lanes and obj["has_map"] == rec.has_map
        else:
            assert obj["regions"] is None and obj["lanenet_lanes"] is None


def test_each_protobuf_schema_is_a_self_contained_descriptor_set(mcap_file):
    """Decode every protobuf message from the descriptors stored in the file, as Foxglove does."""
    _, messages = _read_all(mcap_file)
    classes = {}
    for schema, _channel, message in messages:
        if schema.encoding != "protobuf":
            continue
        if schema.id not in classes:
            fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
            pool = descriptor_pool.DescriptorPool()
            for file in fds.file:  # dependencies must come before the files that import them
                pool.Add(file)
            classes[schema.id] = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
        decoded = classes[schema.id].FromString(message.data)
        generated = {
            "foxglove.CompressedImage": CompressedImage,
            "foxglove.ImageAnnotations": ImageAnnotations,
        }
        assert decoded.ListFields()
        assert (
            decoded.SerializeToString() == generated[schema.name].FromString(message.data).SerializeToString()
        )
    assert len(classes) == 2


def test_zstd_and_stamp_zero_falls_back_to_record_time(tmp_path, drive):
    zero = FrameRecord(
        source="duck.bag",
        topic="/gym/observations",
        index=0,
        stamp_ns=0,
        log_time_ns=1_700_000_000_123_456_789,
        width=drive[0].width,
        height=drive[0].height,
        image=drive[0].image,
    )
    assert message_time_ns(zero.stamp_ns, zero.log_time_ns) == zero.log_time_ns
    path = _write(tmp_path / "z.mcap", [zero, *drive[:3]], mcap_compression="zstd")
    summary, messages = _read_all(path)
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    times = {c.topic: m.log_time for _, c, m in messages if c.topic.startswith("/gym")}
    kinds = ("image", "annotations", "stats")
    assert times == {f"/gym/observations/{kind}": zero.log_time_ns for kind in kinds}


def test_partial_until_closed_and_errors_are_one_sentence(tmp_path, drive):
    path = tmp_path / "a.mcap"
    writer = McapAnnotatedWriter(path)
    writer.write(drive[0])
    assert not path.exists() and writer.partial_path.exists()
    writer.abort()
    _, messages = _read_all(writer.partial_path)
    assert len(messages) == 5  # image, confidence, annotations on each, stats
    with pytest.raises(ReportsError, match="already closed"):
        writer.write(drive[0])
    (tmp_path / "f").write_text("x")
    with pytest.raises(ReportsError, match="cannot write"):
        McapAnnotatedWriter(tmp_path / "f" / "a.mcap")


def test_a_writer_left_over_with_the_partial_open_never_writes_into_its_successor(tmp_path, drive):
    # A fleet's merge made again on another worker while the old one still runs: both on one path.
    path = tmp_path / "a.mcap"
    old = McapAnnotatedWriter(path, ReportsConfig(mcap_chunk_bytes=1024))
    old.write(drive[0])
    new = McapAnnotatedWriter(path, ReportsConfig(mcap_chunk_bytes=1024))
    for rec in drive[:3]:
        new.write(rec)
    for rec in drive[:6]:  # the old one goes on writing, then finishes its own (unlinked) file
        old.write(rec)
    old.abort()
    new.close()
    summary, messages = _read_all(path)
    assert summary.statistics.message_count == len(messages) == 3 * 5
    assert not old.partial_path.exists()  # the old writer's file went with its last handle


def test_frame_ids_are_sanitised():
    assert frame_id_for("/camera/front/image_raw") == "camera/front/image_raw"
    assert frame_id_for(HOSTILE_TOPIC).isascii()
    assert set(frame_id_for('/a b/<"x">')) <= set("abcdefghijklmnopqrstuvwxyz_/")


def test_foxglove_typescript_reader_reads_the_file(mcap_file, drive):
    run = read_mcap_with_node(mcap_file)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["compressions"] == ["lz4"] and out["streamDone"] is True
    expected = _expected_counts(drive)
    assert {t: c["indexedCount"] for t, c in out["channels"].items()} == dict(expected)
    assert {t: c["streamCount"] for t, c in out["channels"].items()} == dict(expected)
    assert out["statisticsMessageCount"] == sum(expected.values())
    for topic, channel in out["channels"].items():
        base = TOPIC if topic.startswith(TOPIC) else HOSTILE_TOPIC
        want = EXPECTED_SCHEMAS[topic[len(base) :]]
        assert (channel["schemaName"], channel["schemaEncoding"], channel["messageEncoding"]) == want
    records = {(r.topic, r.index): r for r in drive}
    for msg in out["channels"][TOPIC + "/annotations"]["messages"]:
        rec = records[(TOPIC, msg["sequence"])]
        assert msg["logTime"] == str(rec.stamp_ns)
        loops = [p["n"] for p in msg["points"] if p["type"] == "LINE_LOOP"]
        strips = [p["n"] for p in msg["points"] if p["type"] == "LINE_STRIP"]
        assert loops == [len(p) for p in (*rec.outlines["enet"], *rec.outlines["lanenet"])]
        assert strips == [len(p) for p in rec.lines["lanenet"]]
    images = out["channels"][TOPIC + "/image"]["messages"]
    assert all(m["format"] == "jpeg" and m["bytes"] > 10_000 for m in images)
    stats = out["channels"][TOPIC + "/stats"]["messages"]
    assert [s["frame_index"] for s in stats] == [r.index for r in drive if r.topic == TOPIC]


def test_the_confidence_map_has_its_annotations_in_its_own_pixels(mcap_file, drive):
    _, messages = _read_all(mcap_file)
    found = {(c.topic, m.sequence): m.data for _, c, m in messages}
    rec = next(r for r in drive if r.confidence is not None and r.outlines["enet"])
    on_image = ImageAnnotations.FromString(found[(rec.topic + "/annotations", rec.index)])
    on_map = ImageAnnotations.FromString(found[(rec.topic + "/confidence/annotations", rec.index)])
    height, width = rec.confidence.shape
    assert len(on_map.points) == len(on_image.points)
    for big, small in zip(on_image.points, on_map.points, strict=True):
        xy = np.array([(p.x, p.y) for p in big.points])
        expected = (xy + 0.5) * (width / rec.width, height / rec.height) - 0.5
        np.testing.assert_allclose([(p.x, p.y) for p in small.points], expected, atol=1e-3)
