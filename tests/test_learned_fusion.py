"""The learned fusion rule (issue 41): fitted to labels by ``roadconf train fusion``, applied by
``--fusion-rule learned --fusion-model RULE.json`` without scikit-learn.

On a case where one algorithm is always right and another always wrong the fitted rule trusts the
right one (its MaxF at least the right one's alone, the paper's rule well below); the rule file
round-trips, and a tampered, foreign or broken one is refused in one sentence (exit 3); a job with
the learned rule stores what ``eval road --rules learned:`` makes of the same masks, says which rule
made its map (run.json, the MCAP, the report), keeps s / N as each region's weight, resumes after a
kill to the same outputs, refuses a resume with another rule file, and is re-fused like any other.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

from evaluation.road_scores import Histogram, frame_histogram, scores
from fusion.learned_rule import FORMAT, LearnedRule, body_digest, read_rule, sealed
from fusion.map_features import feature_names, frame_cells
from fusion.solidity import solidity
from reports.image_codec import confidence_to_u8
from testkit.job_support import (
    ROOT,
    assert_same_outputs,
    job_outputs,
    landed_units,
    on_call_driver,
    roadconf,
    run_cli,
)
from training.fusion_fit import fit_logistic, sample_pixels

UNIT_FRAMES = "4"


def _ok(done: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert done.returncode == 0, done.stderr
    return done


def _refused(done: subprocess.CompletedProcess, status: int) -> str:
    assert done.returncode == status, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr, done.stderr
    lines = [line for line in done.stderr.strip().splitlines() if "error:" in line]
    assert len(lines) == 1, done.stderr
    return lines[0]


@pytest.fixture(scope="module")
def fitted(tmp_path_factory) -> dict[str, Path]:
    """A 12-frame synthetic drive with its truth, a job of it (the demo checkpoints, enet and lanenet),
    and a rule fitted on that job."""
    root = tmp_path_factory.mktemp("learned")
    bag = root / "coast.bag"
    _ok(
        roadconf(
            "synth",
            bag,
            "--frames",
            "12",
            "--seed",
            "5",
            "--size",
            "320x180",
            "--truth",
            root / "coast_truth",
        )
    )
    job = root / "job"
    _ok(run_cli(bag, "--out", job, "--quiet", "--unit-frames", UNIT_FRAMES))
    rule = root / "rule.json"
    done = _ok(
        roadconf("train", "fusion", job, "--format", "synthetic", "--out", rule, "--pixels-per-frame", "400")
    )
    assert "fold 1" in done.stdout and "solidity" in done.stdout and f"wrote {rule}" in done.stdout
    learned = root / "learned"
    _ok(run_cli(bag, "--out", learned, "--quiet", "--unit-frames", UNIT_FRAMES, *_learned(rule)))
    return {"root": root, "bag": bag, "job": job, "rule": rule, "learned": learned}


def _learned(rule: Path) -> list[str]:
    return ["--fusion-rule", "learned", "--fusion-model", str(rule)]


def _trapezoid(shape: tuple[int, int], top: int, left: float, right: float) -> np.ndarray:
    h, w = shape
    rows = np.arange(h)[:, None]
    cols = np.arange(w)[None, :]
    t = np.clip((rows - top) / max(h - top, 1), 0, 1)
    lo, hi = w / 2 - t * (w / 2 - left), w / 2 + t * (right - w / 2)
    return (rows >= top) & (cols >= lo) & (cols <= hi)


def test_one_algorithm_always_right_and_one_always_wrong_are_weighed_so():
    shape = (64, 128)
    rng = np.random.default_rng(1)
    frames = []
    for _ in range(10):
        road = _trapezoid(
            shape, int(rng.integers(20, 30)), float(rng.integers(0, 20)), float(rng.integers(108, 128))
        )
        wrong = np.zeros(shape, bool)
        wrong[: int(rng.integers(8, 16)), int(rng.integers(10, 40)) : int(rng.integers(80, 120))] = True
        regions = {"right": [(road, solidity(road))], "wrong": [(wrong, solidity(wrong))]}
        frames.append((frame_cells(regions, ("right", "wrong"), shape), road.astype(np.uint8), regions))
    xs, ys = [], []
    for cells, truth, _ in frames:
        index = sample_pixels(truth, 600, rng)
        xs.append(cells.features_at(index))
        ys.append(truth.ravel()[index])
    coef, intercept = fit_logistic(np.concatenate(xs), np.concatenate(ys))
    names = feature_names(("right", "wrong"))
    assert coef[names.index("right.inside")] > coef[names.index("wrong.inside")]
    rule = LearnedRule(({"name": "right"}, {"name": "wrong"}), coef, intercept, "", {})
    learned, right_alone, paper = Histogram(), Histogram(), Histogram()
    for cells, truth, regions in frames:
        c = rule.confidence(cells)
        assert c.dtype == np.float32 and c.min() >= 0.0 and c.max() <= 1.0
        learned += frame_histogram(confidence_to_u8(c), truth)
        right_alone += frame_histogram(truth * np.uint8(255), truth)
        (road, s_road), (wrong, s_wrong) = regions["right"][0], regions["wrong"][0]
        solidity_map = road * np.float32(s_road / 2) + wrong * np.float32(s_wrong / 2)
        paper += frame_histogram(confidence_to_u8(solidity_map), truth)
    got, right, fused = scores(learned)["max_f"], scores(right_alone)["max_f"], scores(paper)["max_f"]
    assert got >= right - 1e-9 and got > fused + 0.05, (got, right, fused)


def test_the_rule_file_round_trips_and_a_changed_one_is_refused(fitted, tmp_path):
    rule = read_rule(fitted["rule"])
    document = json.loads(fitted["rule"].read_text())
    assert document["format"] == FORMAT and document["body_sha256"] == body_digest(document)
    assert document["features"] == feature_names(("enet", "lanenet"))
    assert [a["name"] for a in document["algorithms"]] == ["enet", "lanenet"]
    assert all(len(a["checkpoint_sha256"]) == 64 for a in document["algorithms"])
    assert len(document["labels_sha256"]) == 64 and document["sklearn_version"]
    assert len(document["jobs"]) == 1 and len(document["jobs"][0]["fingerprint_sha256"]) == 64
    folds = document["cross_validation"]["folds"]
    assert len(folds) >= 2 and all({"learned", "solidity", "uniform"} <= set(f["maps"]) for f in folds)
    assert rule.coefficients.tolist() == document["model"]["coefficients"]
    # the same content laid out otherwise is the same rule: the digest is of the canonical JSON
    again = tmp_path / "again.json"
    again.write_text(json.dumps(document, sort_keys=True))
    assert read_rule(again).coefficients.tolist() == rule.coefficients.tolist()
    changed = dict(document, model={**document["model"], "intercept": document["model"]["intercept"] + 1})
    bad = tmp_path / "changed.json"
    bad.write_text(json.dumps(changed))
    said = _refused(run_cli(fitted["bag"], "--out", tmp_path / "a", *_learned(bad)), 3)
    assert "was changed after it was written" in said
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    assert "is not JSON" in _refused(run_cli(fitted["bag"], "--out", tmp_path / "b", *_learned(broken)), 3)
    assert not (tmp_path / "a").exists() or not (tmp_path / "a" / "frames.parquet").exists()


def test_a_rule_of_other_algorithms_or_checkpoints_is_refused(fitted, tmp_path):
    three = ["--algorithms", "enet,lanenet,classical"]
    said = _refused(run_cli(fitted["bag"], "--out", tmp_path / "a", *three, *_learned(fitted["rule"])), 3)
    assert "was fitted on enet, lanenet" in said and "classical" in said
    document = json.loads(fitted["rule"].read_text())
    other = dict(
        document,
        algorithms=[{**document["algorithms"][0], "checkpoint_sha256": "0" * 64}, document["algorithms"][1]],
    )
    foreign = tmp_path / "foreign.json"
    foreign.write_text(
        json.dumps(sealed({k: v for k, v in other.items() if k not in ("format", "body_sha256")}))
    )
    said = _refused(run_cli(fitted["bag"], "--out", tmp_path / "b", *_learned(foreign)), 3)
    assert "enet's checkpoint 000000000000" in said
    said = _refused(
        roadconf(
            "eval",
            "road",
            fitted["job"],
            "--format",
            "synthetic",
            "--json",
            tmp_path / "e.json",
            "--rules",
            f"learned:{foreign}",
        ),
        3,
    )
    assert "enet's checkpoint" in said
    # the flags go together
    assert "--fusion-model" in _refused(
        run_cli(fitted["bag"], "--out", tmp_path / "c", "--fusion-rule", "learned"), 2
    )
    said = _refused(run_cli(fitted["bag"], "--out", tmp_path / "d", "--fusion-model", str(fitted["rule"])), 2)
    assert "--fusion-rule learned" in said
    # the lanes task's labels are no road labels to fit on
    done = roadconf("train", "fusion", fitted["job"], "--format", "tusimple", "--out", tmp_path / "r.json")
    assert done.returncode == 2 and "invalid choice" in done.stderr


def test_a_job_with_the_learned_rule_stores_what_the_rule_makes_and_says_so(fitted, tmp_path):
    learned = fitted["learned"]
    info = json.loads((learned / "run.json").read_text())
    rule = info["fusion_rule"]
    assert rule["name"] == "learned" and rule["kind"] == "map"
    assert rule["sha256"] == read_rule(fitted["rule"]).sha256 and rule["model"] == str(
        fitted["rule"].resolve()
    )
    assert info["settings"]["fusion"]["rule"] == "learned"
    table = pq.read_table(learned / "frames.parquet").to_pylist()
    for row in table:  # each region keeps the paper's weight, for reference
        assert row["region_weight"] == pytest.approx([s / 2 for s in row["region_solidity"]])
    with open(learned / "annotated.mcap", "rb") as f:
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert json.loads(metadata["roadconf.job"]["fusion_rule"])["sha256"] == rule["sha256"]
    assert "Fusion rule: <b>learned</b>" in (learned / "report.html").read_text()
    # the stored map is the rule's on the job's regions, as eval road makes it again from the masks
    scored = tmp_path / "road.json"
    args = ("--format", "synthetic", "--json", scored, "--rules", f"learned:{fitted['rule']}")
    _ok(roadconf("eval", "road", fitted["job"], *args))
    maps = {m["name"]: m for m in json.loads(scored.read_text())["maps"]}
    _ok(
        roadconf(
            "eval", "road", learned, "--format", "synthetic", "--json", tmp_path / "l.json", "--stored-only"
        )
    )
    stored = {m["name"]: m for m in json.loads((tmp_path / "l.json").read_text())["maps"]}
    again = maps[f"rule:learned:{fitted['rule']}"]
    assert again["max_f"] == stored["fused"]["max_f"] and again["ap"] == stored["fused"]["ap"]
    # and a re-fusion under the rule stores the same maps
    rerun = tmp_path / "rerun"
    _ok(roadconf("rerun", fitted["job"], "--out", rerun, "--quiet", *_learned(fitted["rule"])))
    assert json.loads((rerun / "run.json").read_text())["fusion_rule"]["sha256"] == rule["sha256"]
    want = pq.read_table(learned / "frames.parquet", columns=["confidence_png"]).column(0).to_pylist()
    got = pq.read_table(rerun / "frames.parquet", columns=["confidence_png"]).column(0).to_pylist()
    assert got == want
    # a re-fusion of the learned job under another rule leaves the rule file behind with its rule
    uniform = tmp_path / "uniform"
    _ok(roadconf("rerun", learned, "--out", uniform, "--quiet", "--fusion-rule", "uniform"))
    assert json.loads((uniform / "run.json").read_text())["fusion_rule"] == {
        "name": "uniform",
        "kind": "region",
    }


def test_a_job_with_the_learned_rule_resumes_and_refuses_another_rule_file(fitted, tmp_path):
    out = tmp_path / "out"
    args = [
        str(fitted["bag"]),
        "--out",
        str(out),
        "--quiet",
        "--unit-frames",
        UNIT_FRAMES,
        *_learned(fitted["rule"]),
    ]
    driver = on_call_driver("reports.outputs:DriveOutputs.write", 6, "os.kill(os.getpid(), signal.SIGKILL)")
    killed = subprocess.run([sys.executable, "-c", driver, *args], cwd=ROOT, capture_output=True, timeout=300)
    assert killed.returncode == -9 and landed_units(out) >= 1
    other = tmp_path / "other.json"
    _ok(
        roadconf(
            "train",
            "fusion",
            fitted["job"],
            "--format",
            "synthetic",
            "--out",
            other,
            "--pixels-per-frame",
            "300",
            "--seed",
            "2",
        )
    )
    resumed = [a if a != str(fitted["rule"]) else str(other) for a in args]
    said = _refused(run_cli(*resumed, "--resume"), 3)
    assert "cannot resume" in said and "fusion_model changed" in said
    _ok(run_cli(*args, "--resume"))
    assert_same_outputs(job_outputs(out), job_outputs(fitted["learned"]))
