"""report.html: built from frames.parquet, run.json and annotated.mcap of a drive made from real frames;
its numbers, its escaping of hostile topic names, and how it renders in headless Chromium."""

from __future__ import annotations

import base64
import shutil
from datetime import UTC, datetime, timedelta
from html.parser import HTMLParser

import cv2
import numpy as np
import pytest

from reports.config import ReportsConfig
from reports.errors import OutputReadError
from reports.outputs import DriveOutputs
from reports.parquet_reader import read_scalars
from reports.report import build_report
from reports.report_data import choose_samples, summarise
from reports.run_json import build_run_info, count_by_status, write_run_json
from testkit.recordmaker import HOSTILE_TOPIC, clip_drive
from tests.externals import run_chromium

SECTIONS = ("summary", "failures", "regions", "lanes", "tracks", "timing", "samples", "run")


class _Page(HTMLParser):
    """Section ids, images (src, alt, data-file) and visible text of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.sections: list[str] = []
        self.images: list[dict[str, str]] = []
        self.text: list[str] = []
        self.attrs: list[dict[str, str]] = []

    def handle_starttag(self, tag, attrs):
        d = {k: v or "" for k, v in attrs}
        self.attrs.append(d)
        if tag == "section":
            self.sections.append(d.get("id", ""))
        if tag == "img":
            self.images.append(d)

    def handle_data(self, data):
        self.text.append(data)


def _parse(html: str) -> _Page:
    page = _Page()
    page.feed(html)
    return page


@pytest.fixture(scope="module")
def drive(shared):
    return clip_drive(shared)


@pytest.fixture(scope="module")
def out_dir(drive, shared, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    start = datetime.now(UTC)
    with DriveOutputs(out) as outputs:  # on the writer thread, as the pipeline uses it
        for rec in drive:
            outputs.write(rec)
    bag = shared / "bags" / "duckietown_compressed.bag"
    info = build_run_info(
        inputs=[{"path": str(bag), "kind": "file", "size_bytes": bag.stat().st_size, "files": 1}],
        topics=sorted({r.topic for r in drive}),
        settings={"reports": ReportsConfig()},
        checkpoints={"enet": {"path": "enet_cityscapes.pth", "sha256": "c55888c1"}},
        libraries={"python": "3.11"},
        device="cpu",
        started=start,
        finished=start + timedelta(seconds=12),
        status_counts=count_by_status(r.status for r in drive),
    )
    write_run_json(out / "run.json", info)
    build_report(out)
    return out


def test_report_files_and_self_contained_page(out_dir):
    html = (out_dir / "report.html").read_text(encoding="utf-8")
    page = _parse(html)
    assert page.sections == list(SECTIONS)
    files = {img["data-file"]: img["src"] for img in page.images}
    assert {"report_regions.png", "report_lanes.png", "report_timing.png"} <= set(files)
    samples = sorted(f for f in files if f.startswith("report_sample_"))
    assert len(samples) == ReportsConfig().sample_frames
    for name, src in files.items():
        on_disk = (out_dir / name).read_bytes()  # written beside the page ...
        header, payload = src.split(",", 1)  # ... and embedded in it
        assert header in ("data:image/png;base64", "data:image/jpeg;base64")
        assert base64.b64decode(payload) == on_disk
        picture = cv2.imdecode(np.frombuffer(on_disk, np.uint8), cv2.IMREAD_COLOR)
        assert picture is not None and picture.shape[1] >= 300 and picture.std() > 10, name
    assert "http://" not in html.replace("http://json-schema.org", "") and "https://" not in html


def test_report_numbers(out_dir, drive):
    page = _parse((out_dir / "report.html").read_text(encoding="utf-8"))
    text = " ".join(t.strip() for t in page.text if t.strip())
    ok = [r for r in drive if r.ok]
    assert "23 frames read" in text and "21 processed" in text and "2 failed" in text
    share = 100 * sum(r.has_map for r in ok) / len(ok)
    assert f"{share:.1f} % with a confidence map" in text
    assert "decode_error 1" in text and "bad_jpeg 1" in text
    assert "sensor_msgs/Image claims 640×480 rgb8 but carries 30 bytes" in text
    classes = [sum(r.lanenet_lanes == k for r in ok) for k in range(4)] + [
        sum(r.lanenet_lanes > 3 for r in ok)
    ]
    assert "lanes 0 1 2 3 >3 share " + " ".join(f"{100 * c / len(ok):.1f} %" for c in classes) in text
    assert "no map" in text and "over lane limit" in text  # the worst frames are tagged


def test_hostile_topic_names_are_escaped(out_dir):
    html = (out_dir / "report.html").read_text(encoding="utf-8")
    assert "<script>alert" not in html
    assert html.count("<script>") == 1  # only the page's own image-size marker
    assert "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt;&amp;amp;$\\alpha$" in html
    page = _parse(html)
    assert HOSTILE_TOPIC in " ".join(page.text)


def test_summary_and_sample_choice_from_the_parquet(out_dir, drive):
    table = read_scalars(out_dir / "frames.parquet")
    summary = summarise(table)
    ok = [r for r in drive if r.ok]
    assert (summary.frames_read, summary.frames_ok, summary.frames_failed) == (23, 21, 2)
    assert [f.status for f in summary.failures] == ["bad_jpeg", "decode_error"]  # equal counts: by name
    assert summary.lane_counts["0"] == sum(r.lanenet_lanes == 0 for r in ok)
    assert summary.lane_counts["3"] == sum(r.lanenet_lanes == 3 for r in ok)
    assert summary.lane_counts[">3"] == sum(r.lanenet_lanes > 3 for r in ok)
    assert sum(summary.lane_shares.values()) == pytest.approx(1.0)
    assert summary.share_with_map == pytest.approx(20 / 21)
    enet_stage = next(t for t in summary.stage_times if t.stage == "enet")
    assert enet_stage.frames == 21
    assert enet_stage.mean_ms == pytest.approx(np.mean([r.timings_ms["enet"] for r in ok]))
    main = summary.series[0]
    assert len(main.enet_regions) == 22 and np.isnan(main.enet_regions[9]) and main.lanenet_lanes[5] == 0
    choices = choose_samples(table, total=5, worst=3)
    reasons = [c.reason for c in choices]
    assert reasons[:2] == ["over lane limit", "no map"] and set(reasons[2:]) == {"typical"}
    over = next(c for c in choices if c.reason == "over lane limit")
    assert drive[[r.index for r in drive[:22]].index(over.frame.index)].over_lane_limit
    assert len({(c.frame.topic, c.frame.index) for c in choices}) == 5


def test_report_without_mcap_or_run_json_still_renders(out_dir, tmp_path):
    shutil.copy(out_dir / "frames.parquet", tmp_path / "frames.parquet")
    html = build_report(tmp_path).read_text(encoding="utf-8")
    page = _parse(html)
    assert page.sections == list(SECTIONS)
    assert "annotated.mcap was not found" in html and "run.json was not found" in html
    assert not list(tmp_path.glob("report_sample_*"))
    with pytest.raises(OutputReadError, match="does not exist"):
        build_report(tmp_path / "empty")


def test_report_renders_in_headless_chromium(out_dir, tmp_path):
    url = (out_dir / "report.html").as_uri()
    shot = tmp_path / "report.png"
    run = run_chromium(tmp_path / "profile", f"--screenshot={shot}", "--window-size=1280,2000", url)
    assert shot.is_file(), run.stderr[-2000:]
    picture = cv2.imread(str(shot), cv2.IMREAD_COLOR)
    assert picture.shape[:2] == (2000, 1280)
    assert picture.std() > 25  # not a blank page
    # The header band is the page's dark blue; plots and photos bring many colours.
    assert np.abs(picture[20, 640].astype(int) - (0x57, 0x3B, 0x1F)).max() < 12
    assert len(np.unique(picture.reshape(-1, 3)[::7], axis=0)) > 500

    dom = run_chromium(tmp_path / "profile", "--dump-dom", "--virtual-time-budget=3000", url)
    assert dom.returncode == 0, dom.stderr[-2000:]
    page = _parse(dom.stdout)
    assert page.sections == list(SECTIONS)
    body = next(a for a in page.attrs if "data-loaded" in a)
    assert body["data-loaded"] == "1"
    widths = [int(img.get("data-natural-width", "0")) for img in page.images]
    # every image decoded: the regions, lanes and timing plots, the colour key and the samples
    assert len(widths) == 4 + ReportsConfig().sample_frames and min(widths) >= 300


def test_report_of_a_drive_with_no_processed_frame(tmp_path, drive):
    """A drive where every message failed (or none was read) still gets a page that says so."""
    with DriveOutputs(tmp_path / "failed") as outputs:
        for rec in drive:
            if not rec.ok:
                outputs.write(rec)
    html = build_report(tmp_path / "failed").read_text(encoding="utf-8")
    assert "No frame was processed" in html and _parse(html).sections == list(SECTIONS)
    assert "bad_jpeg" in html
    DriveOutputs(tmp_path / "empty").close()
    html = build_report(tmp_path / "empty").read_text(encoding="utf-8")
    assert _parse(html).sections == list(SECTIONS) and "No frame failed." in html


def test_overlay_outlines_scale_with_the_picture():
    from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
    from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation

    from reports.samples import FrameMessages, render_overlay

    def bright_rows(width: int, height: int, thickness: float) -> int:
        ann = ImageAnnotations()
        line = ann.points.add()
        line.type = PointsAnnotation.LINE_STRIP
        line.points.add(x=2.0, y=height // 2)
        line.points.add(x=width - 3.0, y=height // 2)
        line.outline_color.r = line.outline_color.g = line.outline_color.b = line.outline_color.a = 1.0
        line.thickness = thickness
        out = render_overlay(FrameMessages(np.zeros((height, width, 3), np.uint8), None, ann))
        return int((out[:, width // 2, 1] > 128).sum())

    assert bright_rows(123, 124, 2.0) == 1  # a 123x124 frame: a one-pixel outline, not one that covers it
    assert bright_rows(1280, 720, 3.2) >= 3  # a full-size frame keeps the MCAP's width


def test_the_reports_files_are_written_durably_together(tmp_path):
    """The report's pictures are written as ``write_bytes_durably`` writes one file (each complete under
    its name, or not there), with one sync of the folder for all; a rename that fails leaves no
    temporary file and every file old or new."""
    from reports.durable import write_files_durably

    files = {"a.png": b"first", "b.jpg": b"second"}
    assert write_files_durably(tmp_path, files) == [tmp_path / "a.png", tmp_path / "b.jpg"]
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == files
    (tmp_path / "blocked.png").mkdir()  # a folder where a file is to go: its rename fails
    (tmp_path / "blocked.png" / "inside").write_bytes(b"")
    with pytest.raises(OSError):
        write_files_durably(tmp_path, {"a.png": b"new", "blocked.png": b"x", "c.png": b"never"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "b.jpg", "blocked.png"]
    assert (tmp_path / "a.png").read_bytes() == b"new"


def test_plots_on_figures_prepared_ahead_are_the_same_pictures(out_dir):
    """The blank figures a job prepares while its networks run (their ticks made too) give the plots the
    same PNG bytes as figures made when drawn; each is drawn once, then figures are made again."""
    from reports import plots
    from reports.parquet_reader import scalar_batches
    from reports.report_data import SUMMARY_COLUMNS

    summary = summarise(scalar_batches(out_dir / "frames.parquet", SUMMARY_COLUMNS))
    assert len(summary.series) >= 1

    def drawn() -> list[bytes]:
        return [
            plots.regions_per_frame(summary),
            plots.lanes_histogram(summary),
            plots.stage_times(summary.stage_times),
            plots.track_lifetimes(summary),
        ]

    fresh = drawn()
    layouts = plots.report_layouts(len(summary.series))
    plots.prepare_figures(layouts)
    ahead = {layout: list(plots._prepared[layout]) for layout in layouts}
    assert all(len(figures) == 1 for figures in ahead.values())
    prepared = drawn()
    assert not any(plots._prepared.values())  # each prepared figure was drawn on
    assert prepared == fresh
    assert drawn() == fresh  # and figures made anew once they are used up
    regions_fig = ahead[plots.regions_layout(len(summary.series))][0][0]
    assert len(regions_fig.axes[0].xaxis.majorTicks) >= plots._SPARE_TICKS  # the spare ticks, not drawn


def test_overlay_is_the_blend_and_outlines_drawn_one_by_one():
    """The overlay in few OpenCV calls (the map's mask made at its own size, consecutive annotations of one
    look drawn in one call) is the same picture as the map resized, blended where it is not black, and
    each outline drawn in turn (an outline drawn later covers an earlier one of another colour)."""
    from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
    from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation

    from reports.samples import FrameMessages, render_overlay

    rng = np.random.default_rng(3)
    h, w, alpha = 720, 1280, 0.45
    loop, strip = PointsAnnotation.LINE_LOOP, PointsAnnotation.LINE_STRIP
    red, green = (1.0, 0.0), (0.0, 1.0)
    looks = [(*red, 2.0, loop)] * 3 + [(*green, 8.0, strip)] * 2 + [(*red, 2.0, loop), (*green, 2.0, loop)]
    ann = ImageAnnotations()
    for r, g, thickness, kind in looks:
        line = ann.points.add(type=kind, thickness=thickness)
        line.outline_color.r, line.outline_color.g, line.outline_color.a = r, g, 1.0
        for x, y in rng.integers(0, 700, size=(int(rng.integers(2, 9)), 2)) + 0.5:  # halves: rint's rounding
            line.points.add(x=float(x), y=float(y))
    ann.points.add(type=strip)  # no points: nothing drawn
    image = rng.integers(0, 255, size=(h, w, 3), dtype=np.uint8)
    conf = cv2.applyColorMap(rng.integers(0, 255, size=(256, 512), dtype=np.uint8), cv2.COLORMAP_TURBO)
    conf[:100] = 0  # where the map is black, the frame is left as it is

    full = cv2.resize(conf, (w, h), interpolation=cv2.INTER_NEAREST)
    expected = image.copy()
    blended = cv2.addWeighted(expected, 1.0 - alpha, full, alpha, 0.0)
    cv2.copyTo(blended, (cv2.cvtColor(full, cv2.COLOR_BGR2GRAY) > 0).view(np.uint8), expected)
    for line in ann.points:
        if not line.points:
            continue
        pts = np.rint(np.array([[p.x, p.y] for p in line.points])).astype(np.int32).reshape(-1, 1, 2)
        c = line.outline_color
        color = (int(c.b * 255), int(c.g * 255), int(c.r * 255))
        thickness = max(1, round(min(line.thickness, w / 320)))
        cv2.polylines(expected, [pts], line.type == loop, color, thickness, cv2.LINE_AA)

    kept = image.copy()
    out = render_overlay(FrameMessages(image, conf, ann), alpha)
    assert np.array_equal(out, expected)
    assert np.array_equal(image, kept)  # the decoded frame is not drawn on


@pytest.mark.parametrize("blocked", ["report_lanes.png", "report_sample_01_full.jpg"])
def test_a_report_file_that_cannot_be_written_is_one_sentence(out_dir, tmp_path, blocked):
    """The plots' files (written by the report's own thread) and the frames' pictures (written by the
    thread that makes them) fail alike: one ``ReportsError`` sentence, no temporary file left, and the
    page of the last report kept, since it is written last."""
    from reports.errors import ReportsError

    out = tmp_path / "run"
    shutil.copytree(out_dir, out)
    page = (out / "report.html").read_bytes()
    (out / blocked).unlink()
    (out / blocked).mkdir()  # a folder where the file is to go: neither removed nor replaced
    (out / blocked / "inside").write_bytes(b"")
    with pytest.raises(ReportsError) as raised:
        build_report(out)
    message = str(raised.value)
    assert message.startswith(f"cannot write the report into {out}: ") and "\n" not in message
    assert isinstance(raised.value.__cause__, OSError)  # what tells a full disk from other failures
    assert not list(out.glob(".*.tmp"))
    assert (out / "report.html").read_bytes() == page
