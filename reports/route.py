"""The drive's route for the report: where each processed frame was (its time placed on the GPS fixes of
``annotated.mcap``) and how confident the map was there, so a reviewer sees *where* detection failed.
No map tiles: longitude against latitude, in metres' proportions."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from mcap.reader import make_reader

from reports.errors import OutputReadError

_LOCATION = LocationFix.DESCRIPTOR.full_name


@dataclass(frozen=True, slots=True, eq=False)
class Route:
    """Per processed frame inside the GPS's time span: its latitude, longitude and mean confidence."""

    latitude: np.ndarray
    longitude: np.ndarray
    confidence: np.ndarray
    fixes: int


def read_fixes(mcap: Path) -> np.ndarray:
    """(N, 3) float64 of (time ns, latitude, longitude) of the file's ``foxglove.LocationFix`` messages
    that can be placed on a map, in time order; (0, 3) for a drive without GPS."""
    rows = []
    try:
        with open(mcap, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None:
                return np.zeros((0, 3))
            channels = summary.channels.values()
            topics = [c.topic for c in channels if summary.schemas[c.schema_id].name == _LOCATION]
            if not topics:
                return np.zeros((0, 3))
            for _, _, message in reader.iter_messages(topics=topics):
                fix = LocationFix.FromString(message.data)
                rows.append((message.log_time, fix.latitude, fix.longitude))
    except Exception as exc:  # the mcap reader reports damage as several exception types
        raise OutputReadError(f"cannot read the GPS fixes of {mcap}: {exc}") from exc
    out = np.array(rows, dtype=np.float64).reshape(-1, 3)
    placeable = np.isfinite(out).all(axis=1) & (np.abs(out[:, 1]) <= 90) & (np.abs(out[:, 2]) <= 180)
    out = out[placeable]  # the job writes none that is not; a file from elsewhere may hold some
    return out[np.argsort(out[:, 0], kind="stable")]


def route_of(fixes: np.ndarray, batches: Iterable[pa.RecordBatch]) -> Route | None:
    """The frames of ``batches`` (``stamp_ns``, ``log_time_ns``, ``status``, ``confidence_mean``) placed on
    the route by linear interpolation in time; None without two fixes, or without a processed frame in
    their span (a map of no frame is empty axes: no map at all)."""
    if len(fixes) < 2:
        return None
    lat, lon, conf = [], [], []
    lo, hi = fixes[0, 0], fixes[-1, 0]
    for batch in batches:
        stamp = batch.column("stamp_ns").to_numpy(zero_copy_only=False).astype(np.float64)
        log = batch.column("log_time_ns").to_numpy(zero_copy_only=False).astype(np.float64)
        t = np.where(stamp > 0, stamp, log)
        ok = np.asarray(batch.column("status").to_pylist(), dtype=object) == "ok"
        c = np.asarray(batch.column("confidence_mean").to_numpy(zero_copy_only=False), dtype=np.float64)
        keep = ok & (t >= lo) & (t <= hi) & np.isfinite(c)
        lat.append(np.interp(t[keep], fixes[:, 0], fixes[:, 1]))
        lon.append(np.interp(t[keep], fixes[:, 0], fixes[:, 2]))
        conf.append(c[keep])
    if not any(len(c) for c in conf):
        return None
    return Route(np.concatenate(lat), np.concatenate(lon), np.concatenate(conf), len(fixes))
