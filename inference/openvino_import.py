"""OpenVINO, imported with its telemetry off and without its model converter until one is built.

``import openvino`` starts threads that try to send usage statistics (``openvino_telemetry``), and at
the interpreter's exit waits for them: an offline batch job on a car's computer or a cluster has
nobody to send them to, and its exit took longer (benchmarks/RESULTS.md). A user
who sets ``OPENVINO_TELEMETRY_OPTOUT`` keeps their setting.

``import openvino`` also imports its model converter (``openvino.tools.ovc``, and with it the
telemetry), which only a model cache build uses: 70-100 ms of every job's start-up (issue 23). Its
package offers the converter only if it imports, so it is held back while the runtime is imported,
and ``convert_model`` imports it when a model is built.
"""

from __future__ import annotations

import os
import sys
from typing import Any

os.environ.setdefault("OPENVINO_TELEMETRY_OPTOUT", "1")

#: The converter's module: held back (``None`` in ``sys.modules`` makes its import fail) until used.
_CONVERTER = "openvino.tools.ovc"

if "openvino" not in sys.modules and _CONVERTER not in sys.modules:
    sys.modules[_CONVERTER] = None  # type: ignore[assignment]
    try:
        import openvino as ov
    finally:
        if sys.modules.get(_CONVERTER, ...) is None:
            del sys.modules[_CONVERTER]
else:
    import openvino as ov


def convert_model(model: Any, **options: Any) -> Any:
    """``openvino.convert_model``, its module imported now (``openvino.tools.ovc``)."""
    from openvino.tools.ovc import convert_model as convert

    return convert(model, **options)


__all__ = ["convert_model", "ov"]
