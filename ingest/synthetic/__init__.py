"""Synthetic drives: procedural road scenes with exact road, class and lane truth, as ROS1 bags.

    from ingest.synthetic import drive_scene, random_scene, render_frame, write_drive

    frame = render_frame(random_scene(seed=3), (512, 256))   # a training sample
    frame.bgr, frame.road_mask, frame.lane_instances, frame.class_map, frame.lanes, frame.h_samples

    write_drive("drive.bag", n_frames=150, seed=7, truth_dir="drive_truth")   # a 10 s drive at 15 fps

A ``SceneParams`` (``ingest.synthetic.scene``) describes a frame in metres and radians; ``render_frame``
draws it at any size. ``drive_scene(seed, i)`` is frame ``i`` of drive ``seed``; ``random_scene(seed)``
an independent scene. Everything is a pure function of its arguments. ``python -m ingest.synthetic
OUT.bag --frames N --seed S`` writes a drive from the command line.
"""

from ingest.synthetic import classes
from ingest.synthetic.bag import WrittenDrive, write_drive
from ingest.synthetic.config import DEFAULT_CONFIG, SyntheticConfig
from ingest.synthetic.errors import SyntheticError
from ingest.synthetic.layout import DriveSpec, drive_scene, drive_spec, random_scene, scene_at
from ingest.synthetic.mosaic import bayer_mosaic
from ingest.synthetic.render import SyntheticFrame, render_frame
from ingest.synthetic.scene import Building, Camera, Light, Pole, Road, SceneParams, Tree, Vehicle
from ingest.synthetic.truth import ABSENT, h_samples_for

__all__ = [
    "ABSENT",
    "DEFAULT_CONFIG",
    "Building",
    "Camera",
    "DriveSpec",
    "Light",
    "Pole",
    "Road",
    "SceneParams",
    "SyntheticConfig",
    "SyntheticError",
    "SyntheticFrame",
    "Tree",
    "Vehicle",
    "WrittenDrive",
    "bayer_mosaic",
    "classes",
    "drive_scene",
    "drive_spec",
    "h_samples_for",
    "random_scene",
    "render_frame",
    "scene_at",
    "write_drive",
]
