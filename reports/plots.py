"""The report's plots as PNG bytes, drawn with matplotlib's Agg backend (no display needed).

Figures are made as ``Figure`` objects, never through ``pyplot``: no figure manager and no global state
shared by the threads that draw (the job warms the plots up on a thread of its own), and less to import.

Topic names come from the input and are drawn with ``parse_math=False`` so a ``$`` in one is just text.
"""

from __future__ import annotations

import io
import itertools
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from fusion.registry import algorithm_info
from reports.report_data import LANE_CLASSES, DriveSummary, StageTime, TopicSeries
from reports.route import Route

#: The colour of the lane plots (the lane histogram, the tracks' lifetimes).
LANES_COLOR = "#d1495b"
MAX_TOPIC_PANELS = 6


def _series_label(name: str) -> str:
    shown = algorithm_info(name)
    return f"{shown.label} regions" + (" (lanes)" if shown.lanes else "")


@dataclass(frozen=True, slots=True)
class Layout:
    """A figure of ``nrows`` axes with fixed margins, in inches: drawn in half the time of matplotlib's
    constrained layout, which measures every label first (the report is drawn after the last unit)."""

    nrows: int
    figsize: tuple[float, float]
    left: float = 0.85
    right: float = 0.2
    top: float = 0.4
    bottom: float = 0.55
    gap: float = 0.55


def regions_layout(topics: int) -> Layout:
    """The regions plot's figure: a panel per topic (one at least, ``MAX_TOPIC_PANELS`` at most)."""
    panels = min(max(topics, 1), MAX_TOPIC_PANELS)
    return Layout(panels, (10, 2.6 * panels + 0.6))


LANES_LAYOUT = Layout(1, (6.4, 3.6))
TRACKS_LAYOUT = Layout(1, (6.4, 3.4))
TIMING_LAYOUT = Layout(1, (6.4, 3.4), left=1.45)

#: Ticks made on each axis of a figure prepared ahead: more than a plot here draws, so that none is made
#: while it draws (each is two lines and two texts, ~0.5 ms); those not drawn are never seen.
_SPARE_TICKS = 12
#: Figures made before they were needed (``prepare_figures``), by layout; each is drawn once.
_prepared: dict[Layout, list[tuple[Figure, np.ndarray]]] = {}
_prepared_lock = threading.Lock()


def _new_figure(layout: Layout) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=layout.figsize)
    axes = fig.subplots(layout.nrows, 1, squeeze=False)
    (w, h), gap = layout.figsize, layout.gap
    panel = (h - layout.top - layout.bottom) / layout.nrows
    fig.subplots_adjust(
        left=layout.left / w,
        right=1 - layout.right / w,
        top=1 - layout.top / h,
        bottom=layout.bottom / h,
        hspace=gap / max(panel - gap, 0.1),
    )
    return fig, axes


def _figure(layout: Layout) -> tuple[Figure, np.ndarray]:
    """A blank figure of ``layout``: one prepared ahead where there is one, else a new one."""
    with _prepared_lock:
        waiting = _prepared.get(layout)
        if waiting:
            return waiting.pop()
    return _new_figure(layout)


def prepare_figures(layouts: Iterable[Layout]) -> None:
    """Make blank figures of ``layouts``, their ticks too, for the plots to draw on later: a job makes the
    report's while its networks run (a fifth of each plot's time at the end). A figure's pixels are the
    same whether it was prepared or not."""
    for layout in layouts:
        fig, axes = _new_figure(layout)
        for ax in axes[:, 0]:
            ax.xaxis.get_major_ticks(_SPARE_TICKS)
            ax.yaxis.get_major_ticks(_SPARE_TICKS)
        with _prepared_lock:
            _prepared.setdefault(layout, []).append((fig, axes))


def report_layouts(topics: int) -> tuple[Layout, ...]:
    """The layouts of a report's fixed-margin plots when its drive has ``topics`` topics to plot."""
    return (regions_layout(topics), LANES_LAYOUT, TRACKS_LAYOUT, TIMING_LAYOUT)


def _title(ax: Axes, text: str, **kwargs: Any) -> None:
    """``text`` over ``ax``, at its top: where matplotlib puts it on axes with no ticks above, without
    measuring every tick label first to find that out (the same pixels; that measuring was 9 % of the
    plots' drawing)."""
    ax.set_title(text, y=1.0, **kwargs)


