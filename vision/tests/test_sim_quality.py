"""Detection quality against the simulator's ground truth, on held-out seeds.

Vegetation mask IoU per growth stage and object-wise precision and recall for crop and weed (the
metric of the paper's Table 2, ``vision.evaluation``). The floors are regression gates a little
below what the committed model measures (``docs/vision.md`` has the figures); they are not the
aims of the issue, which the benchmark reports.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from vision import Detector, load_model
from vision.config import PIXELWISE_MODEL_PATH
from vision.evaluation import ObjectScores, overlaps, truth_tables
from vision.tests.simdata import STAGES, held_out_frames, mm_per_px

MIN_VISIBLE_MM2 = 20.0

#: (mask IoU, crop precision, crop recall, weed precision, weed recall) floors, percent for P/R
#: (measured with the committed model at the time of writing: 2-leaf 0.920 / 90 / 86 / 94 / 94,
#: 4-leaf 0.969 / 92 / 87 / 85 / 64, mature 0.981 / 95 / 100 / 92 / 16; 20-45 plants per class)
FLOORS = {
    "2-leaf": (0.90, 80, 70, 80, 85),
    "4-leaf": (0.95, 75, 70, 70, 45),
    "mature": (0.96, 80, 85, 75, 5),
}


#: the same for the pixel-wise model (contract v2, vision/models/crop_weed_v2.onnx, not the
#: default: it misses the crop recall and weed precision floors of the default above; measured
#: at the time of writing: 2-leaf 0.920 / 100 / 57 / 80 / 97, 4-leaf 0.969 / 92 / 77 / 61 / 95,
#: mature 0.981 / 89 / 97 / 90 / 67)
FLOORS_V2 = {
    "2-leaf": (0.90, 95, 55, 75, 95),
    "4-leaf": (0.95, 90, 75, 55, 90),
    "mature": (0.96, 85, 95, 85, 60),
}
MODELS = ("default", "pixelwise")


@functools.cache
def detector(model: str = "default") -> Detector:
    if model == "pixelwise":
        return Detector(classifier=load_model(PIXELWISE_MODEL_PATH))
    return Detector()


@functools.cache
def stage_scores(stage: str, model: str = "default") -> tuple[float, ObjectScores]:
    det = detector(model)
    inter = union = 0
    scores = ObjectScores()
    mmpp = mm_per_px()
    for f in held_out_frames(stage):
        a = det.analyse(f.image, f.nir)
        truth = f.truth.label > 0
        inter += int(np.logical_and(a.mask > 0, truth).sum())
        union += int(np.logical_or(a.mask > 0, truth).sum())
        cls, area, counted = truth_tables(f.truth.plants, mmpp, MIN_VISIBLE_MM2)
        scores.add_frame(
            a.predicted, overlaps(a.labels, a.components, f.truth.label), cls, area, counted
        )
    return inter / union, scores


@pytest.mark.parametrize("stage", STAGES)
def test_vegetation_mask_iou_per_stage(stage):
    iou, _ = stage_scores(stage)
    assert iou >= FLOORS[stage][0], f"{stage}: mask IoU {iou:.3f}"


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("stage", STAGES)
def test_objectwise_precision_recall_per_stage(stage, model):
    _, s = stage_scores(stage, model)
    floors = (FLOORS if model == "default" else FLOORS_V2)[stage]
    summary = s.summary()
    assert s.plants["crop"] > 5 and s.plants["weed"] > 5, summary
    got = (s.precision("crop"), s.recall("crop"), s.precision("weed"), s.recall("weed"))
    for name, value, floor in zip(
        ("crop precision", "crop recall", "weed precision", "weed recall"),
        got,
        floors[1:],
        strict=True,
    ):
        assert 100 * value >= floor, (
            f"{model} model, {stage}: {name} {100 * value:.1f} % < {floor} %: {summary}"
        )
