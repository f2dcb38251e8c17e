# ruff: noqa: E501  (the docstring's table rows are long)
"""``compare.mcap``: the change between two runs on the drive's timeline, to scrub in Foxglove beside the
runs' own ``annotated.mcap``.

For each image topic ``T`` of the drive, at each frame's time in the runs' own files:

| topic | schema | content |
|---|---|---|
| `T/compare/a`, `T/compare/b` | `foxglove.CompressedImage` | each run's C, colour-mapped as its own MCAP shows it |
| `T/compare/a/annotations`, `T/compare/b/annotations` | `foxglove.ImageAnnotations` | each run's regions over its map, copied from its MCAP |
| `T/compare/delta` | `foxglove.CompressedImage` | the change of C, absolute (the disagreement colour map: black unchanged) |
| `T/compare/stats` | JSON (`roadconf.CompareStats`) | the frame's row of `compare.parquet` |

``compare_layout.json`` beside it opens the three maps of each camera side by side above a plot of the
deltas.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

from reports.config import ReportsConfig
from reports.errors import OutputReadError
from reports.foxglove_layout import MAX_CAMERAS, image_panel, layout_document, side_by_side, split
from reports.image_codec import colormapped_png, encode_png
from reports.mcap_messages import (
    CONFIDENCE_ANNOTATIONS_SUFFIX,
    compressed_image,
    frame_id_for,
    message_sequence,
    message_time_ns,
)
from reports.mcap_writer import McapAnnotatedWriter

COMPARE_MCAP = "compare.mcap"
COMPARE_LAYOUT = "compare_layout.json"
A_SUFFIX, B_SUFFIX, DELTA_SUFFIX = "/compare/a", "/compare/b", "/compare/delta"
ANNOTATIONS = "/annotations"
STATS_SUFFIX = "/compare/stats"
STATS_KIND = "compare_stats"
STATS_SCHEMA_NAME = "roadconf.CompareStats"
#: The per-frame figures ``T/compare/stats`` carries (``compare.parquet``'s columns) and plots.
STATS_FIELDS = ("mean_abs_delta_c", "changed_share", "iou_c_half", "delta_lanes", "delta_agreement_min")
LABEL_FIELDS = ("f_a", "f_b", "delta_f")
PLOTTED = ("mean_abs_delta_c", "changed_share", "delta_lanes")

STATS_JSON_SCHEMA: dict[str, Any] = {
    "$schema": "http://json-schema.org/draft-07/schema#",
    "title": STATS_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "frame_index": {"type": "integer"},
        "status_change": {"type": "string"},
        **{name: {"type": ["number", "null"]} for name in (*STATS_FIELDS, *LABEL_FIELDS)},
    },
}


class CompareMcap:
    """``CompareMcap(path)``; ``frame(...)`` per frame; ``copy_annotations(a_mcap, b_mcap)``; ``close()``."""

    def __init__(self, path: Path, config: ReportsConfig) -> None:
        self.config = config
        self.writer = McapAnnotatedWriter(path, config)
        self.writer.add_json_kind(STATS_KIND, STATS_SCHEMA_NAME, STATS_JSON_SCHEMA)
        self.topics: list[str] = []

    def frame(
        self, row: dict[str, Any], a_png: bytes | None, b_png: bytes | None, delta_u8: np.ndarray | None
    ) -> None:
        """One frame's messages: ``row`` is its ``compare.parquet`` row plus ``log_time_ns``."""
        topic = row["topic"]
        if topic not in self.topics:
            self.topics.append(topic)
        ns = message_time_ns(row["stamp_ns"], row["log_time_ns"])
        sequence = message_sequence(row["frame_index"])
        frame_id = frame_id_for(topic)
        pictures = {A_SUFFIX: a_png, B_SUFFIX: b_png}
        for suffix, png in pictures.items():
            if png is not None:
                data = colormapped_png(png, self.config.confidence_colormap)
                self._image(topic + suffix, ns, sequence, frame_id, data)
        if delta_u8 is not None:
            data = colormapped_png(encode_png(delta_u8), self.config.disagreement_colormap)
            self._image(topic + DELTA_SUFFIX, ns, sequence, frame_id, data)
        stats = {name: row.get(name) for name in (*STATS_FIELDS, *LABEL_FIELDS)}
        stats.update(
            timestamp={"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
            frame_index=int(row["frame_index"]),
            status_change=row.get("status_change") or "",
        )
        payload = json.dumps(stats, allow_nan=False).encode()
        self.writer.write_message(topic + STATS_SUFFIX, STATS_KIND, ns, ns, sequence, payload)

    def _image(self, topic: str, ns: int, sequence: int, frame_id: str, data: bytes) -> None:
        message = compressed_image(ns, frame_id, data, "png").SerializeToString()
        self.writer.write_message(topic, "image", ns, ns, sequence, message)

    def copy_annotations(self, runs: Sequence[tuple[Path, str]]) -> None:
        """Each run's regions over its map (``T/confidence/annotations`` of its MCAP, ``(path, suffix)``),
        as ``T<suffix>/annotations``, for the topics compared."""
        for path, suffix in runs:
            wanted = {t + CONFIDENCE_ANNOTATIONS_SUFFIX: t for t in self.topics}
            try:
                with open(path, "rb") as f:
                    for _schema, channel, message in make_reader(f).iter_messages(topics=list(wanted)):
                        topic = wanted[channel.topic] + suffix + ANNOTATIONS
                        self.writer.write_message(
                            topic,
                            "annotations",
                            message.log_time,
                            message.publish_time,
                            message.sequence,
                            message.data,
                        )
            except (OSError, McapError, ValueError) as exc:
                raise OutputReadError(f"{path} is not a readable MCAP file: {exc}") from exc

    def close(self) -> Path:
        return self.writer.close()

    def abort(self) -> None:
        self.writer.abort()


def compare_layout(topics: Sequence[str]) -> dict[str, Any]:
    """Foxglove's layout of ``compare.mcap``: per camera (up to ``MAX_CAMERAS``) a row of A's map, B's
    and |ΔC|, each with its run's regions, and below them the plot of ``PLOTTED``."""
    config: dict[str, Any] = {}
    rows = []
    paths = []
    for k, topic in enumerate(topics[:MAX_CAMERAS]):
        panels = []
        for name, suffix in (("a", A_SUFFIX), ("b", B_SUFFIX), ("delta", DELTA_SUFFIX)):
            panel = f"Image!{name}{k}"
            annotations = [topic + suffix + ANNOTATIONS] if suffix != DELTA_SUFFIX else []
            config[panel] = image_panel(topic + suffix, annotations)
            panels.append(panel)
        rows.append(side_by_side(panels))
        paths += [
            {"value": f"{topic}{STATS_SUFFIX}.{field}", "enabled": True, "timestampMethod": "receiveTime"}
            for field in PLOTTED
        ]
    config["Plot!deltas"] = {"title": "per-frame change, B against A", "paths": paths, "showLegend": True}
    body = rows[0]
    for more in rows[1:]:
        body = split(body, more, "column", 50)
    return layout_document(config, split(body, "Plot!deltas", "column", 70))


def layout_bytes(topics: Sequence[str]) -> bytes:
    return (json.dumps(compare_layout(topics), indent=2, ensure_ascii=False) + "\n").encode()
