# ruff: noqa: E501  (the docstring's table rows are long)
r"""The columns of ``frames.parquet``: one row per image message considered, in the order processed.

| column | type | meaning |
|---|---|---|
| `drive` | string | the drive's name (a fleet's drive, or the job's `--drive-name`, by default its first input's name): one query over a fleet's tables tells the drives apart |
| `source`, `topic` | string | input path and topic, as valid Unicode: a byte of a path that is not UTF-8 (Linux paths are bytes) is written `\xNN` |
| `source_bytes` | binary | the source path's exact bytes when it is not UTF-8, null otherwise (`os.fsdecode` gives Python's path back) |
| `frame_index` | int64 | 0-based index within (source, topic) |
| `stamp_ns`, `log_time_ns` | int64 | header stamp, bag record time |
| `width`, `height` | int32 | input image size |
| `encoding` | string | the message's image encoding (`bgr8`, `jpeg`, ...) |
| `frame_id` | string | the message's `header.frame_id` (the camera's coordinate frame; `""` for folders, videos and messages without one) |
| `file` | string | the file the frame was read from: an image folder's image file, else the source itself (a bag, a video); as valid Unicode, as `source` |
| `status`, `error` | string | `ok`, or an error kind with its message (`""` when ok) |
| `enet_road_png` | binary | PNG, 1-bit (1 = road; OpenCV reads it as 0/255), ENet's road-class mask at the network's output size, before post-processing |
| `lanenet_binary_png` | binary | PNG, 1-bit (1 = lane; OpenCV reads it as 0/255), LaneNet's binary argmax at its output size, before post-processing |
| `lanenet_instances_png` | binary | PNG uint8, lane cluster id + 1 after the top is cleared, before blob removal; 0 = none |
| `confidence_png` | binary | PNG uint8, round(255 × C_M) at the output resolution |
| `enet_regions`, `lanenet_lines`, `lanenet_lanes` | int32 | counts after post-processing (the count columns that predate the registry of algorithms: 0 when that algorithm did not take part) |
| `region_source` | list\<string\> | one entry per region, the name of the algorithm that found it (one of the run's `--algorithms`: built in `enet`, `lanenet`, `classical`, or a plug-in's), grouped in the run's order of algorithms (by default ENet's first, then lanes left to right) |
| `region_area` | list\<int64\> | region area in output-resolution pixels, same order |
| `region_solidity` | list\<double\> | region area / convex hull area, same order |
| `region_weight` | list\<double\> | the region's weight in the fusion sum, same order |
| `algorithm_regions` | map\<string, int32\> | regions per algorithm, every algorithm of the run in its order (0 for one that found none): `algorithm_regions['classical']` |
| `agreement_iou` | map\<string, double\> | per pair of algorithms (`"enet\|lanenet"`, in the run's order): the IoU of their roads (the union of each one's regions, at the output resolution); 1 when neither found road |
| `agreement_min` | double | the lowest of `agreement_iou`: how much the algorithms disagree on this frame (null with fewer than two algorithms) |
| `disagreement_mean` | double | mean over the map of the per-pixel disagreement 4·p·(1 − p), p the share of algorithms saying "road" there (0: all agree; the map is `T/disagreement` in the MCAP) |
| `confidence_mean` | double | mean of C_M over the map |
| `confidence_nonzero` | double | fraction of map pixels with C_M > 0 |
| `has_map` | bool | some pixel of the map is above 0 |
| `over_lane_limit` | bool | the lane source (the first algorithm of the run whose regions are lanes: LaneNet by default) found more lanes than post-processing allows |
| `ego_lane` | int32 | the index among the lane source's lanes (left to right) of the vehicle's own, the lane under the image's bottom centre; null when there is none |
| `line_fit` | list\<list\<double\>\> | per lane line, left to right: the coefficients [c0, c1, c2] of its robust fit x = c0 + c1·y + c2·y², in pixels of the input image |
| `line_rows` | list\<list\<double\>\> | per lane line: [top, bottom], the rows of the input image it covers (the fit holds there) |
| `lane_track_ids` | list\<int32\> | per lane line, same order: its track id, the same from frame to frame while the line is seen (per source and topic, from 0) |
| `lanes_held` | int32 | the lane source's lane count with hysteresis: a lane missing from a frame or two while its line's track lives on is still counted; a new count is taken once it has lasted `track_max_missed + 1` frames in a row (per source and topic) |
| `confidence_temporal_png` | binary | PNG uint8, round(255 × C_T), the temporally fused map C_T(t) = α·C_M(t) + (1 − α)·C_T(t−1) of the frame's source and topic |
| `confidence_temporal_mean` | double | mean of C_T over the map |
| `cluster_capped` | bool | the lane pixels exceeded the mean-shift point cap: a seeded sample was clustered and the rest assigned to the nearest mode |
| `warm_up` | bool | the frame was in its session's first batch through the networks, whose times include the runtime's one-off set-up (the report's stage times leave it out) |
| `t_decode_ms` … `t_fusion_ms` | double | milliseconds per stage: decode, preprocess, enet, lanenet, cluster, postproc, fusion; on OpenVINO, where two frames and both networks run at once, `t_enet_ms`/`t_lanenet_ms` are each frame's latency (overlapping, not shares of the wall time) |

`lane_track_ids`, `lanes_held` and the two `confidence_temporal_*` columns are the temporal pass's,
computed in the order of the frames once every unit of work has landed (so they depend neither on how
the drive was cut into units nor on a kill and resume).
Rows whose `status` is not `ok` have nulls in every result column (masks, counts, region lists,
confidence statistics and flags); their timings are kept where a stage ran. A stage that did not run
has a null timing. The masks decode with `cv2.imdecode(..., cv2.IMREAD_UNCHANGED)` or with
`reports.parquet_reader`. The file's key-value metadata holds `roadconf.schema_version`.
"""

