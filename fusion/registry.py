"""The road algorithms, each registered once by name where it is defined; everything after fusion reads
the list from here.

The paper's closing claim is a test-bed: "the number of simultaneous algorithms can be increased, and
each algorithm can be updated or replaced with more confidence". A job names its algorithms
(``FusionConfig.algorithms``, ``--algorithms``; default the paper's two); N is the number named.
Built in, each registered by ``register`` in its own module (as torchvision registers its models):
``enet`` (ENet's road) and ``lanenet`` (LaneNet's lanes, ``fusion.algorithms``), ``classical`` (a
classical ego-lane detector with no network, ``fusion.classical_lanes``).

Third-party algorithms register through the entry-point group ``roadconf.algorithms``: an entry point
``NAME = module:factory`` whose ``factory()`` (no arguments) returns an object with ``name`` (NAME),
``needs`` (a tuple of ``FRAME_INPUTS``) and ``detect(inputs) -> fusion.Detection``. An algorithm says
how it is drawn by optional attributes (``label``, ``color`` RGBA in [0, 1], ``plot_color``, ``lanes``:
its regions are lanes left to right with lines, ``region_word``, ``palette``: its regions one colour
each, left to right); ``describe`` reads them with defaults, so a plug-in needs none. A plug-in is
checked when it loads (``fusion.plug_ins``: its name, what it needs, what it declares: one sentence for
what is wrong, the command line's exit 3), and what it returns per frame by ``fusion.contract``.

The API: ``register`` (a built-in), ``list_algorithms``, ``check_algorithms``, ``get_algorithm`` and
``get_algorithms`` (made from the post-processing settings), ``describe`` (an algorithm's drawing),
``algorithm_info`` (by name, wherever it can be made or not), ``lane_source``, ``legacy_columns`` and
``provenance`` (what each one's results were computed from, for run.json).
"""

from __future__ import annotations

import functools
import re
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from fusion import plug_ins
from fusion.detection import RoadAlgorithm
from fusion.errors import FusionConfigError
from fusion.plug_ins import shown
from inference.meta import ENET, LANENET
from postproc.config import DEFAULT_POSTPROC, PostprocConfig

if TYPE_CHECKING:
    from importlib import metadata

ALGORITHMS_GROUP = "roadconf.algorithms"
#: The paper's two, the default list.
DEFAULT_ALGORITHMS: tuple[str, ...] = (ENET, LANENET)
#: What a frame offers an algorithm: the BGR frame at its recorded size, and the networks' outputs.
FRAME_INPUTS: tuple[str, ...] = ("image", "enet_road", "lanenet_binary", "lanenet_instances")
#: Overlay colours (RGBA) of algorithms that do not name one: saturated, none white or grey (visible on
#: the white plots and on a frame alike), none the built-ins' (green, red, white, slate). The installed
#: plug-ins take them in their names' order, so that up to six are told apart; others by their name.
PALETTE = (
    (0.55, 0.35, 1.0, 1.0),
    (1.0, 0.6, 0.1, 1.0),
    (0.1, 0.75, 0.8, 1.0),
    (1.0, 0.45, 0.8, 1.0),
    (0.8, 0.7, 0.05, 1.0),
    (0.2, 0.45, 1.0, 1.0),
)

Factory = Callable[[PostprocConfig], RoadAlgorithm]
F = TypeVar("F", bound=Callable[..., Any])
#: The built-in algorithms by name: how each is made from the post-processing settings (``register``).
_BUILT_IN: dict[str, Factory] = {}


def register(name: str) -> Callable[[F], F]:
    """Register a built-in algorithm's factory (a class or function of the post-processing settings)
    under ``name``, once, in the module that defines it."""

    def add(factory: F) -> F:
        if name in _BUILT_IN:
            raise ValueError(f"the algorithm {name!r} is registered twice")
        _BUILT_IN[name] = factory
        return factory

    return add


def is_built_in(name: str) -> bool:
    """Whether ``name`` is a built-in algorithm's."""
    return name in _BUILT_IN


