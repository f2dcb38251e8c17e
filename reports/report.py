"""``build_report(out_dir)``: ``report.html`` and its PNG plots, from ``frames.parquet``, ``run.json`` and
``annotated.mcap`` alone, so the report can be rebuilt any time after (or without) the run.

Writes beside ``report.html``: ``report_regions.png`` (Fig. 13), ``report_lanes.png`` (Fig. 14),
``report_tracks.png`` (how long lane tracks lived), ``report_timing.png`` and ``report_sample_NN.jpg``;
the page embeds them all as data URIs, so it is self-contained. ``frames.parquet`` is required;
without ``run.json`` or ``annotated.mcap`` the page says what is missing and shows the rest.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pyarrow as pa

from reports.config import ReportsConfig
from reports.durable import write_bytes_durably, write_files_durably
from reports.errors import OutputReadError, ReportsError
from reports.html_page import Picture, render_page, run_figures_restamped
from reports.image_codec import colorize_confidence, encode_jpeg, encode_png
from reports.layout import ANNOTATED_MCAP, FRAMES_PARQUET, REPORT_HTML, RUN_JSON
from reports.parquet_reader import scalar_batches
from reports.report_data import (
    SUMMARY_COLUMNS,
    DriveSummary,
    SampleChoice,
    choose_disagreements,
    choose_samples,
    summarise,
)
from reports.route import Route, read_fixes, route_of
from reports.run_json import read_run_json
from reports.samples import read_frame_messages, render_overlay, thumbnail_jpeg

_warming: list[threading.Thread] = []


def _warm_up_plots(panels: int) -> None:
    import pyarrow.compute  # noqa: F401  (a table's cast imports it: the merge's last row group)

    from reports import plots

    plots.warm_up()
    plots.prepare_figures(plots.report_layouts(panels))


def prepare_plotting(panels: int = 1) -> None:
    """Import and warm up what the finish uses (matplotlib, its fonts; ``pyarrow.compute``) and make the
    plots' blank figures (a drive of ``panels`` topics) on a background thread, once: a job that waits
    on its networks does it for free, and its merge and report are then done sooner. Not a daemon: a
    process that ends through the interpreter's exit (a library caller's) waits for it rather than
    exiting while the thread is inside matplotlib's C++ code, which aborts the process. The commands end
    through ``common.command.end_process``, which neither waits for it nor tears anything down."""
    if not _warming:
        _warming.append(
            threading.Thread(target=_warm_up_plots, args=(panels,), name="report-warm-up", daemon=False)
        )
        _warming[0].start()


def _plots() -> ModuleType:
    for thread in _warming:
        thread.join()
    from reports import plots  # matplotlib is imported only to draw

    return plots


def _route(out: Path) -> Route | None:
    """The drive's route from the MCAP's GPS fixes, or None (no GPS, or fixes that cannot be read)."""
    try:
        fixes = read_fixes(out / ANNOTATED_MCAP)
    except OutputReadError:
        return None
    columns = ("stamp_ns", "log_time_ns", "status", "confidence_mean")
    return route_of(fixes, scalar_batches(out / FRAMES_PARQUET, columns))


def _pictures(
    mcap: Path, choices: list[SampleChoice], prefix: str, config: ReportsConfig, full_frames: dict[str, bytes]
) -> tuple[list[Picture], str]:
    """The chosen frames with their overlays, as thumbnails (their full-size frames into ``full_frames``),
    and a note on what could not be shown."""
    if not choices or not mcap.exists():
        return [], ""
    try:
        messages = read_frame_messages(mcap, [c.frame for c in choices])
    except OutputReadError as exc:
        return [], str(exc)
    pictures, missing = [], 0
    for n, (choice, msgs) in enumerate(zip(choices, messages, strict=False), start=1):
        picture = render_overlay(msgs, config.overlay_alpha)
        if picture is None:
            missing += 1
            continue
        full = f"report_{prefix}_{n:02d}_full.jpg"
        full_frames[full] = encode_jpeg(picture, 90)
        pictures.append(
            Picture(
                filename=f"report_{prefix}_{n:02d}.jpg",
                data=thumbnail_jpeg(picture, config.thumb_width),
                mime="image/jpeg",
                alt=f"frame {choice.frame.index} of {choice.frame.topic}",
                caption=f"{choice.frame.topic} #{choice.frame.index}: {choice.caption}",
                tag=choice.reason,
                link=full,
            )
        )
    note = f"{missing} chosen frame(s) have no image in {ANNOTATED_MCAP}." if missing else ""
    return pictures, note


def colour_key_png(colormap: str) -> bytes:
    """The colour scale of the confidence overlay, 0 to 1 left to right, as a PNG strip."""
    ramp = np.repeat(np.linspace(0, 255, 512).round().astype(np.uint8)[None, :], 16, axis=0)
    return encode_png(colorize_confidence(ramp, colormap))


@dataclass(frozen=True, slots=True)
class _Chosen:
    """The frames the report shows: samples and disagreements."""

    samples: list[SampleChoice]
    disagreement: list[SampleChoice]


def _choose_frames(out: Path, config: ReportsConfig) -> _Chosen:
    """Which frames the report shows. Chosen before its pictures are made on a thread beside the plots:
    the reading of the rows would wait for the GIL at every batch there."""
    batches = lambda columns: scalar_batches(out / FRAMES_PARQUET, columns)  # noqa: E731
    return _Chosen(
        choose_samples(batches, config.sample_frames, config.worst_frames),
        choose_disagreements(batches, config.disagreement_frames),
    )


def _frame_pictures(
    out: Path, config: ReportsConfig, chosen: _Chosen
) -> tuple[list[Picture], str, list[Picture]]:
    """The sample and disagreement frames' pictures and their note; their files (the full-size frames
    too) written in place of the last report's, before the page that names them."""
    full_frames: dict[str, bytes] = {}
    mcap_path = out / ANNOTATED_MCAP
    samples, note = _pictures(mcap_path, chosen.samples, "sample", config, full_frames)
    if not mcap_path.exists():
        note = f"{ANNOTATED_MCAP} was not found, so no sample frames are shown."
    elif not chosen.samples:
        note = "No frame was processed, so there is no sample to show."
    disagreement, _ = _pictures(mcap_path, chosen.disagreement, "disagreement", config, full_frames)
    with _writing(out):
        for pattern in ("report_sample_*.jpg", "report_disagreement_*.jpg"):  # _full ones too
            for old in out.glob(pattern):
                old.unlink()
        write_files_durably(out, {**{p.filename: p.data for p in (*samples, *disagreement)}, **full_frames})
    return samples, note, disagreement


