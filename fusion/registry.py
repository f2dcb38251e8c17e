"""The road algorithms, each registered once by name; everything after fusion reads the list from here.

The paper's closing claim is a test-bed: "the number of simultaneous algorithms can be increased, and
each algorithm can be updated or replaced with more confidence". A job names its algorithms
(``FusionConfig.algorithms``, ``--algorithms``; default the paper's two); N is the number named.
Built in: ``enet`` (ENet's road), ``lanenet`` (LaneNet's lanes) and ``classical`` (a classical ego-lane
detector with no network, ``fusion.classical_lanes``).

Third-party algorithms register through the entry-point group ``roadconf.algorithms``: an entry point
``NAME = module:factory`` whose ``factory()`` (no arguments) returns an object with ``name`` (NAME),
``needs`` (a tuple of ``FRAME_INPUTS``) and ``detect(inputs) -> fusion.Detection``. An algorithm says
how it is drawn by optional attributes (``label``, ``color`` RGBA in [0, 1], ``plot_color``, ``lanes``:
its regions are lanes left to right with lines, ``region_word``, ``palette``: its regions one colour
each, left to right); ``describe`` reads them with defaults, so a plug-in needs none. What each one's
results were computed from (a network's checkpoint, a version) goes to run.json (``provenance``).
"""

from __future__ import annotations

import functools
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from fusion.algorithms import Detection, EnetRoad, LanenetLanes, RoadAlgorithm
from fusion.errors import FusionConfigError
from postproc.config import DEFAULT_POSTPROC, PostprocConfig

if TYPE_CHECKING:
    from importlib import metadata

ALGORITHMS_GROUP = "roadconf.algorithms"
#: The paper's two, the default list.
DEFAULT_ALGORITHMS: tuple[str, ...] = ("enet", "lanenet")
#: What a frame offers an algorithm: the BGR frame at its recorded size, and the networks' outputs.
FRAME_INPUTS: tuple[str, ...] = ("image", "enet_road", "lanenet_binary", "lanenet_instances")
#: Overlay colours (RGBA) of algorithms that do not name one, picked by their name.
PALETTE = ((1.0, 1.0, 1.0, 1.0), (0.55, 0.35, 1.0, 1.0), (1.0, 0.5, 0.8, 1.0), (0.6, 0.6, 0.6, 1.0))


def _classical(config: PostprocConfig) -> RoadAlgorithm:
    from fusion.classical_lanes import ClassicalEgoLane

    return ClassicalEgoLane()


#: The built-in algorithms and how each is made from the post-processing settings.
BUILT_IN: dict[str, Callable[[PostprocConfig], RoadAlgorithm]] = {
    "enet": EnetRoad,
    "lanenet": LanenetLanes,
    "classical": _classical,
}
#: The count columns of ``frames.parquet`` that predate the registry, kept for compatibility: each
#: column's algorithm and what it counts ("regions" or "lines"), as the built-in algorithms declare.
LEGACY_COLUMNS: dict[str, tuple[str, str]] = {
    column: (name, what)
    for name, cls in (("enet", EnetRoad), ("lanenet", LanenetLanes))
    for what, column in cls.legacy_columns.items()
}


@dataclass(frozen=True, slots=True)
class AlgorithmInfo:
    """How an algorithm is named and drawn (see the module docstring)."""

    name: str
    label: str
    color: tuple[float, float, float, float]
    plot_color: str
    lanes: bool
    region_word: str
    #: Its regions drawn one colour per lane, left to right (LaneNet's), rather than all in its colour.
    palette: bool = False


def describe(algorithm: RoadAlgorithm) -> AlgorithmInfo:
    """An algorithm's label and drawing, from its attributes, with defaults for a plug-in's."""
    name = algorithm.name
    default = PALETTE[zlib.crc32(name.encode()) % len(PALETTE)]
    color = tuple(float(v) for v in getattr(algorithm, "color", default))
    if len(color) != 4 or not all(0.0 <= v <= 1.0 for v in color):
        color = default
    r, g, b, _ = color
    plot = getattr(algorithm, "plot_color", None) or "#" + "".join(f"{round(v * 255):02x}" for v in (r, g, b))
    lanes = bool(getattr(algorithm, "lanes", False))
    word = str(getattr(algorithm, "region_word", "lane" if lanes else "region"))
    palette = bool(getattr(algorithm, "palette", False))
    return AlgorithmInfo(name, str(getattr(algorithm, "label", name)), color, str(plot), lanes, word,  # type: ignore[arg-type]
                         palette)  # fmt: skip


@functools.cache
def info(name: str) -> AlgorithmInfo:
    """``describe`` of the algorithm named ``name`` (its drawing does not depend on the settings)."""
    return describe(build_algorithm(name))


def safe_info(name: str) -> AlgorithmInfo:
    """``info``, or a plain description where the algorithm cannot be made here (a report rebuilt
    where a plug-in of the run is not installed)."""
    try:
        return info(name)
    except FusionConfigError:
        return AlgorithmInfo(name, name, PALETTE[zlib.crc32(name.encode()) % len(PALETTE)], "#888888", False,
                             "region")  # fmt: skip


