"""Lane tracks and the temporal map: the pure functions, and the job's temporal pass (the same whatever the
units of work, in the Parquet and in the MCAP, recomputed by the re-fusion)."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

from fusion.config import FusionConfig
from fusion.errors import FusionConfigError
from fusion.temporal import TemporalState, blend
from postproc.config import PostprocConfig
from postproc.errors import PostprocConfigError
from postproc.lane_count import CountState, hold_count
from postproc.lane_fit import LineFit
from postproc.tracks import TrackState, track_lines
from reports.config import ReportsConfig
from reports.parquet_schema import RUN_COLUMNS, TEMPORAL_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
SIZE = (1280, 720)
CONFIG = PostprocConfig()


def _line(x_bottom: float, slope: float = -0.5) -> LineFit:
    """A straight line x(y) through (x_bottom, 719) over the lower rows."""
    return LineFit((x_bottom - slope * 719, slope), 300.0, 719.0)


def _track(frames: list[list[LineFit]]) -> list[list[int]]:
    state, out = TrackState(), []
    for fits in frames:
        ids, state = track_lines(state, fits, SIZE, CONFIG)
        out.append(ids)
    return out


def test_lines_moving_slowly_keep_their_ids_and_a_new_line_gets_a_new_one() -> None:
    frames = [[_line(300 + 5 * t), _line(700 + 5 * t)] for t in range(10)]
    frames.append([_line(100), _line(350), _line(750)])  # a line appears on the left
    ids = _track(frames)
    assert all(frame == [0, 1] for frame in ids[:10])
    assert ids[10] == [2, 0, 1]


def test_a_track_survives_a_few_missed_frames_and_not_more() -> None:
    left, right = _line(300), _line(700)
    gap = [[left, right]] + [[left]] * CONFIG.track_max_missed + [[left, right]]
    assert _track(gap)[-1] == [0, 1]
    long_gap = [[left, right]] + [[left]] * (CONFIG.track_max_missed + 1) + [[left, right]]
    assert _track(long_gap)[-1] == [0, 2]


def test_a_jump_beyond_the_gate_is_a_new_track_and_two_lines_never_share_an_id() -> None:
    jump = CONFIG.track_gate * SIZE[0] * 1.5
    assert _track([[_line(500)], [_line(500 + jump)]])[-1] == [1]
    ids = _track([[_line(500)], [_line(495), _line(505)]])[-1]
    assert len(set(ids)) == 2 and 0 in ids


def _side_exit(bend: float) -> LineFit:
    """A far-right line from (900, 300) that leaves the image through its right side at row 420,
    bending by ``bend``: how much its end tangent, extended to the bottom, swings from frame to frame."""
    a = (1279 - 900 - bend * 120**2) / 120
    return LineFit((900 - a * 300 + bend * 300**2, a - 2 * bend * 300, bend), 300.0, 420.0)


def test_a_line_leaving_through_the_image_side_keeps_its_id_whatever_its_extension() -> None:
    # the real clip_0601_1494453683523055480's road edge got 8 ids over 20 frames when compared over the
    # image's lower half, which such a line does not reach: its curve there is its extension
    frames = [[_line(300), _line(800, 0.4), _side_exit(0.004 if t % 2 else -0.004)] for t in range(10)]
    assert {tuple(ids) for ids in _track(frames)} == {(0, 1, 2)}


def _held(counts: list[int], frames: int) -> list[int]:
    state, out = CountState(), []
    for count in counts:
        value, state = hold_count(state, count, frames)
        out.append(value)
    return out


def test_the_lane_count_holds_through_a_missing_lane_and_takes_a_change_that_lasts() -> None:
    frames = CONFIG.track_max_missed + 1  # as long as a track outlives its line
    assert _held([3, 3, 2, 3, 3, 4, 3, 2, 2, 3], frames) == [3] * 10  # one-frame or two-frame dips
    assert _held([3, 3, 2, 2, 2, 2, 2], frames) == [3, 3, 3, 3, 3, 2, 2]  # taken at its 4th frame
    assert _held([3, 2, 4, 2, 4, 2], 2) == [3] * 6  # a streak is of one count, in a row
    assert _held([3, 2, 4, 1], 1) == [3, 2, 4, 1]  # 1: no hysteresis


def test_the_temporal_map_blends_and_restarts_at_a_gap() -> None:
    alpha, period = 0.5, 50_000_000
    ones, zeros = np.ones((4, 4), np.float32), np.zeros((4, 4), np.float32)
    state = TemporalState()
    c, state = blend(state, ones, 0, alpha, 3.0)
    assert np.all(c == 1)  # the first frame is its own map
    c, state = blend(state, zeros, period, alpha, 3.0)
    assert np.allclose(c, 0.5)
    c, state = blend(state, zeros, 2 * period, alpha, 3.0)
    assert np.allclose(c, 0.25)
    c, state = blend(state, ones, 2 * period + 4 * period, alpha, 3.0)  # 4 periods later: restart
    assert np.all(c == 1)
    c, _ = blend(state, np.ones((2, 2), np.float32), 7 * period, alpha, 3.0)  # another size: restart
    assert c.shape == (2, 2)


def test_settings_of_tracks_and_the_temporal_map_are_checked() -> None:
    with pytest.raises(PostprocConfigError, match="track_gate"):
        PostprocConfig(track_gate=0)
    with pytest.raises(PostprocConfigError, match="lane_method"):
        PostprocConfig(lane_method="magic")
    with pytest.raises(FusionConfigError, match="temporal_alpha"):
        FusionConfig(temporal_alpha=0)
    with pytest.raises(FusionConfigError, match="temporal_reset_periods"):
        FusionConfig(temporal_reset_periods=float("nan"))


def _job(out: Path, *extra: str) -> None:
    cmd = [sys.executable, str(ROOT / "run_batch.py"), "--out", str(out), "--quiet", *extra]
    subprocess.run(cmd, check=True, cwd=ROOT, timeout=600)


@pytest.fixture(scope="module")
def demo_jobs(tmp_path_factory) -> tuple[Path, Path]:
    """The demo drive in units of 64 and of 4 frames."""
    root = tmp_path_factory.mktemp("temporal")
    _job(root / "u64")
    _job(root / "u4", "--unit-frames", "4")
    return root / "u64", root / "u4"


def test_the_temporal_columns_do_not_depend_on_the_units_of_work(demo_jobs) -> None:
    a, b = (pq.read_table(d / "frames.parquet") for d in demo_jobs)
    columns = [c for c in a.column_names if c not in RUN_COLUMNS]
    assert a.select(columns).equals(b.select(columns))
    rows = a.select([*TEMPORAL_COLUMNS, "status", "lanenet_lines", "confidence_mean"]).to_pylist()
    ok = [r for r in rows if r["status"] == "ok"]
    assert ok and all(len(r["lane_track_ids"]) == r["lanenet_lines"] for r in ok)
    assert all(isinstance(r["lanes_held"], int) for r in ok)
    ids = [i for r in ok for i in r["lane_track_ids"]]
    lived = Counter(ids)
    assert max(lived.values()) >= 10  # a line kept its id over many frames
    assert any(r["confidence_temporal_mean"] != pytest.approx(r["confidence_mean"]) for r in ok[1:])
    assert ok[0]["confidence_temporal_mean"] == pytest.approx(ok[0]["confidence_mean"], abs=2e-3)


def test_the_temporal_pass_gives_the_same_rows_whole_or_in_batches(demo_jobs) -> None:
    """The pass works a bounded number of rows ahead on threads: a whole drive's table at once (more
    rows than it holds ahead) gives what the merge's batches of 16 gave, in the Parquet."""
    from job.temporal_pass import TemporalPass

    stored = pq.read_table(demo_jobs[0] / "frames.parquet")
    assert stored.num_rows > 32
    whole = TemporalPass(CONFIG, FusionConfig(), ReportsConfig()).apply(stored)
    assert whole.select(list(TEMPORAL_COLUMNS)).equals(stored.select(list(TEMPORAL_COLUMNS)))


