"""Synthetic drives: procedural road scenes with exact road, class and lane truth, as ROS1 bags.

    from synthetic import drive_scene, random_scene, render_frame, write_drive

    frame = render_frame(random_scene(seed=3), (512, 256))   # a training sample
    frame.bgr, frame.road_mask, frame.lane_instances, frame.class_map, frame.lanes, frame.h_samples

    write_drive("drive.bag", n_frames=150, seed=7, truth_dir="drive_truth")   # a 10 s drive at 15 fps

A ``SceneParams`` (``synthetic.scene``) describes a frame in metres and radians; ``render_frame``
draws it at any size. ``drive_scene(seed, i)`` is frame ``i`` of drive ``seed``; ``random_scene(seed)``
an independent scene. Everything is a pure function of its arguments. ``python -m synthetic
OUT.bag --frames N --seed S`` writes a drive from the command line.
"""

from __future__ import annotations

import importlib
from typing import Any

#: Where each public name lives; imported when first used, so that a job that only asks whether its
#: inputs are the demo drive (``synthetic.demo``) does not load the generator.
_WHERE = {
    **dict.fromkeys(("ABSENT", "h_samples_for"), "synthetic.truth"),
    **dict.fromkeys(("DEFAULT_CONFIG", "SyntheticConfig"), "synthetic.config"),
    **dict.fromkeys(
        ("Building", "Camera", "Light", "Pole", "Road", "SceneParams", "Tree", "Vehicle"), "synthetic.scene"
    ),
    **dict.fromkeys(
        ("DriveSpec", "drive_scene", "drive_spec", "random_scene", "scene_at"), "synthetic.layout"
    ),
    **dict.fromkeys(("SyntheticFrame", "render_frame"), "synthetic.render"),
    **dict.fromkeys(("WrittenDrive", "write_drive"), "synthetic.bag"),
    "SyntheticError": "synthetic.errors",
    "bayer_mosaic": "synthetic.mosaic",
}

__all__ = sorted([*_WHERE, "classes"])


def __getattr__(name: str) -> Any:
    if name == "classes":
        return importlib.import_module("synthetic.classes")
    if name not in _WHERE:
        raise AttributeError(f"module 'synthetic' has no attribute {name!r}")
    return getattr(importlib.import_module(_WHERE[name]), name)