def safe_lane_source(names: Sequence[str]) -> str | None:
    """``lane_source`` with ``safe_info``."""
    return next((name for name in names if safe_info(name).lanes), None)


def label(name: str) -> str:
    """An algorithm's label by its name."""
    return info(name).label


def lane_source(names: Sequence[str]) -> str | None:
    """The first of ``names`` whose regions are lanes (``describe(a).lanes``): the algorithm a frame's
    ego lane, line fits and lane tracks are about."""
    for name in names:
        if info(name).lanes:
            return name
    return None


def _plug_ins() -> dict[str, metadata.EntryPoint]:
    from importlib import metadata  # only for a name that is not built in: 25 ms of a job's start

    found = {}
    for ep in metadata.entry_points(group=ALGORITHMS_GROUP):
        if ep.name not in BUILT_IN:
            found.setdefault(ep.name, ep)
    return found


def algorithm_names() -> tuple[str, ...]:
    """Every algorithm that can be named: the built-in ones, then the installed plug-ins'."""
    return (*BUILT_IN, *sorted(_plug_ins()))


def check_algorithms(names: Sequence[str]) -> None:
    """Raise ``FusionConfigError`` (one sentence) unless ``names`` is a list of registered algorithms,
    each once."""
    if not names:
        raise FusionConfigError("name at least one algorithm.")
    twice = sorted({n for n in names if list(names).count(n) > 1})
    if twice:
        raise FusionConfigError(f"the algorithm {twice[0]!r} is named twice; name each once.")
    known = None
    for name in names:
        if name in BUILT_IN:
            continue
        known = known if known is not None else _plug_ins()
        if name not in known:
            raise FusionConfigError(
                f"unknown algorithm {name!r}; the algorithms are {', '.join(algorithm_names())}."
            )


_plugged: dict[str, RoadAlgorithm] = {}


def _check_plug_in(name: str, made: Any) -> RoadAlgorithm:
    if not isinstance(made, RoadAlgorithm) or made.name != name:
        raise FusionConfigError(
            f"the algorithm plug-in {name!r} gives no algorithm named {name!r} (an object with name, needs "
            "and detect())."
        )
    needs = tuple(made.needs)
    unknown = [n for n in needs if n not in FRAME_INPUTS]
    if unknown or not all(isinstance(n, str) for n in needs):
        raise FusionConfigError(
            f"the algorithm plug-in {name!r} needs {unknown[0]!r}, which no frame offers (it offers "
            f"{', '.join(FRAME_INPUTS)})."
        )
    return made


def build_algorithm(name: str, config: PostprocConfig = DEFAULT_POSTPROC) -> RoadAlgorithm:
    """The algorithm named ``name`` (a plug-in's made once per process); raises ``FusionConfigError``
    (one sentence) for a name no algorithm has, or a plug-in that does not load."""
    if name in BUILT_IN:
        return BUILT_IN[name](config)
    if name not in _plugged:
        check_algorithms([name])
        ep = _plug_ins()[name]
        try:
            made = ep.load()()
        except Exception as exc:  # the plug-in's import or factory failing: its own, in one sentence
            raise FusionConfigError(
                f"the algorithm plug-in {name!r} ({ep.value}) does not load: {type(exc).__name__}: {exc}"
            ) from None
        _plugged[name] = _check_plug_in(name, made)
    return _plugged[name]


def build_algorithms(names: Sequence[str], config: PostprocConfig = DEFAULT_POSTPROC) -> list[RoadAlgorithm]:
    """The algorithms of a job, in its order."""
    check_algorithms(names)
    return [build_algorithm(name, config) for name in names]


def provenance(algorithm: RoadAlgorithm, checkpoints: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """What an algorithm's results were computed by, for run.json: its network's checkpoint (sha256)
    for a network's algorithm, its version otherwise (the project's for a built-in one, its
    distribution's for a plug-in)."""
    from importlib import metadata

    name = algorithm.name
    out: dict[str, Any] = {"name": name, "label": describe(algorithm).label, "needs": list(algorithm.needs)}
    network = getattr(algorithm, "network", None)
    if name in BUILT_IN:
        out["origin"] = "built in"
        try:
            out["version"] = metadata.version("atlascar-roadconf")
        except metadata.PackageNotFoundError:
            out["version"] = None
    else:
        ep = _plug_ins().get(name)
        dist = getattr(ep, "dist", None)
        out["origin"] = f"plug-in {ep.value}" if ep is not None else "plug-in"
        out["version"] = f"{dist.name} {dist.version}" if dist is not None else None
    if network is not None and network in checkpoints:
        out["network"] = network
        out["checkpoint_sha256"] = checkpoints[network].get("sha256")
    return out


__all__ = [
    "ALGORITHMS_GROUP", "BUILT_IN", "DEFAULT_ALGORITHMS", "FRAME_INPUTS", "LEGACY_COLUMNS", "AlgorithmInfo",
    "Detection", "algorithm_names", "build_algorithm", "build_algorithms", "check_algorithms", "describe",
    "provenance",
]  # fmt: skip
