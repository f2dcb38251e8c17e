"""The training loop: seeded, resumable step for step, on the CPU or CUDA, with a progress bar.

``train(config)`` opens the data set ``config.data`` (or takes a ``Source``), and runs Adam with the
"poly" schedule for ``config.steps`` steps. Every ``checkpoint_every`` steps and at the end it writes
into ``out_dir``: the training state (``train_state.pt``, see ``training.state``), the
weights so far as a ``roadconf/v1`` checkpoint (``enet.pth`` / ``lanenet.pth``, which
``inference.checkpoints.load_model`` and the runner read) and ``training.json`` (settings, data,
losses, time). With ``resume`` a run continues from that state and ends with bit-identical weights
to an uninterrupted run on the same device and threads.
"""

from __future__ import annotations

import copy
import json
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader
from tqdm import tqdm

from inference.checkpoints import save_checkpoint
from inference.hardware import resolve_device, set_threads
from inference.meta import ENET, ModelMeta
from inference.preprocess import normalise
from training.batches import StepBatches
from training.config import TrainConfig
from training.errors import TrainError
from training.sources import Source
from training.state import STATE_NAME, load_state, rng_states, save_state, set_rng_states
from training.tasks import Task, make_task

REPORT_NAME = "training.json"


@dataclass(frozen=True)
class TrainResult:
    """Where a run left its files, how far it got, its loss history (one dict per step) and its time."""

    checkpoint: Path
    state: Path
    step: int
    history: list[dict[str, float]]
    seconds: float

    def mean_loss(self, first: int, last: int | None, key: str = "loss") -> float:
        """Mean of ``key`` over steps ``first .. last - 1``."""
        return float(np.mean([h[key] for h in self.history[first:last]]))


def open_source(config: TrainConfig) -> Source:
    """The data set of ``config.data`` in the layout its task trains on."""
    if config.data is None:
        raise TrainError(f"training {config.task} needs a data folder (config.data).")
    if config.task == ENET:
        from training.cityscapes_data import CityscapesSource

        return CityscapesSource(config.data, config.split)
    from training.tusimple_data import TusimpleSource

    return TusimpleSource(config.data, config.lane_thickness_720)


@contextmanager
def deterministic(device: torch.device, flush_denormal: bool) -> Iterator[None]:
    """Deterministic algorithms (where torch has them) and, on the CPU, subnormals flushed; undone after."""
    was = torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled()
    cudnn = torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark
    if device.type == "cuda":
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")  # deterministic cuBLAS
    torch.use_deterministic_algorithms(True, warn_only=True)
    torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = True, False
    flushed = flush_denormal and torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(was[0], warn_only=was[1])
        torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = cudnn
        if flushed:
            torch.set_flush_denormal(False)


def seed_everything(seed: int) -> None:
    """Seed torch (CPU and CUDA), numpy's and Python's global generators."""
    import random

    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def poly_schedule(steps: int, power: float) -> Callable[[int], float]:
    """The learning-rate factor of the "poly" schedule, ``(1 - step / steps) ** power``."""
    return lambda step: max(0.0, 1.0 - step / steps) ** power


def write_weights(path: Path, model: nn.Module, meta: ModelMeta, dtype: str) -> Path:
    """The model in eval mode as a ``roadconf/v1`` checkpoint, its floats stored as ``dtype``."""
    model = copy.deepcopy(model).cpu().eval()
    if dtype == "float16":
        model = model.half()
    return save_checkpoint(path, model, meta)


