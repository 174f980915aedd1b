"""Draw a frame's detections (box, outline colour by class, label and confidence).

    python -m vision.draw --out docs/images/detection.png     # a held-out simulated frame
    python -m vision.draw --model vision/models/crop_weed_v2.onnx --out docs/images/detection_v2.png

The command renders a camera-1 frame of the simulator (a held-out seed), runs the detector and
writes the picture: detections on the left (boxes, and each plant's pixels tinted by its class:
weeds red, crops green), ground truth on the right.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import cv2
import numpy as np

from vision.detection import FrameDetections

logger = logging.getLogger(__name__)

COLOURS_BGR = {"weed": (40, 40, 255), "crop": (60, 230, 60)}
OTHER_BGR = (0, 220, 255)


def draw_detections(
    image_bgr: np.ndarray, result: FrameDetections, thickness: int = 2
) -> np.ndarray:
    """A copy of ``image_bgr`` with every detection's box, centroid, label and confidence."""
    out = image_bgr.copy()
    scale = max(0.4, image_bgr.shape[1] / 1100)
    for d in result.detections:
        colour = COLOURS_BGR.get(d.label, OTHER_BGR)
        x, y, w, h = d.box_px
        cv2.rectangle(out, (x, y), (x + w - 1, y + h - 1), colour, thickness)
        cx, cy = (round(v) for v in d.centroid_px)
        cv2.drawMarker(out, (cx, cy), colour, cv2.MARKER_CROSS, 12, thickness)
        text = f"{d.label} {d.confidence:.2f}"
        ty = y - 6 if y > 20 else y + h + 18
        cv2.putText(out, text, (x, ty), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), thickness + 2)
        cv2.putText(out, text, (x, ty), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thickness)
    return out


def tint_classes(
    image_bgr: np.ndarray, labels: np.ndarray, components: list, predicted: list[str]
) -> np.ndarray:
    """A copy of ``image_bgr`` with every plant's pixels tinted in its class colour (what a
    pixel-wise model labelled them)."""
    lut = np.zeros((int(labels.max()) + 1, 3), np.float32)
    for c, label in zip(components, predicted, strict=True):
        lut[c.index] = COLOURS_BGR.get(label, OTHER_BGR)
    colour = lut[labels]
    on = colour.any(axis=2, keepdims=True)
    out = image_bgr.astype(np.float32)
    out = np.where(on, 0.6 * out + 0.4 * colour, out)
    return out.astype(np.uint8)


def draw_truth(image_bgr: np.ndarray, truth: object, thickness: int = 2) -> np.ndarray:
    """A copy of ``image_bgr`` with the outline of every truth plant in its class colour."""
    out = image_bgr.copy()
    for p in truth.plants:
        own = (truth.label == p.plant_id).astype(np.uint8)
        contours, _ = cv2.findContours(own, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, contours, -1, COLOURS_BGR.get(p.cls, OTHER_BGR), thickness)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m vision.draw", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="PNG to write")
    p.add_argument("--seed", type=int, default=1201, help="scenario seed (>= 1000: held out)")
    p.add_argument("--stage", default="4-leaf", choices=["2-leaf", "4-leaf", "mature"])
    p.add_argument("--frame", type=int, default=3, help="which camera-1 frame of the pass")
    p.add_argument("--density", type=float, default=30.0, help="weeds per m^2")
    p.add_argument("--model", type=Path, default=None, help="ONNX model (default: configured)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    from unitconfig import load_unit_config
    from vision.detector import Detector
    from vision.training.dataset import scenario_frames

    unit = load_unit_config()
    frames = list(
        scenario_frames(
            unit, args.seed, args.stage, 1.0, args.frame, weed_density_per_m2=args.density
        )
    )
    frame = frames[-1]
    det = Detector.from_unit_config(unit)
    if args.model is not None:
        from vision.classifier import load_model

        det = Detector(
            det.config,
            classifier=load_model(args.model),
            mm_per_px=det.mm_per_px_ref,
            width_px=det.width_px_ref,
        )
    result = det.detect_frame(frame)
    a = det.analyse(frame.image, frame.nir)
    left = draw_detections(tint_classes(frame.image, a.labels, a.components, a.predicted), result)
    right = draw_truth(frame.image, frame.truth)
    panels = []
    for img, title in (
        (left, "detections: weed red, crop green (pixels tinted)"),
        (right, "ground truth"),
    ):
        bar = np.full((56, img.shape[1], 3), 255, np.uint8)
        cv2.putText(bar, title, (12, 40), cv2.FONT_HERSHEY_SIMPLEX, 1.3, (0, 0, 0), 2)
        panels.append(np.vstack([bar, img]))
    left, right = panels
    picture = np.hstack([left, np.full((left.shape[0], 8, 3), 255, np.uint8), right])
    picture = cv2.resize(picture, None, fx=0.6, fy=0.6, interpolation=cv2.INTER_AREA)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), picture)
    logger.info(
        "wrote %s: seed %d %s frame %d, %d detections (%s)",
        args.out,
        args.seed,
        args.stage,
        frame.frame_id,
        len(result.detections),
        ", ".join(f"{d.label} {d.confidence:.2f}" for d in result.detections),
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
