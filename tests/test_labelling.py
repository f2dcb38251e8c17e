"""The labelling loop (issue 43): ``roadconf export labels`` chooses the frames worth labelling and
writes their images, manifest and pre-labels (COCO, Label Studio); the labels a person made come back
as the ``coco`` and ``labelstudio`` formats of ``eval road``, ``compare --labels`` and ``train fusion``.

The export is read by ``pycocotools`` (its masks are the job's road at the threshold, exactly) and by
``datumaro``; a COCO file edited here scores through ``eval road`` as numpy says it must; a Label
Studio export written here round-trips; hostile label files are one sentence each."""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
from pycocotools import mask as coco_mask
from pycocotools.coco import COCO

from evaluation.road_labels import LabelSet
from evaluation.road_scores import IGNORED
from labelling.coco import annotations_of
from labelling.drawn import counts_mask, rle_counts
from labelling.errors import LabellingError
from labelling.prelabels import PreLabels, road_mask
from labelling.selection import Selection, parse_selection, select_frames
from labelling.shapes import flat, mask_shapes, with_slits
from reports.samples import read_frame_messages
from testkit.job_support import clip_folder, roadconf, run_cli, small_checkpoints
from tests.externals import import_with_datumaro

# -- the shapes: exact along the pixels' edges --------------------------------------------------------


def _blobs(seed: int, shape=(60, 80), sigma=2.5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.random(shape), (0, 0), sigma) > 0.5


def _decoded(polygons: list[list[float]], height: int, width: int) -> np.ndarray:
    return coco_mask.decode(coco_mask.merge(coco_mask.frPyObjects(polygons, height, width))).astype(bool)


def test_each_region_comes_back_exactly_from_its_polygon_its_slit_polygon_or_its_mask():
    holes = 0
    for seed in range(60):
        mask = _blobs(seed)
        shapes = mask_shapes(mask)
        union = np.zeros_like(mask)
        for shape in shapes:
            union |= shape.mask
            # a polygon along the pixels' edges (pycocotools fills COCO's so), with slits into its holes
            assert (_decoded([flat(with_slits(shape))], *mask.shape) == shape.mask).all()
            if not shape.holes:
                assert (_decoded([flat(shape.outer)], *mask.shape) == shape.mask).all()
            holes += bool(shape.holes)
        assert (union == mask).all()  # every pixel in one region, no region twice
        assert [s.area for s in shapes] == sorted((s.area for s in shapes), reverse=True)
        # COCO's annotations of them: polygons, or masks for the regions with holes
        labels = PreLabels(mask.shape[1], mask.shape[0], tuple(shapes))
        for annotation, shape in zip(annotations_of(1, labels, 1), shapes, strict=True):
            seg = annotation["segmentation"]
            got = coco_mask.decode(seg).astype(bool) if isinstance(seg, dict) else _decoded(seg, *mask.shape)
            assert (got == shape.mask).all() and annotation["area"] == shape.area
            assert isinstance(seg, dict) == bool(shape.holes) and annotation["iscrowd"] == int(
                bool(shape.holes)
            )
    assert holes > 20  # the case the masks are for was met


def test_two_pixels_touching_at_a_corner_are_one_region_and_a_ring_has_a_hole():
    diagonal = np.zeros((4, 4), bool)
    diagonal[1, 1] = diagonal[2, 2] = True
    (shape,) = mask_shapes(diagonal)
    assert shape.area == 2 and not shape.holes
    assert (_decoded([flat(shape.outer)], 4, 4) == diagonal).all()
    ring = np.ones((5, 5), bool)
    ring[2, 2] = False
    (shape,) = mask_shapes(ring)
    assert len(shape.holes) == 1 and shape.outer.tolist() == [[0, 0], [5, 0], [5, 5], [0, 5]]