def test_each_units_first_batch_is_in_the_networks_before_the_unit_before_lands(
    shared, tmp_path, monkeypatch
):
    """Each unit's first batch goes into the networks before the unit before it lands; the temporal pass
    runs over every row in the merge (issue 38 removed the pass ahead of the merge, which saved a
    fraction of a second a job), and a fusion re-run gives the same temporal columns."""
    from inference.config import InferenceConfig
    from job import JobConfig, run_job
    from job.drive_job import DriveJob
    from job.frames import BatchPipeline
    from job.temporal_pass import TemporalPass
    from testkit.bagmaker import ImageStream, default_stamps, tusimple_clip, write_ros1_bag
    from testkit.job_support import small_checkpoints

    enet, lanenet = small_checkpoints(shared, tmp_path, size=(128, 64))
    clip = tusimple_clip(shared, size=(320, 180))
    stream = ImageStream("/cam", clip[:7], "bgr8", stamps_ns=default_stamps(7))
    bag = write_ros1_bag(tmp_path / "drive.bag", [stream])
    inference = InferenceConfig(enet_weights=enet, lanenet_weights=lanenet, device="cpu", threads=1)
    config = JobConfig(
        inputs=(bag,), out_dir=tmp_path / "out", inference=inference, unit_frames=3, progress="quiet"
    )
    seen: list[int] = []
    apply = TemporalPass.apply

    def counted(self, table, messages=False):
        seen.append(table.num_rows)
        return apply(self, table, messages)

    monkeypatch.setattr(TemporalPass, "apply", counted)
    events: list[tuple[str, int]] = []
    push, land = BatchPipeline.push, DriveJob.land
    monkeypatch.setattr(
        BatchPipeline,
        "push",
        lambda self, batch, wait_ms: (
            events.extend(("frame", f.index) for f in batch),
            push(self, batch, wait_ms),
        )[1],
    )
    monkeypatch.setattr(
        DriveJob,
        "land",
        lambda self, done, save=True: (events.append(("land", done.number)), land(self, done, save))[1],
    )
    run_job(config)
    assert sum(seen) == 7  # every row through the pass, once
    # each unit's first frame went into the networks before the unit before it landed
    assert events.index(("frame", 3)) < events.index(("land", 0)) < events.index(("land", 1))
    assert events.index(("frame", 6)) < events.index(("land", 1)) < events.index(("land", 2))
    rerun = tmp_path / "rerun"  # a fusion re-run passes the stored rows anew: the same temporal columns
    _job(rerun, "--rerun-fusion", str(tmp_path / "out"))
    columns = list(TEMPORAL_COLUMNS)
    original = pq.read_table(tmp_path / "out" / "frames.parquet", columns=columns)
    assert pq.read_table(rerun / "frames.parquet", columns=columns).equals(original)


