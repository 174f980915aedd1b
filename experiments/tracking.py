"""Tracking error against terrain, growth stage and speed (the paper's Figs. 11-13).

Each point is one simulated pass through the tracker alone (``sim.tracker_eval.evaluate``:
the simulator's plants as detections after the paper's 0.138 s delay), measured against the
simulator's truth: intra-camera RMSE (every predicted pixel of every weed in the camera that
tracks it) and hand-over RMSE (the measured pixel of each accepted inter-camera alignment), in
pixels of the full-resolution camera.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from typing import Any

from experiments.cells import STAGES, TABLE5_SPEEDS_MPS, TERRAINS

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrackingPoint:
    """One pass of the tracking figures.

    Parameters
    ----------
    figure : str
        ``stage`` (Fig. 11), ``terrain`` (Fig. 12) or ``speed`` (Fig. 13).
    stage, terrain : str
        Field of the pass.
    speed_mps : float
        Constant speed, m/s.
    seed : int
        Field seed.
    distance_m : float
        Pass length, m.
    """

    figure: str
    stage: str
    terrain: str
    speed_mps: float
    seed: int = 501
    distance_m: float = 1.6


def tracking_points(quick: bool = False) -> list[TrackingPoint]:
    d = 1.0 if quick else 1.6
    pts = [TrackingPoint("stage", s, "flat", 0.2, distance_m=d) for s in STAGES]
    pts += [TrackingPoint("terrain", "4-leaf", t, 0.2, distance_m=d) for t in TERRAINS]
    speeds = (0.1, 0.4, 1.0) if quick else TABLE5_SPEEDS_MPS
    pts += [TrackingPoint("speed", "4-leaf", "flat", v, distance_m=d) for v in speeds]
    return pts


def run_point(p: TrackingPoint, config_path: str | None, scale: float) -> dict[str, Any]:
    """Run one tracking pass; returns the point with its figures."""
    from sim import Scenario, World
    from sim.tracker_eval import evaluate
    from unitconfig import load_unit_config
    from vision.tracker.config import TrackerConfig

    cfg = load_unit_config(config_path)
    sc = Scenario.model_validate(
        {
            "seed": p.seed,
            "distance_m": p.distance_m,
            "scale": scale,
            "terrain": p.terrain,
            "stage": p.stage,
            "speed": {"kind": "constant", "speed_mps": p.speed_mps},
        }
    )
    with World(cfg, sc) as world:
        res = evaluate(
            cfg, world.frames(), scale, 0.138, tracker_config=cfg.section("tracker", TrackerConfig)
        )
    keep = (
        "intra_rmse_px",
        "handover_rmse_px",
        "intra_samples",
        "handovers",
        "handover_failures",
        "frames",
    )
    return {**asdict(p), "scale": scale, **{k: res[k] for k in keep}}