def test_our_run_length_reader_reads_what_pycocotools_writes_and_refuses_what_does_not_add_up():
    for seed in range(20):
        mask = _blobs(seed, (37, 53))
        rle = coco_mask.encode(np.asfortranarray(mask.astype(np.uint8)))
        counts = rle_counts(rle["counts"].decode("ascii"), 53, 37, "here")
        assert (counts_mask(counts, 53, 37) == mask).all()
    with pytest.raises(LabellingError, match="cover 10 pixels, not its image's 12"):
        rle_counts([4, 6], 3, 4, "here")
    with pytest.raises(LabellingError, match="character"):
        rle_counts("ab\x01", 3, 4, "here")


# -- choosing the frames ------------------------------------------------------------------------------


def _rows() -> list[dict]:
    return [
        {"status": "ok", "agreement_min": 0.9, "over_lane_limit": False},
        {"status": "decode_error", "agreement_min": None, "over_lane_limit": None},
        {"status": "ok", "agreement_min": 0.2, "over_lane_limit": False},
        {"status": "ok", "agreement_min": 0.5, "over_lane_limit": True},
        {"status": "ok", "agreement_min": 0.2, "over_lane_limit": False},
        {"status": "ok", "agreement_min": None, "over_lane_limit": False},
    ]


def test_the_frames_are_chosen_as_the_selection_says():
    rows = _rows()
    assert [i for i, _ in select_frames(rows, parse_selection("disagreement"), 3)] == [2, 4, 3]
    worst = select_frames(rows, parse_selection("worst"), 4)
    assert worst == [
        (1, "failed: decode_error"),
        (3, "over the lane limit"),
        (2, "agreement 0.200"),
        (4, "agreement 0.200"),
    ]
    assert [i for i, _ in select_frames(rows, parse_selection("every:2"), 10)] == [0, 2, 4]
    assert [i for i, _ in select_frames(rows, Selection("every", 4), 1)] == [0]
    for bad in ("every:0", "every:x", "worst:3", "random"):
        with pytest.raises(Exception, match="expected one of"):
            parse_selection(bad)


# -- a real export of the demo drive ------------------------------------------------------------------


def _export(job: Path, out: Path, *flags: object) -> dict:
    done = roadconf("export", "labels", job, "--out", out, "--quiet", *flags)
    assert done.returncode == 0, done.stderr
    assert "exported" in done.stdout and "Traceback" not in done.stderr
    return json.loads((out / "manifest.json").read_text())


def _stored_maps(job: Path) -> dict[tuple[str, int], np.ndarray]:
    table = pq.read_table(job / "frames.parquet", columns=["topic", "frame_index", "confidence_png"])
    return {
        (r["topic"], r["frame_index"]): cv2.imdecode(np.frombuffer(r["confidence_png"], np.uint8), -1)
        for r in table.to_pylist()
        if r["confidence_png"] is not None
    }


def _road_truth(u8: np.ndarray, width: int, height: int, threshold: float) -> np.ndarray:
    """The job's road at the threshold, at the frame's size: computed here, as the docs say."""
    big = cv2.resize(u8, (width, height), interpolation=cv2.INTER_NEAREST_EXACT)
    return big >= int(np.ceil(threshold * 255))


