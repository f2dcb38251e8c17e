"""A labelling tool's file read back, each labelled image matched to the frame it is through the export's
``manifest.json`` (beside the file, or in the folder given).

An image is matched by the frame or the manifest's id where the file keeps them (Label Studio's
``data.roadconf_frame``, ``data.roadconf_id``), else by its name: the manifest's image name, alone or at
the end of the tool's (after a folder, or a prefix such as Label Studio's upload hash ``1a2b3c4d-``). An
image that matches nothing is listed as a label without a frame by the caller, never guessed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from labelling.coco import ANNOTATIONS_JSON, read_coco
from labelling.drawn import DrawnImage
from labelling.errors import LabellingError
from labelling.label_studio import TASKS_JSON, read_label_studio, task_frame, task_id
from labelling.manifest import MANIFEST_JSON, ManifestImage, read_manifest
from reports.text import shown

COCO, LABEL_STUDIO = "coco", "labelstudio"
#: Each format and the file its folder holds (a Label Studio export is named by Label Studio).
FILE_NAMES = {COCO: ANNOTATIONS_JSON, LABEL_STUDIO: None}
#: The labelling tools' formats, written by the export and read back.
FORMATS: tuple[str, ...] = tuple(FILE_NAMES)


@dataclass(frozen=True, slots=True)
class LabelledImage:
    """One labelled image: the frame it is (None: none of the manifest's), and what was drawn."""

    frame: ManifestImage | None
    drawn: DrawnImage

    @property
    def key(self) -> str:
        return self.frame.image if self.frame is not None else self.drawn.name


def _file_and_folder(fmt: str, path: Path) -> tuple[Path, Path]:
    if path.is_dir():
        name = FILE_NAMES[fmt]
        if name is None:
            found = sorted(p for p in path.glob("*.json") if p.name not in (MANIFEST_JSON, TASKS_JSON))
            if len(found) != 1:
                raise LabellingError(
                    f"give the Label Studio export's file itself: {shown(path)} holds "
                    f"{len(found)} candidate JSON files."
                )
            return found[0], path
        return path / name, path
    return path, path.parent


def _by_name(name: str, names: dict[str, ManifestImage]) -> ManifestImage | None:
    base = PurePosixPath(name.replace("\\", "/")).name
    if base in names:
        return names[base]
    tails = [
        entry for known, entry in names.items() if base.endswith(known) and base[-len(known) - 1] in "-_"
    ]
    return tails[0] if len(tails) == 1 else None


def read_labelled(fmt: str, path: Path) -> tuple[Path, list[LabelledImage]]:
    """The file read and every labelled image of it, with its frame: a ``coco`` or ``labelstudio`` file,
    or the folder holding it and its manifest."""
    if fmt not in FILE_NAMES:
        raise LabellingError(f"the labelling formats are {', '.join(FILE_NAMES)}, not {fmt!r}.")
    file, folder = _file_and_folder(fmt, Path(path))
    manifest = read_manifest(folder)
    names = {entry.name: entry for entry in manifest}
    by_id = {entry.id: entry for entry in manifest}
    out: list[LabelledImage] = []
    if fmt == COCO:
        for drawn in read_coco(file):
            out.append(LabelledImage(_by_name(drawn.name, names), drawn))
    else:
        by_key = {entry.key: entry for entry in manifest}
        for task in read_label_studio(file):
            key, ident = task_frame(task.data), task_id(task.data)
            if key is not None:
                frame = by_key.get(key)
            elif ident is not None:
                frame = by_id.get(ident)
            else:
                frame = _by_name(task.url, names)
            size = task.size or ((frame.width, frame.height) if frame is not None else (0, 0))
            out.append(LabelledImage(frame, task.drawn(size)))
    for item in out:
        frame = item.frame
        if frame is not None and (item.drawn.width, item.drawn.height) != (frame.width, frame.height):
            raise LabellingError(
                f"{shown(file)}: {item.drawn.name!r} is {item.drawn.width}x{item.drawn.height}, but its "
                f"frame ({frame.image}) is {frame.width}x{frame.height}."
            )
    return file, out


__all__ = ["COCO", "FILE_NAMES", "FORMATS", "LABEL_STUDIO", "LabelledImage", "read_labelled"]