def _png(fig: Figure, dpi: int) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})  # fast: drawn at the end
    return buf.getvalue()


def warm_up() -> None:
    """Draw and encode a tiny figure: loads the fonts and the renderer, once per process."""
    fig = Figure(figsize=(1, 1))
    ax = fig.subplots()
    ax.set_title("0", fontsize=10)
    ax.text(0.5, 0.5, "0", fontsize=8)
    _png(fig, 20)


def regions_per_frame(summary: DriveSummary, dpi: int = 100) -> bytes:
    """Each algorithm's regions per frame over the drive, one curve per algorithm and one panel per topic
    (Fig. 13): every frame while a topic has few, else the band between the fewest and the most of each
    bin of frames (``reports.streaming_stats.Envelope``), so a long drive is drawn in the same time and
    memory."""
    series = summary.series[:MAX_TOPIC_PANELS] or ()
    fig, axes = _figure(regions_layout(len(series)))
    if not series:
        axes[0, 0].text(0.5, 0.5, "no frames", ha="center", va="center", transform=axes[0, 0].transAxes)
    top = 1.0
    for s in series:
        for values in s.high.values():
            if np.isfinite(values).any():
                top = max(top, float(np.nanmax(values)))
    for ax, s in zip(axes[:, 0], series, strict=False):
        if s.bin_frames == 1:
            _frame_steps(ax, s)
        else:
            _envelopes(ax, s)
        _title(ax, s.topic, loc="left", fontsize=10, parse_math=False)
        ax.set_ylim(-0.3, top + 0.8)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylabel("regions")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncols=min(4, len(s.high) + 1))
    axes[-1, 0].set_xlabel("frame number")
    return _png(fig, dpi)


def _look(i: int) -> dict[str, Any]:
    """The ``i``-th curve's line: the first widest and solid, each later one thinner and dashed
    otherwise, so that two algorithms with the same counts (ENet's one road and the classical ego
    lane) both show where they overlap."""
    return {"lw": max(3.2 - 0.9 * i, 1.0), "linestyle": ("-", "--", "-.", ":")[i % 4]}


def _frame_steps(ax: Axes, s: TopicSeries) -> None:
    """Every frame's counts as steps, failed frames marked."""
    x = np.arange(s.frames)
    marker = "o" if len(x) <= 60 else None  # a short series (one frame) is invisible as a line alone
    for i, (name, values) in enumerate(s.high.items()):
        color = algorithm_info(name).plot_color
        ax.step(
            x, values, where="mid", color=color, label=_series_label(name), marker=marker, ms=3.5, **_look(i)
        )
    ax.set_xlim(-0.5, max(len(x) - 0.5, 0.5))
    if len(x) <= 12:
        ax.set_xticks(x)
    else:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    failed = s.failed > 0
    if failed.any():
        ax.plot(x[failed], np.zeros(int(failed.sum())), "x", color="0.35", ms=5, label="failed frame")


def _envelopes(ax: Axes, s: TopicSeries) -> None:
    """Each bin's fewest to most counts as a band, bins with failed frames marked."""
    edges = np.append(s.starts, s.frames)
    for i, (name, high) in enumerate(s.high.items()):
        low, color, label = s.low[name], algorithm_info(name).plot_color, _series_label(name)
        ax.stairs(high, edges, baseline=low, fill=True, color=color, alpha=0.35, lw=0)
        look = _look(i)
        look["lw"] *= 0.6
        ax.stairs(high, edges, color=color, label=f"{label}: fewest to most of {s.bin_frames} frames", **look)
    failed = s.failed > 0
    if failed.any():
        ax.plot(s.starts[failed], np.zeros(int(failed.sum())), "|", color="0.35", ms=6, label="failed frames")
    ax.set_xlim(0, max(s.frames, 1))
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def share_axis_top(shares: Sequence[float]) -> float:
    """The top of an axis of shares in %: room above the tallest bar for its figures, never past 100 %
    (a taller bar's figures go inside it)."""
    return min(max([*shares, 1.0]) * 1.25, 100.0)


