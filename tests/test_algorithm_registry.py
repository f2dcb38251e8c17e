"""Algorithms as a registry (issue 20): a plug-in installed as a separate package (a ``.dist-info`` with
its ``entry_points.txt`` on the path, as ``pip install`` leaves one) takes part in a job, a fleet and a
fusion re-run; with N = 3 a region of solidity 1 weighs exactly 1/3; a plug-in that fails makes error
rows naming it, never a crash; a name nobody registered is one sentence listing those that are; and
the default list gives the same rows and messages as ever, with the algorithms' agreement beside them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from mcap.reader import make_reader

from fusion import Detection, EnetRoad, LanenetLanes, Region, fuse_frame
from fusion.errors import FusionConfigError
from fusion.registry import DEFAULT_ALGORITHMS, get_algorithms, list_algorithms
from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag
from testkit.job_support import ROOT, install_plugin, small_checkpoints

#: The README's example plug-in, as a package of its own (plus one that fails on every other frame).
PLUGIN = '''
import numpy as np
from fusion import Detection, Region


class LowerHalf:
    """Says the lower half of every frame is road: a region of solidity 1."""

    name = "lower_half"
    needs = ("image",)
    color = (1.0, 0.0, 1.0, 1.0)

    def detect(self, inputs):
        h, w = inputs["image"].shape[:2]
        mask = np.zeros((h, w), bool)
        mask[h // 2 :] = True
        outline = np.array([[0, h // 2], [w - 1, h // 2], [w - 1, h - 1], [0, h - 1]], np.float32)
        return Detection(regions=[Region(source=self.name, mask=mask, outline=outline)], shape=(h, w))


def make():
    return LowerHalf()


class Flaky(LowerHalf):
    """Fails on every other frame: it raises, or returns what is not a Detection."""

    name = "flaky"

    def __init__(self):
        self.calls = 0

    def detect(self, inputs):
        self.calls += 1
        if self.calls % 2 == 0:
            raise RuntimeError("the flaky detector gave up")
        return {"not": "a Detection"} if self.calls % 4 == 3 else super().detect(inputs)


def make_flaky():
    return Flaky()


class Half:
    name = "half"

    def weight(self, mask, solidity, n):
        return 0.5 / n


def make_half():
    return Half()
'''

ENTRY_POINTS = """
[roadconf.algorithms]
lower_half = roadconf_test_plugin:make
flaky = roadconf_test_plugin:make_flaky

