"""``manifest.json``: which frame of which job each exported image is, so that labels made on the
images find their frames again (``evaluation.road_labels``'s ``coco`` and ``labelstudio`` formats).

A frame is known by its drive, topic, frame index and header stamp (``frame_key``): the same in every
run of the same recording, a re-run or a fleet's drive alike, wherever the job's folder has moved.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from labelling.errors import LabellingError
from labelling.json_file import count, read_json
from reports.durable import write_bytes_durably
from reports.text import shown

MANIFEST_JSON = "manifest.json"
#: Where the images go, beside the manifest.
IMAGES_DIR = "images"
#: What the manifest says it is, and its version.
KIND, VERSION = "roadconf.labels", 1

FrameKey = tuple[str, str, int, int]


@dataclass(frozen=True, slots=True)
class ManifestImage:
    """One exported image and the frame it is: ``id`` is its COCO image id and Label Studio task's."""

    id: int
    image: str  # its path under the export's folder: images/NAME
    job: str  # the job's (or the fleet drive's) folder
    drive: str
    topic: str
    frame_index: int
    stamp_ns: int
    source: str
    file: str
    width: int
    height: int
    why: str  # why it was chosen ("agreement 0.41", "failed: decode_error", "every 10th")
    image_from: str  # "file" (copied as recorded) or "mcap" (decoded from the job's annotated.mcap)

    @property
    def key(self) -> FrameKey:
        return frame_key(self.drive, self.topic, self.frame_index, self.stamp_ns)

    @property
    def name(self) -> str:
        """The image's file name, which labelling tools keep (often behind a prefix of their own)."""
        return Path(self.image).name


def frame_key(drive: Any, topic: Any, frame_index: Any, stamp_ns: Any) -> FrameKey:
    """A frame as the manifest names it (a ``frames.parquet`` row's ``drive``, ``topic``, ...)."""
    return (str(drive), str(topic), int(frame_index), int(stamp_ns))


def write_manifest(folder: Path, header: Mapping[str, Any], images: Sequence[ManifestImage]) -> Path:
    """``folder/manifest.json``, written durably."""
    document = {"kind": KIND, "version": VERSION, **header, "images": [asdict(i) for i in images]}
    text = json.dumps(document, indent=1, ensure_ascii=False) + "\n"
    return write_bytes_durably(folder / MANIFEST_JSON, text.encode("utf-8"))


_TEXT = {f.name for f in fields(ManifestImage) if f.type == "str"}
_INTS = {f.name for f in fields(ManifestImage) if f.type == "int"}


def read_manifest(folder: Path) -> list[ManifestImage]:
    """The images of the manifest in ``folder``, checked; one sentence when it is missing or not one."""
    path = folder / MANIFEST_JSON
    if not path.is_file():
        raise LabellingError(
            f"{shown(folder)} has no {MANIFEST_JSON}: the labels' frames are found through the manifest "
            "roadconf export labels wrote beside them (keep it with the label file)."
        )
    document = read_json(path, "the manifest")
    if (
        not isinstance(document, dict)
        or document.get("kind") != KIND
        or not isinstance(document.get("images"), list)
    ):
        raise LabellingError(f"{shown(path)} is not a manifest of roadconf export labels.")
    out = []
    for n, entry in enumerate(document["images"]):
        if not isinstance(entry, dict):
            raise LabellingError(f"{shown(path)}: image {n} is not an object.")
        bad = [k for k in _TEXT if not isinstance(entry.get(k), str)]
        bad += [
            k
            for k in _INTS
            if not count(entry.get(k)) and not (k == "stamp_ns" and isinstance(entry.get(k), int))
        ]
        if bad:
            raise LabellingError(f"{shown(path)}: image {n} has no valid {sorted(bad)[0]!r}.")
        out.append(ManifestImage(**{f.name: entry[f.name] for f in fields(ManifestImage)}))
    return out


__all__ = [
    "IMAGES_DIR",
    "MANIFEST_JSON",
    "FrameKey",
    "ManifestImage",
    "frame_key",
    "read_manifest",
    "write_manifest",
]
