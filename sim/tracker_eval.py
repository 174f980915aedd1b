"""Tracking error on a simulated pass (``sim.World``), against the simulator's ground truth.

The detector is :class:`TruthDetector` (the simulator's plant masks, labels flipped with a given
probability) delivered after a fixed classification delay, so the figure measures the tracker
alone: intra-camera RMSE (every frame's predicted pixel of every object, in the camera that tracks
it, against the truth centroid of its plant; weeds only, as crops are dropped once classified;
``intra_rmse_px_all_objects`` includes them) and hand-over RMSE (the measured pixel of each
accepted inter-camera alignment). Pixels are full-resolution pixels (divided by the scale).

``python -m sim.tracker_eval --distance-m 1.4 --scale 0.25`` prints the figures;
``--prediction`` measures the lateral prediction of Eq. 8 instead (``prediction_errors``).
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gateway.messages import Action, TargetMessage
from sim.truth_detector import TruthDetector
from vision.detection import FrameDetections
from vision.sensors import feed_sensors

logger = logging.getLogger(__name__)


@dataclass
class _Acc:
    sq: float = 0.0
    n: int = 0

    def add(self, e: float) -> None:
        self.sq += e * e
        self.n += 1

    @property
    def rmse(self) -> float:
        return float(np.sqrt(self.sq / self.n)) if self.n else float("nan")


def evaluate(
    unit_config: Any,
    frames: Iterable[Any],
    scale: float,
    delay_s: float = 0.138,
    label_flip: float = 0.0,
    tracker_config: Any = None,
    min_visible: float = 0.9,
    truth_point: str = "centroid",
) -> dict[str, Any]:
    """Run a tracker over ``frames`` (simulated, with truth) and measure its pixel errors."""
    from vision.tracker.config import TrackerConfig
    from vision.tracker.tracker import Tracker

    cfg = tracker_config or TrackerConfig()
    tracker = Tracker(unit_config, cfg, camera_scale=scale)
    det = TruthDetector(label_flip=label_flip)
    pending: list[tuple[int, FrameDetections]] = []
    plant_of: dict[int, int] = {}
    intra: dict[int, _Acc] = {c: _Acc() for c in tracker.cameras}
    ho, pre = _Acc(), _Acc()
    all_objects = _Acc()
    truth_at: dict[tuple[int, int], dict[int, tuple[float, float]]] = {}
    odo_t = [-1]
    frame_ms: list[float] = []
    n_frames = 0
    decided: dict[int, str] = {}
    kinds: dict[int, str] = {}
    delay_ns = int(delay_s * 1e9)
    for f in frames:
        n_frames += 1
        feed_sensors(tracker, f, odo_t)
        t0 = time.perf_counter()
        tracker.add_frame(f.camera_id, f.frame_id, f.t_exposure_ns, f.image)
        frame_ms.append((time.perf_counter() - t0) * 1e3)
        vis = {
            p.plant_id: (p.centroid_px if truth_point == "centroid" else p.stem_px)
            for p in f.truth.plants
            if p.visible >= min_visible
        }
        for p in f.truth.plants:
            kinds[p.plant_id] = p.cls
        truth_at[(f.camera_id, f.t_exposure_ns)] = vis
        for oid, (u, v) in tracker.predicted_px(f.camera_id, f.t_exposure_ns).items():
            obj = tracker.objects[oid]
            pid = plant_of.get(oid)
            if obj.camera_id != f.camera_id or pid not in vis:
                continue
            tu, tv = vis[pid]
            err = float(np.hypot(u - tu, v - tv)) / scale
            all_objects.add(err)
            if kinds.get(pid) == "weed":  # weeds are what reaches the tools; crops are dropped
                intra[f.camera_id].add(err)
        if f.camera_id == tracker.detection_camera_id:
            fd = det.detect_frame(f)
            pending.append((f.t_exposure_ns + delay_ns, fd))
        while pending and pending[0][0] <= f.t_exposure_ns:
            fd = pending.pop(0)[1]
            ids = tracker.add_detections(fd)
            truth_then = truth_at.get((fd.camera_id, fd.t_exposure_ns), {})
            for oid, d in zip(ids, fd.detections, strict=True):
                if oid is None or oid in plant_of:
                    continue
                pid = f_truth_nearest(truth_then, d.centroid_px)
                if pid is not None:
                    plant_of[oid] = pid
        ev = tracker.update(f.t_exposure_ns)
        for oid in ev.weeds:
            decided[oid] = "weed"
        for oid in ev.crops:
            decided[oid] = "crop"
        if len(truth_at) > 400:
            for key in sorted(truth_at, key=lambda k: k[1])[:200]:
                del truth_at[key]
    for e in tracker.handover_log:
        if not e.accepted or e.object_id not in plant_of:
            continue
        vis = truth_at.get((e.camera_id, e.t_ns), {})
        pid = plant_of[e.object_id]
        if pid not in vis:
            continue
        tu, tv = vis[pid]
        ho.add(float(np.hypot(e.measured_px[0] - tu, e.measured_px[1] - tv)) / scale)
        pre.add(float(np.hypot(e.predicted_px[0] - tu, e.predicted_px[1] - tv)) / scale)
    all_intra = _Acc(sum(a.sq for a in intra.values()), sum(a.n for a in intra.values()))
    crops_as_weeds = sum(
        1 for o, d in decided.items() if d == "weed" and kinds.get(plant_of.get(o, -1)) == "crop"
    )
    weeds_as_crops = sum(
        1 for o, d in decided.items() if d == "crop" and kinds.get(plant_of.get(o, -1)) == "weed"
    )
    return {
        "intra_rmse_px": all_intra.rmse,
        "intra_rmse_px_by_camera": {c: a.rmse for c, a in intra.items()},
        "intra_rmse_px_all_objects": all_objects.rmse,
        "intra_samples": all_intra.n,
        "handover_rmse_px": ho.rmse,
        "pre_handover_rmse_px": pre.rmse,
        "handovers": ho.n,
        "handover_failures": tracker.counters.handover_failures,
        "objects": tracker.counters.created,
        "decided": len(decided),
        "crops_as_weeds": crops_as_weeds,
        "weeds_as_crops": weeds_as_crops,
        "frames": n_frames,
        "frame_ms_mean": float(np.mean(frame_ms)) if frame_ms else float("nan"),
        "visual_steps": tracker.counters.visual_steps,
        "odometry_steps": tracker.counters.odometry_steps,
    }


def f_truth_nearest(
    truth: dict[int, tuple[float, float]], px: tuple[float, float], gate_px: float = 6.0
) -> int | None:
    best, best_d = None, gate_px
    for pid, (u, v) in truth.items():
        d = float(np.hypot(u - px[0], v - px[1]))
        if d < best_d:
            best, best_d = pid, d
    return best


def score_targets(cfg, world, t0_ns: int, msgs: list[TargetMessage]):
    """Where each target hits, from the simulator's truth: for the final state of every target
    that fires before the pass ends (later ones were not re-planned near the tools), the tuple
    (target, nearest plant, dx_mm, lane_ok). ``dx_mm`` is how far the plant is from the tool
    along x at the moment the tool acts; ``lane_ok`` says the lane is the plant's nearest, or its
    neighbour when the plant is within 8 mm of the boundary between the two."""
    tools = cfg.tools
    ranks = {"front_stamp": tools.front_stamp, "rear_stamp": tools.rear_stamp, "spray": tools.spray}
    delay_ms = {
        "front_stamp": tools.front_stamp.valve_latency_ms + tools.front_stamp.extend_ms,
        "rear_stamp": tools.rear_stamp.valve_latency_ms + tools.rear_stamp.extend_ms,
        "spray": tools.spray.open_latency_ms + tools.spray.spray_travel_ms,
    }
    final: dict[int, TargetMessage] = {}
    for m in sorted(msgs, key=lambda m: m.seq):
        final[m.id] = m
    plants = world.plants_passed()
    xy = np.array([[p.x_mm, p.y_mm] for p in plants])
    out = []
    for m in final.values():
        if m.action == Action.CANCEL:
            continue
        rank = ranks[m.list.value]
        t_hit = m.t_fire_ns + delay_ms[m.list.value] * 1e6
        if m.list.value == "spray":
            t_hit += m.duration_ms * 1e6 / 2
        if t_hit > t0_ns + world.end_s * 1e9:
            continue
        pose = world.pose((t_hit - t0_ns) / 1e9)
        rot = pose.rotation[:2, :2]
        pv = (xy - np.array([pose.x_mm, pose.y_mm])) @ rot  # field -> vehicle frame
        tool = np.array([rank.x_mm, rank.lane_y_mm(m.lane)])
        i = int(np.argmin(np.hypot(*(pv - tool).T)))
        dx = float(pv[i, 0] - rank.x_mm)
        y = float(pv[i, 1])
        true_lane = rank.nearest_lane(y, cfg.unit.lanes)
        boundary = abs(abs(y - rank.lane_y_mm(true_lane)) - rank.pitch_mm / 2)
        lane_ok = m.lane == true_lane or (abs(m.lane - true_lane) == 1 and boundary < 8.0)
        out.append((m, plants[i], dx, lane_ok))
    return out


#: Time-to-go bins of :func:`prediction_errors`, s.
PREDICTION_BINS_S = ((0.0, 0.2), (0.2, 0.4), (0.4, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 6.0))


#: Yaw-rate estimators compared by :func:`prediction_errors`: name -> (method, window s, degree).
YAW_ESTIMATORS: dict[str, tuple[str, float, int]] = {
    "mean_150ms": ("mean", 0.15, 1),
    "line_250ms": ("fit", 0.25, 1),
    "quad_150ms": ("fit", 0.15, 2),
    "quad_200ms": ("fit", 0.20, 2),
    "quad_250ms": ("fit", 0.25, 2),
    "quad_400ms": ("fit", 0.40, 2),
}


def prediction_errors(
    unit_config: Any,
    world: Any,
    scale: float,
    yaw_horizons_mm: Sequence[float] = (50.0, 100.0, 200.0),
    every: int = 5,
) -> dict[str, Any]:
    """Lateral prediction error of Eq. 8 at the front rank against the simulator's truth, by the
    time the weed still has to go, for the motion models fed the same tracker states: planar (no
    yaw rate), the tracker's yaw rate held throughout (a constant-rate turn), and each yaw-rate
    estimator of :data:`YAW_ESTIMATORS` held over each of ``yaw_horizons_mm`` of travel (then the
    heading). The sidecar runs the pass (truth detector, 5 % flipped labels, the unit's delays);
    every ``every``-th call of its controller is sampled.

    Returns
    -------
    dict
        ``front_rank_lateral``: per time-to-go bin, RMS in mm of each model
        (``<estimator>_h<mm>_rms_mm``), the tracking error of the weed's position at the time of
        the estimate (``now_rms_mm``), the true yaw rate and each estimator's error against it
        (rad/s RMS); ``best``: the best estimator and horizon per bin.
    """
    from vision.delays import DelayInjector
    from vision.predictive_control import Velocity, ground_point_after, time_to_tool_ms
    from vision.sidecar import Sidecar

    if every < 1:
        raise ValueError(f"every = {every!r}: expected >= 1")
    t0_ns = world.scenario.t0_ns
    car = Sidecar(unit_config, TruthDetector(label_flip=0.05, seed=2), camera_scale=scale,
                  delay=DelayInjector.from_config(unit_config.delays), first_target_id=1)  # fmt: skip
    calls: list[tuple[Any, Any, dict[str, float]]] = []
    plan = car.control.plan
    pose = car.tracker.pose

    def rates() -> dict[str, float]:
        out = {}
        for name, (kind, win, deg) in YAW_ESTIMATORS.items():
            if kind == "mean":
                out[name] = pose.yaw_rate_rad_s(window_s=win, complete_only=True)
            else:
                out[name] = pose.yaw_rate_fit_rad_s(window_s=win, complete_only=True, degree=deg)
        return out

    def recording_plan(w: Any, v: Any, now_ns: int, crops: Any = ()) -> list[TargetMessage]:
        calls.append((w, v, rates()))
        return plan(w, v, now_ns, crops)

    car.control.plan = recording_plan  # type: ignore[method-assign]
    car.run(world.frames())
    weeds = [p for p in world.plants_passed() if p.cls == "weed"]
    centres = np.array([world.plant_centre_mm(p) for p in weeds]).reshape(-1, 2)
    x_tool = unit_config.tools.front_stamp.x_mm
    rows = []
    for w, v, est in calls[::every]:
        if not len(centres) or v.vx_mps <= 0:
            continue
        t_s = (w.t_ns - t0_ns) / 1e9
        wp = world.pose(t_s)
        f = wp.to_field(np.array([w.x_mm, w.y_mm, 0.0]))
        d = np.hypot(centres[:, 0] - f[0], centres[:, 1] - f[1])
        i = int(np.argmin(d))
        if d[i] > 10.0:
            continue
        passing = world.machine.pass_over(centres[i, 0], centres[i, 1], x_tool, world.end_s + 10)
        if passing is None:
            continue
        now = wp.rotation.T @ (np.array([*centres[i], wp.z_mm]) - wp.translation)
        before, after = world.pose(t_s - 0.01), world.pose(t_s + 0.01)
        yaw_true = float(np.radians(after.yaw_deg - before.yaw_deg) / 0.02)
        row = {"to_go_s": passing[0] - t_s, "now": w.y_mm - float(now[1]), "yaw_true": yaw_true}
        models: dict[str, tuple[Any, float | None]] = {
            "planar": (Velocity(v.vx_mps, v.vy_mps), None),
            "constant_rate": (v, None),
        }
        for name, r in est.items():
            row[f"yaw_err_{name}"] = r - yaw_true
            for h_mm in yaw_horizons_mm:
                models[f"{name}_h{h_mm:g}"] = (Velocity(v.vx_mps, v.vy_mps, r), h_mm / v.vx_mps)
        for name, (vel, h) in models.items():
            dt = time_to_tool_ms(w.x_mm, w.y_mm, vel, x_tool, h)
            y = np.nan if dt is None else ground_point_after(w.x_mm, w.y_mm, vel, dt, h)[1]
            row[name] = y - passing[1]
        rows.append(row)

    def rms(vals: list[float], digits: int = 2) -> float:
        a = np.asarray(vals, dtype=float)
        a = a[np.isfinite(a)]
        return round(float(np.sqrt(np.mean(a * a))), digits) if len(a) else float("nan")

    bins = []
    model_names = [k for k in (rows[0] if rows else {}) if k not in ("to_go_s", "now", "yaw_true")]
    for lo, hi in PREDICTION_BINS_S:
        sel = [r for r in rows if lo <= r["to_go_s"] < hi]
        if not sel:
            continue
        b: dict[str, Any] = {"to_go_s": [lo, hi], "samples": len(sel)}
        for m in model_names:
            if m.startswith("yaw_err_"):
                b[f"{m}_rms_rad_s"] = rms([r[m] for r in sel], 4)
            else:
                b[f"{m}_rms_mm"] = rms([r[m] for r in sel])
        b["now_rms_mm"] = rms([r["now"] for r in sel])
        b["yaw_rate_true_rms_rad_s"] = rms([r["yaw_true"] for r in sel], 4)
        mm = {k: v for k, v in b.items() if k.endswith("_rms_mm") and k != "now_rms_mm"}
        b["best"] = min(mm, key=lambda k: mm[k]) if mm else None
        bins.append(b)
    return {"front_rank_lateral": bins, "controller_calls": len(calls)}


BASELINE_PATH = Path(__file__).resolve().parents[1] / "vision" / "tracker" / "baseline.json"
"""The tracker's committed baseline (gated by vision/tests/test_tracker_baseline.py)."""

#: The short low-resolution pass of the committed baseline (and of its regression test).
BASELINE_SEQUENCE: dict[str, Any] = {
    "seed": 5,
    "distance_m": 1.2,
    "scale": 0.25,
    "weed_density_per_m2": 40.0,
    "speed": {"kind": "constant", "speed_mps": 0.4},
}
BASELINE_METRICS = ("intra_rmse_px", "handover_rmse_px")


def _fingerprinted(frames: Iterable[Any], n: int, digest: Any) -> Iterable[Any]:
    for k, f in enumerate(frames):
        if k < n:
            digest.update(np.ascontiguousarray(f.image).tobytes())
        yield f


def run_baseline_sequence(unit_config: Any) -> dict[str, Any]:
    """The metrics of :data:`BASELINE_SEQUENCE` with the default tracker, and ``frames_sha256``:
    a digest of its first frames, which tells whether the simulator still renders the same pass
    (a change of the simulator moves the figures without any change of the tracker)."""
    import hashlib

    from sim import Scenario, World

    sc = Scenario.model_validate(BASELINE_SEQUENCE)
    digest = hashlib.sha256()
    with World(unit_config, sc) as world:
        res = evaluate(unit_config, _fingerprinted(world.frames(), 6, digest), sc.scale)
    res["frames_sha256"] = digest.hexdigest()
    return res


#: The synthetic pass of the hermetic baseline (vision/tracker/synthetic.py, owned here: it
#: changes only with the tracker's own code).
SYNTHETIC_SETTINGS: dict[str, Any] = {"length_mm": 1300.0, "camera_scale": 0.25, "work_scale": 0.25}


def run_synthetic_baseline(unit_config: Any) -> dict[str, Any]:
    from vision.tracker.synthetic import PassSettings, run_pass

    return run_pass(unit_config, PassSettings(**SYNTHETIC_SETTINGS))


def write_baseline(unit_config: Any) -> dict[str, Any]:
    sim_res = run_baseline_sequence(unit_config)
    syn = run_synthetic_baseline(unit_config)
    doc = {
        "simulator": {
            "sequence": BASELINE_SEQUENCE,
            "frames_sha256": sim_res["frames_sha256"],
            "metrics": {k: round(sim_res[k], 3) for k in BASELINE_METRICS},
            "handovers": sim_res["handovers"],
            "crops_as_weeds": sim_res["crops_as_weeds"],
        },
        "synthetic": {
            "settings": SYNTHETIC_SETTINGS,
            "metrics": {k: round(syn[k], 3) for k in BASELINE_METRICS},
            "handovers": syn["handovers"],
            "crops_as_weed": syn["crops_as_weed"],
        },
        "command": "python -m sim.tracker_eval --write-baseline",
        "note": "pixels of the full-resolution camera (1296x966); regenerate after an improvement, "
        "or when the simulator's frames changed (frames_sha256)",
    }
    BASELINE_PATH.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return doc


def main(argv: list[str] | None = None) -> dict[str, Any]:
    from sim import Scenario, World
    from unitconfig import load_unit_config
    from vision.tracker.config import TrackerConfig

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=None, help="unit configuration (default: embedded)")
    ap.add_argument("--distance-m", type=float, default=1.4)
    ap.add_argument("--speed-mps", type=float, default=0.2)
    ap.add_argument("--scale", type=float, default=0.25)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--terrain", choices=("flat", "rough"), default="flat")
    ap.add_argument("--delay-s", type=float, default=0.138)
    ap.add_argument(
        "--prediction",
        action="store_true",
        help="lateral prediction error of Eq. 8 at the front rank by time to go (planar, "
        "constant yaw rate, each yaw-rate estimator held over each --yaw-horizon-mm of travel), "
        "running the sidecar",
    )
    ap.add_argument(
        "--yaw-horizon-mm",
        type=float,
        nargs="+",
        default=[50.0, 100.0, 200.0],
        help="travel over which the turn is extrapolated before the heading is held, mm",
    )
    ap.add_argument(
        "--write-baseline",
        action="store_true",
        help=f"run the baseline sequence and write {BASELINE_PATH.name} (after an improvement)",
    )
    args = ap.parse_args(argv)
    cfg = load_unit_config(args.config)
    if args.write_baseline:
        doc = write_baseline(cfg)
        print(json.dumps(doc, indent=1))  # noqa: T201 - command-line output
        return doc
    sc = Scenario.model_validate(
        {"seed": args.seed, "distance_m": args.distance_m, "scale": args.scale,
         "terrain": args.terrain, "speed": {"kind": "constant", "speed_mps": args.speed_mps}}
    )  # fmt: skip
    tcfg = cfg.section("tracker", TrackerConfig)
    with World(cfg, sc) as world:
        if args.prediction:
            res = prediction_errors(cfg, world, args.scale, args.yaw_horizon_mm)
        else:
            res = evaluate(cfg, world.frames(), args.scale, args.delay_s, tracker_config=tcfg)
    logging.getLogger(__name__).info("%s", res)
    print(json.dumps(res, indent=1))  # noqa: T201 - command-line output
    return res


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
