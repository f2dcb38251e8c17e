"""``compare.html``: one self-contained page (images as data URIs) of what changed from run A to run B.

What differs between the runs first; then cards (frames compared, the share of pixels changed, frames
better and worse where labels are given); mean |ΔC| and Δ lanes along the drive, per frame (the frame
axis of the report's Fig. 13), or as each bin's lowest to highest on a long drive; and the
``TOP_FRAMES`` frames that changed most (the worst first with labels) as A | B | |ΔC| over the frame,
each rebuilt from its run's own MCAP. A fleet's page holds a row per drive, each linking to its drive's.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from comparison.drive import DriveComparison, TopFrame
from comparison.run_diff import difference_lines
from reports.html_page import CSS, Picture, data_uri, esc
from reports.image_codec import colorize_confidence
from reports.layout import ANNOTATED_MCAP
from reports.row import info_from_row
from reports.samples import read_frame_messages, render_overlay, thumbnail_jpeg

COMPARE_HTML = "compare.html"
_THUMB = 360
_OWN_CSS = """
.triple{display:grid;grid-template-columns:repeat(3,1fr);gap:.4em;margin:.2em 0 1.2em}
.triple figure{margin:0}.triple img{width:100%}
table.drives td,table.drives th{padding:.2em .6em;text-align:right}
table.drives td:first-child,table.drives th:first-child{text-align:left}
"""


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, pil_kwargs={"compress_level": 1})
    return buf.getvalue()


def along_drive(result: DriveComparison) -> bytes:
    """Mean |ΔC| and Δ lanes over the drive's frames (both ok), one panel each."""
    fig = Figure(figsize=(7.2, 4.2))
    axes = fig.subplots(2, 1, sharex=True)
    fig.subplots_adjust(left=0.11, right=0.98, top=0.93, bottom=0.12, hspace=0.25)
    for ax, series, title, color in (
        (axes[0], result.mean_delta_series, "mean |ΔC| of each frame", "#1f77b4"),
        (axes[1], result.lanes_series, "Δ lanes (B − A)", "#d1495b"),
    ):
        edges = np.append(series.starts, series.frames)
        low, high = series.low, series.high
        if series.bin_frames == 1:
            x = series.starts
            ax.step(x, high, where="mid", color=color, lw=1.3, marker="o" if len(x) <= 60 else None, ms=3)
        else:
            ax.stairs(high, edges, baseline=low, fill=True, color=color, alpha=0.35, lw=0)
            ax.stairs(
                high, edges, color=color, lw=0.8, label=f"lowest to highest of {series.bin_frames} frames"
            )
            ax.legend(fontsize=8, loc="upper right")
        ax.set_title(title, fontsize=10, y=1.0)
        ax.grid(alpha=0.3)
    axes[1].yaxis.set_major_locator(MaxNLocator(integer=True))
    axes[1].set_xlabel("frame (in A's order)")
    return _png(fig)


def _cards(summary: Mapping[str, Any]) -> str:
    cards = [
        (
            "frames compared",
            f"{summary['frames_compared']:,}",
            f"{summary['frames_ok_in_both']:,} ok in both",
        ),
        (
            "pixels changed",
            f"{100 * summary['share_changed']:.2f} %",
            f"C moved by more than 0.25; {summary['frames_changed']:,} frames with any",
        ),
        ("mean |ΔC|", f"{summary['mean_abs_delta_c']:.4f}", "over the frames ok in both"),
        ("status changes", f"{summary['status_changes']:,}", "ok → failed and back"),
        (
            "in one run only",
            f"{summary['frames_only_in_a']:,} / {summary['frames_only_in_b']:,}",
            "frames only in A / only in B",
        ),
    ]
    labels = summary.get("labels")
    if labels:
        cards.append(
            (
                "B against A (labels)",
                f"{labels['better']:,} better · {labels['worse']:,} worse",
                f"{labels['unchanged']:,} unchanged (|ΔF| < 0.01) of {labels['frames']:,} labelled",
            )
        )
        a, b = labels["a"], labels["b"]
        cards.append(
            ("MaxF A → B", f"{a['max_f']:.4f} → {b['max_f']:.4f}", f"AP {a['ap']:.4f} → {b['ap']:.4f}")
        )
        cards.append(("ECE A → B", f"{a['ece']:.4f} → {b['ece']:.4f}", "calibration: lower is better"))
    cells = "".join(
        f'<div class="card"><div class="label">{esc(t)}</div><div class="value">{esc(v)}</div>'
        f'<div class="note">{esc(n)}</div></div>'
        for t, v, n in cards
    )
    return f'<div class="cards">{cells}</div>'


def _jpeg_uri(image: np.ndarray | None) -> str:
    if image is None:
        return ""
    return data_uri(Picture("frame.jpg", thumbnail_jpeg(image, _THUMB), "image/jpeg", ""))


