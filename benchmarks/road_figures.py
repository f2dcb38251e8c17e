"""Does the fusion beat each algorithm? ``roadconf eval road`` on every labelled set here, for the
tables of ``benchmarks/RESULTS.md``.

Each set is processed twice by ``run_batch.py``, with N = 2 (``enet,lanenet``) and N = 3
(``enet,lanenet,classical``), and each job scored with ``--rules solidity,uniform``:

- ``synthetic``: the README's demo drive (45 frames, the demo checkpoints) against its own truth;
- ``cityscapes``: the Cityscapes val frame of ``../shared`` (256x128) against its ``labelTrainIds``;
- ``tusimple`` (the lanes task): the 18 labelled TuSimple frames of ``../shared``
  (``testkit.tusimple_labelled``): both test clips whole (20 frames each, frame 20 labelled, so that
  C_T has its sequence) and the 16 single frames, their label lines' ``raw_file`` pointed at the copies;
- ``culane`` (the lanes task): the 2 CULane frames of ``../shared``.

The real checkpoints serve every set but the demo. Prints one Markdown table per set and writes every
job's JSON under ``--out``.

    python -m benchmarks.road_figures [--shared ../shared] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from testkit.tusimple_labelled import LABEL_FILES, labelled_frames

ROOT = Path(__file__).resolve().parents[1]
ALGORITHMS = {2: "enet,lanenet", 3: "enet,lanenet,classical"}
SHOWN = ("fused", "temporal", "rule:solidity", "rule:uniform")


@dataclass
class LabelledSet:
    """A set's job inputs, its labels and their format (no inputs: the demo drive)."""

    name: str
    inputs: list[Path]
    labels: Path | None
    format: str


def _tusimple(shared: Path, tmp: Path) -> LabelledSet:
    """The labelled TuSimple frames copied where their label lines can name them."""
    root = tmp / "tusimple"
    singles = root / "singles"
    singles.mkdir(parents=True)
    lines, inputs = [], []
    clips = {shared / name for name, field in LABEL_FILES if name.endswith("/label.json")}
    for n, frame in enumerate(labelled_frames(shared)):
        label = {
            "lanes": [list(lane) for lane in frame.label.lanes],
            "h_samples": list(frame.label.h_samples),
        }
        folder = frame.image.parent
        if folder / "label.json" in clips:  # a whole clip: its sequence, frame 20 labelled
            copy = root / folder.name
            if not copy.exists():
                shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("*.json"))
                inputs.append(copy)
            label["raw_file"] = f"{folder.name}/{frame.image.name}"
        else:
            name = f"{n:02d}_{frame.image.name}"
            shutil.copy(frame.image, singles / name)
            label["raw_file"] = f"singles/{name}"
        lines.append(json.dumps(label))
    (root / "labels.json").write_text("\n".join(lines) + "\n")
    return LabelledSet("tusimple", [*inputs, singles], root / "labels.json", "tusimple")


def _sets(shared: Path, tmp: Path) -> list[LabelledSet]:
    city = shared / "frames/cityscapes"
    culane = shared / "frames/more/culane"
    return [
        LabelledSet("synthetic", [], None, "synthetic"),
        LabelledSet("cityscapes", [city / "leftImg8bit/val/frankfurt"], city / "gtFine", "cityscapes"),
        _tusimple(shared, tmp),
        LabelledSet("culane", [culane], culane, "culane"),
    ]


def _job(s: LabelledSet, n: int, shared: Path, out: Path) -> None:
    weights = (
        []
        if not s.inputs
        else [
            "--enet-weights",
            str(shared / "models/enet_cityscapes.pth"),
            "--lanenet-weights",
            str(shared / "models/lanenet_tusimple.pth"),
        ]
    )
    command = [sys.executable, str(ROOT / "run_batch.py"), *map(str, s.inputs), "--out", str(out)]
    subprocess.run([*command, "--quiet", "--algorithms", ALGORITHMS[n], *weights], check=True)


def _score(s: LabelledSet, job: Path, out: Path) -> dict:
    labels = [] if s.labels is None else ["--labels", str(s.labels)]
    command = [str(Path(sys.executable).parent / "roadconf"), "eval", "road", str(job), "--format", s.format]
    command += [*labels, "--json", str(out), "--rules", "solidity,uniform", "--quiet"]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return json.loads(out.read_text())


def _row(n: int, m: dict) -> str:
    mark = " ~" if m["approximate"] else ""
    threshold = "–" if m["threshold"] is None else f"{m['threshold']:.3f}"
    figures = f"{m['max_f']:.4f} | {m['ap']:.4f} | {m['iou_at_0_5']:.4f} | {m['ece']:.4f} | {threshold}"
    return f"| {n} | {m['name']}{mark} | {figures} |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument(
        "--out", type=Path, help="keep the jobs and their JSON here (default: a temporary folder)"
    )
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        out = args.out or tmp / "out"
        for s in _sets(args.shared, tmp):
            rows, frames, seen = [], set(), set()
            for n in ALGORITHMS:
                job = out / f"{s.name}_n{n}"
                if job.exists():
                    shutil.rmtree(job)
                _job(s, n, args.shared, job)
                result = _score(s, job, out / f"{s.name}_n{n}.json")
                frames.add(len(result["frames"]))
                by_name = {m["name"]: m for m in result["maps"]}
                alone = [name for name in by_name if name.startswith(("alone:", "only:"))]
                for name in (*SHOWN, *sorted(set(alone) - seen)):
                    rows.append(_row(n, by_name[name]))
                seen |= set(alone)
            task = "lanes" if s.format in ("tusimple", "culane") else "road"
            print(f"\n{s.name} ({task} task, {', '.join(map(str, sorted(frames)))} labelled frames)\n")
            print("| N | map | MaxF | AP | IoU@0.5 | ECE | t of MaxF |\n|---|---|---|---|---|---|---|")
            print("\n".join(rows))


if __name__ == "__main__":
    main()
