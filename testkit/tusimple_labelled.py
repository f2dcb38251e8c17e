"""The real labelled TuSimple frames in ``../shared``, each with its label: both test clips' frame 20,
the 6 training examples and the 10 small (512×288) training frames, 18 in all."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from evaluation.tusimple import TusimpleLabel
from evaluation.tusimple_files import find_image, read_labels

#: (label file, the field naming each image) under ``shared``, in the order the frames are listed.
LABEL_FILES = (
    ("frames/tusimple/clip_0601_1494452927854312215/label.json", "raw_file"),
    ("frames/more/tusimple/clip_0601_1494453683523055480/label.json", "raw_file"),
    ("frames/tusimple/train_examples/labels.json", "maybeshewill_image"),
    ("frames/more/tusimple/small_512x288/label_data.json", "raw_file"),
)


class LabelledFrame(NamedTuple):
    """One labelled frame: its image file and its label (in the image's own pixels)."""

    image: Path
    label: TusimpleLabel


def labelled_frames(shared: Path) -> list[LabelledFrame]:
    """Every labelled frame of ``LABEL_FILES``; raises ``FileNotFoundError`` for a missing image."""
    frames = []
    for name, field in LABEL_FILES:
        file = shared / name
        for label in read_labels([file]):
            image = find_image(file.parent, label, field)
            if image is None:
                raise FileNotFoundError(f"the image of {label.raw_file} is not under {file.parent}")
            frames.append(LabelledFrame(image, label))
    return frames
