"""``roadconf compare``: what changed between two runs of the same drive, or two fleets of the same drives.

``runs`` opens and pairs the runs, ``run_diff`` says what differs between them, ``join`` pairs their
frames, ``deltas`` measures each frame's change, ``labelled`` scores both against labels, ``drive``
streams one drive into ``table`` (compare.parquet) and ``mcap_out`` (compare.mcap), ``page`` writes
compare.html, ``run`` is the whole comparison and ``cli`` its command line.
"""

from comparison.errors import CompareError
from comparison.run import CompareConfig, compare_runs

__all__ = ["CompareConfig", "CompareError", "compare_runs"]
