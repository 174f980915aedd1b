"""Pictures of the stem model's plants: instances, classes and stems on a held-out frame.

    python -m vision.stems_draw --out docs/images/stems_mature.png --stage mature

Left: each plant's pixels tinted by its class (weeds red, crops green; neighbouring plants of a
class in alternating shades, so that instances show), its stem as a ring with a dot, plants
without a stem in view without one. Right: the ground truth, outlines in class colours and every
stem in view as a cross.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import cv2
import numpy as np

from vision.draw import COLOURS_BGR, OTHER_BGR, draw_truth

logger = logging.getLogger(__name__)

SHADES = (1.0, 0.55)


def draw_instances(image_bgr: np.ndarray, analysis: object) -> np.ndarray:
    """The image with each plant tinted by class (alternating shades) and its stem drawn."""
    a = analysis
    lut = np.zeros((int(a.labels.max()) + 1, 3), np.float32)
    for i, (c, label) in enumerate(zip(a.components, a.predicted, strict=True)):
        lut[c.index] = np.array(COLOURS_BGR.get(label, OTHER_BGR), np.float32) * SHADES[i % 2]
    colour = lut[a.labels]
    on = (a.labels > 0)[..., None]
    out = np.where(on, 0.45 * image_bgr + 0.55 * colour, image_bgr).astype(np.uint8)
    stems = a.stems_px if a.stems_px is not None else [None] * len(a.components)
    for label, stem in zip(a.predicted, stems, strict=True):
        if stem is None:
            continue
        p = (round(stem[0]), round(stem[1]))
        cv2.circle(out, p, 9, (255, 255, 255), 3)
        cv2.circle(out, p, 9, COLOURS_BGR.get(label, OTHER_BGR), 1)
        cv2.circle(out, p, 2, (255, 255, 255), -1)
    return out


def draw_truth_stems(image_bgr: np.ndarray, truth: object) -> np.ndarray:
    """Truth outlines and a cross at every stem in view."""
    out = draw_truth(image_bgr, truth)
    h, w = image_bgr.shape[:2]
    for p in truth.plants:
        x, y = p.stem_px
        if 0 <= x < w and 0 <= y < h:
            cv2.drawMarker(out, (round(x), round(y)), (255, 255, 255), cv2.MARKER_CROSS, 16, 3)
            cv2.drawMarker(
                out,
                (round(x), round(y)),
                COLOURS_BGR.get(p.cls, OTHER_BGR),
                cv2.MARKER_CROSS,
                16,
                1,
            )
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m vision.stems_draw", description=__doc__.splitlines()[0]
    )
    p.add_argument("--out", type=Path, required=True, help="PNG to write")
    p.add_argument("--seed", type=int, default=1301, help="scenario seed (>= 1000: held out)")
    p.add_argument("--stage", default="4-leaf", choices=["2-leaf", "4-leaf", "mature"])
    p.add_argument("--frame", type=int, default=3, help="which camera-1 frame of the pass")
    p.add_argument("--density", type=float, default=30.0, help="weeds per m^2")
    p.add_argument("--terrain", default="flat", choices=["flat", "rough"])
    p.add_argument("--model", type=Path, default=None, help="ONNX model (default: the v3 model)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("sim").setLevel(logging.WARNING)
    from unitconfig import load_unit_config
    from vision.config import MODELS_DIR
    from vision.detector import Detector
    from vision.stems import load_any_model
    from vision.training.dataset import scenario_frames

    unit = load_unit_config()
    frames = list(
        scenario_frames(
            unit,
            args.seed,
            args.stage,
            1.0,
            args.frame,
            terrain=args.terrain,
            weed_density_per_m2=args.density,
        )
    )
    frame = frames[-1]
    base = Detector.from_unit_config(unit)
    det = Detector(
        base.config,
        classifier=load_any_model(args.model or MODELS_DIR / "crop_weed_v3.onnx"),
        mm_per_px=base.mm_per_px_ref,
        width_px=base.width_px_ref,
    )
    a = det.analyse(frame.image, frame.nir)
    panels = []
    for img, title in (
        (draw_instances(frame.image, a), "plants found: weed red, crop green; stem: ring"),
        (draw_truth_stems(frame.image, frame.truth), "ground truth: outlines, stems: crosses"),
    ):
        bar = np.full((56, img.shape[1], 3), 255, np.uint8)
        cv2.putText(bar, title, (12, 40), cv2.FONT_HERSHEY_SIMPLEX, 1.2, (0, 0, 0), 2)
        panels.append(np.vstack([bar, img]))
    left, right = panels
    picture = np.hstack([left, np.full((left.shape[0], 8, 3), 255, np.uint8), right])
    picture = cv2.resize(picture, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), picture)
    logger.info(
        "wrote %s: seed %d %s frame %d, %d plants (%d weeds), %d with a stem",
        args.out,
        args.seed,
        args.stage,
        frame.frame_id,
        len(a.components),
        a.predicted.count("weed"),
        sum(s is not None for s in (a.stems_px or [])),
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
