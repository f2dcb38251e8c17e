"""``write_drive``: a synthetic drive as a real ROS1 bag in ATLASCAR2's style, with its truth beside it.

The bag holds ``sensor_msgs/Image`` frames in ``bayer_rggb8`` (the raw mosaic a Flea3 sends) and a
``sensor_msgs/CameraInfo`` with the intrinsics used for every frame, header stamps at ``fps``,
written with ``rosbags`` in LZ4 chunks. The truth folder, when asked for, holds per frame the
Cityscapes train-id map, the lane-line instance map and the road mask as PNGs, all frames' TuSimple
labels in ``labels.json`` (one JSON object per line), and ``drive.json`` saying how to regenerate it
all (``drive_scene(seed, index)`` at the same size gives the same frame).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_typestore

from ingest.naming import SYNTHETIC_CALLERID
from ingest.side_topics import calibration_topic
from synthetic.config import DEFAULT_CONFIG, SyntheticConfig
from synthetic.errors import SyntheticError
from synthetic.layout import drive_scene
from synthetic.mosaic import bayer_mosaic
from synthetic.render import SyntheticFrame, check_size, render_frame

IMAGE_TYPE = "sensor_msgs/msg/Image"
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
ENCODING = "bayer_rggb8"
LABELS = "labels.json"
DESCRIPTION = "drive.json"

_STORE = get_typestore(Stores.ROS1_NOETIC)


@dataclass(frozen=True)
class WrittenDrive:
    """What ``write_drive`` wrote."""

    path: Path
    frames: int
    size: tuple[int, int]
    stamps_ns: tuple[int, ...]
    image_topic: str
    info_topic: str
    camera_matrix: np.ndarray
    truth_dir: Path | None


def frame_name(index: int) -> str:
    """Base name of frame ``index``'s truth files (and its ``raw_file`` in ``labels.json``)."""
    return f"{index:06d}"


def stamps(frames: int, fps: float, start_ns: int) -> list[int]:
    """Header stamps of ``frames`` frames at ``fps`` (no drift: each is rounded from the start)."""
    return [start_ns + round(i * 1e9 / fps) for i in range(frames)]


