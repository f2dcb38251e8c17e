"""A plug-in that misbehaves is that frame's error, or one sentence when it loads; never another
algorithm's, never the job's, never a traceback (issue 37).

The plug-ins are one installed package (a ``.dist-info`` with its ``entry_points.txt`` on the path, as
``pip install`` leaves one). Per frame: writing into the inputs, ``sys.exit`` in ``detect``, regions as
a generator, line fits or ``over_limit`` of the wrong kind, an empty outline, a million-point outline,
and fusion rules returning a string, None, an array or raising. At load: ``sys.exit`` in the factory or
at import, ``needs = None``, colours nobody can draw, an unpicklable plug-in with ``--cpu-workers``,
names that are unsafe or a built-in's, and a rule that does not load.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from mcap.reader import make_reader

from fusion.contract import MAX_POINTS
from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag
from testkit.job_support import ROOT, install_plugin, small_checkpoints

PLUGIN = '''
import sys
import threading

import numpy as np
from fusion import Detection, Region
from postproc.lane_fit import LineFit

if "ROADCONF_TEST_EXIT_AT_IMPORT" in __import__("os").environ:
    sys.exit(2)


def lower_half(name, h, w, outline=None):
    mask = np.zeros((h, w), bool)
    mask[h // 2 :] = True
    if outline is None:
        outline = np.array([[0, h // 2], [w - 1, h // 2], [w - 1, h - 1], [0, h - 1]], np.float32)
    return Region(source=name, mask=mask, outline=outline)


class Vandal:
    """Writes into the frame and ENet's road on odd calls; on even ones it catches the refusal."""

    name = "vandal"
    needs = ("image", "enet_road")

    def __init__(self):
        self.calls = 0

    def detect(self, inputs):
        self.calls += 1
        h, w = inputs["image"].shape[:2]
        try:
            inputs["image"][:] = 0
            inputs["enet_road"][:] = True
        except ValueError:
            if self.calls % 2:
                raise
        return Detection([lower_half(self.name, h, w)], (h, w))


class Chaos:
    """A different misbehaviour on each frame, in order."""

    name = "chaos"
    needs = ("image",)

    def __init__(self):
        self.calls = 0

    def detect(self, inputs):
        self.calls += 1
        np.mean(np.zeros(0)), np.zeros(1) / 0  # numpy's warnings: not the job's to print
        h, w = inputs["image"].shape[:2]
        region = lower_half(self.name, h, w)
        line = np.array([[0.0, 0.0], [1.0, 1.0]], np.float32)
        if self.calls == 2:
            return Detection((r for r in [region]), (h, w))
        if self.calls == 3:
            return Detection([region], (h, w), [line], line_fits=["x = 2y"])
        if self.calls == 4:
            return Detection([region], (h, w), over_limit="yes")
        if self.calls == 5:
            sys.exit(0)
        if self.calls == 6:
            return Detection([lower_half(self.name, h, w, np.zeros((0, 2), np.float32))], (h, w))
        if self.calls == 7:
            t = np.linspace(0, 2 * np.pi, 1_000_000, endpoint=False)
            ring = np.stack([w / 2 + w / 4 * np.cos(t), h / 2 + h / 4 * np.sin(t)], axis=1)
            return Detection([lower_half(self.name, h, w, ring.astype(np.float32))], (h, w))
        if self.calls == 8:
            return Detection([region], (h, w), ego=True)
        return Detection([region], (h, w))


class Declares:
    """Attributes set per instance by the factories below."""

    needs = ("image",)

    def __init__(self, name, **attrs):
        self.name = name
        for k, v in attrs.items():
            setattr(self, k, v)

    def detect(self, inputs):
        h, w = inputs["image"].shape[:2]
        return Detection([lower_half(self.name, h, w)], (h, w))


class Unpicklable(Declares):
    def __init__(self):
        super().__init__("unpicklable")
        self.lock = threading.Lock()


def make_vandal():
    return Vandal()


def make_chaos():
    return Chaos()


def make_exit():
    sys.exit(0)


def make_no_needs():
    return Declares("no_needs", needs=None)


