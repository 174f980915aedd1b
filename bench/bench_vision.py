"""Vision benchmark: time per stage at 1296x966, service frame rate, held-out detection quality.

Every committed model is measured on the same frames: the default one (names without a prefix)
and the others under their own prefix (``object-wise v1``, ``pixel-wise v2``, ``stems v3``).
Per growth stage: weed and crop recall and precision (object-wise, the paper's Table 2 metric),
the stem error (median and 90th percentile, mm on the ground, models that give stems), and the
detector's frames/s on one core (onnxruntime on one thread, the whole frame).

    python -m bench vision          # through the runner
    python bench/bench_vision.py    # alone, prints the figures as JSON

Frames are rendered by the simulator on held-out seeds (>= 1000, never used by the training)
before timing starts; only the detector and the service are timed.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import statistics
import time

import numpy as np

from unitconfig import load_unit_config
from vision import DetectionService, Detector
from vision.config import DEFAULT_MODEL_PATH, MODELS_DIR
from vision.evaluation import ObjectScores
from vision.stems import load_any_model, score_frames
from vision.training.dataset import scenario_frames
from vision.training.train import HELD_OUT_FROM

log = logging.getLogger(__name__)

COMMAND = "python -m bench vision"
STAGES = ("2-leaf", "4-leaf", "mature")
SEEDS_PER_STAGE = int(os.environ.get("BENCH_VISION_SEEDS", "3"))
FRAMES_PER_SEED = int(os.environ.get("BENCH_VISION_FRAMES", "5"))
SERVICE_S = float(os.environ.get("BENCH_VISION_SERVICE_S", "6"))


#: the committed models and the prefix of their figures when they are not the default
MODELS = (
    ("crop_weed_v1.onnx", "object-wise v1 "),
    ("crop_weed_v2.onnx", "pixel-wise v2 "),
    ("crop_weed_v3.onnx", "stems v3 "),
)


@functools.cache
def _frames(stage: str, scale: float) -> list:
    unit = load_unit_config()
    base = HELD_OUT_FROM + 100 + 10 * STAGES.index(stage)  # other held-out seeds than the tests'
    out = []
    for i in range(SEEDS_PER_STAGE):
        out += list(
            scenario_frames(
                unit,
                base + i,
                stage,
                scale,
                FRAMES_PER_SEED,
                terrain="rough" if i % 2 else "flat",
                weed_density_per_m2=(10.0, 25.0, 40.0)[i % 3],
            )
        )
    return out


def _stage_times(det: Detector, frames: list, repeats: int = 3) -> dict[str, float]:
    """Median ms of mask, components, classification (patches + model) and the whole frame."""
    t: dict[str, list[float]] = {"mask": [], "components": [], "classify": [], "frame": []}
    for _ in range(repeats):
        for f in frames:
            t0 = time.perf_counter()
            r = det.detect_frame(f)
            t["frame"].append((time.perf_counter() - t0) * 1e3)
            for k in ("mask", "components", "classify"):
                t[k].append(r.timings_ms[k])
    return {k: statistics.median(v) for k, v in t.items()}


def _quality(
    det: Detector, frames: list, mm_per_px: float
) -> tuple[float, ObjectScores, list[float]]:
    inter = union = 0
    for f in frames:
        a = det.analyse(f.image, f.nir)
        truth = f.truth.label > 0
        inter += int(np.logical_and(a.mask > 0, truth).sum())
        union += int(np.logical_or(a.mask > 0, truth).sum())
    scores, errors = score_frames(det, frames, mm_per_px, 20.0)
    return inter / union, scores, errors


def _service_rate(det: Detector, frames: list) -> dict[str, float]:
    """Frames/s the service labels while a producer offers a new frame every 2 ms."""
    submit_us: list[float] = []
    with DetectionService(det) as svc:
        t_end = time.perf_counter() + SERVICE_S
        i = 0
        t0 = time.perf_counter()
        while time.perf_counter() < t_end:
            f = frames[i % len(frames)]
            s0 = time.perf_counter()
            svc.submit(f)
            submit_us.append((time.perf_counter() - s0) * 1e6)
            svc.poll()
            i += 1
            time.sleep(0.002)  # a producer at ~500 Hz: always a frame pending
        elapsed = time.perf_counter() - t0
        stats = svc.stats()
    return {
        "fps": stats.processed / elapsed,
        "submit_median_us": statistics.median(submit_us),
        "submit_max_us": max(submit_us),
        "dropped": stats.dropped,
        "submitted": stats.submitted,
    }


def main() -> list[dict]:
    logging.getLogger("sim").setLevel(logging.WARNING)
    results = _model_results(Detector(), "")
    for name, prefix in MODELS:
        path = MODELS_DIR / name
        if path != DEFAULT_MODEL_PATH and path.is_file():
            results += _model_results(Detector(classifier=load_any_model(path)), prefix)
    return results


def _model_results(det: Detector, prefix: str) -> list[dict]:
    """The figures of one model; ``prefix`` starts every name (empty for the default model)."""
    # the same model without the split of touching plants: its cost, measured in the same run
    no_split = Detector(
        det.config.model_copy(update={"split_core_mm": 0.0}), classifier=det.classifier
    )
    unit = load_unit_config()
    mmpp = unit.detection_camera.mm_per_px
    out: list[dict] = []
    all_frames: list = []
    total = ObjectScores()
    all_errors: list[float] = []
    for stage in STAGES:
        frames = _frames(stage, 1.0)
        all_frames += frames[:4]
        times = _stage_times(det, frames)
        n_plants = statistics.mean(len(det.detect_frame(f).detections) for f in frames)
        for k, label in (
            ("mask", "vegetation mask"),
            ("components", "components"),
            ("classify", "classification"),
            ("frame", "whole frame"),
        ):
            out.append(
                {
                    "name": f"{label} {stage}",
                    "value": round(times[k], 2),
                    "unit": "ms/frame",
                    "command": COMMAND,
                    "note": f"1296x966, median of {3 * len(frames)}; {n_plants:.1f} plants/frame",
                }
            )
        if det.config.split_core_mm > 0:
            plain = _stage_times(no_split, frames)
            out.append(
                {
                    "name": f"components without split {stage}",
                    "value": round(plain["components"], 2),
                    "unit": "ms/frame",
                    "command": COMMAND,
                    "note": f"same frames and run; the split costs "
                    f"{times['components'] / max(plain['components'], 1e-6):.2f}x these components' "
                    f"time; whole frame {times['frame'] / max(plain['frame'], 1e-6):.2f}x",
                }
            )
        out.append(
            {
                "name": f"detector frame rate {stage}",
                "value": round(1e3 / times["frame"], 2),
                "unit": "frames/s",
                "command": COMMAND,
                "note": "1296x966, one core (onnxruntime 1 thread), whole frame; aim >= 8",
            }
        )
        iou, s, errors = _quality(det, frames, mmpp)
        total.merge(s)
        all_errors += errors
        if errors:
            out += _stem_rows(stage, errors)
        out.append(
            {
                "name": f"mask IoU {stage}",
                "value": round(iou, 4),
                "unit": "",
                "command": COMMAND,
                "note": f"held-out seeds, {len(frames)} frames, 1296x966",
            }
        )
        for m, v in (
            ("weed recall", s.recall("weed")),
            ("weed precision", s.precision("weed")),
            ("crop recall", s.recall("crop")),
            ("crop precision", s.precision("crop")),
        ):
            out.append(
                {
                    "name": f"{m} {stage}",
                    "value": round(100 * v, 1),
                    "unit": "%",
                    "command": COMMAND,
                    "note": f"object-wise (Table 2 metric), {s.plants['weed']} weeds, {s.plants['crop']} crops",
                }
            )
    for m, v, note in (
        ("weed recall", total.recall("weed"), "paper Table 2: weed recall 92-95"),
        ("weed precision", total.precision("weed"), "paper Table 2: weed precision 73-98"),
        ("crop recall", total.recall("crop"), "paper Table 2: crop recall 91-96"),
        ("crop precision", total.precision("crop"), "paper Table 2: crop precision 86-90"),
        (
            "weed object recall",
            total.object_recall("weed"),
            "over detected objects only (how the paper labelled its ground truth)",
        ),
        (
            "crop object recall",
            total.object_recall("crop"),
            "over detected objects only (how the paper labelled its ground truth)",
        ),
    ):
        out.append(
            {
                "name": f"{m} all stages",
                "value": round(100 * v, 1),
                "unit": "%",
                "command": COMMAND,
                "note": f"held-out, 1296x966, {total.plants['weed']} weeds, "
                f"{total.plants['crop']} crops; {note}",
            }
        )
    if all_errors:
        out += _stem_rows("all stages", all_errors)
    svc = _service_rate(det, all_frames)
    out.append(
        {
            "name": "service frame rate",
            "value": round(svc["fps"], 2),
            "unit": "frames/s",
            "command": COMMAND,
            "note": f"1296x966, all stages, no injected delay, {svc['dropped']} of "
            f"{svc['submitted']} offered frames dropped (aim 5-8 Hz)",
        }
    )
    out.append(
        {
            "name": "submit() latency median",
            "value": round(svc["submit_median_us"], 1),
            "unit": "us",
            "command": COMMAND,
            "note": f"max {svc['submit_max_us']:.0f} us while the worker labels",
        }
    )
    for r in out:
        r["name"] = prefix + r["name"]
    return out


def _stem_rows(where: str, errors: list[float]) -> list[dict]:
    return [
        {
            "name": f"stem error {q} {where}",
            "value": round(float(np.percentile(errors, p)), 2),
            "unit": "mm",
            "command": COMMAND,
            "note": f"held-out, 1296x966, {len(errors)} plants (the detection covering most of "
            "each plant, stem in view); aim median <= 2 mm",
        }
        for q, p in (("median", 50), ("p90", 90))
    ]


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO)
    print(json.dumps(main(), indent=2))
