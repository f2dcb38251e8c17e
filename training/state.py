"""The training state on disk: everything a stopped run needs to go on exactly as if never stopped.

Model, optimiser and schedule state, every random generator (torch CPU and CUDA, numpy's and
Python's global ones), the step reached, the loss history and the task's precomputed values, in
plain types and tensors only, so that it reads back with ``torch.load(weights_only=True)`` like any
checkpoint (a state file is as untrusted as one).
"""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import torch

from inference.checkpoints import read_checkpoint
from inference.errors import InferenceError
from training.errors import TrainError

STATE_NAME = "train_state.pt"
STATE_FORMAT = "roadconf-train/v1"


def rng_states() -> dict[str, object]:
    """The global generators' states as tensors and plain values."""
    _kind, keys, pos, has_gauss, cached = np.random.get_state(legacy=True)  # type: ignore[misc]
    version, internal, gauss_next = random.getstate()
    out: dict[str, object] = {
        "torch": torch.get_rng_state(),
        "numpy": {
            "keys": torch.from_numpy(np.asarray(keys, np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },
        "python": {"version": int(version), "internal": list(internal), "gauss_next": gauss_next},
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        out["cuda"] = torch.cuda.get_rng_state_all()
    return out


def set_rng_states(states: dict[str, object]) -> None:
    """Put the generators back as ``rng_states`` found them."""
    torch.set_rng_state(states["torch"])  # type: ignore[arg-type]
    n = states["numpy"]
    np.random.set_state(
        ("MT19937", n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached"])  # type: ignore[index]
    )
    p = states["python"]
    random.setstate((p["version"], tuple(p["internal"]), p["gauss_next"]))  # type: ignore[index]
    if "cuda" in states and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(states["cuda"])  # type: ignore[arg-type]


def save_state(path: Path, payload: dict[str, object]) -> Path:
    """Write a state dict atomically (a run killed while saving keeps the previous state)."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": STATE_FORMAT, **payload}, tmp)
    tmp.replace(path)
    return path


def load_state(path: Path) -> dict[str, object]:
    """A state written by ``save_state``, read safely; anything else is a ``TrainError``."""
    try:
        raw = read_checkpoint(path)
    except InferenceError as exc:
        raise TrainError(f"cannot resume: {exc}") from None
    if not isinstance(raw, dict) or raw.get("format") != STATE_FORMAT:
        raise TrainError(f"cannot resume: {path} is not a training state of format {STATE_FORMAT}.")
    missing = [
        k for k in ("step", "config", "model", "optimizer", "scheduler", "rng", "history") if k not in raw
    ]
    if missing:
        raise TrainError(f"cannot resume: {path} lacks the field {missing[0]!r}.")
    return raw
