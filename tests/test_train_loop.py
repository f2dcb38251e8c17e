"""The training loop on the shared samples: the loss falls, a resumed run is bit-identical to an
uninterrupted one, the checkpoints it writes run in the batch job's runner, and bad input is one sentence."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from inference.checkpoints import load_model, read_checkpoint
from inference.config import InferenceConfig
from inference.runner import NetworkRunner
from training.cityscapes_data import CityscapesSource
from training.cli import main
from training.config import TrainConfig
from training.errors import TrainError
from training.loop import TrainResult, train
from training.tusimple_data import TusimpleSource


def _enet_config(shared: Path, out: Path, **changes: object) -> TrainConfig:
    base = TrainConfig(
        task="enet",
        data=shared / "frames" / "cityscapes",
        split="val",
        out_dir=out,
        steps=20,
        batch_size=2,
        lr=5e-3,
        input_size=(128, 64),
        crop_min=64,
        crop_max=64,
        crop_stages=1,
        scale_range=(0.9, 1.1),
        rotation_deg=3.0,
        threads=1,
        progress=False,
        checkpoint_every=100,
    )
    return replace(base, **changes)


def _lanenet_config(shared: Path, out: Path, **changes: object) -> TrainConfig:
    base = TrainConfig(
        task="lanenet",
        data=shared / "frames" / "tusimple" / "train_examples",
        out_dir=out,
        steps=20,
        batch_size=2,
        lr=5e-3,
        input_size=(128, 64),
        lane_thickness_720=12.0,
        threads=1,
        progress=False,
        checkpoint_every=100,
    )
    return replace(base, **changes)


@pytest.fixture(scope="module")
def enet_run(shared: Path, tmp_path_factory: pytest.TempPathFactory) -> TrainResult:
    """20 steps on the one Cityscapes frame (crops of it, 128x64)."""
    return train(_enet_config(shared, tmp_path_factory.mktemp("enet")))


@pytest.fixture(scope="module")
def enet_run_40(shared: Path, tmp_path_factory: pytest.TempPathFactory) -> TrainResult:
    """40 steps, for what the trained network finds: after 20, the road it finds swings with the last
    bit of OpenCV's resampling (91 % of it with OpenCV 5.0, 26 % with 5.1 on the same seed); after 40
    it is 91-95 % with OpenCV 4.14, 5.0 and 5.1 alike."""
    return train(_enet_config(shared, tmp_path_factory.mktemp("enet40"), steps=40))


@pytest.fixture(scope="module")
def lanenet_run(shared: Path, tmp_path_factory: pytest.TempPathFactory) -> TrainResult:
    """20 steps on one TuSimple training frame (its label file cut to one line)."""
    source = TusimpleSource(shared / "frames" / "tusimple" / "train_examples", thickness_720=12.0)
    source.labels, source.images = source.labels[:1], source.images[:1]
    return train(_lanenet_config(shared, tmp_path_factory.mktemp("lanenet")), source)


def test_enet_loss_falls_on_the_cityscapes_sample(enet_run: TrainResult) -> None:
    assert enet_run.step == 20 and len(enet_run.history) == 20
    assert enet_run.mean_loss(15, 20) < 0.7 * enet_run.mean_loss(0, 5)
    lrs = [h["lr"] for h in enet_run.history]
    assert lrs[0] == pytest.approx(5e-3) and lrs == sorted(lrs, reverse=True)  # the poly schedule


def test_lanenet_losses_fall_on_a_tusimple_frame(lanenet_run: TrainResult) -> None:
    history = lanenet_run.history
    assert lanenet_run.mean_loss(15, 20) < 0.7 * lanenet_run.mean_loss(0, 5)
    assert lanenet_run.mean_loss(15, 20, "dice") < lanenet_run.mean_loss(0, 5, "dice")
    assert {"dice", "var", "dist", "reg"} <= set(history[0])


def test_trained_checkpoints_load_and_run_in_the_runner(
    enet_run_40: TrainResult, lanenet_run: TrainResult, shared: Path
) -> None:
    enet_run = enet_run_40
    enet = load_model(enet_run.checkpoint, arch="enet")
    lane = load_model(lanenet_run.checkpoint, arch="lanenet")
    assert enet.meta.source_format == "roadconf/v1" and enet.meta.num_classes == 19
    assert enet.meta.class_names[0] == "road"
    assert enet.meta.preprocessing.input_size == (128, 64) and enet.meta.preprocessing.color_order == "rgb"
    assert lane.meta.embedding_dim == 4 and lane.meta.preprocessing.color_order == "bgr"
    assert lane.meta.preprocessing.scale == pytest.approx(1 / 127.5)
    # the file holds the trained weights, in eval mode's batch-norm statistics
    state = read_checkpoint(enet_run.state)
    for key, value in enet.model.state_dict().items():
        assert torch.equal(value, state["model"][key]), key
    image, _ = CityscapesSource(shared / "frames" / "cityscapes", "val").load(0, (256, 128))
    runner = NetworkRunner(
        InferenceConfig(
            enet_weights=enet_run.checkpoint, lanenet_weights=lanenet_run.checkpoint, device="cpu", threads=1
        )
    )
    (out,) = runner.run([image])
    assert out.enet_trainids.shape == (64, 128) and out.lanenet_binary.shape == (64, 128)
    assert out.lanenet_embedding.shape == (4, 64, 128)
    # 40 steps on this very frame: most of its road is found
    truth = CityscapesSource(shared / "frames" / "cityscapes", "val").load(0, (128, 64))[1] == 0
    assert (out.enet_road & truth).sum() > 0.5 * truth.sum()


def test_a_resumed_run_continues_bit_identically(shared: Path, tmp_path: Path) -> None:
    config = _lanenet_config(shared, tmp_path / "straight", steps=6, input_size=(64, 32), batch_size=2)
    straight = train(config)
    interrupted = replace(config, out_dir=tmp_path / "resumed")
    first = train(interrupted, stop_at=3)
    assert first.step == 3 and read_checkpoint(first.state)["step"] == 3
    resumed = train(replace(interrupted, resume=True))
    assert resumed.step == 6
    assert resumed.history == straight.history  # every loss of every step, exactly
    a, b = read_checkpoint(straight.state), read_checkpoint(resumed.state)
    for key, value in a["model"].items():
        assert torch.equal(value, b["model"][key]), key
    for (ka, va), (kb, vb) in zip(
        a["optimizer"]["state"].items(), b["optimizer"]["state"].items(), strict=True
    ):
        assert ka == kb and all(torch.equal(va[name], vb[name]) for name in va)
    assert straight.history[:3] == first.history


def test_resume_refuses_changed_settings_and_new_runs_refuse_a_used_folder(
    shared: Path, tmp_path: Path
) -> None:
    config = _enet_config(shared, tmp_path, steps=4, input_size=(64, 32), crop_min=32, crop_max=32)
    train(config, stop_at=2)
    with pytest.raises(TrainError, match="already holds a training state"):
        train(config)
    with pytest.raises(TrainError, match=r"trained with lr = 0\.005, now 0\.001"):
        train(replace(config, resume=True, lr=1e-3))
    done = train(replace(config, resume=True, device="cpu", checkpoint_every=1))  # how it runs may change
    assert done.step == 4


def test_float16_weights_are_half_the_size_and_read_back_as_float32(
    enet_run: TrainResult, tmp_path: Path
) -> None:
    from training.loop import write_weights

    loaded = load_model(enet_run.checkpoint)
    half = write_weights(tmp_path / "half.pth", loaded.model, loaded.meta, "float16")
    assert half.stat().st_size < 0.6 * enet_run.checkpoint.stat().st_size
    again = load_model(half)
    for key, value in again.model.state_dict().items():
        if value.is_floating_point():
            assert value.dtype == torch.float32
            np.testing.assert_array_equal(
                value.numpy(), loaded.model.state_dict()[key].half().float().numpy()
            )


def test_cli_bad_input_is_one_sentence(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["enet", "--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out"), "--steps", "1"])
    err = capsys.readouterr().err.strip()
    assert code == 3  # issue 38: the one exit table (as roadconf train's)
    assert err.startswith("python -m training: error: ") and "nowhere" in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert (
        main(["lanenet", "--data", str(tmp_path), "--out", str(tmp_path / "o"), "--input-size", "100x50"])
        == 3
    )
    assert "multiples of 8" in capsys.readouterr().err


def test_init_from_the_public_checkpoints(shared: Path, tmp_path: Path) -> None:
    """Retraining starts from a public checkpoint: its weights, layout, classes and normalisation."""
    models = shared / "models"
    public = load_model(models / "enet_cityscapes.pth")
    # one step at a negligible learning rate: the parameters are still the public ones (to ~1e-9)
    tuned = train(_enet_config(shared, tmp_path / "tuned", steps=1, lr=1e-9, init_weights=public.path))
    trained = load_model(tuned.checkpoint)
    params = dict(trained.model.named_parameters())
    for name, value in public.model.named_parameters():
        assert torch.allclose(params[name], value, atol=1e-6, rtol=0), name
    assert trained.meta.preprocessing.mean == public.meta.preprocessing.mean  # ImageNet statistics kept
    assert trained.meta.preprocessing.input_size == (128, 64)
    lane = train(
        _lanenet_config(shared, tmp_path / "lane", steps=1, init_weights=models / "lanenet_tusimple.pth")
    )
    meta = load_model(lane.checkpoint).meta
    assert meta.preprocessing.input_size == (128, 64) and meta.preprocessing.color_order == "bgr"
    assert meta.variant == load_model(models / "lanenet_tusimple.pth").meta.variant
    with pytest.raises(TrainError, match="cannot start from"):
        train(_enet_config(shared, tmp_path / "wrong", steps=1, init_weights=models / "lanenet_tusimple.pth"))


_TRAIN_WITH_A_WORKER = """
import faulthandler, json, sys
faulthandler.enable()
sys.path.insert(0, sys.argv[1])
from pathlib import Path
from tests.test_train_loop import _lanenet_config
from dataclasses import replace
from training.loop import train
config = _lanenet_config(Path(sys.argv[2]), Path(sys.argv[3]), steps=3, input_size=(64, 32), workers=1)
print(json.dumps(train(config).history))
"""


def test_worker_processes_give_the_same_run(shared: Path, tmp_path: Path) -> None:
    config = _lanenet_config(shared, tmp_path / "inline", steps=3, input_size=(64, 32))
    inline = train(config)
    # the run with a DataLoader worker in a process of its own, as the command line trains: a worker
    # process started from this test process (which has run OpenVINO, Dask and compiled graphs by
    # now) once took it down with a segmentation fault on an AMX machine
    root = Path(__file__).resolve().parents[1]
    script = [sys.executable, "-c", _TRAIN_WITH_A_WORKER, str(root), str(shared), str(tmp_path / "workers")]
    done = subprocess.run(script, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.strip().splitlines()[-1]) == inline.history


def test_cli_trains_with_a_progress_bar_showing_the_losses(
    shared: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = shared / "frames" / "more" / "tusimple" / "small_512x288"
    args = [
        "lanenet",
        "--data",
        str(data),
        "--out",
        str(tmp_path),
        "--steps",
        "2",
        "--batch-size",
        "2",
        "--input-size",
        "64x32",
        "--threads",
        "1",
        "--checkpoint-every",
        "1",
    ]
    assert main(args) == 0
    captured = capsys.readouterr()
    assert "dice=" in captured.err and "dist=" in captured.err  # tqdm's bar, on stderr
    assert f"wrote {tmp_path / 'lanenet.pth'} after 2 of 2 steps" in captured.out
    assert main(args) == 3  # the folder holds a state now: refused without --resume (the one exit table)
    assert "already holds a training state; resume it (--resume)" in capsys.readouterr().err
    assert main([*args, "--resume"]) == 0
