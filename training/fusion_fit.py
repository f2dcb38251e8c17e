"""``roadconf train fusion``: a fusion rule fitted to road labels, cross-validated, written as a rule file.

The learned rule (``fusion.learned_rule``) is a logistic model of each pixel's features
(``fusion.map_features``): scikit-learn's ``LogisticRegression`` on standardised features, the scaling
folded back into the coefficients, so that the file applies to the features as they are. A logistic
model fitted by maximum likelihood on pixels sampled in their classes' own proportions is calibrated
by construction: its C is a probability of road.

Each labelled ok frame gives at most ``pixels_per_frame`` pixels (stratified: road and not road in
the frame's own proportions; ignored pixels never). The frames' groups (``training.fusion_data``) are
split by ``GroupKFold``; each fold's model is scored on its held-out frames, whole, as ``roadconf eval
road`` scores a map (MaxF, AP, ECE of the pooled 8-bit histograms at the labels' size), beside the
paper's rule (solidity) and uniform on the same frames. The rule written is then fitted on every frame.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from evaluation.errors import EvaluationError
from evaluation.road_labels import LabelSet, default_labels
from evaluation.road_run import at_label_size, job_folders, job_inputs
from evaluation.road_scores import Histogram, frame_histogram, scores
from evaluation.text_files import shown
from fusion.confidence import confidence_layers, measured_regions
from fusion.learned_rule import LearnedRule, sealed
from fusion.map_features import feature_names, frame_cells
from reports.durable import write_bytes_durably
from reports.image_codec import confidence_to_u8
from training.errors import TrainError
from training.fusion_data import TrainingSet, assign_groups, open_training_set

#: The models ``--model`` offers.
MODELS = ("logistic",)
#: The rules each fold's learned rule is scored beside.
REFERENCES = ("solidity", "uniform")
_FIGURES = ("max_f", "ap", "ece")
Say = Callable[[str], None]


@dataclass(frozen=True, slots=True)
class FitConfig:
    """What ``roadconf train fusion`` fits: the jobs, their labels, where the rule goes, the model, the
    pixels a frame gives, the folds at most, and the sampling's seed."""

    jobs: tuple[Path, ...]
    format: str
    out: Path
    labels: Path | None = None
    pairs: Path | None = None
    model: str = "logistic"
    pixels_per_frame: int = 4000
    folds: int = 5
    seed: int = 0


@dataclass
class _Samples:
    features: list[np.ndarray]
    truth: list[np.ndarray]
    keys: list[tuple[str, str]]

    def arrays(self, keep: Sequence[bool] | None = None) -> tuple[np.ndarray, np.ndarray]:
        chosen = range(len(self.keys)) if keep is None else [i for i, k in enumerate(keep) if k]
        return np.concatenate([self.features[i] for i in chosen]), np.concatenate(
            [self.truth[i] for i in chosen]
        )


