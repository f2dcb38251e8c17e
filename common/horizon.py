"""The horizon: the rows at the top of a frame that both networks' outputs clear.

The original LaneNet code zeroes rows 0-49 of 256 before clustering: lines converge there and the top
is sky. ``PostprocConfig.horizon_fraction`` is the one setting of it (default ``DEFAULT_HORIZON_FRACTION``);
the networks' runner is given the same value, so that the lane pixels it clusters are the ones
post-processing keeps.
"""

from __future__ import annotations

DEFAULT_HORIZON_FRACTION = 50 / 256


def horizon_rows(height: int, fraction: float) -> int:
    """How many top rows of a map ``height`` rows tall lie above the horizon at ``fraction`` of its
    height: ``round(fraction * height)``, the rows post-processing clears and clustering leaves out."""
    return min(height, round(fraction * height))
