"""``python -m vision.training.objectwise``: train an object-wise model (contract v1).

python -m vision.training.objectwise                        # the committed model, seed 0
python -m vision.training.objectwise --out /tmp/m.onnx --train-seeds 1-10 --frames-per-seed 3
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from vision.config import MODELS_DIR, VisionConfig
from vision.training.train import STAGES, TrainSpec, train

logger = logging.getLogger(__name__)


def _seeds(text: str) -> tuple[int, ...]:
    out: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-", 1)
            out.extend(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return tuple(out)


def _override(text: str) -> tuple[str, float | str]:
    """``key=value`` of a ``[vision]`` setting (a number when it reads as one)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected key=value, got {text!r}")
    try:
        return key, float(value)
    except ValueError:
        return key, value


def main(argv: list[str] | None = None) -> int:
    d = TrainSpec()
    p = argparse.ArgumentParser(
        prog="python -m vision.training.objectwise", description=__doc__.splitlines()[0]
    )
    p.add_argument(
        "--out",
        type=Path,
        default=MODELS_DIR / "crop_weed_v1.onnx",
        help="ONNX file to write (and .json)",
    )
    p.add_argument(
        "--config", type=Path, default=None, help="unit configuration (default: embedded)"
    )
    p.add_argument(
        "--seed", type=int, default=d.seed, help="seed of the fit and of the pass variations"
    )
    p.add_argument(
        "--train-seeds", type=_seeds, default=d.train_seeds, help="scenario seeds, e.g. 1-40"
    )
    p.add_argument(
        "--val-seeds", type=_seeds, default=d.val_seeds, help="scenario seeds, e.g. 500-511"
    )
    p.add_argument("--stages", default=",".join(d.stages), help=f"comma list of {list(STAGES)}")
    p.add_argument(
        "--scales", default=",".join(str(s) for s in d.scales), help="image scales, e.g. 0.5,1"
    )
    p.add_argument("--frames-per-seed", type=int, default=d.frames_per_seed)
    p.add_argument("--hidden", default=",".join(str(h) for h in d.hidden), help="MLP layer sizes")
    p.add_argument("--augment", type=int, default=d.augment, help="rotated/mirrored copies, 1-8")
    p.add_argument("--alpha", type=float, default=d.alpha, help="L2 penalty of the MLP")
    p.add_argument(
        "--vision",
        action="append",
        type=_override,
        default=[],
        metavar="KEY=VALUE",
        help="override a [vision] setting of the unit file, e.g. split_core_mm=3 (repeatable)",
    )
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    from unitconfig import load_unit_config

    unit = load_unit_config(args.config)
    spec = TrainSpec(
        seed=args.seed,
        train_seeds=args.train_seeds,
        val_seeds=args.val_seeds,
        stages=tuple(s for s in args.stages.split(",") if s),
        scales=tuple(float(s) for s in args.scales.split(",") if s),
        frames_per_seed=args.frames_per_seed,
        hidden=tuple(int(h) for h in args.hidden.split(",") if h),
        alpha=args.alpha,
        augment=args.augment,
    )
    base = unit.section("vision", VisionConfig)
    config = VisionConfig(**{**base.model_dump(), **dict(args.vision)})
    meta = train(unit, spec, args.out, config)
    logger.info("validation: %s", json.dumps(meta["training"]["metrics_validation"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