from __future__ import annotations

import pyarrow as pa

from reports.records import STAGES

#: 2: the drive and warm_up columns; 3: source_bytes; 4: ego_lane, line_fit, line_rows and the
#: temporal pass's columns; 5: algorithm_regions and the algorithms' agreement; 6: lanes_held; 7: file.
SCHEMA_VERSION = "7"

#: The binary PNG columns and the record field each one encodes.
PNG_COLUMNS: dict[str, str] = {
    "enet_road_png": "enet_road",
    "lanenet_binary_png": "lanenet_binary",
    "lanenet_instances_png": "lanenet_instances",
    "confidence_png": "confidence",
}

#: The temporal pass's columns (``job.temporal_pass``): null in the parts, filled as they are merged.
TEMPORAL_COLUMNS: tuple[str, ...] = (
    "lane_track_ids",
    "lanes_held",
    "confidence_temporal_png",
    "confidence_temporal_mean",
)

TIMING_COLUMNS: tuple[str, ...] = tuple(f"t_{stage}_ms" for stage in STAGES)
#: The columns that say how a run went rather than what a frame holds: its times, and whether it was
#: in a session's warm-up batch. Two runs of one job (a resumed one, say) differ there only.
RUN_COLUMNS: tuple[str, ...] = (*TIMING_COLUMNS, "warm_up")

FRAMES_SCHEMA: pa.Schema = pa.schema(
    [
        pa.field("drive", pa.string(), nullable=False),
        pa.field("source", pa.string(), nullable=False),
        pa.field("source_bytes", pa.binary()),
        pa.field("topic", pa.string(), nullable=False),
        pa.field("frame_index", pa.int64(), nullable=False),
        pa.field("stamp_ns", pa.int64(), nullable=False),
        pa.field("log_time_ns", pa.int64(), nullable=False),
        pa.field("width", pa.int32(), nullable=False),
        pa.field("height", pa.int32(), nullable=False),
        pa.field("encoding", pa.string(), nullable=False),
        pa.field("frame_id", pa.string(), nullable=False),
        pa.field("file", pa.string(), nullable=False),
        pa.field("status", pa.string(), nullable=False),
        pa.field("error", pa.string(), nullable=False),
        *(pa.field(name, pa.binary()) for name in PNG_COLUMNS),
        pa.field("enet_regions", pa.int32()),
        pa.field("lanenet_lines", pa.int32()),
        pa.field("lanenet_lanes", pa.int32()),
        pa.field("region_source", pa.list_(pa.string())),
        pa.field("region_area", pa.list_(pa.int64())),
        pa.field("region_solidity", pa.list_(pa.float64())),
        pa.field("region_weight", pa.list_(pa.float64())),
        pa.field("algorithm_regions", pa.map_(pa.string(), pa.int32())),
        pa.field("agreement_iou", pa.map_(pa.string(), pa.float64())),
        pa.field("agreement_min", pa.float64()),
        pa.field("disagreement_mean", pa.float64()),
        pa.field("confidence_mean", pa.float64()),
        pa.field("confidence_nonzero", pa.float64()),
        pa.field("has_map", pa.bool_()),
        pa.field("over_lane_limit", pa.bool_()),
        pa.field("ego_lane", pa.int32()),
        pa.field("line_fit", pa.list_(pa.list_(pa.float64()))),
        pa.field("line_rows", pa.list_(pa.list_(pa.float64()))),
        pa.field("lane_track_ids", pa.list_(pa.int32())),
        pa.field("lanes_held", pa.int32()),
        pa.field("confidence_temporal_png", pa.binary()),
        pa.field("confidence_temporal_mean", pa.float64()),
        pa.field("cluster_capped", pa.bool_()),
        pa.field("warm_up", pa.bool_(), nullable=False),
        *(pa.field(name, pa.float64()) for name in TIMING_COLUMNS),
    ],
    metadata={"roadconf.schema_version": SCHEMA_VERSION},
)

#: Every column that is not a PNG: what the report reads (cheap: no image bytes).
SCALAR_COLUMNS: tuple[str, ...] = tuple(
    n for n in FRAMES_SCHEMA.names if n not in PNG_COLUMNS and n != "confidence_temporal_png"
)