def _header(stamp_ns: int, frame_id: str, seq: int) -> Any:
    stamp = _STORE.types["builtin_interfaces/msg/Time"](
        sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000
    )
    return _STORE.types["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame_id)


def image_message(bgr: np.ndarray, stamp_ns: int, frame_id: str, seq: int) -> bytes:
    """A serialized ROS1 ``sensor_msgs/Image`` holding the ``bayer_rggb8`` mosaic of a BGR frame."""
    raw = bayer_mosaic(bgr, "rggb")
    msg = _STORE.types[IMAGE_TYPE](
        header=_header(stamp_ns, frame_id, seq),
        height=raw.shape[0],
        width=raw.shape[1],
        encoding=ENCODING,
        is_bigendian=0,
        step=raw.shape[1],
        data=raw.reshape(-1),
    )
    return bytes(_STORE.serialize_ros1(msg, IMAGE_TYPE))


def camera_info_message(
    k: np.ndarray, size: tuple[int, int], stamp_ns: int, frame_id: str, seq: int
) -> bytes:
    """A serialized ROS1 ``sensor_msgs/CameraInfo``: intrinsics ``k``, no distortion, ``P = [K | 0]``."""
    width, height = size
    projection = np.zeros((3, 4))
    projection[:, :3] = k
    roi = _STORE.types["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    msg = _STORE.types[INFO_TYPE](
        header=_header(stamp_ns, frame_id, seq),
        height=height,
        width=width,
        distortion_model="plumb_bob",
        D=np.zeros(5),
        K=np.asarray(k, np.float64).reshape(-1),
        R=np.eye(3).reshape(-1),
        P=projection.reshape(-1),
        binning_x=0,
        binning_y=0,
        roi=roi,
    )
    return bytes(_STORE.serialize_ros1(msg, INFO_TYPE))


def _check(path: Path, frames: int, size: tuple[int, int], fps: float, topic: str, overwrite: bool):
    if frames < 1:
        raise SyntheticError(f"a drive needs at least 1 frame, got {frames}")
    width, height = check_size(size)
    if width % 2 or height % 2:
        raise SyntheticError(f"a Bayer image needs an even width and height, got {width}x{height}")
    if not fps > 0:
        raise SyntheticError(f"fps must be > 0, got {fps}")
    if not topic.startswith("/") or topic.endswith("/") or " " in topic:
        raise SyntheticError(
            f"topic must be an absolute ROS name such as /top_right_camera/image_raw, got {topic!r}"
        )
    if not path.parent.is_dir():
        raise SyntheticError(f"cannot write {path}: folder {path.parent} does not exist")
    if path.exists() and not overwrite:
        raise SyntheticError(f"{path} already exists (pass overwrite=True, or --force, to replace it)")
    return width, height


def write_drive(
    path: str | os.PathLike[str],
    n_frames: int,
    seed: int,
    size: tuple[int, int] = (1280, 720),
    fps: float | None = None,
    topic: str | None = None,
    *,
    truth_dir: str | os.PathLike[str] | None = None,
    info_topic: str | None = None,
    overwrite: bool = False,
    config: SyntheticConfig = DEFAULT_CONFIG,
    progress: Callable[[int, SyntheticFrame], None] | None = None,
) -> WrittenDrive:
    """Render frames ``0 .. n_frames - 1`` of drive ``seed`` into a ROS1 bag at ``path``.

    ``fps`` and ``topic`` default to the config's (15 fps on ``/top_right_camera/image_raw``);
    ``info_topic`` to the image topic's ``camera_info`` sibling. The bag is written to a
    ``.part`` file and renamed when complete, so a crash never leaves a bag that looks whole.
    ``progress(index, frame)`` is called after each frame. Raises ``SyntheticError`` for bad requests.
    """
    path = Path(path)
    fps = config.fps if fps is None else fps
    topic = config.image_topic if topic is None else topic
    size = _check(path, n_frames, size, fps, topic, overwrite)
    info_topic = info_topic or calibration_topic(topic)
    config = replace(config, fps=fps)
    truth = Path(truth_dir) if truth_dir is not None else None
    if truth is not None:
        try:
            truth.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise SyntheticError(f"cannot make the truth folder {truth}: {err.strerror}") from None
    times = stamps(n_frames, fps, config.start_ns)
    partial = path.with_name(path.name + ".part")
    partial.unlink(missing_ok=True)
    writer = Writer(partial)
    writer.set_compression(Writer.CompressionFormat.LZ4)
    k = None
    labels = []
    try:
        with writer:
            # marked as roadconf synth's: a job knows the drive for a synthetic one (the demo checkpoints'
            # own kind of road) whatever the bag is called
            mark = {"typestore": _STORE, "callerid": SYNTHETIC_CALLERID}
            image_conn = writer.add_connection(topic, IMAGE_TYPE, **mark)
            info_conn = writer.add_connection(info_topic, INFO_TYPE, **mark)
            for index, stamp in enumerate(times):
                frame = render_frame(drive_scene(seed, index, config), size, config)
                k = frame.camera_matrix
                log_time = stamp + config.record_delay_ns
                writer.write(info_conn, log_time, camera_info_message(k, size, stamp, config.frame_id, index))
                writer.write(image_conn, log_time, image_message(frame.bgr, stamp, config.frame_id, index))
                if truth is not None:
                    _write_truth(truth, index, frame)
                    labels.append(
                        {**frame.tusimple_label(frame_name(index)), "index": index, "stamp_ns": stamp}
                    )
                if progress is not None:
                    progress(index, frame)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    partial.replace(path)
    if truth is not None:
        with (truth / LABELS).open("w") as out:
            out.writelines(json.dumps(label) + "\n" for label in labels)
        description = {
            "bag": str(path),
            "seed": seed,
            "frames": n_frames,
            "size": list(size),
            "fps": fps,
            "image_topic": topic,
            "info_topic": info_topic,
            "start_ns": config.start_ns,
            "camera_matrix": np.asarray(k).tolist(),
            "files": {
                "classes": "NNNNNN_trainIds.png",
                "lanes": "NNNNNN_lanes.png",
                "road": "NNNNNN_road.png",
            },
            "regenerate": "render_frame(drive_scene(seed, index, config), size) of synthetic",
            "config": asdict(config),
        }
        (truth / DESCRIPTION).write_text(json.dumps(description, indent=2) + "\n")
    return WrittenDrive(path, n_frames, size, tuple(times), topic, info_topic, np.asarray(k), truth)


def _write_truth(folder: Path, index: int, frame: SyntheticFrame) -> None:
    name = frame_name(index)
    for suffix, image in (
        ("trainIds", frame.class_map),
        ("lanes", frame.lane_instances),
        ("road", frame.road_mask.astype(np.uint8) * 255),
    ):
        target = folder / f"{name}_{suffix}.png"
        if not cv2.imwrite(str(target), image):
            raise SyntheticError(f"could not write {target}")
