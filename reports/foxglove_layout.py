"""A Foxglove layout for ``annotated.mcap``: import it (Layouts → Import from file) and the drive opens
with each camera's frame and its annotations and lane tracks, the confidence map with its own
annotations, the temporal map, and a plot of the per-frame counts.

The layout is Foxglove's JSON (``configById`` of panels, a ``layout`` tree of splits); only the
panels' topics and message paths are set, so Foxglove fills the rest with its defaults.
"""

from __future__ import annotations

import json
from collections.abc import Collection, Sequence
from typing import Any

from reports.mcap_messages import (
    ANNOTATIONS_SUFFIX,
    CALIBRATION_SUFFIX,
    CONFIDENCE_ANNOTATIONS_SUFFIX,
    CONFIDENCE_SUFFIX,
    IMAGE_SUFFIX,
    STATS_SUFFIX,
    TEMPORAL_SUFFIX,
    TRACKS_SUFFIX,
)

#: Cameras laid out side by side at most; a drive with more gets the first ones (any can be picked
#: in Foxglove's panel settings).
MAX_CAMERAS = 3
#: The ``T/stats`` fields plotted over the drive.
PLOTTED = ("lanenet_lanes", "enet_regions", "confidence_mean", "agreement_min")


def image_panel(topic: str, annotations: Sequence[str], calibration: str | None = None) -> dict[str, Any]:
    """An Image panel's config: ``topic`` with ``annotations`` over it."""
    mode: dict[str, Any] = {"imageTopic": topic, "annotations": {a: {"visible": True} for a in annotations}}
    if calibration is not None:
        mode["calibrationTopic"] = calibration
    return {"imageMode": mode}


def split(first: Any, second: Any, direction: str, percent: float) -> dict[str, Any]:
    """Two parts of a layout, ``first`` taking ``percent`` of a ``row`` or a ``column``."""
    return {"first": first, "second": second, "direction": direction, "splitPercentage": percent}


def side_by_side(panels: list[str]) -> Any:
    """Panels side by side, each the same width."""
    if len(panels) == 1:
        return panels[0]
    return split(panels[0], side_by_side(panels[1:]), "row", 100 / len(panels))


def layout_for(
    topics: Sequence[str], calibrated: Collection[str] = (), gps: Sequence[str] = ()
) -> dict[str, Any]:
    """The layout of a drive whose image topics are ``topics``: per camera (up to ``MAX_CAMERAS``) a
    column of its frame (with its calibration, for the ``calibrated`` ones), its confidence map and
    its temporal map, and below them the plot of the counts, beside a map of the route when the drive
    has ``gps`` topics."""
    config: dict[str, Any] = {}
    columns = []
    plot_paths = []
    for k, topic in enumerate(topics[:MAX_CAMERAS]):
        frame, conf, temporal = f"Image!frame{k}", f"Image!confidence{k}", f"Image!temporal{k}"
        calibration = topic + CALIBRATION_SUFFIX if topic in calibrated else None
        config[frame] = image_panel(
            topic + IMAGE_SUFFIX, [topic + ANNOTATIONS_SUFFIX, topic + TRACKS_SUFFIX], calibration
        )
        config[conf] = image_panel(topic + CONFIDENCE_SUFFIX, [topic + CONFIDENCE_ANNOTATIONS_SUFFIX])
        config[temporal] = image_panel(topic + TEMPORAL_SUFFIX, [])
        columns.append(split(frame, split(conf, temporal, "row", 50), "column", 60))
        plot_paths += [
            {"value": f"{topic}{STATS_SUFFIX}.{field}", "enabled": True, "timestampMethod": "receiveTime"}
            for field in PLOTTED
        ]
    config["Plot!counts"] = {"title": "per-frame counts", "paths": plot_paths, "showLegend": True}
    bottom: Any = "Plot!counts"
    if gps:
        config["map!route"] = {"layer": "map", "disabledTopics": []}
        bottom = split("Plot!counts", "map!route", "row", 60)
    body = side_by_side(columns) if columns else None
    return layout_document(config, split(body, bottom, "column", 75) if body is not None else bottom)


def layout_document(config: dict[str, Any], layout: Any) -> dict[str, Any]:
    """A whole layout: its panels' ``config`` (by id) arranged as ``layout``."""
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": layout,
    }


def layout_json(topics: Sequence[str], calibrated: Collection[str] = (), gps: Sequence[str] = ()) -> bytes:
    """``layout_for(...)`` as the file's bytes."""
    return (json.dumps(layout_for(topics, calibrated, gps), indent=2, ensure_ascii=False) + "\n").encode()
