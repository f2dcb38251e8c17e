"""The drive report as one self-contained HTML page (inline CSS, images as data URIs).

Every string that comes from the data (topics, sources, error messages, settings) goes through ``esc``:
topic names are hostile input.
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fusion.registry import algorithm_info
from reports.report_data import LANE_CLASSES, DriveSummary
from reports.text import display_text


@dataclass(frozen=True, slots=True)
class Picture:
    """An image of the page: its file beside report.html and its bytes (also embedded)."""

    filename: str
    data: bytes
    mime: str
    alt: str
    caption: str = ""
    tag: str = ""
    #: A file beside report.html that the picture opens when clicked (a sample's full-size frame).
    link: str = ""


def esc(value: Any) -> str:
    """HTML-escaped text of any value (quotes included, so it is safe in attributes too), as valid
    Unicode (``reports.text``)."""
    return html.escape(display_text("" if value is None else str(value)), quote=True)


def data_uri(picture: Picture) -> str:
    return f"data:{picture.mime};base64,{base64.b64encode(picture.data).decode('ascii')}"


def _pct(share: float | None) -> str:
    return "–" if share is None else f"{100.0 * share:.1f} %"


def _num(value: Any, fmt: str = "{:,}") -> str:
    return "–" if value is None else esc(fmt.format(value))


def _img(picture: Picture, cls: str = "plot") -> str:
    return (
        f'<img class="{cls}" src="{data_uri(picture)}" alt="{esc(picture.alt)}" '
        f'data-file="{esc(picture.filename)}">'
    )


CSS = """
body { font-family: "DejaVu Sans", Arial, sans-serif; margin: 0; color: #1d2327; background: #f5f6f8; }
header { background: #1f3b57; color: #fff; padding: 18px 32px; }
header h1 { margin: 0 0 4px 0; font-size: 24px; }
header p { margin: 0; opacity: 0.85; font-size: 14px; }
main { padding: 8px 32px 32px 32px; max-width: 1240px; }
section { background: #fff; border-radius: 8px; padding: 14px 20px; margin: 16px 0;
          box-shadow: 0 1px 3px rgba(0,0,0,0.12); }
h2 { font-size: 19px; margin: 4px 0 12px 0; color: #1f3b57; }
.cards { display: flex; flex-wrap: wrap; gap: 12px; }
.card { border: 1px solid #d8dde3; border-radius: 6px; padding: 10px 16px; min-width: 150px; }
.card .v { font-size: 26px; font-weight: bold; }
.card .k { font-size: 13px; color: #56606b; }
.card.bad .v { color: #b3261e; }
table { border-collapse: collapse; font-size: 14px; margin: 6px 0; }
th, td { border-bottom: 1px solid #e2e6ea; padding: 4px 10px; text-align: left; vertical-align: top; }
th { background: #eef1f4; }
td.n { text-align: right; font-variant-numeric: tabular-nums; }
img.plot { max-width: 100%; height: auto; display: block; margin: 8px 0; }
.strip { display: flex; flex-wrap: wrap; gap: 14px; }
figure { margin: 0; width: 380px; }
figure img { width: 380px; height: auto; display: block; border-radius: 4px; }
figcaption { font-size: 12.5px; color: #333; margin-top: 4px; overflow-wrap: anywhere; }
.tag { display: inline-block; font-size: 11px; font-weight: bold; border-radius: 3px; padding: 1px 6px;
       margin-right: 6px; color: #fff; background: #457b9d; }
.tag.worst { background: #b3261e; }
.swatch { display: inline-block; width: 12px; height: 12px; border: 1px solid #999; margin-right: 4px;
  vertical-align: middle; }
.note { color: #8a5300; font-size: 14px; }
img.key { height: 14px; width: 240px; vertical-align: middle; }
.warnings { background: #fff3cd; border: 2px solid #b8860b; padding: 8px 14px; margin: 12px 0; }
details pre { font-size: 12px; background: #f3f4f6; padding: 8px; overflow-x: auto; max-height: 480px; }
code { overflow-wrap: anywhere; }
"""

# Marks every image with its decoded size once the page has loaded, so a headless check can see it.
SCRIPT = """
window.addEventListener("load", function () {
  document.querySelectorAll("img").forEach(function (img) {
    img.setAttribute("data-natural-width", String(img.naturalWidth));
  });
  document.body.setAttribute("data-loaded", "1");
});
"""


def _resolved(path: str) -> str:
    try:
        return str(Path(path).resolve())
    except (OSError, RuntimeError, ValueError):
        return path


def _max_lanes(run: Mapping[str, Any]) -> int | None:
    """The lane limit the job was given (None: none)."""
    value = ((run.get("settings") or {}).get("postproc") or {}).get("max_lanes")
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _lane_limit_card(summary: DriveSummary, run: Mapping[str, Any]) -> tuple[str, str, str]:
    """The share of frames over the lane limit, in the words of what was measured: a limit given for
    the drive's roads, or none."""
    limit = _max_lanes(run)
    if limit is None:
        return ("lane limit: none given (--max-lanes N flags frames with more lanes)", "–", "")
    title = (
        f"{_lane_label(summary)} found more than {limit} lanes (--max-lanes {limit}, given for this "
        "drive's roads: a probable false detection)"
    )
    return (title, esc(_pct(summary.share_over_lane_limit)), "")


def _lane_label(summary: DriveSummary) -> str:
    return algorithm_info(summary.lane_source).label if summary.lane_source else "The lane algorithm"


def _algorithms_key(summary: DriveSummary) -> str:
    """Each algorithm's outline colour, in words and swatches."""
    parts = []
    for name in summary.algorithms:
        shown = algorithm_info(name)
        r, g, b, _ = shown.color
        rgb = f"rgb({r * 255:.0f}, {g * 255:.0f}, {b * 255:.0f})"
        swatch = f'<span class="swatch" style="background: {rgb}"></span>'
        what = "lanes, one colour per lane, the ego lane filled stronger" if shown.palette else "outline"
        parts.append(f"{swatch}{esc(shown.label)} ({esc(what)})")
    return ", ".join(parts)


#: Around the summary's cards that come from run.json's figures of time: written again from the final
#: run.json once the report is drawn (``run_figures_restamped``), so the page says what run.json and
#: the terminal say, its own drawing included.
RUN_FIGURES = ("<!--run-figures-->", "<!--/run-figures-->")
#: Around the Run section's start and end times, written again with them.
RUN_TIMES = ("<!--run-times-->", "<!--/run-times-->")


def _cells(cards: Sequence[tuple[str, str, str]]) -> str:
    return "".join(
        f'<div class="card {cls}"><div class="v">{v}</div><div class="k">{esc(k)}</div></div>'
        for k, v, cls in cards
    )


def run_figures(run: Mapping[str, Any] | None) -> str:
    """The summary's cards of run.json's figures of time, between their markers (``RUN_FIGURES``)."""
    run = run or {}
    timing = run.get("timing") or {}
    device = run.get("device") or {}
    mode = " · ".join(str(device[k]) for k in ("name", "runtime", "precision") if device.get(k))
    if device.get("precision_asked"):
        mode += f" ({device['precision_asked']} asked: this CPU has no bf16 units)"
    whole = timing.get("whole_s", run.get("wall_s"))
    cards = [
        ("steady frames / s", _num(timing.get("steady_frames_per_s"), "{:.2f}"), ""),
        ("whole job frames / s", _num(run.get("frames_per_s"), "{:.2f}"), ""),
        ("start-up", _num(timing.get("startup_s"), "{:.1f} s"), ""),
        ("wall time", _num(whole, "{:.1f} s"), ""),
        ("device · runtime · precision", esc(mode or "–"), ""),
    ]
    return f"{RUN_FIGURES[0]}{_cells(cards)}{RUN_FIGURES[1]}"


def run_times(run: Mapping[str, Any]) -> str:
    """The Run section's start and end, between their markers (``RUN_TIMES``)."""
    said = f"<p>Started {esc(run.get('started'))}, finished {esc(run.get('finished'))}.</p>"
    return f"{RUN_TIMES[0]}{said}{RUN_TIMES[1]}"


def run_figures_restamped(page: str, run: Mapping[str, Any]) -> str:
    """``page`` with its cards of run.json's figures and its start and end times made from ``run``
    (each as it was where the page has no markers: a report of an older version)."""
    for markers, made in ((RUN_FIGURES, run_figures(run)), (RUN_TIMES, run_times(run))):
        start, end = page.find(markers[0]), page.find(markers[1])
        if start >= 0 and end > start:
            page = page[:start] + made + page[end + len(markers[1]) :]
    return page


def _summary(summary: DriveSummary, run: Mapping[str, Any] | None) -> str:
    run = run or {}
    cards = [
        ("frames read", _num(summary.frames_read), ""),
        ("processed", _num(summary.frames_ok), ""),
        ("failed", _num(summary.frames_failed), "bad" if summary.frames_failed else ""),
        ("with a confidence map", esc(_pct(summary.share_with_map)), ""),
        _lane_limit_card(summary, run),
    ]
    cells = _cells(cards) + run_figures(run)
    topics = "".join(f"<li><code>{esc(t)}</code></li>" for t in summary.topics)
    # as run.json names the inputs: resolved (a path typed through a symbolic link is its target)
    sources = "".join(f"<li><code>{esc(_resolved(s))}</code></li>" for s in summary.sources)
    return (
        f'<section id="summary"><h2>Summary</h2><div class="cards">{cells}</div>'
        f"<p>Topics:</p><ul>{topics or '<li>none</li>'}</ul>"
        f"<p>Sources:</p><ul>{sources or '<li>none</li>'}</ul></section>"
    )


def _failures(summary: DriveSummary) -> str:
    if not summary.failures:
        body = "<p>No frame failed.</p>"
    else:
        rows = "".join(
            f'<tr><td><code>{esc(f.status)}</code></td><td class="n">{f.count:,}</td>'
            f'<td class="n">{esc(_pct(f.count / summary.frames_read))}</td><td>{esc(f.example)}</td></tr>'
            for f in summary.failures
        )
        body = (
            "<table><tr><th>reason</th><th>frames</th><th>share</th><th>example message</th></tr>"
            f"{rows}</table>"
        )
    return f'<section id="failures"><h2>Failed frames by reason</h2>{body}</section>'


def _lanes(summary: DriveSummary, plot: Picture) -> str:
    head = "".join(f"<th>{esc(k)}</th>" for k in LANE_CLASSES)
    shares = "".join(f'<td class="n">{esc(_pct(summary.lane_shares[k]))}</td>' for k in LANE_CLASSES)
    counts = "".join(f'<td class="n">{summary.lane_counts[k]:,}</td>' for k in LANE_CLASSES)
    return (
        '<section id="lanes"><h2>Lanes detected per frame (cf. the paper\'s Fig. 14)</h2>'
        f"<table><tr><th>lanes</th>{head}</tr><tr><th>share</th>{shares}</tr>"
        f"<tr><th>frames</th>{counts}</tr></table>{_img(plot)}</section>"
    )


def _warnings(run: Mapping[str, Any] | None) -> str:
    """run.json's warnings, at the top: the demo checkpoints on a real drive, a recovered bag…"""
    warnings = [w for w in (run or {}).get("warnings", []) if isinstance(w, str)]
    if not warnings:
        return ""
    items = "".join(f"<li>{esc(w)}</li>" for w in warnings)
    return f'<section id="warnings" class="warnings"><strong>Warnings</strong><ul>{items}</ul></section>'


def _route(plot: Picture | None) -> str:
    if plot is None:
        return ""  # a drive without GPS
    return (
        '<section id="route"><h2>The route, by road confidence</h2><p>Each processed frame where the GPS '
        f"put it, coloured by its mean road confidence: where detection failed.</p>{_img(plot)}</section>"
    )


def _tracks(summary: DriveSummary, plot: Picture | None) -> str:
    text = "<p>No lane line was tracked.</p>"
    if summary.longest_track is not None:
        seen, span = summary.longest_track
        text = (
            f"<p>{summary.tracks:,} lane tracks (a lane line keeping its id from frame to frame, per "
            f"topic); the longest was seen in {seen:,} frames over {span:,}; half were seen in "
            f"{summary.median_track_frames():,} frames or more.</p>"
        )
    image = _img(plot) if plot is not None else ""
    return f'<section id="tracks"><h2>Lane tracks over the drive</h2>{text}{image}</section>'


def _timing(summary: DriveSummary, plot: Picture) -> str:
    total = sum(t.total_s for t in summary.stage_times) or 1.0
    rows = "".join(
        f'<tr><td>{esc(t.stage)}</td><td class="n">{t.frames:,}</td><td class="n">{t.mean_ms:.1f}</td>'
        f'<td class="n">{t.median_ms:.1f}</td><td class="n">{t.p95_ms:.1f}</td>'
        f'<td class="n">{t.total_s:.1f}</td><td class="n">{100 * t.total_s / total:.1f} %</td></tr>'
        for t in summary.stage_times
    )
    table = (
        "<table><tr><th>stage</th><th>frames</th><th>mean ms</th><th>median ms</th><th>p95 ms</th>"
        f"<th>total s</th><th>share of stage time</th></tr>{rows}</table>"
        if rows
        else "<p>No timings beyond the warm-up batch's: every frame timed was in it (a drive of a frame or "
        "two), or none was processed.</p>"
    )
    note = (
        "<p>Per frame, the warm-up batch (each session's first through the networks, which pays the "
        f"runtime's one-off set-up) left out{_warmup(summary)}. On the OpenVINO runtime the two "
        "networks and two frames run at once: their times are each frame's latency, overlapping, not "
        "shares of the wall time (run.json's timing has the frames per second).</p>"
    )
    chart = _img(plot) if rows else ""  # no bar to draw: no empty chart
    return f'<section id="timing"><h2>Processing time per stage</h2>{note}{table}{chart}</section>'


def _warmup(summary: DriveSummary) -> str:
    if not summary.warmup_times:
        return ""
    parts = ", ".join(f"{t.stage} {t.median_ms:.0f} ms" for t in summary.warmup_times)
    return f" ({summary.warmup_frames} frame(s): {parts})"


def _linked(picture: Picture) -> str:
    image = _img(picture, "sample")
    if not picture.link:
        return image
    return f'<a href="{esc(picture.link)}" target="_blank" title="the full-size frame">{image}</a>'


def _which(samples: Sequence[Picture], limited: bool) -> str:
    """What the sample frames are: the worst first when there are any, else typical ones (``limited``:
    the job was given a lane limit)."""
    worst = "over the lane limit, then without a map" if limited else "without a map"
    if any(p.tag != "typical" for p in samples):
        return f"the worst first ({worst}), then typical ones"
    return f"typical ones, spread over the drive (none {worst.replace(', then', ' or')})"


def _samples(
    samples: Sequence[Picture],
    note: str,
    key: Picture | None = None,
    algorithms: str = "",
    limited: bool = True,
) -> str:
    figures = "".join(
        f'<figure>{_linked(p)}<figcaption><span class="tag{" worst" if p.tag != "typical" else ""}">'
        f"{esc(p.tag)}</span>{esc(p.caption)}</figcaption></figure>"
        for p in samples
    )
    legend = (
        f'<p class="key">road confidence C: 0 {_img(key, "key")} 1 (where C is 0, no algorithm says road: '
        "the frame is shown as it is)</p>"
        if key is not None
        else ""
    )
    body = f'<div class="strip">{figures}</div>' if figures else ""
    note_html = f'<p class="note">{esc(note)}</p>' if note else ""
    return (
        f'<section id="samples"><h2>Sample frames with their overlays: {esc(_which(samples, limited))}</h2>'
        f"<p>Input frame with the road confidence map blended over it and each algorithm's regions: "
        f"{algorithms}; click a frame for its full size.</p>{legend}{note_html}{body}</section>"
    )


def _disagreement(pictures: Sequence[Picture]) -> str:
    """The frames where the algorithms disagree most (none: a run of one algorithm, or outputs of
    before the algorithms' agreement was measured)."""
    if not pictures:
        return ""
    figures = "".join(
        f'<figure>{_linked(p)}<figcaption><span class="tag worst">{esc(p.tag)}</span>{esc(p.caption)}'
        "</figcaption></figure>"
        for p in pictures
    )
    return (
        '<section id="disagreement"><h2>Where the algorithms disagree most</h2><p>The frames whose '
        "algorithms agree least on where the road is (the lowest IoU of any two of them, "
        "<code>agreement_min</code>), lowest first: the frames to review first. The per-pixel disagreement "
        f'is <code>T/disagreement</code> in the MCAP.</p><div class="strip">{figures}</div></section>'
    )


def _fusion_rule(run: Mapping[str, Any]) -> str:
    """Which rule made the map, in words (run.json's ``fusion_rule``, or its settings')."""
    rule = run.get("fusion_rule") or {}
    name = rule.get("name") or ((run.get("settings") or {}).get("fusion") or {}).get("rule") or "solidity"
    said = {
        "solidity": "each region weighs its solidity / N (the paper's rule)",
        "uniform": "each region weighs 1 / N (the older method)",
    }.get(str(name), "a plug-in's rule")
    if rule.get("kind") == "map":
        said = (
            f"C per pixel from every algorithm's regions by the rule fitted to labels in "
            f"<code>{esc(rule.get('model'))}</code> "
            f"(sha256 <code>{esc(str(rule.get('sha256'))[:12])}…</code>); "
            "each region's weight is its solidity / N, for reference"
        )
        return f"Fusion rule: <b>{esc(name)}</b>: {said}."
    return f"Fusion rule: <b>{esc(name)}</b>: {esc(said)}."


def _run(run: Mapping[str, Any] | None) -> str:
    if run is None:
        return '<section id="run"><h2>Run</h2><p class="note">run.json was not found.</p></section>'
    inputs = "".join(
        f"<tr><td><code>{esc(i.get('path'))}</code></td><td>{esc(i.get('kind'))}</td>"
        f'<td class="n">{_num(i.get("size_bytes"))}</td></tr>'
        for i in run.get("inputs", [])
    )
    checkpoints = "".join(
        f"<tr><td>{esc(name)}</td><td><code>{esc(c.get('path'))}</code></td><td>{esc(c.get('format'))}</td>"
        f"<td><code>{esc(c.get('sha256'))}</code></td></tr>"
        for name, c in (run.get("checkpoints") or {}).items()
    )
    details = {k: run.get(k) for k in ("settings", "libraries", "device", "frames")}
    return (
        '<section id="run"><h2>Run</h2>'
        f"{run_times(run)}"
        f"<p>{_fusion_rule(run)}</p>"
        f"<table><tr><th>input</th><th>kind</th><th>bytes</th></tr>{inputs}</table>"
        f"<table><tr><th>checkpoint</th><th>path</th><th>format</th><th>sha256</th></tr>{checkpoints}</table>"
        "<details><summary>Settings, libraries, device, frame counts</summary>"
        f"<pre>{esc(json.dumps(details, indent=2))}</pre></details></section>"
    )


def render_page(
    *,
    title: str,
    summary: DriveSummary,
    run: Mapping[str, Any] | None,
    regions_plot: Picture,
    lanes_plot: Picture,
    timing_plot: Picture,
    samples: Sequence[Picture],
    samples_note: str = "",
    tracks_plot: Picture | None = None,
    colour_key: Picture | None = None,
    route_plot: Picture | None = None,
    disagreement: Sequence[Picture] = (),
) -> str:
    """The whole page as a string."""
    regions = (
        '<section id="regions"><h2>Regions per frame over the drive (cf. the paper\'s Fig. 13)</h2>'
        f"{_img(regions_plot)}</section>"
    )
    names = " + ".join(algorithm_info(name).label for name in summary.algorithms) or "Road"
    limited = _max_lanes(run or {}) is not None
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{esc(title)}</title><style>{CSS}</style></head><body>"
        f"<header><h1>{esc(title)}</h1><p>{esc(names)} road confidence: how each algorithm did on this "
        "drive</p></header><main>"
        f"{_warnings(run)}{_summary(summary, run)}{_failures(summary)}{regions}{_lanes(summary, lanes_plot)}"
        f"{_tracks(summary, tracks_plot)}{_route(route_plot)}"
        f"{_timing(summary, timing_plot)}"
        f"{_samples(samples, samples_note, colour_key, _algorithms_key(summary), limited)}"
        f"{_disagreement(disagreement)}"
        f"{_run(run)}"
        f"</main><script>{SCRIPT}</script></body></html>\n"
    )
