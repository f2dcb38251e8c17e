"""Settings of the output writers and the drive report, in one frozen dataclass."""

from __future__ import annotations

from dataclasses import dataclass

from common.settings import setting
from reports.errors import ReportsError

#: The report's drawing: rebuilt from the merged outputs at the end, it changes none of them.
_REPORT_ONLY = {"output": False, "commands": ("run", "fleet", "rerun")}

MCAP_COMPRESSIONS = ("lz4", "zstd", "none")


@dataclass(frozen=True, slots=True)
class ReportsConfig:
    """How ``frames.parquet``, ``annotated.mcap`` and ``report.html`` are written.

    Defaults favour speed over size where the payload is already compressed (PNG masks, JPEG frames).
    """

    #: Rows buffered before a Parquet row group is written: bounds memory on a long drive.
    row_group_rows: int = 64
    #: Rows per row group of a finished frames.parquet (the job's merge, a fusion re-run): few enough
    #: groups that a long drive's footer stays small (391 for 100,000 frames, rather than 1,563 of 64
    #: rows, which cost the writer 100 MB and every reader its parse), few enough rows that the one
    #: group the merge holds while the networks run stays small (5-10 MB at full size).
    table_row_group_rows: int = 256
    #: zlib level of the mask PNGs (0-9). 1 is ~3x faster than the default 3 and barely larger for masks.
    png_compression: int = 1
    #: Codec of the non-PNG Parquet columns; PNG columns are stored uncompressed (they already are).
    parquet_compression: str = "zstd"
    #: JPEG quality of the input frame on ``T/image``.
    jpeg_quality: int = 85
    #: MCAP chunk compression: "lz4" (fast; JPEG payloads gain nothing from zstd), "zstd" or "none".
    mcap_compression: str = "lz4"
    #: Target size of an MCAP chunk before it is compressed and written (the merge holds one of the
    #: output's while the networks run: 1 MiB keeps that small; readers seek as well by 1 MiB chunks).
    mcap_chunk_bytes: int = 1024 * 1024
    #: OpenCV colour map of ``T/confidence`` (a colour-mapped PNG; confidence 0 is drawn black).
    confidence_colormap: str = "turbo"
    #: OpenCV colour map of ``T/disagreement`` (0, every algorithm agreeing, is drawn black).
    disagreement_colormap: str = "inferno"
    #: Frames the report shows where the algorithms disagree most.
    disagreement_frames: int = setting(4, **_REPORT_ONLY)
    #: Frames shown in the report's sample strip, of which up to ``worst_frames`` are the worst ones.
    sample_frames: int = setting(8, **_REPORT_ONLY)
    worst_frames: int = setting(4, **_REPORT_ONLY)
    #: Width in pixels of a sample thumbnail in the report.
    thumb_width: int = setting(480, **_REPORT_ONLY)
    #: Opacity of the confidence map over a sample frame in the report.
    overlay_alpha: float = setting(0.45, **_REPORT_ONLY)
    #: Dots per inch of the report's plots.
    plot_dpi: int = setting(100, **_REPORT_ONLY)

    def __post_init__(self) -> None:
        for name in ("row_group_rows", "table_row_group_rows"):
            if getattr(self, name) < 1:
                raise ReportsError(f"{name} must be at least 1, got {getattr(self, name)}")
        if not 0 <= self.png_compression <= 9:
            raise ReportsError(f"png_compression must be 0..9, got {self.png_compression}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ReportsError(f"jpeg_quality must be 1..100, got {self.jpeg_quality}")
        if self.mcap_compression not in MCAP_COMPRESSIONS:
            raise ReportsError(
                f"mcap_compression must be one of {', '.join(MCAP_COMPRESSIONS)}, "
                f"got {self.mcap_compression!r}"
            )
        if self.worst_frames > self.sample_frames or self.sample_frames < 0 or self.worst_frames < 0:
            raise ReportsError("worst_frames must be between 0 and sample_frames")
        if not 0.0 <= self.overlay_alpha <= 1.0:
            raise ReportsError(f"overlay_alpha must be in [0, 1], got {self.overlay_alpha}")