def _delta_over(image: np.ndarray | None, delta_u8: np.ndarray | None, colormap: str) -> np.ndarray | None:
    if image is None or delta_u8 is None:
        return None
    h, w = image.shape[:2]
    delta = cv2.resize(colorize_confidence(delta_u8, colormap), (w, h), interpolation=cv2.INTER_NEAREST)
    moved = cv2.resize((delta_u8 > 0).view(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
    out = image.copy()
    blended = cv2.addWeighted(image, 0.35, delta, 0.65, 0.0)
    cv2.copyTo(blended, moved, out)
    return out


def _top_frames(top: Sequence[TopFrame], folders: tuple[Path, Path], colormap: str, labelled: bool) -> str:
    if not top:
        return "<p>No frame is ok in both runs.</p>"
    infos_a = [info_from_row(t.row_a) for t in top]
    infos_b = [info_from_row(t.row_b) for t in top]
    seen_a = read_frame_messages(folders[0] / ANNOTATED_MCAP, infos_a)
    seen_b = read_frame_messages(folders[1] / ANNOTATED_MCAP, infos_b)
    parts = []
    for t, info, ma, mb in zip(top, infos_a, seen_a, seen_b, strict=True):
        f = t.figures
        said = f"{info.topic} frame {info.index}" + (f" ({Path(info.file).name})" if info.file else "")
        if f.get("status_change"):
            said += f": {f['status_change']}"
        elif f.get("mean_abs_delta_c") is not None:
            said += f": mean |ΔC| {f['mean_abs_delta_c']:.4f}, {100 * f['changed_share']:.1f} % changed"
        if labelled and f.get("delta_f") is not None:
            said += f", F {f['f_a']:.3f} → {f['f_b']:.3f}"
        pictures = (
            ("A", render_overlay(ma)),
            ("B", render_overlay(mb)),
            ("|ΔC|", _delta_over(ma.image, t.delta_u8, colormap)),
        )
        cells = "".join(
            f'<figure><img src="{_jpeg_uri(image)}" alt="{esc(name)}">'
            f"<figcaption>{esc(name)}</figcaption></figure>"
            if image is not None
            else f"<figure><figcaption>{esc(name)}: no picture</figcaption></figure>"
            for name, image in pictures
        )
        parts.append(f'<h3>{esc(said)}</h3><div class="triple">{cells}</div>')
    return "".join(parts)


def _page(title: str, body: str) -> str:
    return (
        f'<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{esc(title)}</title>'
        f"<style>{CSS}{_OWN_CSS}</style></head><body><main><h1>{esc(title)}</h1>{body}</main></body></html>\n"
    )


def _header(paths: tuple[Path, Path], differences: list[dict[str, Any]]) -> str:
    items = "".join(f"<li>{esc(line)}</li>" for line in difference_lines(differences))
    return (
        f"<p>A: <code>{esc(paths[0])}</code><br>B: <code>{esc(paths[1])}</code></p>"
        f"<h2>What differs between the runs</h2><ul>{items}</ul>"
    )


def drive_page(
    result: DriveComparison,
    folders: tuple[Path, Path],
    differences: list[dict[str, Any]],
    colormap: str,
) -> str:
    """The page of one drive's comparison."""
    summary = result.summary()
    labelled = "labels" in summary
    plot = Picture(
        "along_drive.png", along_drive(result), "image/png", "mean |ΔC| and Δ lanes along the drive"
    )
    order = "the worst ΔF first" if labelled else "the largest mean |ΔC| first"
    body = (
        _header(folders, differences)
        + _cards(summary)
        + f'<h2>Along the drive</h2><img class="plot" src="{data_uri(plot)}" alt="{esc(plot.alt)}">'
        + f"<h2>The frames that changed most ({order})</h2>"
        + _top_frames(result.top, folders, colormap, labelled)
    )
    return _page(f"B against A: {result.drive}", body)


def fleet_page(
    summary: Mapping[str, Any],
    drives: Sequence[Mapping[str, Any]],
    paths: tuple[Path, Path],
    differences: list[dict[str, Any]],
) -> str:
    """The page of two fleets compared: the pooled cards and a row per drive, linking to its page."""
    rows = "".join(
        f'<tr><td><a href="{esc(d["drive"])}/{COMPARE_HTML}">{esc(d["drive"])}</a></td>'
        f"<td>{d['frames_compared']:,}</td><td>{100 * d['share_changed']:.2f} %</td>"
        f"<td>{d['mean_abs_delta_c']:.4f}</td><td>{d['status_changes']:,}</td></tr>"
        for d in drives
    )
    table = (
        '<table class="drives"><tr><th>drive</th><th>frames</th><th>pixels changed</th>'
        f"<th>mean |ΔC|</th><th>status changes</th></tr>{rows}</table>"
    )
    only = ""
    if summary.get("drives_only_in_a") or summary.get("drives_only_in_b"):
        only = (
            f"<p>Drives only in A: {esc(', '.join(summary['drives_only_in_a']) or 'none')}; only in B: "
            f"{esc(', '.join(summary['drives_only_in_b']) or 'none')}.</p>"
        )
    body = _header(paths, differences) + _cards(summary) + "<h2>Drives</h2>" + table + only
    return _page("B against A: a fleet", body)
