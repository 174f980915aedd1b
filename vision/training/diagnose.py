"""Why plants are missed: ``python -m vision.training.diagnose [--seeds 520-525] [--model M]``.

For every plant that counts for recall and is not found as its class, says why: not in the mask
(or too small), in its own component but misclassified, merged into a component of another
plant of its class and mislabelled, or merged into a component of the other class.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections import Counter
from pathlib import Path

from vision.classifier import load_model
from vision.detector import Detector
from vision.evaluation import majority_id, overlaps, truth_tables
from vision.training.dataset import scenario_frames
from vision.training.objectwise import _seeds
from vision.training.train import STAGES, pass_variation

logger = logging.getLogger(__name__)


def diagnose(
    unit_config: object, detector: Detector, seeds: tuple[int, ...], scale: float, frames: int
) -> dict[str, dict[str, int]]:
    """Counts per stage: plants per class and the reason of each miss."""
    mmpp = unit_config.detection_camera.mm_per_px / scale
    out: dict[str, dict[str, int]] = {}
    for stage in STAGES:
        counts: Counter[str] = Counter()
        for seed in seeds:
            for f in scenario_frames(
                unit_config, seed, stage, scale, frames, **pass_variation(0, seed)
            ):
                a = detector.analyse(f.image, f.nir)
                pred = a.predicted
                ovs = overlaps(a.labels, a.components, f.truth.label)
                cls, area, counted = truth_tables(f.truth.plants, mmpp, 20.0)
                for pid in counted:
                    c = cls[pid]
                    counts[f"{c} plants"] += 1
                    same = sum(ov.get(pid, 0) for ov, p in zip(ovs, pred, strict=True) if p == c)
                    if same >= 0.5 * area[pid]:
                        continue
                    if sum(ov.get(pid, 0) for ov in ovs) < 0.5 * area[pid]:
                        counts[f"{c} not in mask or too small"] += 1
                        continue
                    j = max(range(len(ovs)), key=lambda j: ovs[j].get(pid, 0))
                    owner = majority_id(ovs[j])
                    if owner == pid:
                        counts[f"{c} misclassified in its own component"] += 1
                    elif owner and cls.get(owner) == c:
                        counts[f"{c} merged with its class, mislabelled"] += 1
                    elif owner:
                        counts[f"{c} merged into a {cls.get(owner)}"] += 1
                    else:
                        counts[f"{c} merged, soil majority"] += 1
        out[stage] = dict(sorted(counts.items()))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m vision.training.diagnose", description=__doc__.splitlines()[0]
    )
    p.add_argument("--seeds", type=_seeds, default=tuple(range(520, 526)), help="scenario seeds")
    p.add_argument("--scale", type=float, default=0.5, help="image scale")
    p.add_argument("--frames", type=int, default=4, help="frames per pass")
    p.add_argument("--model", type=Path, default=None, help="ONNX model (default: configured)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    from unitconfig import load_unit_config

    unit = load_unit_config()
    det = Detector.from_unit_config(unit)
    if args.model is not None:
        det = Detector(
            det.config,
            classifier=load_model(args.model),
            mm_per_px=det.mm_per_px_ref,
            width_px=det.width_px_ref,
        )
    result = diagnose(unit, det, args.seeds, args.scale, args.frames)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