def lanes_histogram(summary: DriveSummary, dpi: int = 100) -> bytes:
    """Share of processed frames with 0, 1, 2, 3 and more than 3 lanes detected (Fig. 14)."""
    fig, ((ax,),) = _figure(LANES_LAYOUT)
    shares = [100.0 * summary.lane_shares[k] for k in LANE_CLASSES]
    bars = ax.bar(LANE_CLASSES, shares, color=[LANES_COLOR] * 4 + ["#7a1f2b"])
    top = share_axis_top(shares)
    for bar, share, k in zip(bars, shares, LANE_CLASSES, strict=True):
        inside = share > 0.8 * top  # a tall bar's figures go inside it, under the axis' end
        ax.annotate(
            f"{share:.1f} %\n({summary.lane_counts[k]})",
            (bar.get_x() + bar.get_width() / 2, bar.get_height()),
            xytext=(0, -4 if inside else 2),
            textcoords="offset points",
            ha="center",
            va="top" if inside else "bottom",
            color="white" if inside else "black",
            fontsize=9,
        )
    source = algorithm_info(summary.lane_source).label if summary.lane_source else "the lane algorithm"
    ax.set_xlabel(f"lanes detected by {source} in the frame")
    ax.set_ylabel("share of processed frames (%)")
    ax.set_ylim(0, top)
    ax.grid(axis="y", alpha=0.3)
    return _png(fig, dpi)


def track_lifetimes(summary: DriveSummary, dpi: int = 100) -> bytes:
    """How long the drive's lane tracks lived: the number of tracks seen in 1, 2-3, 4-7 … frames."""
    fig, ((ax,),) = _figure(TRACKS_LAYOUT)
    lifetimes = summary.track_lifetimes
    if not lifetimes:
        ax.text(0.5, 0.5, "no lane tracks", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return _png(fig, dpi)
    longest = max(lifetimes)
    edges = [int(e) for e in 2 ** np.arange(int(np.log2(longest)) + 2)]  # 1, 2, 4, ... > longest
    frames = np.array(list(lifetimes), dtype=np.int64)
    counts, _ = np.histogram(frames, bins=edges, weights=np.array(list(lifetimes.values())))
    labels = [str(lo) if hi - lo == 1 else f"{lo}-{hi - 1}" for lo, hi in itertools.pairwise(edges)]
    ax.bar(labels, counts, color=LANES_COLOR)
    ax.set_xlabel("frames a lane track was seen in")
    ax.set_ylabel("lane tracks")
    _title(
        ax,
        f"{summary.tracks} tracks; median {summary.median_track_frames()} frames, longest {longest}",
        fontsize=10,
    )
    ax.grid(axis="y", alpha=0.3)
    return _png(fig, dpi)


def route(route: Route, dpi: int = 100) -> bytes:
    """The route, each frame a dot where it was, coloured by its mean road confidence."""
    fig = Figure(figsize=(6.4, 5.0), layout="constrained")
    ax = fig.subplots()
    ax.plot(route.longitude, route.latitude, color="0.8", lw=1, zorder=1)
    dots = ax.scatter(
        route.longitude, route.latitude, c=route.confidence, cmap="turbo", vmin=0, vmax=0.5, s=12, zorder=2
    )
    fig.colorbar(dots, ax=ax, label="frame's mean road confidence")
    if route.latitude.size and np.isfinite(route.latitude).all():
        ax.set_aspect(1 / max(np.cos(np.radians(float(np.mean(route.latitude)))), 1e-6))
    ax.set_xlabel("longitude (°)")
    ax.set_ylabel("latitude (°)")
    ax.ticklabel_format(useOffset=False)
    ax.xaxis.set_major_locator(MaxNLocator(4))
    _title(ax, f"{route.latitude.size} frames on {route.fixes} GPS fixes", fontsize=10)
    return _png(fig, dpi)


def stage_times(times: tuple[StageTime, ...], dpi: int = 100) -> bytes:
    """Median milliseconds per frame of each stage, with a whisker to the 95th percentile."""
    fig, ((ax,),) = _figure(TIMING_LAYOUT)
    if not times:
        ax.text(0.5, 0.5, "no timings recorded", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return _png(fig, dpi)
    names = [t.stage for t in times]
    medians = np.array([t.median_ms for t in times])
    p95 = np.array([t.p95_ms for t in times])
    y = np.arange(len(times))
    ax.barh(
        y, medians, xerr=[np.zeros_like(medians), np.maximum(p95 - medians, 0)], color="#457b9d", capsize=3
    )
    ax.set_yticks(y, names)
    ax.invert_yaxis()
    ax.set_xlabel("ms per frame (bar: median, whisker: 95th percentile)")
    ax.grid(axis="x", alpha=0.3)
    return _png(fig, dpi)
