"""Object-wise scores on the validation passes: ``python -m vision.training.validate``.

Renders the validation passes exactly as the training does (seeds 500-511 by default: stage and
image scale alternate per pass) and scores the detector on them, with the ``[vision]`` settings
given as ``key=value`` overrides (for instance ``split_core_mm=3``) and optionally another model.
``--truth-labels`` labels every component of the vegetation mask with the truth class covering
most of its pixels: the ceiling that a perfect object classifier (contract v1) would reach with
this segmentation. Held-out seeds
(>= 1000) are refused: choices are made here, never on the held-out passes.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from vision.classifier import load_model
from vision.config import VisionConfig
from vision.detector import Detector
from vision.evaluation import ObjectScores, majority_id, overlaps, truth_tables
from vision.training.dataset import scenario_frames
from vision.training.objectwise import _override, _seeds
from vision.training.train import HELD_OUT_FROM, TrainSpec, pass_variation

logger = logging.getLogger(__name__)


def validate(
    unit_config: object, detector: Detector, spec: TrainSpec, truth_labels: bool = False
) -> dict[str, dict[str, float | int | None]]:
    """Object-wise summary per stage and over all stages on ``spec.val_seeds``."""
    cam = unit_config.detection_camera
    per: dict[str, ObjectScores] = {}
    total = ObjectScores()
    for i, seed in enumerate(spec.val_seeds):
        stage = spec.stages[i % len(spec.stages)]
        scale = spec.scales[(i // len(spec.stages)) % len(spec.scales)]
        mmpp = cam.mm_per_px / scale
        var = pass_variation(spec.seed, seed)
        for f in scenario_frames(unit_config, seed, stage, scale, spec.frames_per_seed, **var):
            if truth_labels:
                _, labels, comps, _ = detector.segment(f.image, f.nir)
            else:
                a = detector.analyse(f.image, f.nir)
                labels, comps = a.labels, a.components
            ovs = overlaps(labels, comps, f.truth.label)
            cls, area, counted = truth_tables(f.truth.plants, mmpp, spec.min_visible_mm2)
            pred = [cls.get(majority_id(ov), "crop") for ov in ovs] if truth_labels else a.predicted
            for s in (per.setdefault(stage, ObjectScores()), total):
                s.add_frame(pred, ovs, cls, area, counted)
    out = {stage: s.summary() for stage, s in sorted(per.items())}
    out["all"] = total.summary()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m vision.training.validate", description=__doc__.splitlines()[0]
    )
    p.add_argument("overrides", nargs="*", type=_override, help="[vision] key=value")
    p.add_argument("--model", type=Path, default=None, help="ONNX model (default: configured)")
    p.add_argument("--val-seeds", type=_seeds, default=TrainSpec().val_seeds)
    p.add_argument("--truth-labels", action="store_true", help="label components by truth")
    args = p.parse_args(argv)
    if any(s >= HELD_OUT_FROM for s in args.val_seeds):
        p.error(f"seeds >= {HELD_OUT_FROM} are held out: not for choosing")
    logging.basicConfig(level=logging.WARNING)
    from unitconfig import load_unit_config

    unit = load_unit_config()
    base = unit.section("vision", VisionConfig)
    config = VisionConfig(**{**base.model_dump(), **dict(args.overrides)})
    clf = load_model(args.model) if args.model else None
    det = Detector(
        config,
        classifier=clf,
        mm_per_px=unit.detection_camera.mm_per_px,
        width_px=unit.detection_camera.width_px,
    )
    spec = TrainSpec(val_seeds=args.val_seeds)
    result = validate(unit, det, spec, args.truth_labels)
    keys = ("recall_weed", "precision_weed", "recall_crop", "precision_crop")
    print(json.dumps({"config": dict(args.overrides), **result}, indent=2))
    for stage, s in result.items():
        print(stage, " ".join(f"{k} {s[k]}" for k in keys))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
