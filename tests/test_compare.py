"""``roadconf compare``: two runs of a drive (or two fleets) compared from their stored outputs (issue 40).

A run against itself changes nothing; the real clip with two algorithms against three gives each
frame's mean |ΔC| as the two tables' maps say it; a frame that failed in one run is a status change;
frames of one run only are listed; runs over different drives are refused; the MCAP is read back
with the ``mcap`` reader and the page rendered by headless Chromium; two fleets are compared drive
by drive on Dask; and with labels each frame's F is the one ``roadconf eval road`` gives.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import duckdb
import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

from comparison.mcap_out import A_SUFFIX, ANNOTATIONS, B_SUFFIX, DELTA_SUFFIX, STATS_SUFFIX
from testkit.job_support import clip_folder, roadconf, run_cli, small_checkpoints
from tests.externals import run_chromium

REAL = ("--enet-weights", "models/enet_cityscapes.pth", "--lanenet-weights", "models/lanenet_tusimple.pth")


def _weights(shared: Path, names: tuple[str, ...] = REAL) -> list[str]:
    return [str(shared / n) if n.startswith("models/") else n for n in names]


@pytest.fixture(scope="module")
def clip_runs(shared, tmp_path_factory) -> tuple[Path, Path]:
    """The real 20-frame clip with the real checkpoints: ENet and LaneNet (A), and with the classical
    detector added (B)."""
    root = tmp_path_factory.mktemp("clip_runs")
    frames = clip_folder(shared, root / "clip", 20)
    runs = []
    for name, algorithms in (("a", "enet,lanenet"), ("b", "enet,lanenet,classical")):
        out = root / name
        done = run_cli(frames, "--out", out, "--quiet", "--algorithms", algorithms, *_weights(shared))
        assert done.returncode == 0, done.stderr
        runs.append(out)
    return runs[0], runs[1]


@pytest.fixture(scope="module")
def small(shared, tmp_path_factory) -> tuple[Path, list[str]]:
    """A 6-frame folder of the clip and small checkpoints: jobs of a second or two."""
    root = tmp_path_factory.mktemp("small")
    enet, lanenet = small_checkpoints(shared, root, size=(128, 64))
    clip_folder(shared, root / "drive", 6)
    return root, ["--enet-weights", str(enet), "--lanenet-weights", str(lanenet), "--quiet"]


def _one_sentence(stderr: str) -> str:
    """The one line a refused comparison says (no traceback)."""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("roadconf compare: error: "), stderr
    return lines[0]


def _run(folder: Path, out: Path, flags: list[str], *more: str) -> Path:
    done = run_cli(folder, "--out", out, *flags, *more)
    assert done.returncode == 0, done.stderr
    return out


def _compare(*args: object) -> tuple[dict, str]:
    done = roadconf("compare", *args)
    assert done.returncode == 0, done.stderr
    out = Path(str(args[args.index("--out") + 1]))
    return json.loads((out / "compare.json").read_text()), done.stdout


def test_a_run_compared_with_itself_changes_nothing(clip_runs, tmp_path):
    a, _ = clip_runs
    result, said = _compare(a, a, "--out", tmp_path / "same")
    assert result["differences"] == [] and "the same settings" in said
    s = result["summary"]
    assert s["frames_compared"] == s["frames_ok_in_both"] == 20
    assert s["frames_changed"] == 0 and s["share_changed"] == 0.0 and s["mean_abs_delta_c"] == 0.0
    assert s["status_changes"] == s["frames_only_in_a"] == s["frames_only_in_b"] == 0
    table = tmp_path / "same" / "compare.parquet"
    row = duckdb.sql(
        f"select count(*), max(mean_abs_delta_c), max(changed_share), min(iou_c_half), "
        f"max(abs(delta_lanes)), max(abs(delta_agreement_min)), count(*) filter (where status_change <> '') "
        f"from read_parquet('{table}')"
    ).fetchall()[0]
    assert row == (20, 0.0, 0.0, 1.0, 0, 0.0, 0)


def test_three_algorithms_against_two_on_the_real_clip(clip_runs, tmp_path):
    a, b = clip_runs
    out = tmp_path / "cmp"
    result, said = _compare(a, b, "--out", out)
    assert {
        "what": "settings.fusion.algorithms",
        "a": ["enet", "lanenet"],
        "b": ["enet", "lanenet", "classical"],
    } in (result["differences"])
    assert "settings.fusion.algorithms" in said.splitlines()[0]
    rows = pq.read_table(out / "compare.parquet").to_pylist()
    maps = {}
    for name, run in (("a", a), ("b", b)):
        for r in pq.read_table(run / "frames.parquet", columns=["frame_index", "confidence_png"]).to_pylist():
            png = np.frombuffer(r["confidence_png"], np.uint8)
            maps[name, r["frame_index"]] = cv2.imdecode(png, cv2.IMREAD_UNCHANGED).astype(np.int16)
    assert len(rows) == 20
    for row in rows:
        delta = np.abs(maps["b", row["frame_index"]] - maps["a", row["frame_index"]])
        assert row["mean_abs_delta_c"] == pytest.approx(delta.mean() / 255.0, abs=1e-12)
        assert row["changed_share"] == pytest.approx((delta > 255 * 0.25).mean(), abs=1e-12)
        assert dict(row["delta_regions"])["enet"] == 0 and "classical" in dict(row["delta_regions"])
    assert result["summary"]["frames_changed"] > 0
    # the MCAP, read back: each run's map, |ΔC| and the figures on every frame, the regions copied
    with open(out / "compare.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    counts = {c.topic: summary.statistics.channel_message_counts[i] for i, c in summary.channels.items()}
    topic = "/images"
    for suffix in (
        A_SUFFIX,
        B_SUFFIX,
        DELTA_SUFFIX,
        STATS_SUFFIX,
        A_SUFFIX + ANNOTATIONS,
        B_SUFFIX + ANNOTATIONS,
    ):
        assert counts[topic + suffix] == 20, (suffix, counts)
    with open(out / "compare.mcap", "rb") as f:
        stats = [
            json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic + STATS_SUFFIX])
        ]
    by_index = {r["frame_index"]: r for r in rows}
    assert [s["mean_abs_delta_c"] for s in stats] == [
        by_index[s["frame_index"]]["mean_abs_delta_c"] for s in stats
    ]
    layout = json.loads((out / "compare_layout.json").read_text())
    shown = {p["imageMode"]["imageTopic"] for p in layout["configById"].values() if "imageMode" in p}
    assert shown == {topic + A_SUFFIX, topic + B_SUFFIX, topic + DELTA_SUFFIX}
    # the page, as a browser shows it: the cards, and the 12 frames that changed most, largest first
    dom = run_chromium(tmp_path / "profile", "--dump-dom", (out / "compare.html").as_uri())
    assert dom.returncode == 0, dom.stderr
    page = dom.stdout
    assert page.count('class="triple"') == 12 and "frames compared" in page and "pixels changed" in page
    shown_order = [int(x.split(" ")[0]) for x in page.split("/images frame ")[1:]]
    largest = sorted(rows, key=lambda r: -r["mean_abs_delta_c"])[:12]
    assert shown_order == [r["frame_index"] for r in largest]


def test_a_frame_that_failed_in_one_run_is_a_status_change(small, tmp_path):
    root, flags = small
    drive = tmp_path / "drive"
    shutil.copytree(root / "drive", drive)
    a = _run(drive, tmp_path / "a", flags)
    (drive / "3.jpg").write_bytes((drive / "3.jpg").read_bytes()[:300])  # cut short after run A
    b = _run(drive, tmp_path / "b", flags)
    result, said = _compare(a, b, "--out", tmp_path / "cmp")
    assert result["summary"]["status_changes"] == 1 and "1 status changes" in said
    (change,) = result["status_changes"]
    assert change["change"].startswith("ok→") and "|2|" in change["frame"]
    row = duckdb.sql(
        f"select status_a, status_b, mean_abs_delta_c from read_parquet('{tmp_path}/cmp/compare.parquet') "
        "where frame_index = 2"
    ).fetchall()[0]
    assert row[0] == "ok" and row[1] != "ok" and row[2] is None


def test_frames_of_one_run_only_are_counted_and_listed(small, tmp_path):
    root, flags = small
    drive = tmp_path / "drive"
    shutil.copytree(root / "drive", drive)
    a = _run(drive, tmp_path / "a", flags)
    (drive / "6.jpg").unlink()
    b = _run(drive, tmp_path / "b", flags)
    result, _ = _compare(a, b, "--out", tmp_path / "cmp")
    assert result["summary"]["frames_only_in_a"] == 1 and result["summary"]["frames_compared"] == 5
    assert len(result["frames_only_in_a"]) == 1 and result["frames_only_in_a"][0].endswith(
        f"|5|{pq.read_table(a / 'frames.parquet').column('stamp_ns')[5].as_py()}"
    )
    in_runs = duckdb.sql(
        f"select in_runs, count(*) from '{tmp_path}/cmp/compare.parquet' group by 1 order by 1"
    )
    assert in_runs.fetchall() == [("a", 1), ("both", 5)]


def test_runs_over_different_drives_or_no_run_are_one_sentence(small, tmp_path):
    root, flags = small
    a = _run(root / "drive", tmp_path / "a", flags)
    other = tmp_path / "elsewhere"
    shutil.copytree(root / "drive", other)
    b = _run(other, tmp_path / "b", flags)
    for args, words in (
        ((a, b), "are runs over different drives"),
        ((a, tmp_path / "nothing"), "holds no finished job"),
        ((a, a, "--format", "mask", "--labels", tmp_path), "mask label"),
    ):
        done = roadconf("compare", *args, "--out", tmp_path / "cmp")
        assert done.returncode == 3, done.stderr
        assert words in _one_sentence(done.stderr)
    done = roadconf("compare", a, a, "--out", a)
    assert done.returncode == 3 and "is a run being compared" in _one_sentence(done.stderr)


def test_two_fleets_are_compared_drive_by_drive_on_dask(small, tmp_path):
    root, flags = small
    drives = tmp_path / "drives"
    for name, frames in (("north", 4), ("south", 3)):
        (drives / name).mkdir(parents=True)
        for n in range(1, frames + 1):
            shutil.copy2(root / "drive" / f"{n}.jpg", drives / name / f"{n}.jpg")
    fleets = []
    for name, algorithms in (("fa", "enet,lanenet"), ("fb", "enet,lanenet,classical")):
        done = run_cli("--fleet", drives, "--out", tmp_path / name, *flags, "--algorithms", algorithms)
        assert done.returncode == 0, done.stderr
        fleets.append(tmp_path / name)
    out = tmp_path / "cmp"
    result, said = _compare(*fleets, "--out", out, "--workers", "1")
    assert result["kind"] == "fleet" and [d["drive"] for d in result["drives"]] == ["north", "south"]
    assert result["summary"]["frames_compared"] == 7 and "each drive's in" in said
    for name, frames in (("north", 4), ("south", 3)):
        assert pq.read_metadata(out / name / "compare.parquet").num_rows == frames
        assert (out / name / "compare.mcap").is_file() and (out / name / "compare.html").is_file()
    per_drive = duckdb.sql(
        f"select drive, count(*) from '{out}/compare.parquet' group by 1 order by 1"
    ).fetchall()
    assert per_drive == [("north", 4), ("south", 3)]
    page = (out / "compare.html").read_text()
    assert 'href="north/compare.html"' in page and 'href="south/compare.html"' in page


def test_with_labels_each_frame_is_scored_as_eval_road_scores_it(tmp_path):
    bag = tmp_path / "coast.bag"
    done = roadconf(
        "synth", bag, "--frames", "6", "--seed", "3", "--size", "320x180", "--truth", tmp_path / "coast_truth"
    )
    assert done.returncode == 0, done.stderr
    a = tmp_path / "a"
    done = run_cli(bag, "--out", a, "--quiet")
    assert done.returncode == 0, done.stderr
    b = tmp_path / "b"
    done = roadconf("rerun", a, "--out", b, "--fusion-rule", "uniform", "--quiet")
    assert done.returncode == 0, done.stderr
    # a re-fusion is of its source's drive, in run.json as in its rows: the two are compared
    assert json.loads((b / "run.json").read_text())["settings"]["job"]["drive"] == "coast"
    assert pq.read_table(b / "frames.parquet", columns=["drive"]).column(0).unique().to_pylist() == ["coast"]
    result, said = _compare(
        a, b, "--out", tmp_path / "cmp", "--format", "synthetic"
    )  # the truth beside the bag
    assert {"what": "settings.fusion.rule", "a": "solidity", "b": "uniform"} in result["differences"]
    labels = result["summary"]["labels"]
    assert labels["better"] + labels["worse"] + labels["unchanged"] == labels["frames"] == 6
    assert "better on" in said and "MaxF" in said
    for name, run in (("a", a), ("b", b)):
        scored = tmp_path / f"road_{name}.json"
        done = roadconf("eval", "road", run, "--format", "synthetic", "--json", scored, "--stored-only")
        assert done.returncode == 0, done.stderr
        road = json.loads(scored.read_text())
        fused = next(m for m in road["maps"] if m["name"] == "fused")
        assert labels[name]["max_f"] == fused["max_f"] and labels[name]["ap"] == fused["ap"]
        want = {int(f["key"].split("|")[-1]): f["f"]["fused"] for f in road["frames"]}
        rows = pq.read_table(
            tmp_path / "cmp" / "compare.parquet", columns=["frame_index", f"f_{name}"]
        ).to_pylist()
        assert {r["frame_index"]: r[f"f_{name}"] for r in rows} == want
