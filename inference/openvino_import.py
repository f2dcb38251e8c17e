"""OpenVINO, imported with its telemetry off.

``import openvino`` starts threads that try to send usage statistics (``openvino_telemetry``), and at
the interpreter's exit waits up to 3 s for them: an offline batch job on a car's computer or a
cluster has nobody to send them to, and its exit took 0.4 s longer (benchmarks/RESULTS.md). A user
who sets ``OPENVINO_TELEMETRY_OPTOUT`` keeps their setting.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENVINO_TELEMETRY_OPTOUT", "1")

import openvino as ov

__all__ = ["ov"]