def sample_pixels(truth: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """At most ``count`` flat indices of ``truth``'s labelled pixels (1 road, 0 not; ignored ones never),
    road and not road in their own proportions."""
    flat = truth.ravel()
    road, other = np.flatnonzero(flat == 1), np.flatnonzero(flat == 0)
    valid = road.size + other.size
    if valid == 0:
        return np.zeros(0, np.int64)
    n = min(count, valid)
    n_road = min(road.size, round(n * road.size / valid))
    n_other = min(other.size, n - n_road)
    picked = [rng.choice(road, n_road, replace=False), rng.choice(other, n_other, replace=False)]
    return np.sort(np.concatenate(picked))


def fit_logistic(features: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, float]:
    """Coefficients and intercept of a logistic model of ``truth`` (0/1) on ``features`` as they are."""
    from sklearn.linear_model import LogisticRegression

    if np.unique(truth).size < 2:
        raise TrainError("the labelled pixels are all of one class: a rule needs road and not road to learn.")
    mean, scale = features.mean(axis=0), features.std(axis=0)
    scale[scale == 0] = 1.0
    model = LogisticRegression(C=1.0, max_iter=2000)
    model.fit((features - mean) / scale, truth)
    coef = model.coef_[0] / scale
    return coef, float(model.intercept_[0] - np.sum(coef * mean))


def _rule(algorithms: list[dict[str, Any]], coef: np.ndarray, intercept: float) -> LearnedRule:
    return LearnedRule(tuple(algorithms), np.asarray(coef, np.float64), float(intercept), "", {})


def _truth_at(truth: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    if truth.shape == shape:
        return truth
    return cv2.resize(truth, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST_EXACT)


def _first_pass(found: TrainingSet, config: FitConfig, say: Say) -> _Samples:
    rng = np.random.default_rng(config.seed)
    samples = _Samples([], [], [])
    for frame in found.frames():
        width, height = frame.fusion.output_size
        cells = frame_cells(measured_regions(frame.regions, frame.fusion), found.names, (height, width))
        truth = _truth_at(frame.truth, (height, width))
        index = sample_pixels(truth, config.pixels_per_frame, rng)
        if index.size == 0:
            continue
        samples.features.append(cells.features_at(index))
        samples.truth.append(truth.ravel()[index].astype(np.int8))
        samples.keys.append((frame.key, frame.group))
        if len(samples.keys) % 25 == 0:
            say(f"  {len(samples.keys):,} frames sampled")
    return samples


def _maps(frame: Any, names: tuple[str, ...], rule: LearnedRule) -> dict[str, np.ndarray]:
    """A held-out frame's maps (8-bit): the fold's learned rule's, and the references'."""
    width, height = frame.fusion.output_size
    measured = measured_regions(frame.regions, frame.fusion)
    learned = rule.confidence(frame_cells(measured, names, (height, width)))
    out = {"learned": confidence_to_u8(learned)}
    for name in REFERENCES:
        fused, _, _ = confidence_layers(frame.regions, replace(frame.fusion, rule=name, model=None))
        out[name] = confidence_to_u8(fused)
    return out


def _figures(hist: Histogram) -> dict[str, float]:
    got = scores(hist)
    return {k: round(float(got[k]), 6) for k in _FIGURES}


def _fold_line(title: str, maps: dict[str, dict[str, float]]) -> str:
    parts = [
        f"{figure} " + " · ".join(f"{name} {maps[name][figure]:.4f}" for name in ("learned", *REFERENCES))
        for figure in _FIGURES
    ]
    return f"{title}: " + "; ".join(parts)


def fit_fusion(config: FitConfig, say: Say | None = None) -> dict[str, Any]:
    """Fit, cross-validate and write the rule file (see the module docstring); returns its content.
    ``TrainError`` with one sentence when it cannot."""
    from sklearn import __version__ as sklearn_version
    from sklearn.model_selection import GroupKFold

    say = say or (lambda _text: None)
    if config.model not in MODELS:
        raise TrainError(f"--model must be one of {', '.join(MODELS)}, got {config.model!r}.")
    if config.pixels_per_frame < 10:
        raise TrainError(f"--pixels-per-frame must be at least 10, got {config.pixels_per_frame}.")
    if config.folds < 2:
        raise TrainError(f"--folds must be at least 2, got {config.folds}.")
    try:
        folders = [f for job in config.jobs for f in job_folders(job)]
        path = config.labels or default_labels(config.format, job_inputs(folders))
        if path is None:
            raise TrainError(f"give --labels (the {config.format} labels' folder or file).")
        labels = LabelSet(config.format, path, pairs=config.pairs)
    except EvaluationError as exc:
        raise TrainError(str(exc)) from None
    found = open_training_set(config.jobs, labels)
    say(f"fitting a {config.model} rule of {', '.join(found.names)} on {len(found.folders)} job(s)")
    samples = _first_pass(found, config, say)
    if not samples.keys:
        raise TrainError(
            f"no ok frame of the jobs has a {config.format} label in {shown(path)}: "
            "check --format and --labels."
        )
    groups, grouping = assign_groups(samples.keys)
    group_names = sorted(set(groups.values()))
    if len(group_names) < 2:
        raise TrainError("one labelled frame is too few to cross-validate a rule: give more labelled frames.")
    k = min(config.folds, len(group_names))
    sample_groups = np.array([groups[key] for key, _ in samples.keys])
    fold_of: dict[str, int] = {}
    for fold, (_, test) in enumerate(
        GroupKFold(n_splits=k).split(np.zeros((len(sample_groups), 1)), groups=sample_groups)
    ):
        for g in set(sample_groups[test]):
            fold_of[str(g)] = fold
    rules = []
    for fold in range(k):
        x, y = samples.arrays([fold_of[groups[key]] != fold for key, _ in samples.keys])
        rules.append(_rule(found.algorithms, *fit_logistic(x, y)))
    say(f"{len(samples.keys):,} frames in {len(group_names)} groups ({grouping}), {k} folds")
    pooled = [{name: Histogram() for name in ("learned", *REFERENCES)} for _ in range(k)]
    frames_in = [0] * k
    found.groups = groups
    for frame in found.frames():
        fold = fold_of.get(groups.get(frame.key, ""))
        if fold is None:  # a frame without a labelled pixel
            continue
        frames_in[fold] += 1
        shape = (int(frame.truth.shape[0]), int(frame.truth.shape[1]))
        for name, values in _maps(frame, found.names, rules[fold]).items():
            pooled[fold][name] += frame_histogram(at_label_size(values, shape), frame.truth)
    folds = []
    total = {name: Histogram() for name in ("learned", *REFERENCES)}
    for fold in range(k):
        maps = {name: _figures(hist) for name, hist in pooled[fold].items()}
        held = sorted(g for g, f in fold_of.items() if f == fold)
        folds.append({"fold": fold + 1, "groups": held, "frames": frames_in[fold], "maps": maps})
        say(_fold_line(f"fold {fold + 1} ({len(held)} groups, {frames_in[fold]} frames)", maps))
        for name, hist in pooled[fold].items():
            total[name] += hist
    every = {name: _figures(hist) for name, hist in total.items()}
    say(_fold_line(f"all folds ({sum(frames_in)} frames held out)", every))
    x, y = samples.arrays()
    coef, intercept = fit_logistic(x, y)
    body = {
        "model": {"type": config.model, "coefficients": [float(c) for c in coef], "intercept": intercept},
        "features": feature_names(found.names),
        "algorithms": found.algorithms,
        "labels": {"format": config.format, "path": str(Path(path).resolve())},
        "labels_sha256": found.labels_sha256(),
        "jobs": found.jobs,
        "sklearn_version": sklearn_version,
        "fitted_on": {
            "frames": len(samples.keys),
            "pixels": int(y.size),
            "road_share": round(float(y.mean()), 6),
        },
        "cross_validation": {
            "grouping": grouping,
            "groups": len(group_names),
            "folds": folds,
            "all_folds": every,
            "pixels_per_frame": config.pixels_per_frame,
            "seed": config.seed,
            "left_out": dict(found.left_out),
        },
    }
    document = sealed(body)
    try:
        write_bytes_durably(config.out, (json.dumps(document, indent=1, allow_nan=False) + "\n").encode())
    except OSError as exc:
        raise TrainError(f"cannot write {shown(config.out)} ({exc.strerror or exc}).") from None
    return document


__all__ = ["MODELS", "FitConfig", "fit_fusion", "fit_logistic", "sample_pixels"]
