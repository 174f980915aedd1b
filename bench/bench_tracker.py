"""Tracker figures: intra-camera estimator ms per frame (full and quarter resolution),
inter-camera alignment ms per object, tracking RMSE against the simulator's truth, and where the
sidecar's targets hit on a simulated pass.

    python -m bench tracker
    python bench/bench_tracker.py
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

CMD = "python -m bench tracker"


def _estimator_ms(cfg: Any, work_scale: float, repeats: int = 15) -> float:
    from vision.tracker.geometry import GroundCamera
    from vision.tracker.motion import IntraCameraEstimator, to_work_gray
    from vision.tracker.synthetic import GroundWorld, random_plants

    cam = GroundCamera(cfg.camera(1))
    rng = np.random.default_rng(0)
    world = GroundWorld(
        (-150.0, 250.0), (-180.0, 180.0), 0.25, random_plants(rng, (-100, 200), (-140, 140), 6)
    )
    a, _ = world.render(cam, (0.0, 0.0), 800.0)
    b, _ = world.render(cam, (10.0, 0.5), 800.0)
    est = IntraCameraEstimator(cam, work_scale=work_scale)
    prev = to_work_gray(a, work_scale)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        cur = to_work_gray(b, work_scale)  # per frame: grey, resize, flatten, soil mask, shift
        est.visual(prev, cur, 800.0)
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def _phase_yardstick_ms(repeats: int = 30) -> float:
    """cv2.phaseCorrelate of two 324x242 float images: the yardstick (0.9 ms on an idle
    machine of this kind), measured in the same run so that a loaded machine shows in the ratio."""
    import cv2

    rng = np.random.default_rng(1)
    a = cv2.GaussianBlur(rng.standard_normal((242, 324)).astype(np.float32), (0, 0), 2.0)
    b = np.roll(a, (5, 3), axis=(0, 1))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        cv2.phaseCorrelate(a, b)
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def _alignment_ms(cfg: Any, repeats: int = 200) -> float:
    from vision.tracker.geometry import GroundCamera
    from vision.tracker.handover import Template, align_in, extract
    from vision.tracker.synthetic import GroundWorld, Plant

    cam = GroundCamera(cfg.camera(2))
    world = GroundWorld((-600.0, -200.0), (-180.0, 180.0), 0.25, [Plant(1, -400, 0, 7, "weed")])
    img, _ = world.render(cam, (0.0, 0.0), 800.0)
    gray = img[:, :, 1].astype(np.float32)
    tmpl = Template(1, 0, extract(gray, (648.0, 483.0), 64), (648.0, 483.0))
    radius = round(12.0 / cam.mm_per_px())  # the default 12 mm search radius, ~50 px
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        align_in(gray, tmpl, (651.3, 480.2), radius, 0.6)
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def _sidecar_hits(cfg: Any) -> dict[str, float]:
    from sim import Scenario, World
    from sim.tracker_eval import score_targets
    from sim.truth_detector import TruthDetector
    from vision.delays import DelayInjector
    from vision.sidecar import Sidecar

    sc = Scenario.model_validate(
        {"seed": 5, "distance_m": 1.8, "scale": 0.25, "weed_density_per_m2": 40,
         "speed": {"kind": "constant", "speed_mps": 0.4}}
    )  # fmt: skip
    with World(cfg, sc) as world:
        car = Sidecar(cfg, TruthDetector(label_flip=0.05, seed=2), camera_scale=sc.scale,
                      delay=DelayInjector.from_config(cfg.delays), first_target_id=1)  # fmt: skip
        msgs = car.run(world.frames())
        res = score_targets(cfg, world, sc.t0_ns, msgs)
    dx = np.array([abs(d) for _, _, d, _ in res])
    return {
        "targets": float(len(res)),
        "median_dx_mm": float(np.median(dx)) if len(dx) else float("nan"),
        "p90_dx_mm": float(np.percentile(dx, 90)) if len(dx) else float("nan"),
        "lane_ok_pct": 100.0 * sum(ok for *_, ok in res) / max(1, len(res)),
        "crops_hit": float(sum(1 for _, p, d, _ in res if p.cls == "crop" and abs(d) < 20)),
    }


def main() -> list[dict]:
    from sim.tracker_eval import BASELINE_SEQUENCE, run_baseline_sequence
    from unitconfig import load_unit_config

    cfg = load_unit_config()
    full = _estimator_ms(cfg, 1.0, repeats=5)
    quarter = _estimator_ms(cfg, 0.25)
    yard = _phase_yardstick_ms()
    out = [
        {"name": "tracker intra-camera estimator, 1296x966", "value": round(full, 2), "unit": "ms/frame",
         "command": CMD, "note": "grey, soil mask, flatten, phase correlation + ECC translation"},
        {"name": "tracker intra-camera estimator, 324x242 (default)", "value": round(quarter, 2),
         "unit": "ms/frame", "command": CMD,
         "note": f"same run: full/quarter = {full / quarter:.1f}x; "
                 f"= {quarter / yard:.1f}x one phaseCorrelate at 324x242 ({yard:.2f} ms here, "
                 "0.9 ms on an idle machine of this kind)"},
        {"name": "tracker hand-over alignment", "value": round(_alignment_ms(cfg), 3),
         "unit": "ms/object", "command": CMD,
         "note": "64x64 template, 12 mm (50 px) search radius, NCC + sub-pixel peak"},
    ]  # fmt: skip
    res = run_baseline_sequence(cfg)
    seq = f"sim seed {BASELINE_SEQUENCE['seed']}, {BASELINE_SEQUENCE['distance_m']} m at 0.4 m/s, scale 0.25"
    out += [
        {"name": "tracker intra-camera RMSE (weeds)", "value": round(res["intra_rmse_px"], 2),
         "unit": "px (full res)", "command": "python -m sim.tracker_eval --write-baseline",
         "note": f"{seq}; paper: ~2 px; {res['intra_samples']} samples"},
        {"name": "tracker hand-over RMSE", "value": round(res["handover_rmse_px"], 2),
         "unit": "px (full res)", "command": "python -m sim.tracker_eval --write-baseline",
         "note": f"{seq}; {res['handovers']} hand-overs; before alignment "
                 f"{res['pre_handover_rmse_px']:.1f} px"},
        {"name": "tracker per-frame cost in the pass", "value": round(res["frame_ms_mean"], 2),
         "unit": "ms/frame", "command": CMD, "note": f"{seq}; all cameras, mean"},
    ]  # fmt: skip
    hits = _sidecar_hits(cfg)
    note = "sim seed 5, 1.8 m at 0.4 m/s, truth detector (5 % flipped labels), lognormal delays"
    out += [
        {"name": "sidecar targets scored", "value": hits["targets"], "unit": "targets",
         "command": CMD, "note": note},
        {"name": "sidecar hit error along x, median", "value": round(hits["median_dx_mm"], 1),
         "unit": "mm", "command": CMD, "note": f"p90 {hits['p90_dx_mm']:.1f} mm; {note}"},
        {"name": "sidecar lane correct", "value": round(hits["lane_ok_pct"], 1), "unit": "%",
         "command": CMD, "note": f"crops hit: {hits['crops_hit']:.0f}"},
    ]  # fmt: skip
    return out


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    for row in main():
        log.warning("%s: %s %s (%s)", row["name"], row["value"], row["unit"], row["note"])