class _Run:
    """One training run's objects, built in the order that makes a resume exact."""

    def __init__(self, config: TrainConfig, source: Source, device: torch.device) -> None:
        self.config = config
        self.source = source
        self.device = device
        self.state_path = config.out_dir / STATE_NAME
        self.checkpoint_path = config.out_dir / config.checkpoint_name
        saved = self._saved_state()
        self.task: Task = make_task(config, source)
        if saved is not None:
            self.task.restore(saved["task"])  # type: ignore[arg-type]
        seed_everything(config.seed)
        self.model = self.task.build().to(device)
        self.optimizer = torch.optim.Adam(
            self.model.parameters(), lr=config.lr, weight_decay=config.weight_decay
        )
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(
            self.optimizer, poly_schedule(config.steps, config.lr_power)
        )
        self.step = 0
        self.history: list[dict[str, float]] = []
        self.seconds = 0.0
        if saved is not None:
            self._restore(saved)

    def _saved_state(self) -> dict[str, object] | None:
        c = self.config
        if not self.state_path.exists():
            return None
        if not c.resume:
            raise TrainError(
                f"{c.out_dir} already holds a training state; resume it (--resume) "
                "or choose another output folder."
            )
        saved = load_state(self.state_path)
        old = saved["config"]
        new = c.result_settings()
        changed = sorted(k for k in new if old.get(k) != new[k])  # type: ignore[union-attr]
        if changed:
            k = changed[0]
            raise TrainError(
                f"cannot resume {self.state_path}: it was trained with {k} = {old.get(k)!r}, "  # type: ignore[union-attr]
                f"now {new[k]!r}; only where and how fast it runs may change on a resume."
            )
        return saved

    def _restore(self, saved: dict[str, object]) -> None:
        self.model.load_state_dict(saved["model"])  # type: ignore[arg-type]
        self.optimizer.load_state_dict(saved["optimizer"])  # type: ignore[arg-type]
        self.scheduler.load_state_dict(saved["scheduler"])  # type: ignore[arg-type]
        set_rng_states(saved["rng"])  # type: ignore[arg-type]
        self.step = int(saved["step"])  # type: ignore[arg-type]
        self.history = list(saved["history"])  # type: ignore[arg-type]
        self.seconds = float(saved.get("seconds", 0.0))  # type: ignore[arg-type]

    def save(self) -> None:
        """State, weights so far and the report, in that order."""
        self.config.out_dir.mkdir(parents=True, exist_ok=True)
        save_state(
            self.state_path,
            {
                "step": self.step,
                "config": self.config.result_settings(),
                "model": {k: v.detach().cpu().clone() for k, v in self.model.state_dict().items()},
                "optimizer": self.optimizer.state_dict(),
                "scheduler": self.scheduler.state_dict(),
                "rng": rng_states(),
                "history": self.history,
                "task": self.task.state(),
                "seconds": self.seconds,
            },
        )
        write_weights(self.checkpoint_path, self.model, self.task.meta, self.config.weights_dtype)
        self._report()

    def _report(self) -> None:
        tail = self.history[-20:]
        keys = [k for k in tail[0] if k not in ("step", "lr")] if tail else []
        report = {
            "task": self.config.task,
            "data": self.source.describe(),
            "step": self.step,
            "steps": self.config.steps,
            "seconds": round(self.seconds, 1),
            "device": str(self.device),
            "threads": torch.get_num_threads(),
            "torch": torch.__version__,
            "checkpoint": self.checkpoint_path.name,
            "final_losses": {k: float(np.mean([h[k] for h in tail])) for k in keys},  # last 20 steps
            "settings": self.config.to_dict(),
        }
        (self.config.out_dir / REPORT_NAME).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")

    def one_step(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        x = normalise(batch["image"], self.task.meta.preprocessing, self.device)
        label = batch["label"].to(self.device)
        lr = self.optimizer.param_groups[0]["lr"]
        total, parts = self.task.loss(self.model, x, label)
        if not torch.isfinite(total):
            raise TrainError(
                f"the {self.config.task} loss is {float(total)} at step {self.step}; training diverged "
                f"(try a lower learning rate than {self.config.lr})."
            )
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        self.scheduler.step()
        record = {"step": float(self.step), "loss": float(total.detach()), "lr": float(lr)}
        record.update({k: float(v.detach()) for k, v in parts.items()})
        return record


def _postfix(record: dict[str, float]) -> str:
    return " ".join(f"{k}={v:.4g}" for k, v in record.items() if k not in ("step", "lr"))


def train(config: TrainConfig, source: Source | None = None, *, stop_at: int | None = None) -> TrainResult:
    """Train (or, with ``config.resume``, go on training) up to ``config.steps``, or ``stop_at`` if sooner.

    Raises ``TrainError`` (one sentence) for a bad data set, setting or state, and
    ``inference.errors.ConfigError`` for a device that is not there.
    """
    device = torch.device(resolve_device(config.device))
    set_threads(config.threads)
    source = source if source is not None else open_source(config)
    end = config.steps if stop_at is None else max(0, min(stop_at, config.steps))
    with deterministic(device, config.flush_denormal and device.type == "cpu"):
        run = _Run(config, source, device)
        batches = StepBatches(source, config)
        loader = DataLoader(
            batches,
            batch_size=None,
            sampler=range(run.step, max(run.step, end)),
            num_workers=config.workers,
            # spawned, never forked: a fork of a process whose OpenVINO, OpenMP or Arrow threads run
            # may crash or deadlock in the child (a forked worker took the test process down with it)
            multiprocessing_context="spawn" if config.workers else None,
            generator=torch.Generator().manual_seed(config.seed),  # never the global generator
        )
        run.model.train()
        bar = tqdm(
            total=config.steps,
            initial=run.step,
            desc=f"train {config.task}",
            unit="step",
            disable=not config.progress,
            dynamic_ncols=True,
        )
        saved_at = run.step
        try:
            started = time.perf_counter()
            for batch in loader:
                record = run.one_step(batch)
                run.history.append(record)
                run.step += 1
                run.seconds += time.perf_counter() - started
                started = time.perf_counter()
                bar.update(1)
                bar.set_postfix_str(_postfix(record), refresh=False)
                if run.step % config.checkpoint_every == 0 or run.step == end:
                    run.save()
                    saved_at = run.step
        finally:
            bar.close()
        if saved_at != run.step or not run.checkpoint_path.exists():
            run.save()
    return TrainResult(run.checkpoint_path, run.state_path, run.step, run.history, run.seconds)
