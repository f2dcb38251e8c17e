"""The labelling loop: export the frames worth labelling with pre-labels for CVAT (COCO) or Label
Studio (``roadconf export labels``), and read the labels people made back (the ``coco`` and
``labelstudio`` formats of ``evaluation.road_labels``)."""

from labelling.errors import LabellingError
from labelling.export import ExportConfig, ExportResult, export_labels
from labelling.label_files import COCO, LABEL_STUDIO, LabelledImage, read_labelled

__all__ = [
    "COCO",
    "LABEL_STUDIO",
    "ExportConfig",
    "ExportResult",
    "LabelledImage",
    "LabellingError",
    "export_labels",
    "read_labelled",
]