[roadconf.fusion_rules]
half = roadconf_test_plugin:make_half
"""


@pytest.fixture(scope="module")
def plugin_site(tmp_path_factory) -> Path:
    """A folder holding an installed plug-in package: its module and its ``.dist-info``."""
    return install_plugin(tmp_path_factory.mktemp("site"), "roadconf_test_plugin", PLUGIN, ENTRY_POINTS)


@pytest.fixture(scope="module")
def weights(shared, tmp_path_factory) -> tuple[Path, Path]:
    return small_checkpoints(shared, tmp_path_factory.mktemp("weights"), size=(128, 64))


@pytest.fixture(scope="module")
def bag(shared, tmp_path_factory) -> Path:
    clip = tusimple_clip(shared, size=(320, 180))
    path = tmp_path_factory.mktemp("bag") / "drive.bag"
    return write_ros1_bag(path, ImageStream("/front/image_raw", clip[:8], "jpeg"))


def _run(site: Path | None, *args: object) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if site is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return subprocess.run(
        [sys.executable, str(ROOT / "run_batch.py"), *map(str, args)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def _job(weights, *inputs: object) -> list[object]:
    return [
        *inputs,
        "--enet-weights",
        weights[0],
        "--lanenet-weights",
        weights[1],
        "--unit-frames",
        4,
        "--threads",
        1,
        "--quiet",
    ]


def test_the_registry_names_the_built_in_algorithms_and_refuses_others():
    assert list_algorithms()[:3] == ("enet", "lanenet", "classical")
    assert DEFAULT_ALGORITHMS == ("enet", "lanenet")
    assert [a.name for a in get_algorithms(["lanenet", "enet"])] == ["lanenet", "enet"]
    with pytest.raises(FusionConfigError, match="unknown algorithm 'nope'; the algorithms are enet, lanenet"):
        get_algorithms(["enet", "nope"])
    with pytest.raises(FusionConfigError, match="named twice"):
        get_algorithms(["enet", "enet"])


def test_with_three_algorithms_a_region_of_solidity_1_weighs_a_third():
    class Square:
        name, needs = "square", ("image",)

        def detect(self, inputs):
            mask = np.zeros((32, 64), bool)
            mask[8:24, 16:48] = True
            outline = np.array([[16, 8], [47, 8], [47, 23], [16, 23]], np.float32)
            return Detection([Region(self.name, mask, outline)], (32, 64))

    road = np.zeros((64, 128), bool)
    instances = np.zeros((32, 64), np.uint8)
    inputs = {"enet_road": road, "lanenet_instances": instances, "image": np.zeros((32, 64, 3), np.uint8)}
    fused = fuse_frame(inputs, [EnetRoad(), LanenetLanes(), Square()])
    (region,) = fused.stats.regions
    assert region.source == "square" and region.solidity == 1.0 and region.weight == 1 / 3
    assert fused.confidence.max() == np.float32(1 / 3) and fused.stats.n_representations == 3
    assert fused.stats.regions_by_algorithm == {"enet": 0, "lanenet": 0, "square": 1}
    # ENet and LaneNet found no road, the square did: they agree with each other, not with it
    assert fused.stats.agreement_iou == {"enet|lanenet": 1.0, "enet|square": 0.0, "lanenet|square": 0.0}
    assert fused.stats.agreement_min == 0.0
    assert fused.disagreement.max() == pytest.approx(4 * (1 / 3) * (2 / 3))  # one vote of three


def _weights_of(rows: list[dict], source: str) -> list[float]:
    pairs = (zip(r["region_source"], r["region_weight"], strict=True) for r in rows)
    return [w for row in pairs for s, w in row if s == source]


def test_a_plug_in_takes_part_in_a_job_and_a_rerun_with_its_weight_a_third(
    plugin_site, weights, bag, tmp_path
):
    out = tmp_path / "three"
    done = _run(plugin_site, *_job(weights, bag, "--out", out, "--algorithms", "enet,lanenet,lower_half"))
    assert done.returncode == 0, done.stderr
    rows = pq.read_table(out / "frames.parquet").to_pylist()
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows)
    for row in rows:
        counts = dict(row["algorithm_regions"])
        assert list(counts) == ["enet", "lanenet", "lower_half"] and counts["lower_half"] == 1
        assert _weights_of([row], "lower_half") == [1 / 3]  # solidity 1 over N = 3
        assert row["region_source"][-1] == "lower_half"  # grouped in the run's order
        assert set(dict(row["agreement_iou"])) == {"enet|lanenet", "enet|lower_half", "lanenet|lower_half"}
        assert row["agreement_min"] == min(dict(row["agreement_iou"]).values())
    run = json.loads((out / "run.json").read_text())
    names = [a["name"] for a in run["algorithms"]]
    assert names == ["enet", "lanenet", "lower_half"]
    plugin = run["algorithms"][2]
    assert plugin["version"] == "roadconf-test-plugin 1.0" and plugin["origin"].startswith("plug-in")
    assert run["algorithms"][0]["checkpoint_sha256"] == run["checkpoints"]["enet"]["sha256"]
    with open(out / "annotated.mcap", "rb") as f:
        reader = make_reader(f)
        found = reader.iter_messages(topics=["/front/image_raw/annotations"])
        annotations = [ImageAnnotations.FromString(m.data) for _, _, m in found]
    colours = {
        (p.outline_color.r, p.outline_color.g, p.outline_color.b) for a in annotations for p in a.points
    }
    assert (1.0, 0.0, 1.0) in colours  # the plug-in's own colour
    assert "lower_half" in (out / "report.html").read_text()
    # the re-run told to drop the plug-in: N is 2 again, and every weight is recomputed
    again = tmp_path / "two"
    rerun = _run(
        plugin_site, "--rerun-fusion", out, "--out", again, "--algorithms", "enet,lanenet", "--quiet"
    )
    assert rerun.returncode == 0, rerun.stderr
    two = pq.read_table(again / "frames.parquet").to_pylist()
    assert all("lower_half" not in r["region_source"] for r in two)
    enet_three, enet_two = _weights_of(rows, "enet"), _weights_of(two, "enet")
    assert enet_two == pytest.approx([w * 3 / 2 for w in enet_three])  # s/3 became s/2


def test_a_plug_in_that_fails_makes_error_rows_naming_it_and_the_others_go_on(
    plugin_site, weights, bag, tmp_path
):
    out = tmp_path / "flaky"
    done = _run(plugin_site, *_job(weights, bag, "--out", out, "--algorithms", "enet,lanenet,flaky"))
    assert done.returncode == 0, done.stderr
    rows = pq.read_table(out / "frames.parquet", columns=["status", "error"]).to_pylist()
    failed = [r for r in rows if r["status"] != "ok"]
    assert failed and len(failed) < len(rows)
    assert all(r["status"] == "fusion_error" and "algorithm 'flaky'" in r["error"] for r in failed)
    assert any("gave up" in r["error"] for r in failed)
    assert any("not a fusion.Detection" in r["error"] for r in failed)


def test_an_unknown_algorithm_is_one_sentence_listing_those_there_are(plugin_site, weights, bag, tmp_path):
    done = _run(plugin_site, *_job(weights, bag, "--out", tmp_path / "x", "--algorithms", "enet,nope"))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    listed = "unknown algorithm 'nope'; the algorithms are enet, lanenet, classical, flaky, lower_half"
    assert listed in done.stderr
    rule = _run(plugin_site, *_job(weights, bag, "--out", tmp_path / "y", "--fusion-rule", "half"))
    assert rule.returncode == 0, rule.stderr
    weights_half = pq.read_table(tmp_path / "y" / "frames.parquet", columns=["region_weight"]).to_pylist()
    solidities = pq.read_table(tmp_path / "y" / "frames.parquet", columns=["region_solidity"]).to_pylist()
    for w, s in zip(weights_half, solidities, strict=True):
        assert w["region_weight"] == pytest.approx([0.5 / 2] * len(s["region_solidity"]))


def test_a_plug_in_takes_part_in_a_fleet(plugin_site, weights, bag, tmp_path):
    drives = tmp_path / "drives"
    drives.mkdir()
    (drives / "d.bag").symlink_to(bag)
    out = tmp_path / "fleet"
    done = _run(
        plugin_site,
        "--fleet",
        drives,
        "--out",
        out,
        "--algorithms",
        "enet,lanenet,lower_half",
        "--enet-weights",
        weights[0],
        "--lanenet-weights",
        weights[1],
        "--workers",
        1,
        "--threads",
        1,
        "--quiet",
    )
    assert done.returncode == 0, done.stderr
    rows = pq.read_table(out / "d" / "frames.parquet", columns=["algorithm_regions"]).to_pylist()
    assert all(dict(r["algorithm_regions"])["lower_half"] == 1 for r in rows)


def test_the_default_run_writes_the_disagreement_map_and_ranks_it_in_the_report(weights, bag, tmp_path):
    out = tmp_path / "default"
    done = _run(None, *_job(weights, bag, "--out", out))
    assert done.returncode == 0, done.stderr
    rows = pq.read_table(out / "frames.parquet").to_pylist()
    assert all(list(dict(r["algorithm_regions"])) == ["enet", "lanenet"] for r in rows)
    assert all(list(dict(r["agreement_iou"])) == ["enet|lanenet"] for r in rows)
    with open(out / "annotated.mcap", "rb") as f:
        found = make_reader(f).iter_messages(topics=["/front/image_raw/disagreement"])
        maps = [CompressedImage.FromString(m.data) for _, _, m in found]
    assert len(maps) == 8 and all(m.format == "png" for m in maps)
    html = (out / "report.html").read_text()
    assert 'id="disagreement"' in html and html.count("report_disagreement_0") >= 4
    lowest = min(r["agreement_min"] for r in rows)
    assert f"lowest IoU {lowest:.2f}" in html
