"""Run with datumaro's own interpreter (``tests/datumaro/.venv``, made by ``.ci/run``): import a COCO
dataset folder as ``coco_instances`` and print what datumaro read, as JSON, for the tests to compare
with the export (datumaro is the dataset library CVAT uses; its pins clash with the project's, so it
lives in a venv of its own)."""

import hashlib
import json
import sys

import datumaro as dm
import numpy as np

dataset = dm.Dataset.import_from(sys.argv[1], "coco_instances")
names = [c.name for c in dataset.categories()[dm.AnnotationType.label]]
items = []
for item in dataset:
    shapes = []
    for a in item.annotations:
        if a.type == dm.AnnotationType.polygon:
            shapes.append(
                {"type": "polygon", "label": names[a.label], "points": [float(v) for v in a.points]}
            )
        elif a.type == dm.AnnotationType.mask:
            mask = np.ascontiguousarray(a.image.astype(bool))
            digest = hashlib.sha256(np.packbits(mask).tobytes()).hexdigest()
            shapes.append(
                {"type": "mask", "label": names[a.label], "pixels": int(mask.sum()), "sha256": digest}
            )
    size = list(item.media.size) if item.media is not None and item.media.has_size else None
    items.append({"id": item.id, "size": size, "shapes": shapes})
print(json.dumps({"categories": names, "items": items}))