@pytest.fixture(scope="module")
def coco_export(demo_job, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("coco") / "labels"
    _export(demo_job, out, "--select", "disagreement", "--count", "10", "--threshold", "0.5", "--previews")
    return out


def test_the_coco_export_reads_back_with_pycocotools_as_the_jobs_road_at_the_threshold(demo_job, coco_export):
    manifest = json.loads((coco_export / "manifest.json").read_text())
    rows = pq.read_table(
        demo_job / "frames.parquet",
        columns=["drive", "topic", "frame_index", "stamp_ns", "source", "agreement_min", "region_source"],
    )
    rows = rows.to_pylist()
    lowest = sorted(rows, key=lambda r: (r["agreement_min"], r["frame_index"]))[:10]
    images = manifest["images"]
    assert [i["frame_index"] for i in images] == [r["frame_index"] for r in lowest]  # least agreement first
    assert (
        manifest["not_exported"] == []
        and manifest["threshold"] == 0.5
        and manifest["select"] == "disagreement"
    )
    coco = COCO(str(coco_export / "annotations.json"))
    assert [c["name"] for c in coco.loadCats([1, 2, 3])] == ["road", "lane", "ignore"]
    maps = _stored_maps(demo_job)
    masks_seen = 0
    mcap = read_frame_messages(demo_job / "annotated.mcap", [_info(i) for i in images])
    for entry, messages in zip(images, mcap, strict=True):
        row = next(r for r in rows if r["frame_index"] == entry["frame_index"])
        named = ("drive", "topic", "stamp_ns", "source")
        assert {k: entry[k] for k in named} == {k: row[k] for k in named} and entry["image_from"] == "mcap"
        (image,) = coco.loadImgs([entry["id"]])
        assert image["file_name"] == Path(entry["image"]).name and (image["width"], image["height"]) == (
            1280,
            720,
        )
        # the image is the frame the MCAP holds, losslessly
        assert (cv2.imread(str(coco_export / entry["image"])) == messages.image).all()
        road = np.zeros((720, 1280), bool)
        for annotation in coco.loadAnns(coco.getAnnIds(imgIds=[entry["id"]], catIds=[1])):
            road |= coco.annToMask(annotation).astype(bool)
            masks_seen += annotation["iscrowd"]
        want = _road_truth(maps[(entry["topic"], entry["frame_index"])], 1280, 720, 0.5)
        assert want.any() and (road == want).all()
        lanes = coco.getAnnIds(imgIds=[entry["id"]], catIds=[2])
        sources = next(r["region_source"] for r in rows if r["frame_index"] == entry["frame_index"])
        assert len(lanes) == sources.count("lanenet") > 0  # each of the job's lane polygons
        assert (coco_export / "previews" / (Path(entry["image"]).stem + ".jpg")).is_file()
    assert masks_seen > 0  # regions with holes went as masks


def _info(entry: dict):
    from ingest.frame import FrameInfo

    return FrameInfo(source="", topic=entry["topic"], index=entry["frame_index"], stamp_ns=entry["stamp_ns"])


def test_datumaro_imports_the_export_as_coco(coco_export, tmp_path):
    # datumaro's COCO layout: annotations/instances_<subset>.json, images/<subset>/
    root = tmp_path / "dataset"
    (root / "annotations").mkdir(parents=True)
    shutil.copy(coco_export / "annotations.json", root / "annotations" / "instances_default.json")
    (root / "images").mkdir()
    (root / "images" / "default").symlink_to(coco_export / "images")
    got = import_with_datumaro(root)
    assert got["categories"] == ["road", "lane", "ignore"]
    document = json.loads((coco_export / "annotations.json").read_text())
    by_name = {Path(i["file_name"]).stem: i for i in document["images"]}
    assert sorted(item["id"] for item in got["items"]) == sorted(by_name)
    for item in got["items"]:
        image = by_name[item["id"]]
        assert item["size"] == [image["height"], image["width"]]
        ours = [a for a in document["annotations"] if a["image_id"] == image["id"]]
        polygons = sorted(
            (a["category_id"], a["segmentation"][0]) for a in ours if isinstance(a["segmentation"], list)
        )
        names = {1: "road", 2: "lane"}
        theirs = sorted((s["label"], s["points"]) for s in item["shapes"] if s["type"] == "polygon")
        want = sorted((names[c], p) for c, p in polygons)
        assert [label for label, _ in theirs] == [label for label, _ in want]
        for (_, got_points), (_, want_points) in zip(theirs, want, strict=True):
            assert np.allclose(got_points, want_points, atol=0.006)  # datumaro keeps 2 decimals
        masks = [
            coco_mask.decode(a["segmentation"]).astype(bool)
            for a in ours
            if isinstance(a["segmentation"], dict)
        ]
        import hashlib

        want = sorted((int(m.sum()), hashlib.sha256(np.packbits(m).tobytes()).hexdigest()) for m in masks)
        assert sorted((s["pixels"], s["sha256"]) for s in item["shapes"] if s["type"] == "mask") == want


def _histogram_max_f(pairs: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """KITTI's MaxF of 8-bit maps against 0/1 labels, by brute force over every threshold."""
    best = 0.0
    for k in range(1, 256):
        tp = fp = fn = 0
        for values, label in pairs:
            predicted = values >= k
            tp += int((predicted & (label == 1)).sum())
            fp += int((predicted & (label == 0)).sum())
            fn += int((~predicted & (label == 1)).sum())
        if tp:
            best = max(best, 2 * tp / (2 * tp + fp + fn))
    return best


def test_a_coco_file_edited_by_hand_scores_through_eval_road_as_expected(demo_job, coco_export, tmp_path):
    edited = tmp_path / "edited"
    shutil.copytree(coco_export, edited)
    document = json.loads((edited / "annotations.json").read_text())
    first = document["images"][0]["id"]
    road = [a for a in document["annotations"] if a["image_id"] == first and a["category_id"] == 1]
    polygon = next(a for a in road if isinstance(a["segmentation"], list))
    points = np.array(polygon["segmentation"][0]).reshape(-1, 2)
    points[:, 0] = np.clip(points[:, 0] + 60, 0, 1280)  # a person moved the road 60 px to the right
    polygon["segmentation"] = [points.ravel().tolist()]
    (edited / "annotations.json").write_text(json.dumps(document))
    out = tmp_path / "road.json"
    done = roadconf(
        "eval", "road", demo_job, "--labels", edited, "--format", "coco", "--json", out, "--stored-only"
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    fused = next(m for m in result["maps"] if m["name"] == "fused")
    # what it must be: the edited file rasterised by pycocotools, the stored maps, every threshold
    coco = COCO(str(edited / "annotations.json"))
    maps = _stored_maps(demo_job)
    manifest = json.loads((edited / "manifest.json").read_text())
    pairs = []
    for entry in manifest["images"]:
        label = np.zeros((720, 1280), np.uint8)
        for a in coco.loadAnns(coco.getAnnIds(imgIds=[entry["id"]], catIds=[1])):
            label |= coco.annToMask(a)
        values = cv2.resize(
            maps[(entry["topic"], entry["frame_index"])], (1280, 720), interpolation=cv2.INTER_NEAREST_EXACT
        )
        pairs.append((values, label))
    want = _histogram_max_f(pairs)
    assert want < 1.0 and fused["max_f"] == pytest.approx(want, abs=1e-12)
    assert len(result["frames"]) == 10 and fused["pixels"] == 10 * 1280 * 720
    # unedited, the fused map is its own pre-label: F = 1 at the export's threshold
    done = roadconf(
        "eval", "road", demo_job, "--labels", coco_export, "--format", "coco", "--json", out, "--stored-only"
    )
    assert done.returncode == 0, done.stderr
    fused = next(m for m in json.loads(out.read_text())["maps"] if m["name"] == "fused")
    assert fused["max_f"] == 1.0


def test_a_label_studio_export_round_trips(demo_job, tmp_path):
    out = tmp_path / "ls"
    manifest = _export(demo_job, out, "--format", "labelstudio", "--count", "4", "--threshold", "0.5")
    config = ET.fromstring((out / "labeling_config.xml").read_text())
    image, polygons = config.find("Image"), config.find("PolygonLabels")
    assert (
        image.get("name") == "image" and polygons.get("name") == "label" and polygons.get("toName") == "image"
    )
    assert [label.get("value") for label in polygons.findall("Label")] == ["road", "lane", "ignore"]
    tasks = json.loads((out / "tasks.json").read_text())
    assert len(tasks) == 4 and [t["data"]["roadconf_id"] for t in tasks] == [1, 2, 3, 4]
    for task, entry in zip(tasks, manifest["images"], strict=True):
        frame = [entry["drive"], entry["topic"], entry["frame_index"], entry["stamp_ns"]]
        assert task["data"]["roadconf_frame"] == frame
    for task in tasks:
        (prediction,) = task["predictions"]
        for result in prediction["result"]:
            assert result["type"] == "polygonlabels" and (result["from_name"], result["to_name"]) == (
                "label",
                "image",
            )
            assert (result["original_width"], result["original_height"]) == (1280, 720)
            points = np.array(result["value"]["points"])
            assert points.shape[1] == 2 and points.min() >= 0 and points.max() <= 100  # percent
    # what Label Studio exports once a person accepted task 1 with an ignored corner, cancelled task 2,
    # accepted task 3 (uploaded: its URL is Label Studio's, and it keeps no roadconf_id), left task 4
    ignore = {
        "type": "polygonlabels",
        "from_name": "label",
        "to_name": "image",
        "original_width": 1280,
        "original_height": 720,
        "value": {"points": [[0, 0], [50, 0], [50, 100], [0, 100]], "polygonlabels": ["ignore"]},
    }
    exported = [
        {
            "id": 11,
            "data": tasks[0]["data"],
            "annotations": [{"result": [*tasks[0]["predictions"][0]["result"], ignore]}],
        },
        {"id": 12, "data": tasks[1]["data"], "annotations": [{"result": [], "was_cancelled": True}]},
        {
            "id": 13,
            "data": {"image": "/data/upload/7/3f9a1c2e-" + Path(manifest["images"][2]["image"]).name},
            "annotations": [{"result": tasks[2]["predictions"][0]["result"]}],
        },
        {"id": 14, "data": tasks[3]["data"], "annotations": []},
    ]
    (out / "export.json").write_text(json.dumps(exported))
    labels = LabelSet("labelstudio", out / "export.json")
    maps = _stored_maps(demo_job)
    rows = {(e["topic"], e["frame_index"]): e for e in manifest["images"]}
    matched = 0
    for (topic, index), entry in rows.items():
        row = {**entry, "file": entry["file"]}
        label = labels.match(row)
        if entry["id"] in (2, 4):
            assert label is None  # nobody labelled it
            continue
        matched += 1
        got = labels.read(label, (1280, 720))
        want = _road_truth(maps[(topic, index)], 1280, 720, 0.5).astype(np.uint8)
        if entry["id"] == 1:
            want[:, :640] = IGNORED  # the ignored half, over road or not
        assert (got == want).all()
    assert matched == 2
    done = roadconf(
        "eval",
        "road",
        demo_job,
        "--labels",
        out / "export.json",
        "--format",
        "labelstudio",
        "--json",
        tmp_path / "r.json",
    )
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "r.json").read_text())
    fused = next(m for m in result["maps"] if m["name"] == "fused")
    assert (
        len(result["frames"]) == 2 and fused["max_f"] == 1.0 and fused["pixels"] == 2 * 1280 * 720 - 640 * 720
    )


def test_the_labels_train_a_fusion_rule(demo_job, tmp_path):
    out = tmp_path / "labels"
    _export(demo_job, out, "--select", "every:2", "--count", "23")
    rule = tmp_path / "rule.json"
    done = roadconf(
        "train",
        "fusion",
        demo_job,
        "--labels",
        out,
        "--format",
        "coco",
        "--out",
        rule,
        "--pixels-per-frame",
        "400",
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(rule.read_text())["labels"]["format"] == "coco" and "23 frames in" in done.stdout


# -- an image folder's job: images as recorded, a failed frame first ------------------------------------


@pytest.fixture(scope="module")
def folder_job(shared, tmp_path_factory) -> tuple[Path, Path, list[str]]:
    root = tmp_path_factory.mktemp("folder")
    enet, lanenet = small_checkpoints(shared, root, size=(128, 64))
    frames = clip_folder(shared, root / "drive", 4)
    (frames / "5.jpg").write_bytes(b"\xff\xd8\xff\xe0 not a whole JPEG")
    flags = ["--enet-weights", str(enet), "--lanenet-weights", str(lanenet), "--quiet"]
    out = root / "job"
    done = run_cli(frames, "--out", out, *flags)
    assert done.returncode == 0, done.stderr
    return frames, out, flags


def test_a_folders_images_are_copied_as_recorded_and_a_failed_frame_comes_first(folder_job, tmp_path):
    _frames, job, _flags = folder_job
    out = tmp_path / "worst"
    done = roadconf(
        "export", "labels", job, "--out", out, "--select", "worst", "--count", "3", "--threshold", "0.1"
    )
    assert done.returncode == 0, done.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    # the failed frame came first; its file does not decode, so it cannot be labelled: said, and listed
    (broken,) = manifest["not_exported"]
    assert broken["why"].startswith("failed: decode_error") and broken["why"].endswith(
        "its image does not decode"
    )
    assert Path(broken["file"]).name == "5.jpg" and "not exported: " in done.stdout
    assert len(manifest["images"]) == 2 and all(e["why"].startswith("agreement") for e in manifest["images"])
    for entry in manifest["images"]:
        assert entry["image_from"] == "file" and entry["image"].endswith(".jpg")
        assert (out / entry["image"]).read_bytes() == Path(entry["file"]).read_bytes()  # byte for byte
    document = json.loads((out / "annotations.json").read_text())
    assert any(a["image_id"] == e["id"] for a in document["annotations"] for e in manifest["images"])
    # the labels are read back by compare --labels, pairing the frames through the manifest
    other = tmp_path / "uniform"
    done = roadconf("rerun", job, "--out", other, "--fusion-rule", "uniform", "--quiet")
    assert done.returncode == 0, done.stderr
    done = roadconf(
        "compare", job, other, "--out", tmp_path / "cmp", "--labels", out, "--format", "coco", "--quiet"
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert summary["summary"]["labels"]["frames"] == 2 and summary["summary"]["labels"]["format"] == "coco"


# -- what is refused ----------------------------------------------------------------------------------


def _refused(done) -> str:
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 3 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    return lines[0]


def _hostile(coco_export: Path, folder: Path, document: object | str) -> Path:
    shutil.copytree(coco_export, folder)
    text = document if isinstance(document, str) else json.dumps(document)
    (folder / "annotations.json").write_text(text)
    return folder


@pytest.mark.parametrize(
    ("edit", "said"),
    [
        ("bad json", "is not JSON"),
        ("outside", "outside its image of 1280x720 pixels"),
        ("million points", "a polygon of 1,000,000 points"),
        ("missing image", "names no image of the file"),
        ("bad mask", "run lengths cover"),
        ("deep", "nested too deep"),
        ("no manifest", "has no manifest.json"),
    ],
)
def test_hostile_label_files_are_one_sentence(demo_job, coco_export, tmp_path, edit, said):
    document = json.loads((coco_export / "annotations.json").read_text())
    first = document["annotations"][0]
    if edit == "bad json":
        document = '{"images": [1, 2'
    elif edit == "outside":
        first["segmentation"] = [[10, 10, 5000, 10, 5000, 400]]
    elif edit == "million points":
        first["segmentation"] = [np.tile([10.0, 10.0, 20.0, 10.0], 500_000).tolist()]
    elif edit == "missing image":
        first["image_id"] = 999
    elif edit == "bad mask":
        first["segmentation"] = {"size": [720, 1280], "counts": [5, 6]}
    elif edit == "deep":
        document = "[" * 100_000 + "]" * 100_000
    folder = _hostile(coco_export, tmp_path / "labels", document)
    if edit == "no manifest":
        (folder / "manifest.json").unlink()
    done = roadconf(
        "eval", "road", demo_job, "--labels", folder, "--format", "coco", "--json", tmp_path / "r.json"
    )
    line = _refused(done)
    assert line.startswith("roadconf eval: error: ") and said in line, line


def test_hostile_label_studio_exports_are_one_sentence(demo_job, coco_export, tmp_path):
    shutil.copy(coco_export / "manifest.json", tmp_path / "manifest.json")
    for document, said in (
        ({"tasks": []}, "a list of tasks"),
        (
            [
                {
                    "data": {"image": "x.png"},
                    "annotations": [{"result": [{"type": "polygonlabels", "value": {}}]}],
                }
            ],
            "original_width",
        ),
        (
            [
                {
                    "data": {"image": "x.png", "roadconf_id": 1},
                    "annotations": [
                        {
                            "result": [
                                {
                                    "type": "polygonlabels",
                                    "original_width": 640,
                                    "original_height": 360,
                                    "value": {"points": [[1, 1]] * 3, "polygonlabels": ["road"]},
                                }
                            ]
                        }
                    ],
                }
            ],
            "is 640x360, but its frame",
        ),
    ):
        (tmp_path / "export.json").write_text(json.dumps(document))
        done = roadconf(
            "eval",
            "road",
            demo_job,
            "--labels",
            tmp_path / "export.json",
            "--format",
            "labelstudio",
            "--json",
            tmp_path / "r.json",
        )
        assert said in _refused(done)


def test_an_export_that_cannot_be_made_is_one_sentence(demo_job, coco_export, tmp_path):
    done = roadconf("export", "labels", demo_job, "--out", coco_export)
    assert "is not an empty folder" in _refused(done)
    done = roadconf("export", "labels", tmp_path, "--out", tmp_path / "x")
    assert "holds no finished job" in _refused(done)
    done = roadconf("export", "labels", demo_job, "--out", tmp_path / "x", "--threshold", "0")
    assert done.returncode == 2 and "expected a threshold in (0, 1], got '0'" in done.stderr
    done = roadconf("export", "labels", demo_job, "--out", tmp_path / "x", "--count", "-3")
    assert done.returncode == 2 and "expected a positive number of frames" in done.stderr
    done = roadconf("export", "labels", demo_job, "--out", tmp_path / "x", "--select", "every:0")
    assert done.returncode == 2 and "expected one of" in done.stderr
    done = roadconf(
        "eval",
        "road",
        demo_job,
        "--labels",
        coco_export,
        "--format",
        "coco",
        "--pairs",
        tmp_path / "p.csv",
        "--json",
        tmp_path / "r.json",
    )
    assert "find their frames through their manifest" in done.stderr and done.returncode != 0


def test_the_road_pre_label_is_the_stored_map_at_the_threshold():
    u8 = np.array([[0, 127], [128, 255]], np.uint8)
    assert road_mask(u8, (2, 2), 0.5).tolist() == [[False, False], [True, True]]
    assert road_mask(u8, (4, 2), 1.0).tolist() == [[False] * 4, [False, False, True, True]]
    assert not road_mask(None, (3, 2), 0.5).any()


def test_the_docs_picture_is_there_and_their_flags_are_the_commands():
    import re

    from labelling.cli import build_parser

    docs = (Path(__file__).resolve().parents[1] / "docs" / "labelling.md").read_text()
    (picture,) = re.findall(r"\]\((pictures/[^)]+)\)", docs)
    assert (Path(__file__).resolve().parents[1] / "docs" / picture).stat().st_size > 10_000
    parser = build_parser()
    labels = parser._subparsers._group_actions[0].choices["labels"]  # the labels subcommand
    known = {s for action in labels._actions for s in action.option_strings}
    export_lines = [line for line in docs.splitlines() if "roadconf export labels" in line]
    used = {flag for line in export_lines for flag in re.findall(r"--[a-z-]+", line)}
    assert used and used <= known, used - known
