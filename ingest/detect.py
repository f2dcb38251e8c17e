"""What kind of input a path is, from its content more than its name.

ROS1 bags start with ``#ROSBAG V2.0``, MCAP files with ``\\x89MCAP0\\r\\n``; a ROS2 bag is a folder with
``metadata.yaml``; image folders hold image files; videos are recognised by suffix and must open.
Anything else is an ``IngestError`` with one sentence that names the path.
"""

from __future__ import annotations

from pathlib import Path

from ingest.errors import IngestError
from ingest.file_sources import IMAGE_SUFFIXES, VIDEO_SUFFIXES, image_files

ROS1_MAGIC = b"#ROSBAG V"
MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"

KINDS = ("ros1", "ros2", "mcap", "folder", "image", "video")


def _head(path: Path, size: int = 16) -> bytes:
    try:
        with path.open("rb") as bio:
            return bio.read(size)
    except PermissionError:
        raise IngestError(f"{path} cannot be read (permission denied).", str(path)) from None
    except OSError as err:
        raise IngestError(f"{path} cannot be read ({err.strerror or err}).", str(path)) from None


def _folder_kind(path: Path) -> str:
    if (path / "metadata.yaml").is_file():
        return "ros2"
    try:
        entries = list(path.iterdir())
    except PermissionError:
        raise IngestError(f"{path} is a folder that cannot be read (permission denied).", str(path)) from None
    except OSError as err:
        raise IngestError(
            f"{path} is a folder that cannot be read ({err.strerror or err}).", str(path)
        ) from None
    storages = [p.name for p in entries if p.suffix in {".db3", ".mcap"}]
    if storages:
        raise IngestError(
            f"{path} looks like a ROS2 bag ({', '.join(sorted(storages)[:3])}) but has no metadata.yaml; "
            "pass the .mcap file itself or restore metadata.yaml (ros2 bag reindex).",
            str(path),
        )
    if image_files(path):
        return "folder"
    if not entries:
        raise IngestError(f"{path} is an empty folder.", str(path))
    sub = _image_subfolders(path)
    hint = f" (its subfolders {', '.join(sub)} have images)" if sub else ""
    raise IngestError(
        f"{path} is a folder with no bag, no metadata.yaml and no image files{hint}.", str(path)
    )


def _image_subfolders(path: Path, depth: int = 3, limit: int = 3) -> list[str]:
    """Up to ``limit`` subfolders (``depth`` levels down at most) that hold images, for a hint."""
    found: list[str] = []
    level = [path]
    for _ in range(depth):
        below = []
        for folder in level:
            try:
                subs = sorted(p for p in folder.iterdir() if p.is_dir())
            except OSError:
                continue
            for sub in subs:
                try:
                    if image_files(sub):
                        found.append(str(sub.relative_to(path)))
                        if len(found) == limit:
                            return found
                except OSError:
                    continue
                below.append(sub)
        level = below
    return found


def detect_kind(path: Path) -> str:
    """One of ``KINDS`` for an input path; raises ``IngestError`` when it is none of them."""
    if not path.exists():
        raise IngestError(f"{path} does not exist.", str(path))
    if path.is_dir():
        return _folder_kind(path)
    if not path.is_file():
        raise IngestError(f"{path} is not a regular file or folder.", str(path))
    head = _head(path)
    if not head:
        raise IngestError(f"{path} is an empty file.", str(path))
    if head.startswith(ROS1_MAGIC):
        if not head.startswith(b"#ROSBAG V2.0"):
            version = head[len(ROS1_MAGIC) :].split(b"\n")[0].decode("ascii", "replace")
            raise IngestError(
                f"{path} is a ROS1 bag of format version {version}; only 2.0 is read.", str(path)
            )
        return "ros1"
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(SQLITE_MAGIC):
        raise IngestError(
            f"{path} is a ROS2 sqlite3 storage file; pass its bag folder (with metadata.yaml) instead.",
            str(path),
        )
    suffix = path.suffix.lower()
    if suffix in IMAGE_SUFFIXES:
        return "image"
    if suffix in VIDEO_SUFFIXES:
        return "video"
    raise IngestError(
        f"{path} is not a ROS1 bag, ROS2 bag, MCAP file, image folder, image or video.", str(path)
    )