def legacy_columns() -> dict[str, tuple[str, str]]:
    """The count columns of ``frames.parquet`` that predate the registry, kept for compatibility: each
    column's algorithm and what it counts ("regions" or "lines"), as the built-in algorithms declare
    (their ``legacy_columns``)."""
    return {
        column: (name, what)
        for name, factory in _BUILT_IN.items()
        for what, column in getattr(factory, "legacy_columns", {}).items()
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


def _declared(algorithm: Any, attr: str, default: Any, ok: Callable[[Any], bool], what: str) -> Any:
    """An optional attribute an algorithm declares (None: not declared), or ``FusionConfigError``."""
    value = getattr(algorithm, attr, None)
    if value is None:
        return default
    if not ok(value):
        declared = shown(value, 40)
        raise FusionConfigError(f"the algorithm {algorithm.name!r} declares {attr} = {declared}, not {what}.")
    return value


def _rgba(value: Any) -> bool:
    def unit(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and 0.0 <= v <= 1.0

    return isinstance(value, tuple | list) and len(value) == 4 and all(unit(v) for v in value)


def _plot_color(value: Any) -> bool:
    if not isinstance(value, str):
        return False
    if re.fullmatch(r"#[0-9a-fA-F]{6}", value):
        return True
    from matplotlib.colors import is_color_like  # only for a plug-in's colour that is not #rrggbb

    return bool(is_color_like(value))


def _text(value: Any) -> bool:
    return isinstance(value, str) and 0 < len(value) <= 60 and value.isprintable()


def _flag(value: Any) -> bool:
    return isinstance(value, bool | np.bool_)


def describe(algorithm: RoadAlgorithm) -> AlgorithmInfo:
    """An algorithm's label and drawing, from its attributes (see the module docstring), with defaults
    for those it does not declare; raises ``FusionConfigError`` (one sentence) for one declared wrong."""
    name = algorithm.name
    installed = sorted(_plug_ins())
    index = installed.index(name) if name in installed else zlib.crc32(name.encode())
    default = PALETTE[index % len(PALETTE)]
    rgba = _declared(algorithm, "color", default, _rgba, "4 numbers (RGBA) in [0, 1]")
    color = tuple(float(v) for v in rgba)
    hex_color = "#" + "".join(f"{round(v * 255):02x}" for v in color[:3])
    plot = _declared(algorithm, "plot_color", hex_color, _plot_color, "a colour matplotlib reads")
    lanes = bool(_declared(algorithm, "lanes", False, _flag, "True or False"))
    word = _declared(algorithm, "region_word", "lane" if lanes else "region", _text, "a short text")
    palette = bool(_declared(algorithm, "palette", False, _flag, "True or False"))
    label = _declared(algorithm, "label", name, _text, "a short text")
    return AlgorithmInfo(name, label, color, plot, lanes, word, palette)  # type: ignore[arg-type]


@functools.cache
def algorithm_info(name: str) -> AlgorithmInfo:
    """How the algorithm named ``name`` is drawn (it does not depend on the settings); a plain
    description where it cannot be made here (a report rebuilt where a plug-in of its run is not
    installed)."""
    try:
        return describe(get_algorithm(name))
    except FusionConfigError:
        return AlgorithmInfo(
            name, name, PALETTE[zlib.crc32(name.encode()) % len(PALETTE)], "#888888", False, "region"
        )


def lane_source(names: Sequence[str]) -> str | None:
    """The first of ``names`` whose regions are lanes: the algorithm a frame's ego lane, line fits and
    lane tracks are about."""
    return next((name for name in names if algorithm_info(name).lanes), None)


def _plug_ins() -> dict[str, metadata.EntryPoint]:
    return plug_ins.entry_points(ALGORITHMS_GROUP, _BUILT_IN)


def plug_in_notes() -> list[str]:
    """What the user should hear about algorithm entry points that are not offered (``fusion.plug_ins``)."""
    return plug_ins.notes(ALGORITHMS_GROUP, _BUILT_IN)


def list_algorithms(loadable: bool = False) -> tuple[str, ...]:
    """Every algorithm that can be named: the built-in ones, then the installed plug-ins'; with
    ``loadable``, only the plug-ins that load here (what an error offers instead)."""
    names = []
    for name in sorted(_plug_ins()):
        if loadable:
            try:
                get_algorithm(name)
            except FusionConfigError:
                continue
        names.append(name)
    return (*_BUILT_IN, *names)


def check_algorithms(names: Sequence[str]) -> None:
    """Raise ``FusionConfigError`` (one sentence) unless ``names`` is a list of registered algorithms,
    each once."""
    if not names:
        raise FusionConfigError("name at least one algorithm.")
    twice = sorted({n for n in names if list(names).count(n) > 1})
    if twice:
        raise FusionConfigError(f"the algorithm {plug_ins.shown(twice[0])} is named twice; name each once.")
    for name in names:
        if name in _BUILT_IN:
            continue
        if not isinstance(name, str) or not plug_ins.NAME_PATTERN.fullmatch(name):
            raise FusionConfigError(
                f"{plug_ins.shown(str(name))} is not an algorithm's name (a name is "
                f"{plug_ins.NAME_RULE}); the algorithms are "
                f"{', '.join(list_algorithms(loadable=True))}."
            )
        if name not in _plug_ins():
            raise FusionConfigError(
                f"unknown algorithm {name!r}; the algorithms are {', '.join(list_algorithms(loadable=True))}."
            )


_plugged: dict[str, RoadAlgorithm] = {}


def _check_plug_in(name: str, made: Any) -> RoadAlgorithm:
    """What a plug-in's factory made, held to what the job relies on when it loads, so that what it
    declares wrong is one sentence now rather than a traceback in the report."""
    if not isinstance(made, RoadAlgorithm) or made.name != name:
        raise FusionConfigError(
            f"the algorithm plug-in {name!r} gives no algorithm named {name!r} (an object with name, needs "
            "and detect())."
        )
    needs = made.needs
    if not isinstance(needs, tuple | list) or not all(isinstance(n, str) for n in needs):
        declared = plug_ins.shown(needs, 40)
        raise FusionConfigError(
            f"the algorithm plug-in {name!r} declares needs = {declared}, not a tuple of "
            f"the frame's inputs ({', '.join(FRAME_INPUTS)})."
        )
    unknown = [n for n in needs if n not in FRAME_INPUTS]
    if unknown:
        raise FusionConfigError(
            f"the algorithm plug-in {name!r} needs {plug_ins.shown(unknown[0])}, which no frame offers (it "
            f"offers {', '.join(FRAME_INPUTS)})."
        )
    if not callable(getattr(made, "detect", None)):
        raise FusionConfigError(f"the algorithm plug-in {name!r} has no detect(inputs) to call.")
    describe(made)
    return made


def get_algorithm(name: str, config: PostprocConfig = DEFAULT_POSTPROC) -> RoadAlgorithm:
    """The algorithm named ``name`` (a plug-in's made once per process); raises ``FusionConfigError``
    (one sentence) for a name no algorithm has, or a plug-in that does not load."""
    if name in _BUILT_IN:
        return _BUILT_IN[name](config)
    if name not in _plugged:
        check_algorithms([name])
        ep = _plug_ins()[name]
        _plugged[name] = plug_ins.load("algorithm", name, ep, lambda made: _check_plug_in(name, made))
    return _plugged[name]


def get_algorithms(names: Sequence[str], config: PostprocConfig = DEFAULT_POSTPROC) -> list[RoadAlgorithm]:
    """The algorithms of a job, in its order."""
    check_algorithms(names)
    return [get_algorithm(name, config) for name in names]


def provenance(algorithm: RoadAlgorithm, checkpoints: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """What an algorithm's results were computed by, for run.json: its network's checkpoint (sha256)
    for a network's algorithm, its version otherwise (the project's for a built-in one, its
    distribution's for a plug-in)."""
    from importlib import metadata

    name = algorithm.name
    out: dict[str, Any] = {"name": name, "label": describe(algorithm).label, "needs": list(algorithm.needs)}
    network = getattr(algorithm, "network", None)
    if name in _BUILT_IN:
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
    "ALGORITHMS_GROUP",
    "DEFAULT_ALGORITHMS",
    "FRAME_INPUTS",
    "AlgorithmInfo",
    "algorithm_info",
    "check_algorithms",
    "describe",
    "get_algorithm",
    "get_algorithms",
    "is_built_in",
    "lane_source",
    "legacy_columns",
    "list_algorithms",
    "plug_in_notes",
    "provenance",
    "register",
]