def test_the_mcap_holds_the_temporal_map_and_the_tracks_in_log_time_order(demo_jobs) -> None:
    counts: Counter[str] = Counter()
    last = 0
    with open(demo_jobs[1] / "annotated.mcap", "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            counts[channel.topic.rsplit("/", 1)[1]] += 1
            assert message.log_time >= last
            last = message.log_time
    ok = pq.read_table(demo_jobs[1] / "frames.parquet", columns=["status"]).column(0).to_pylist().count("ok")
    assert counts["confidence_temporal"] == counts["lane_tracks"] == ok == counts["confidence"]


def test_the_rerun_fusion_recomputes_lanes_tracks_and_the_temporal_map(demo_jobs, tmp_path) -> None:
    _job(tmp_path / "paper", "--rerun-fusion", str(demo_jobs[0]), "--lane-method", "paper")
    _job(tmp_path / "robust", "--rerun-fusion", str(demo_jobs[0]))
    original = pq.read_table(demo_jobs[0] / "frames.parquet")
    robust = pq.read_table(tmp_path / "robust" / "frames.parquet")
    paper = pq.read_table(tmp_path / "paper" / "frames.parquet")
    for name in ("lane_track_ids", "confidence_temporal_png", "ego_lane", "line_fit"):
        assert robust.column(name).equals(original.column(name)), name
    assert not paper.column("confidence_png").equals(original.column("confidence_png"))
    assert not paper.column("confidence_temporal_png").equals(original.column("confidence_temporal_png"))
    assert not (tmp_path / "robust" / ".parts").exists()


def test_the_least_cost_assignment_is_scipys():
    """The tracks' own assignment pairs as ``scipy.optimize.linear_sum_assignment`` does: the same least
    total cost and number of pairs, rows ascending, on tall, wide, tied and gated matrices."""
    from scipy.optimize import linear_sum_assignment

    from postproc.assignment import least_cost_assignment

    rng = np.random.default_rng(7)
    for k in range(3000):
        n, m = (int(v) for v in rng.integers(1, 9, 2))
        cost = rng.random((n, m)) * 100
        if k % 3 == 0:
            cost = np.round(cost / 20)  # ties
        if k % 5 == 0:
            cost = np.where(rng.random((n, m)) < 0.4, 1e9, cost)  # gated pairs, as the tracks pass them
        want_rows, want_cols = linear_sum_assignment(cost)
        rows, cols = least_cost_assignment(cost)
        assert len(rows) == len(want_rows) == min(n, m)
        assert list(rows) == sorted(set(rows)) and len(set(cols)) == len(cols)
        assert cost[rows, cols].sum() == pytest.approx(cost[want_rows, want_cols].sum())
    assert [len(a) for a in least_cost_assignment(np.zeros((0, 3)))] == [0, 0]
    with pytest.raises(ValueError, match="finite"):
        least_cost_assignment(np.array([[np.inf, 1.0]]))
