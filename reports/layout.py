"""The files of an output directory, by name: what a job writes and what the report reads back."""

from __future__ import annotations

#: One row per image message considered (``reports.parquet_schema``).
FRAMES_PARQUET = "frames.parquet"
#: The frames, maps, overlays and numbers for Foxglove (``reports.mcap_messages``).
ANNOTATED_MCAP = "annotated.mcap"
#: What a finished run read, with which settings, and how it went (``reports.run_json``).
RUN_JSON = "run.json"
#: The drive report (``reports.report``), with its plots and samples beside it.
REPORT_HTML = "report.html"
#: A Foxglove layout for ``annotated.mcap`` (``reports.foxglove_layout``).
FOXGLOVE_LAYOUT = "foxglove_layout.json"
#: Suffix of a file being written, renamed away once it is complete (``reports.partial_file``).
PARTIAL_SUFFIX = ".partial"

#: A fleet's folder: one row per drive (``reports.fleet_outputs``), the fleet's run, its page.
DRIVES_PARQUET = "drives.parquet"
FLEET_JSON = "fleet.json"
FLEET_HTML = "fleet.html"
