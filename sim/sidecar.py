"""``python -m sim.sidecar``: the vision sidecar (``vision.sidecar``) on the simulator's cameras,
with the simulator's truth detector besides the unit's model.

The same entry point as ``python -m vision.sidecar`` (every flag of it), plus ``--source sim``
(the default: a simulated pass of ``--distance-m`` at ``--speed-mps``, seed ``--seed``), the
detector ``truth`` (the simulator's plants, each label swapped with probability 0.05: tests and
measurements only) and ``--realtime`` (frames held until the PC monotonic clock reaches their
exposure stamps, with ``--t0 now``: a simulated pass then runs at the speed of the machine it
simulates, so that fire times lie in the PLC's future).
"""

from __future__ import annotations

import argparse
import logging
import time
from typing import Any

from sim.truth_detector import TruthDetector
from vision import sidecar as vision_sidecar

logger = logging.getLogger(__name__)


def make_detector(kind: str, unit_config: Any, label_flip: float = 0.05) -> Any:
    """The plant detector ``kind``: ``truth`` (the simulator's plants, each label swapped with
    probability ``label_flip``, which exercises the Bayes filter; 0 takes detection out of the
    picture altogether) or what ``vision.sidecar.make_detector`` makes (``model``)."""
    if kind == "truth":
        logger.warning("detector 'truth' reads the simulator's ground truth: tests only")
        return TruthDetector(label_flip=label_flip)
    return vision_sidecar.make_detector(kind, unit_config)


def open_source(args: argparse.Namespace, unit_config: Any) -> tuple[Any, float]:
    """(camera source, image scale) for ``--source sim`` (a ``sim.World`` of the flags' scenario)
    or what ``vision.sidecar.open_source`` opens (``replay``, ``camera``)."""
    if args.source != "sim":
        return vision_sidecar.open_source(args, unit_config)
    from sim import Scenario, World

    raw: dict[str, Any] = {"seed": args.seed, "distance_m": args.distance_m, "scale": args.scale}
    if args.speed_mps is not None:
        raw["speed"] = {"kind": "constant", "speed_mps": args.speed_mps}
    if args.t0 == "now":
        raw["t0_ns"] = time.monotonic_ns()
    scenario = Scenario.model_validate(raw)
    logger.info("camera source: simulator %s", scenario.model_dump_json())
    return World(unit_config, scenario), args.scale


def _add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--seed", type=int, default=1, help="simulator seed")
    ap.add_argument("--distance-m", type=float, default=3.0, help="simulated pass length")
    ap.add_argument("--speed-mps", type=float, default=None, help="constant simulated speed")
    ap.add_argument("--t0", choices=("now", "zero"), default="now",
                    help="simulated exposure stamps start at the PC monotonic clock or at 1 s")  # fmt: skip
    ap.add_argument("--realtime", action="store_true",
                    help="pace the frames to the PC monotonic clock (with --t0 now)")  # fmt: skip


def _check_arguments(ap: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.realtime and (args.source != "sim" or args.t0 != "now"):
        ap.error("--realtime needs --source sim --t0 now (stamps on the PC monotonic clock)")


KINDS = vision_sidecar.CliKinds(
    prog="python -m sim.sidecar",
    sources=("sim", "replay", "camera"),
    detectors=("model", "truth"),
    open_source=open_source,
    make_detector=make_detector,
    add_arguments=_add_arguments,
    check_arguments=_check_arguments,
)
"""The sidecar's entry point with the simulator's cameras and truth detector."""


def cli(argv: list[str] | None = None) -> int:
    return vision_sidecar.cli(argv, KINDS)


if __name__ == "__main__":
    raise SystemExit(cli())