@contextlib.contextmanager
def _writing(out: Path) -> Iterator[None]:
    """Where the report's files are written: a failure is one sentence (``ReportsError``)."""
    try:
        yield
    except OSError as exc:
        raise ReportsError(f"cannot write the report into {out}: {exc.strerror or exc}") from exc


def _plot_pictures(
    plots: ModuleType, out: Path, summary: DriveSummary, dpi: int
) -> tuple[Picture, Picture, Picture, Picture | None, Picture | None]:
    """The plots: regions, lanes, stage times, and the tracks' and the route's where there are any."""
    regions = Picture(
        "report_regions.png",
        plots.regions_per_frame(summary, dpi),
        "image/png",
        "each algorithm's regions per frame",
    )
    lanes = Picture(
        "report_lanes.png", plots.lanes_histogram(summary, dpi), "image/png", "histogram of lanes per frame"
    )
    timing = Picture(
        "report_timing.png", plots.stage_times(summary.stage_times, dpi), "image/png", "time per stage"
    )
    tracks = None  # a drive with no lane track (or outputs from before tracks) gets the section's text only
    if summary.track_lifetimes:
        lifetimes = plots.track_lifetimes(summary, dpi)
        tracks = Picture("report_tracks.png", lifetimes, "image/png", "lifetimes of the lane tracks")
    route_plot = None
    route = _route(out) if (out / ANNOTATED_MCAP).exists() else None
    if route is not None:
        drawn = plots.route(route, dpi)
        route_plot = Picture("report_route.png", drawn, "image/png", "the route by road confidence")
    return regions, lanes, timing, tracks, route_plot


def build_report(out_dir: Path | str, config: ReportsConfig | None = None) -> Path:
    """Build ``out_dir/report.html`` (+ plots beside it) and return its path."""
    config = config or ReportsConfig()
    # matplotlib first, where no warm-up imported it: imported while the pictures are made, a process's
    # first report would peak lower than its later ones (a fleet's worker, ``tests/test_fleet.py``)
    plots = _plots()
    out = Path(out_dir)
    chosen = _choose_frames(out, config)
    # The frames' pictures on a thread while this one draws the plots: decoding, blending and encoding
    # them release the GIL, matplotlib does not (0.29 s for both against 0.40 s one after the other).
    with ThreadPoolExecutor(1, thread_name_prefix="report-pictures") as pool:
        framed = pool.submit(_frame_pictures, out, config, chosen)
        summary = summarise(scalar_batches(out / FRAMES_PARQUET, SUMMARY_COLUMNS))
        pa.default_memory_pool().release_unused()  # the rows read go back before the plots are drawn
        run_path = out / RUN_JSON
        run = read_run_json(run_path) if run_path.exists() else None
        regions, lanes, timing, tracks, route_plot = _plot_pictures(plots, out, summary, config.plot_dpi)
        samples, note, disagreement = framed.result()

    title = "Drive report"
    if summary.sources:
        names = ", ".join(Path(s).name for s in summary.sources[:3])
        title += f": {names}" + (" …" if len(summary.sources) > 3 else "")
    key = Picture(
        "report_colour_key.png",
        colour_key_png(config.confidence_colormap),
        "image/png",
        "confidence colour key, 0 to 1",
    )
    page = render_page(
        title=title,
        summary=summary,
        run=run,
        regions_plot=regions,
        lanes_plot=lanes,
        timing_plot=timing,
        samples=samples,
        samples_note=note,
        tracks_plot=tracks,
        colour_key=key,
        route_plot=route_plot,
        disagreement=disagreement,
    )
    with _writing(out):  # the frames' pictures are in place (their thread wrote them)
        plotted = [p for p in (regions, lanes, timing, tracks, route_plot, key) if p is not None]
        write_files_durably(out, {p.filename: p.data for p in plotted})
        return write_bytes_durably(out / REPORT_HTML, page.encode("utf-8"))  # last: what names them


def restamp_report(out_dir: Path | str, run: Mapping[str, Any]) -> None:
    """``report.html``'s figures of time made again from the final run.json (``run``): the report is drawn
    before the job's clock stops, and then says what run.json and the terminal say."""
    path = Path(out_dir) / REPORT_HTML
    try:
        page = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return
    with _writing(Path(out_dir)):
        write_bytes_durably(path, run_figures_restamped(page, run).encode("utf-8"))