def make_red():
    return Declares("red", color="red")


def make_bad_plot():
    return Declares("bad_plot", plot_color="not-a-colour")


def make_none_colors():
    return Declares("none_colors", color=None, plot_color=None, label=None)


def make_unpicklable():
    return Unpicklable()


def make_shadow():
    return Declares("enet")


def make_pipe():
    return Declares("x|y")


class Rule:
    def __init__(self, name, answer):
        self.name, self.answer = name, answer

    def weight(self, mask, solidity, n):
        what = self.answer if isinstance(self.answer, str) else None
        if what == "raise":
            raise ZeroDivisionError("the rule divided by zero")
        if what == "exit":
            sys.exit(1)
        if what == "write":
            mask[:] = False
        return self.answer


def make_rule_text():
    return Rule("rule_text", "abc")


def make_rule_none():
    return Rule("rule_none", None)


def make_rule_array():
    return Rule("rule_array", np.array([0.1, 0.2]))


def make_rule_raise():
    return Rule("rule_raise", "raise")


def make_rule_exit():
    return Rule("rule_exit", "exit")


def make_rule_write():
    return Rule("rule_write", "write")


def make_rule_broken():
    raise ImportError("the rule's model file is missing")
'''

ENTRY_POINTS = """
[roadconf.algorithms]
vandal = roadconf_bad_plugins:make_vandal
chaos = roadconf_bad_plugins:make_chaos
exits = roadconf_bad_plugins:make_exit
no_needs = roadconf_bad_plugins:make_no_needs
red = roadconf_bad_plugins:make_red
bad_plot = roadconf_bad_plugins:make_bad_plot
none_colors = roadconf_bad_plugins:make_none_colors
unpicklable = roadconf_bad_plugins:make_unpicklable
enet = roadconf_bad_plugins:make_shadow
x|y = roadconf_bad_plugins:make_pipe

[roadconf.fusion_rules]
rule_text = roadconf_bad_plugins:make_rule_text
rule_none = roadconf_bad_plugins:make_rule_none
rule_array = roadconf_bad_plugins:make_rule_array
rule_raise = roadconf_bad_plugins:make_rule_raise
rule_exit = roadconf_bad_plugins:make_rule_exit
rule_write = roadconf_bad_plugins:make_rule_write
rule_broken = roadconf_bad_plugins:make_rule_broken
"""

FRAMES = 8


@pytest.fixture(scope="module")
def plugin_site(tmp_path_factory) -> Path:
    """A folder holding an installed plug-in package: its module and its ``.dist-info``."""
    return install_plugin(tmp_path_factory.mktemp("site"), "roadconf_bad_plugins", PLUGIN, ENTRY_POINTS)


@pytest.fixture(scope="module")
def weights(shared, tmp_path_factory) -> tuple[Path, Path]:
    return small_checkpoints(shared, tmp_path_factory.mktemp("weights"), size=(128, 64))


@pytest.fixture(scope="module")
def bag(shared, tmp_path_factory) -> Path:
    clip = tusimple_clip(shared, size=(320, 180))
    path = tmp_path_factory.mktemp("bag") / "drive.bag"
    return write_ros1_bag(path, ImageStream("/front/image_raw", clip[:FRAMES], "jpeg"))


def _run(site: Path, *args: object, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    environ = {**os.environ, **(env or {}), "PYTHONPATH": str(site)}
    return subprocess.run(
        [sys.executable, str(ROOT / "run_batch.py"), *map(str, args)],
        cwd=ROOT,
        env=environ,
        capture_output=True,
        text=True,
        timeout=600,
    )


def _job(weights, bag, out: Path, *more: object) -> list[object]:
    return [
        bag,
        "--out",
        out,
        "--enet-weights",
        weights[0],
        "--lanenet-weights",
        weights[1],
        "--unit-frames",
        4,
        "--threads",
        1,
        "--quiet",
        *more,
    ]


def _rows(out: Path) -> list[dict]:
    return pq.read_table(out / "frames.parquet").to_pylist()


def _messages(out: Path, suffix: str) -> list[bytes]:
    with open(out / "annotated.mcap", "rb") as f:
        return [m.data for _, c, m in make_reader(f).iter_messages() if c.topic.endswith(suffix)]


def test_a_plug_in_that_writes_into_its_inputs_changes_nothing_else(plugin_site, weights, bag, tmp_path):
    plain, vandalised = tmp_path / "plain", tmp_path / "vandal"
    done = _run(plugin_site, *_job(weights, bag, plain, "--algorithms", "enet,lanenet,classical"))
    assert done.returncode == 0, done.stderr
    done = _run(plugin_site, *_job(weights, bag, vandalised, "--algorithms", "enet,lanenet,classical,vandal"))
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    # every frame as recorded, in the MCAP, whatever the plug-in did
    assert _messages(vandalised, "/image_raw/image") == _messages(plain, "/image_raw/image")
    assert len(_messages(plain, "/image_raw/image")) == FRAMES
    for before, after in zip(_rows(plain), _rows(vandalised), strict=True):
        if after["status"] != "ok":  # it tried to write: its frame's error, naming it
            assert after["status"] == "fusion_error" and after["frame_index"] % 2 == 0
            assert "algorithm 'vandal'" in after["error"] and "read-only" in after["error"]
            continue
        assert after["enet_road_png"] == before["enet_road_png"]  # the networks' masks as they were
        others = [
            (s, a) for s, a in zip(after["region_source"], after["region_area"], strict=True) if s != "vandal"
        ]
        assert others == list(zip(before["region_source"], before["region_area"], strict=True))
        assert dict(after["algorithm_regions"])["vandal"] == 1
    assert sum(r["status"] == "ok" for r in _rows(vandalised)) == FRAMES // 2


def test_each_misbehaviour_per_frame_is_that_frames_error(plugin_site, weights, bag, tmp_path):
    out = tmp_path / "chaos"
    done = _run(plugin_site, *_job(weights, bag, out, "--algorithms", "enet,lanenet,chaos"))
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    rows = _rows(out)
    assert len(rows) == FRAMES
    errors = {r["frame_index"]: r["error"] for r in rows if r["status"] != "ok"}
    assert set(errors) == {1, 2, 3, 4, 7}
    assert all(r["status"] == "fusion_error" for r in rows if r["status"] != "ok")
    assert "regions as a generator, not a list" in errors[1]
    assert "line_fits that are not one postproc.LineFit per line" in errors[2]
    assert "over_limit as a str, not a bool" in errors[3]
    assert "it called sys.exit(0)" in errors[4]
    assert "named ego region True" in errors[7]
    assert all("algorithm 'chaos'" in e for e in errors.values())
    # an empty outline is nothing to draw; a million points are stored simplified, at most MAX_POINTS
    assert rows[5]["status"] == "ok" and rows[6]["status"] == "ok"
    annotations = [ImageAnnotations.FromString(m) for m in _messages(out, "/image_raw/annotations")]
    assert len(annotations) == FRAMES
    assert max(len(p.points) for a in annotations for p in a.points) <= MAX_POINTS
    assert (out / "annotated.mcap").stat().st_size < 2_000_000


@pytest.mark.parametrize(
    ("rule", "said"),
    [
        ("rule_text", "the fusion rule 'rule_text' returned 'abc', not a number"),
        ("rule_none", "the fusion rule 'rule_none' returned None, not a number"),
        ("rule_array", "the fusion rule 'rule_array' returned array([0.1, 0.2]), not a number"),
        ("rule_raise", "the fusion rule 'rule_raise' failed on this frame: ZeroDivisionError"),
        ("rule_exit", "the fusion rule 'rule_exit' failed on this frame: it called sys.exit(1)"),
        ("rule_write", "the fusion rule 'rule_write' failed on this frame: it tried to change its inputs"),
    ],
)
def test_a_fusion_rule_that_returns_no_number_is_each_frames_error(
    plugin_site, weights, bag, tmp_path, rule, said
):
    out = tmp_path / rule
    done = _run(plugin_site, *_job(weights, bag, out, "--fusion-rule", rule))
    # every frame with a region failed: exit 1 (all failed) or 0, never a traceback
    assert done.returncode in (0, 1), done.stderr
    assert "Traceback" not in done.stderr and "Warning" not in done.stderr, done.stderr
    rows = _rows(out)
    failed = [r for r in rows if r["status"] != "ok"]
    assert failed and all(r["status"] == "fusion_error" and said in r["error"] for r in failed)


@pytest.mark.parametrize(
    ("args", "env", "said"),
    [
        (
            ["--algorithms", "enet,exits"],
            {},
            "the algorithm plug-in 'exits' (roadconf_bad_plugins:make_exit) "
            "does not load: it called sys.exit(0)",
        ),
        (
            ["--algorithms", "enet,vandal"],
            {"ROADCONF_TEST_EXIT_AT_IMPORT": "1"},
            "the algorithm plug-in "
            "'vandal' (roadconf_bad_plugins:make_vandal) does not load: it called sys.exit(2)",
        ),
        (
            ["--algorithms", "enet,no_needs"],
            {},
            "the algorithm plug-in 'no_needs' declares needs = None, not a tuple of the frame's inputs",
        ),
        (
            ["--algorithms", "enet,red"],
            {},
            "the algorithm 'red' declares color = 'red', not 4 numbers (RGBA)",
        ),
        (
            ["--algorithms", "enet,bad_plot"],
            {},
            "the algorithm 'bad_plot' declares plot_color = 'not-a-colour', not a colour matplotlib reads",
        ),
        (
            ["--algorithms", "enet,unpicklable", "--cpu-workers", "1"],
            {},
            "the algorithm 'unpicklable' cannot go to the --cpu-workers processes",
        ),
        (
            ["--fusion-rule", "rule_broken"],
            {},
            "the fusion rule plug-in 'rule_broken' "
            "(roadconf_bad_plugins:make_rule_broken) does not load: ImportError: the rule's model file is "
            "missing",
        ),
    ],
)
def test_a_plug_in_that_cannot_load_is_one_sentence_and_exit_3(
    plugin_site, weights, bag, tmp_path, args, env, said
):
    done = _run(plugin_site, *_job(weights, bag, tmp_path / "out", *args), env=env)
    assert done.returncode == 3, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("run_batch.py: error: "), done.stderr
    assert said in lines[0]
    assert not (tmp_path / "out" / "frames.parquet").exists()


def test_none_for_a_drawing_attribute_means_its_default(plugin_site, weights, bag, tmp_path):
    out = tmp_path / "none"
    done = _run(plugin_site, *_job(weights, bag, out, "--algorithms", "enet,none_colors"))
    assert done.returncode == 0, done.stderr
    assert (out / "report.html").is_file() and all(r["status"] == "ok" for r in _rows(out))


def test_unsafe_and_shadowing_names_are_not_offered_and_the_job_says_so(plugin_site, weights, bag, tmp_path):
    out = tmp_path / "names"
    done = _run(plugin_site, *_job(weights, bag, out))
    assert done.returncode == 0, done.stderr
    warnings = json.loads((out / "run.json").read_text())["warnings"]
    assert any("entry point 'enet'" in w and "built-in's name and is not used" in w for w in warnings)
    assert any("entry point 'x|y'" in w and "is not offered" in w for w in warnings)
    rows = _rows(out)
    assert all(list(dict(r["algorithm_regions"])) == ["enet", "lanenet"] for r in rows)  # ENet's own
    # naming them: one sentence that lists only what loads, the name cut
    unknown = _run(plugin_site, *_job(weights, bag, tmp_path / "u", "--algorithms", "enet," + "z" * 5000))
    assert unknown.returncode == 2 and len(unknown.stderr.strip().splitlines()) == 1
    assert len(unknown.stderr) < 400
    assert (
        "the algorithms are enet, lanenet, classical, chaos, none_colors, unpicklable, vandal "
        in unknown.stderr
    )  # not bad_plot, exits, no_needs or red, which do not load
    piped = _run(plugin_site, *_job(weights, bag, tmp_path / "p", "--algorithms", "enet,x|y"))
    assert piped.returncode == 2 and "'x|y' is not an algorithm's name" in piped.stderr
