"""The loss budget of a pass: where each weed in reach of a tool was lost, and what each shot hit.

Every weed in reach of a tool (its centre entered camera 1's view area after the start and
passed under its tool before the end, within the working width: the weeds
:func:`sim.scoring.score` scores, plus those beside camera 1's view) gets exactly one outcome,
the first that applies in this order:

1. ``outside_view``: outside camera 1's view (sideways; not in Table 5).
2. ``treated``: a streak covered its centre (the Table 5 rule).
3. ``untraced``: not treated, and the pass has no pipeline trace to say why.
4. The first place in the pipeline where it was lost, following its detections in camera 1's
   frames (a detection belongs to the truth plant whose box contains its centroid, the nearest
   centroid when several do) to the tracker objects they went to, the targets planned for
   those objects, the gateway's fates and the shots on the ground:

   - ``never_detected``: no detection of it, and its centre inside no detection of another
     plant, in any camera-1 frame;
   - ``merged``: no object of its own, and its detections went to objects of other plants, or
     its centre lay inside detections of other plants that made objects in frames where it was
     at least :data:`SEEN_ALONE_VISIBLE` visible and had no detection of its own (one blob of
     the weed and a neighbour); an object belongs to the plant most of its detections came from,
     ``merged_into`` says which;
   - ``no_track``: detected, but no object of its own nor of a neighbour (partial views at the
     image border, rejected results), or its object was lost before it was classified;
   - ``labelled_crop``: the Bayes filter decided crop;
   - ``withheld_crop``: the controller withheld the tool, or cancelled the target, to protect a
     crop (``crop_distance_mm``). The decision that counts is the one of the re-plan that
     cancelled the last target, or, for a weed never planned, the last one before it turned
     ``late`` (:func:`blocking_decision`: a weed held back by a crop or a busy tool until its
     time had passed was lost to the crop or the tool, not to lateness);
   - ``no_tool``: no tool free (both cylinder ranks busy), or cancelled for it;
   - ``not_planned``: decided weed but no target went out for another reason (fire time too
     late, standstill, cancelled after a stop, or no controller decision recorded);
   - ``rejected_plc``: the PLC or the gateway refused the target (``plc_result``: late, full,
     invalid, busy, not_auto, cleared, expired, cancelled, or ``no_fate`` with no shot seen);
   - ``missed_plc``: accepted, but the PLC did not fire it (fate ``missed``, or accepted and no
     shot of that rank and lane near its fire time);
   - ``fired_missed``: fired and missed: the along-track and lateral error of the shot against
     the weed (weed centre minus the nearest point of the streak's centre line, vehicle frame)
     and its ``cause``: ``lane`` when the lane's centre passes farther than the bolt/spot
     radius + tolerance from the weed (even a perfect prediction could not hit it with this
     lane), else ``tracking`` when the prediction (where the weed was at the planned hit time
     against where the target put it) was off by more than the shot landed off the plan along
     track, else ``timing``. Without a recorded prediction: ``timing`` when the along-track
     error dominates, else ``tracking``.

   A weed with several objects of its own (a split track) gets the outcome of the one that went
   farthest down this list.

Each shot gets one outcome too (:func:`sim.scoring.shot_outcomes`): it hit a scored weed, another
weed (a real weed outside the scored set), a crop, or nothing. Crop damage counts every crop of
the pass whose centre a shot's footprint came within ``crop_heart_radius_mm`` of.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.actuators import Actuation
from sim.scoring import crop_heart_radius_mm

log = logging.getLogger(__name__)

__all__ = [
    "FateInfo",
    "LOSS_ORDER",
    "LossBudget",
    "OUTCOMES",
    "OUTCOME_TEXT",
    "WeedOutcome",
    "final_fates",
    "loss_budget",
]

#: Weed outcomes in their priority order (the first that applies is the weed's).
OUTCOMES = (
    "outside_view",
    "treated",
    "untraced",
    "never_detected",
    "merged",
    "no_track",
    "labelled_crop",
    "withheld_crop",
    "no_tool",
    "not_planned",
    "rejected_plc",
    "missed_plc",
    "fired_missed",
)

#: Where an object of the weed's own can end, from upstream to downstream: of several objects
#: the one that went farthest gives the weed's outcome.
LOSS_ORDER = OUTCOMES[OUTCOMES.index("no_track") :]

OUTCOME_TEXT = {
    "outside_view": "outside camera 1's view",
    "treated": "treated",
    "untraced": "not treated (no pipeline trace)",
    "never_detected": "never detected",
    "merged": "merged with another plant",
    "no_track": "no track",
    "labelled_crop": "labelled crop",
    "withheld_crop": "withheld to protect a crop",
    "no_tool": "no tool free",
    "not_planned": "not planned (late, standstill)",
    "rejected_plc": "rejected by the PLC",
    "missed_plc": "missed by the PLC",
    "fired_missed": "fired and missed",
}

CAUSES = ("timing", "lane", "tracking")

#: Target list -> actuator rank of the coil trace.
_LIST_RANK = {"front_stamp": "front", "rear_stamp": "rear", "spray": "spray"}
#: A shot belongs to a target of its rank and lane switched on within this of its fire time.
SHOT_MATCH_NS = 40_000_000
#: Fates that answer a repeated or outdated message and decide nothing.
_ECHO_FATES = {"duplicate", "stale", "resent"}
#: Fates of a target the PLC holds (it fires unless a later fate says otherwise).
_HELD_FATES = {"accepted", "updated"}
#: A plant at least this visible in a frame (the simulated detector's ``min_visible``) that has
#: no detection of its own there, while its centre lies inside another plant's detection, was
#: taken into that detection (one blob of both); a less visible one was hidden.
SEEN_ALONE_VISIBLE = 0.6
#: A detection whose centroid lies in no truth box belongs to the nearest truth centroid within
#: this many pixels, else to no plant (soil, residue).
_TRUTH_GATE_PX = 6.0


@dataclass(frozen=True, slots=True)
class FateInfo:
    """The final word of the gateway on one target.

    Attributes
    ----------
    fate : str
        ``gateway.messages.Fate`` value (``fired``, ``missed``, ``accepted``, ``late`` ...).
    plc_code : int
        The PLC's E_TargetResult code, 0 when the gateway decided.
    detail : str
        The gateway's words.
    """

    fate: str
    plc_code: int = 0
    detail: str = ""


@dataclass(frozen=True, slots=True)
class WeedOutcome:
    """The one outcome of a weed in reach of a tool.

    Attributes
    ----------
    plant_id : int
        The simulator's plant id.
    tool : str
        Tool the size rule assigns (``stamping`` or ``spraying``).
    centre_xy_mm : tuple[float, float]
        Centre (centroid of the top-view area) in the field frame, mm.
    outcome : str
        One of :data:`OUTCOMES`.
    detail : str
        Human-readable reason.
    detections : int
        Camera-1 detections associated with it.
    object_ids : tuple[int, ...]
        Tracker objects its detections went to.
    target_id : int or None
        The target that decided the outcome (the last one of the object that went farthest).
    merged_into : int or None
        ``merged``: the plant that owns the object its detections went to.
    crop_distance_mm : float or None
        ``withheld_crop``: distance to the crop, mm (the controller's figure).
    plc_result : str or None
        ``rejected_plc`` / ``missed_plc``: the fate; ``plc_code`` the PLC's result code.
    along_mm, lateral_mm : float or None
        ``fired_missed``: weed centre minus the nearest point of the shot's streak, along track
        (x, forward) and across (y, left) in the vehicle frame, mm.
    cause : str or None
        ``fired_missed``: ``timing``, ``lane`` or ``tracking``.
    covered : bool
        A streak covered its centre (always for ``treated``; by chance for ``outside_view``).
    crop_stem_mm : float or None
        A weed not treated: the true distance from its stem to the nearest crop's stem, mm.
    untreatable : bool
        A weed not treated whose stem lies within the crop heart radius + the smallest tool
        radius of the unit (the bolt's) of a crop's stem: no shot centred on it spares the crop,
        by the scorer's own rule. A property of the field, not of the controller.
    """

    plant_id: int
    tool: str
    centre_xy_mm: tuple[float, float]
    outcome: str
    detail: str = ""
    detections: int = 0
    object_ids: tuple[int, ...] = ()
    target_id: int | None = None
    merged_into: int | None = None
    crop_distance_mm: float | None = None
    plc_result: str | None = None
    plc_code: int | None = None
    along_mm: float | None = None
    lateral_mm: float | None = None
    cause: str | None = None
    covered: bool = False
    crop_stem_mm: float | None = None
    untreatable: bool = False

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "plant_id": self.plant_id,
            "tool": self.tool,
            "centre_xy_mm": [round(v, 2) for v in self.centre_xy_mm],
            "outcome": self.outcome,
            "detail": self.detail,
            "detections": self.detections,
            "object_ids": list(self.object_ids),
        }
        for k in ("target_id", "merged_into", "plc_result", "plc_code", "cause"):
            v = getattr(self, k)
            if v is not None:
                d[k] = v
        for k in ("crop_distance_mm", "along_mm", "lateral_mm"):
            v = getattr(self, k)
            if v is not None:
                d[k] = round(v, 2)
        if self.covered and self.outcome != "treated":
            d["covered"] = True
        if self.crop_stem_mm is not None:
            d["crop_stem_mm"] = round(self.crop_stem_mm, 2)
        if self.untreatable:
            d["untreatable"] = True
        return d


@dataclass(slots=True)
class LossBudget:
    """One outcome per weed in reach of a tool, and the target each shot was fired for.

    Attributes
    ----------
    weeds : list[WeedOutcome]
        Every weed in reach of a tool, one outcome each.
    shot_targets : dict[int, int]
        Index into the report's shots -> target id it was fired for (shots the trace explains).
    traced : bool
        A pipeline trace was given (else the losses are ``untraced``).
    """

    weeds: list[WeedOutcome]
    shot_targets: dict[int, int] = field(default_factory=dict)
    traced: bool = True

    def counts(self) -> dict[str, dict[str, int]]:
        """Outcome -> {stamping, spraying, total} counts (every outcome of :data:`OUTCOMES`)."""
        out = {o: {"stamping": 0, "spraying": 0, "total": 0} for o in OUTCOMES}
        for w in self.weeds:
            out[w.outcome][w.tool] += 1
            out[w.outcome]["total"] += 1
        return out

    def untreatable(self) -> int:
        """Weeds not treated whose stem lies too near a crop's for any shot on it
        (:attr:`WeedOutcome.untreatable`)."""
        return sum(1 for w in self.weeds if w.untreatable)

    def fired_missed(self) -> dict[str, Any]:
        """Causes and mean absolute errors of the weeds fired at and missed."""
        ws = [w for w in self.weeds if w.outcome == "fired_missed"]
        causes = Counter(w.cause or "unknown" for w in ws)
        along = [abs(w.along_mm) for w in ws if w.along_mm is not None]
        lat = [abs(w.lateral_mm) for w in ws if w.lateral_mm is not None]
        return {
            "n": len(ws),
            "causes": {c: causes.get(c, 0) for c in (*CAUSES, "unknown") if causes.get(c)},
            "mean_abs_along_mm": float(np.mean(along)) if along else None,
            "mean_abs_lateral_mm": float(np.mean(lat)) if lat else None,
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "order": list(OUTCOMES),
            "traced": self.traced,
            "outcomes": {o: c for o, c in self.counts().items() if c["total"]},
            "fired_missed": self.fired_missed(),
            "untreatable": self.untreatable(),
            "weeds": [w.to_dict() for w in self.weeds],
        }

    def markdown_lines(self) -> list[str]:
        counts = self.counts()
        lines = [
            "## Loss budget (every weed in reach of a tool, one outcome each)",
            "",
            "| outcome | stamping | spraying | total |",
            "|---|---|---|---|",
        ]
        for o in OUTCOMES:
            c = counts[o]
            if c["total"] or o in ("treated", "outside_view"):
                lines.append(
                    f"| {OUTCOME_TEXT[o]} | {c['stamping']} | {c['spraying']} | {c['total']} |"
                )
        tot = {t: sum(c[t] for c in counts.values()) for t in ("stamping", "spraying", "total")}
        lines.append(f"| **all** | {tot['stamping']} | {tot['spraying']} | {tot['total']} |")
        lines.append("")
        if not self.traced:
            lines += ["No pipeline trace: the weeds not treated are not followed further.", ""]
        fm = self.fired_missed()
        if fm["n"]:
            causes = ", ".join(f"{c} {n}" for c, n in fm["causes"].items())
            lines += [
                f"Fired and missed: {fm['n']} ({causes}); mean |along-track| "
                f"{fm['mean_abs_along_mm']:.1f} mm, mean |lateral| {fm['mean_abs_lateral_mm']:.1f} mm."
                if fm["mean_abs_along_mm"] is not None
                else f"Fired and missed: {fm['n']} ({causes}).",
                "",
            ]
        n_un = self.untreatable()
        if n_un:
            lines += [
                f"Untreatable: {_n(n_un, 'weed')} not treated whose stem lies within the crop "
                "heart radius + the bolt radius of a crop's stem (no shot centred on it spares "
                "the crop).",
                "",
            ]
        lost = [w for w in self.weeds if w.outcome not in ("treated", "outside_view")]
        if lost:
            lines += ["| weed | tool | outcome | detail |", "|---|---|---|---|"]
            for w in lost:
                lines.append(
                    f"| {w.plant_id} | {w.tool} | {OUTCOME_TEXT[w.outcome]} | {w.detail} |"
                )
            lines.append("")
        return lines


#: Fates that refuse a message: the PLC keeps the previous version of the target (if any).
_REFUSED = frozenset({"busy", "late", "full", "invalid", "not_auto", "expired"})


def _n(k: int, word: str) -> str:
    return f"{k} {word}" + ("" if k == 1 else "s")


# ---------------------------------------------------------------------- fates
def _fate_fields(f: Any) -> tuple[str, int, str, bool]:
    if isinstance(f, str):
        return f, 0, "", True
    if isinstance(f, Mapping):
        fate = f.get("fate", "")
        return (
            str(getattr(fate, "value", fate)),
            int(f.get("plc_code", 0) or 0),
            str(f.get("detail", "") or ""),
            bool(f.get("final", True)),
        )
    fate = getattr(f, "fate", "")
    return (
        str(getattr(fate, "value", fate)),
        int(getattr(f, "plc_code", 0) or 0),
        str(getattr(f, "detail", "") or ""),
        bool(getattr(f, "final", True)),
    )


def final_fates(fates: Mapping[Any, Any] | None) -> dict[int, FateInfo]:
    """The deciding fate per target id.

    ``fates`` maps a target id (int or str) to one fate or a sequence of them, in the order they
    came; a fate is a string, a ``gateway.messages.FateMessage`` or its dict. The deciding fate
    is the last final one that is not an echo (``duplicate``, ``stale``, ``resent``), else the
    last that is not an echo.
    """
    out: dict[int, FateInfo] = {}
    for tid, val in (fates or {}).items():
        seq = val if isinstance(val, Sequence) and not isinstance(val, str | bytes) else [val]
        best: FateInfo | None = None
        best_final = False
        for f in seq:
            fate, code, detail, final = _fate_fields(f)
            if fate in _ECHO_FATES:
                continue
            if final or not best_final:
                best, best_final = FateInfo(fate, code, detail), final or best_final
        if best is not None:
            out[int(tid)] = best
    return out


# ---------------------------------------------------------------------- geometry helpers
def _nearest_on_path(shot: Actuation, x: float, y: float) -> tuple[float, float] | None:
    p = shot.path_xy_mm
    if len(p) == 0:
        return None
    if len(p) == 1:
        return float(p[0, 0]), float(p[0, 1])
    a, b = p[:-1], p[1:]
    ab = b - a
    q = np.array([x, y])
    t = np.clip(((q - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0.0, 1.0)
    pts = a + t[:, None] * ab
    i = int(np.argmin(((pts - q) ** 2).sum(1)))
    return float(pts[i, 0]), float(pts[i, 1])


def _to_vehicle(world: Any, t_ns: int, v_field: tuple[float, float]) -> tuple[float, float]:
    """A field-frame vector in the vehicle frame at PC time ``t_ns`` (yaw only)."""
    pose = world.pose((t_ns - world.scenario.t0_ns) / 1e9)
    r = pose.rotation[:2, :2]
    v = r.T @ np.asarray(v_field, float)
    return float(v[0]), float(v[1])


def _ranks(cfg: Any) -> dict[str, Any]:
    t = cfg.tools
    return {"front_stamp": t.front_stamp, "rear_stamp": t.rear_stamp, "spray": t.spray}


def _default_delay_ns(cfg: Any, lst: str) -> int:
    t = cfg.tools
    if lst == "spray":
        return round((t.spray.open_latency_ms + t.spray.spray_travel_ms) * 1e6)
    rk = t.front_stamp if lst == "front_stamp" else t.rear_stamp
    return round((rk.valve_latency_ms + rk.extend_ms) * 1e6)


# ---------------------------------------------------------------------- association
def _truth_plant(truth: Sequence[Any], px: tuple[float, float]) -> int | None:
    """The truth plant a detection centroid belongs to: the nearest centroid among the plants
    whose box contains it, else the nearest within :data:`_TRUTH_GATE_PX`."""
    u, v = px
    inside = [p for p in truth if p.box_px[0] <= u < p.box_px[2] and p.box_px[1] <= v < p.box_px[3]]
    cands = inside or truth
    best, best_d = None, math.inf if inside else _TRUTH_GATE_PX
    for p in cands:
        d = math.hypot(p.centroid_px[0] - u, p.centroid_px[1] - v)
        if d < best_d:
            best, best_d = p.plant_id, d
    return best


@dataclass(slots=True)
class _Projected:
    plant_id: int
    centroid_px: tuple[float, float]
    box_px: tuple[float, float, float, float]


def _projected_truth(world: Any, camera_id: int, frame_id: int) -> list[_Projected]:
    """Truth of a frame the trace holds no truth for: the plants' centres projected into it,
    with a box of the plant's size (no occlusion)."""
    try:
        t_s = world.exposure(camera_id, frame_id)[0]
    except (KeyError, AttributeError):
        return []
    cam = world.camera_in_field(camera_id, t_s)
    fp = cam.ground_footprint(0.0)
    x0, x1 = float(fp[:, 0].min()), float(fp[:, 0].max())
    y0, y1 = float(fp[:, 1].min()), float(fp[:, 1].max())
    out = []
    specs = [
        s
        for s in world.field.plants_between(x0 - 150.0, x1 + 150.0)
        if y0 - 150 < s.y_mm < y1 + 150
    ]
    if not specs:
        return out
    cs = np.array([world.plant_centre_mm(s) for s in specs])
    z = np.asarray(world.field.height_mm(cs[:, 0], cs[:, 1]), float).reshape(-1)
    uv = cam.project(np.column_stack([cs, z]))
    mm_px = cam.mm_per_px
    for s, (u, v) in zip(specs, uv, strict=True):
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        r = max(4.0, 0.8 * math.sqrt(s.area_mm2 / math.pi) / mm_px)
        out.append(_Projected(s.plant_id, (float(u), float(v)), (u - r, v - r, u + r, v + r)))
    return out


# ---------------------------------------------------------------------- the budget
def blocking_decision(history: Sequence[Any]) -> Any:
    """The decision that kept a weed object from being planned: its last one, or, when that is
    ``late`` (its time at the tool had passed), the last one before that is neither ``late`` nor
    ``planned``: what held it back while there was time (a crop near, no tool free)."""
    if history and history[-1].kind == "late":
        for d in reversed(history):
            if d.kind not in ("late", "planned"):
                return d
    return history[-1] if history else None


def cancelling_decision(history: Sequence[Any], t_cancel_ns: int) -> Any:
    """The decision of the re-plan that cancelled a target (the same pipeline time as the
    CANCEL; a ``cancelled_*`` one first), else :func:`blocking_decision`."""
    at = [d for d in history if d.t_ns == t_cancel_ns]
    for d in at:
        if d.kind.startswith("cancelled_"):
            return d
    return at[0] if at else blocking_decision(history)


def loss_budget(
    world: Any,
    report: Any,
    trace: Any | None,
    fates: Mapping[Any, Any] | None = None,
) -> LossBudget:
    """The loss budget of a scored pass.

    Parameters
    ----------
    world : sim.World
        The pass (field, machine, unit configuration).
    report : sim.scoring.Report
        Its score: the weeds in reach (``plants`` and ``out_of_view``) and the shots.
    trace : vision.trace.PassTrace or None
        What the pipeline did (None: the weeds not treated are ``untraced``).
    fates : mapping or None
        Gateway fates per target id (see :func:`final_fates`). None: no gateway (a target
        with a shot of its rank and lane near its fire time counts as fired).

    Returns
    -------
    LossBudget
        One :class:`WeedOutcome` per weed in reach, in the report's order (scored weeds first).
    """
    scored = [p for p in report.plants if p.cls == "weed"]
    unseen = list(getattr(report, "out_of_view", []) or [])
    out: list[WeedOutcome] = []
    for p in unseen:
        out.append(
            WeedOutcome(
                p.plant_id,
                p.tool,
                p.centre_xy_mm,
                "outside_view",
                "centre outside camera 1's view" + (" (covered by chance)" if p.covered else ""),
                covered=p.covered,
            )
        )
    if trace is None:
        for p in scored:
            oc = "treated" if p.covered else "untraced"
            out.append(WeedOutcome(p.plant_id, p.tool, p.centre_xy_mm, oc, covered=p.covered))
        return LossBudget(_sorted(out, report), {}, traced=False)
    ctx = _Context(world, report, trace, fates)
    for p in scored:
        out.append(ctx.weed(p))
    return LossBudget(_sorted(out, report), ctx.shot_targets, traced=True)


def _sorted(ws: list[WeedOutcome], report: Any) -> list[WeedOutcome]:
    order = {
        p.plant_id: i for i, p in enumerate([*report.plants, *getattr(report, "out_of_view", [])])
    }
    return sorted(ws, key=lambda w: order.get(w.plant_id, len(order)))


class _Context:
    """The associations of one pass, computed once: detections -> plants, objects -> owners,
    targets -> shots."""

    def __init__(self, world: Any, report: Any, trace: Any, fates: Mapping[Any, Any] | None):
        self.world = world
        self.cfg = world.cfg
        self.report = report
        self.trace = trace
        self.tolerance_mm = float(report.tolerance_mm)
        self.have_fates = fates is not None
        self.fates = final_fates(fates)
        # the seqs of each target's messages the PLC or the gateway refused: the PLC kept the
        # version it had (an UPDATE refused as busy fires the previous one)
        self.refused: dict[int, set[int]] = {}
        for tid, v in (fates or {}).items():
            for f in v if isinstance(v, list) else [v]:
                if isinstance(f, dict) and f.get("fate") in _REFUSED and "seq" in f:
                    self.refused.setdefault(int(tid), set()).add(int(f["seq"]))
        self.ranks = _ranks(self.cfg)
        # detections -> truth plants
        cam_id = int(getattr(trace, "detection_camera_id", 1))
        self.dets_of: dict[int, list[Any]] = {}  # plant id -> detection records
        # plant id -> (detection, its plant): detections of other plants whose box contains the
        # plant's centre in that frame (a blob that took the plant in with a neighbour)
        self.inside_of: dict[int, list[tuple[Any, int | None]]] = {}
        per_object: dict[int, Counter[int]] = {}
        projected: dict[int, list[_Projected]] = {}
        by_frame: dict[int, list[Any]] = {}
        for d in trace.detections:
            by_frame.setdefault(d.frame_id, []).append(d)
        for fid, dets in by_frame.items():
            truth = trace.truth.get(fid)
            if truth is None:
                projected[fid] = _projected_truth(world, cam_id, fid)
                truth = projected[fid]
            owners = []
            for d in dets:
                pid = _truth_plant(truth, d.centroid_px)
                owners.append(pid)
                if pid is None:
                    continue
                self.dets_of.setdefault(pid, []).append(d)
                if d.object_id is not None:
                    per_object.setdefault(d.object_id, Counter())[pid] += 1
            for p in truth:
                if p.plant_id in owners or getattr(p, "visible", 1.0) < SEEN_ALONE_VISIBLE:
                    continue  # detected on its own in this frame, or too hidden to be
                u, v = p.centroid_px
                for d, pid in zip(dets, owners, strict=True):
                    x, y, w, h = d.box_px
                    if pid != p.plant_id and x <= u < x + w and y <= v < y + h:
                        self.inside_of.setdefault(p.plant_id, []).append((d, pid))
        if projected:
            log.info(
                "loss budget: %d camera-1 frames without recorded truth (projected)", len(projected)
            )
        self.owner = {o: c.most_common(1)[0][0] for o, c in per_object.items()}
        passed = world.plants_passed()
        self.cls_of: dict[int, str] = {s.plant_id: s.cls for s in passed}
        # stems (field frame), for the weeds too near a crop to be treated at all
        self.stems = {s.plant_id: (s.x_mm, s.y_mm) for s in passed}
        self.crop_stems = [(s.x_mm, s.y_mm) for s in passed if s.cls == "crop"]
        bolt_mm = (
            min(
                self.cfg.tools.front_stamp.bolt_diameter_mm,
                self.cfg.tools.rear_stamp.bolt_diameter_mm,
                self.cfg.tools.spray.spot_diameter_mm,
            )
            / 2.0
        )
        self.untreatable_mm = crop_heart_radius_mm(self.cfg) + bolt_mm
        self.visible: dict[int, tuple[int, float]] = {}  # plant -> (frames, best visibility)
        for truth in trace.truth.values():
            for p in truth:
                self.cls_of.setdefault(p.plant_id, p.cls)
                n, v = self.visible.get(p.plant_id, (0, 0.0))
                self.visible[p.plant_id] = (n + 1, max(v, p.visible))
        # targets -> shots: same rank and lane, switched on nearest its fire time
        self.shot_targets: dict[int, int] = {}
        self.target_shot: dict[int, int] = {}
        self._final = self._final_targets()  # needs self.refused
        self._match_shots()

    # ------------------------------------------------------------------ shots
    def _final_targets(self) -> dict[int, Any]:
        """Each target's last message that the PLC took (a refused ADD or UPDATE is skipped:
        the PLC fires the version it holds; a CANCEL always counts)."""
        out = {}
        for m in self.trace.messages:
            if m.action != "cancel" and m.seq in self.refused.get(m.target_id, ()):
                continue
            if m.target_id not in out or m.seq >= out[m.target_id].seq:
                out[m.target_id] = m
        return out

    def _held_message(self, tid: int) -> Any:
        """The version of target ``tid`` the PLC holds (:meth:`_final_targets`), else the last
        message published (every one refused)."""
        return self._final.get(tid) or self.trace.last_message(tid)

    def _match_shots(self) -> None:
        pairs = []
        shots = self.report.shots
        for tid, m in self._final.items():
            if m.action == "cancel":
                continue
            rank = _LIST_RANK.get(m.list)
            for i, s in enumerate(shots):
                if s.rank == rank and s.lane == m.lane:
                    dt = abs(s.t_on_ns - m.t_fire_ns)
                    if dt <= SHOT_MATCH_NS:
                        pairs.append((dt, tid, i))
        for _, tid, i in sorted(pairs):
            if tid in self.target_shot or i in self.shot_targets:
                continue
            self.target_shot[tid] = i
            self.shot_targets[i] = tid

    # ------------------------------------------------------------------ weeds
    def weed(self, p: Any) -> WeedOutcome:
        w = self._weed(p)
        if w.outcome in ("treated", "outside_view"):
            return w
        stem = self.stems.get(p.plant_id)
        if stem is None or not self.crop_stems:
            return w
        d = min(math.hypot(cx - stem[0], cy - stem[1]) for cx, cy in self.crop_stems)
        return dataclasses.replace(w, crop_stem_mm=d, untreatable=d < self.untreatable_mm)

    def _weed(self, p: Any) -> WeedOutcome:
        base = {"plant_id": p.plant_id, "tool": p.tool, "centre_xy_mm": p.centre_xy_mm}
        dets = self.dets_of.get(p.plant_id, [])
        objs = tuple(sorted({d.object_id for d in dets if d.object_id is not None}))
        if p.covered:
            return WeedOutcome(
                **base, outcome="treated", detections=len(dets), object_ids=objs, covered=True
            )
        inside = self.inside_of.get(p.plant_id, [])
        if not dets and not inside:
            seen = self.visible.get(p.plant_id)
            why = (
                f"in {seen[0]} camera-1 frames' truth, at most {100 * seen[1]:.0f} % visible"
                if seen
                else "not in the recorded truth of any camera-1 frame (hidden, or not recorded)"
            )
            return WeedOutcome(**base, outcome="never_detected", detail=f"no detection; {why}")
        own = [o for o in objs if self.owner.get(o) == p.plant_id]
        if not own:
            # its detections went to objects of other plants, or its centre lay inside the
            # detections of other plants that made objects
            went = Counter(d.object_id for d in dets if d.object_id is not None)
            took = Counter(d.object_id for d, _ in inside if d.object_id is not None)
            if went or took:
                o = (went or took).most_common(1)[0][0]
                other = self.owner.get(o)
                cls = self.cls_of.get(other, "plant") if other is not None else "plant"
                how = (
                    f"its detections went to object {o} of {cls} {other}"
                    if went
                    else f"its centre was inside {_n(sum(took.values()), 'detection')} of other "
                    f"plants, object {o} of {cls} {other}"
                )
                mine = f"; {_n(len(dets), 'detection')} of its own made no object" if dets else ""
                return WeedOutcome(
                    **base,
                    outcome="merged",
                    detections=len(dets),
                    object_ids=tuple(sorted(set(went) | set(took))),
                    merged_into=other,
                    detail=how + (mine if not went else ""),
                )
            n_in = f", inside {_n(len(inside), 'detection')} of other plants" if inside else ""
            return WeedOutcome(
                **base,
                outcome="no_track",
                detections=len(dets),
                detail=f"{_n(len(dets), 'detection')}{n_in}, none made an object (image border, "
                "rejected)",
            )
        results = [self._object(o, p) for o in own]
        best = max(results, key=lambda r: LOSS_ORDER.index(r["outcome"]))
        return WeedOutcome(**base, detections=len(dets), object_ids=objs, **best)

    def _object(self, oid: int, p: Any) -> dict[str, Any]:
        tr = self.trace
        if oid in tr.crops:
            return {"outcome": "labelled_crop", "detail": f"object {oid} decided crop"}
        if oid not in tr.weeds:
            how = "lost" if oid in tr.dropped else "not decided by the end"
            return {"outcome": "no_track", "detail": f"object {oid} {how} before it was classified"}
        targets = tr.targets_of(oid)
        if not targets:
            return self._not_targeted(oid, blocking_decision(tr.decisions.get(oid) or []))
        tid = targets[-1]
        msg = self._held_message(tid)
        if msg is not None and msg.action == "cancel":
            dec = cancelling_decision(tr.decisions.get(oid) or [], msg.t_ns)
            return self._not_targeted(oid, dec, cancelled=tid)
        return self._fired(oid, tid, msg, p)

    def _not_targeted(self, oid: int, dec: Any, cancelled: int | None = None) -> dict[str, Any]:
        kind = dec.kind if dec is not None else None
        what = f"target {cancelled} cancelled" if cancelled is not None else "no target"
        if kind in ("withheld_crop", "cancelled_crop"):
            dist = dec.crop_distance_mm
            at = f" {dist:.1f} mm away" if dist is not None else ""
            return {
                "outcome": "withheld_crop",
                "crop_distance_mm": dist,
                "target_id": cancelled,
                "detail": f"{what}: a crop{at} ({kind})",
            }
        if kind in ("no_tool", "cancelled_no_tool"):
            return {
                "outcome": "no_tool",
                "target_id": cancelled,
                "detail": f"{what}: no tool free ({kind})",
            }
        why = kind or "no controller decision recorded"
        extra = f": {dec.detail}" if dec is not None and dec.detail else ""
        return {
            "outcome": "not_planned",
            "target_id": cancelled,
            "detail": f"object {oid}, {what}: {why}{extra}",
        }

    def _fired(self, oid: int, tid: int, msg: Any, p: Any) -> dict[str, Any]:
        fate = self.fates.get(tid)
        shot_i = self.target_shot.get(tid)
        if fate is not None and fate.fate not in _HELD_FATES | {"fired", "missed"}:
            return {
                "outcome": "rejected_plc",
                "target_id": tid,
                "plc_result": fate.fate,
                "plc_code": fate.plc_code,
                "detail": f"target {tid}: {fate.fate}"
                + (f" (PLC code {fate.plc_code})" if fate.plc_code else "")
                + (f": {fate.detail}" if fate.detail else ""),
            }
        if fate is not None and fate.fate == "missed":
            return {
                "outcome": "missed_plc",
                "target_id": tid,
                "plc_result": "missed",
                "plc_code": fate.plc_code,
                "detail": f"target {tid}: the PLC missed it"
                + (f": {fate.detail}" if fate.detail else ""),
            }
        if shot_i is None:
            if fate is not None and fate.fate == "fired":
                return {
                    "outcome": "fired_missed",
                    "target_id": tid,
                    "detail": f"target {tid} fired; no shot of its rank and lane in the coil trace",
                }
            if fate is None and self.have_fates:
                return {
                    "outcome": "rejected_plc",
                    "target_id": tid,
                    "plc_result": "no_fate",
                    "detail": f"target {tid}: no fate from the gateway, no shot",
                }
            state = fate.fate if fate is not None else "no gateway"
            return {
                "outcome": "missed_plc",
                "target_id": tid,
                "plc_result": state,
                "plc_code": fate.plc_code if fate is not None else None,
                "detail": f"target {tid} ({state}): no shot of {msg.list} lane {msg.lane} "
                "near its fire time",
            }
        return self._miss(tid, msg, self.report.shots[shot_i], p)

    def _miss(self, tid: int, msg: Any, shot: Actuation, p: Any) -> dict[str, Any]:
        w = self.world
        cx, cy = p.centre_xy_mm
        rank = self.ranks[msg.list]
        near = _nearest_on_path(shot, cx, cy)
        if near is None or shot.t_contact_ns is None:
            return {
                "outcome": "fired_missed",
                "target_id": tid,
                "cause": "timing",
                "detail": f"target {tid}: the pulse was too short to reach the ground",
            }
        along, lat = _to_vehicle(w, shot.t_contact_ns, (cx - near[0], cy - near[1]))
        reach = shot.radius_mm + self.tolerance_mm
        passing = w.machine.pass_over(cx, cy, rank.x_mm, w.end_s + 5.0)
        res: dict[str, Any] = {
            "outcome": "fired_missed",
            "target_id": tid,
            "along_mm": along,
            "lateral_mm": lat,
        }
        errs = f"along {along:+.1f} mm, lateral {lat:+.1f} mm"
        if passing is not None:
            y_true = passing[1]
            gap = abs(rank.lane_y_mm(msg.lane) - y_true)
            if gap > reach:
                best = rank.nearest_lane(y_true, self.cfg.unit.lanes)
                why = (
                    f"lane {msg.lane} chosen, lane {best} is nearest"
                    if best != msg.lane
                    else f"nearest lane {msg.lane}"
                )
                res |= {
                    "cause": "lane",
                    "detail": f"target {tid}: {errs}; {why}, its centre "
                    f"passes {gap:.1f} mm from the weed (reach {reach:g} mm)",
                }
                return res
        # the prediction: where the weed was at the planned hit time, against the plan
        delay = self.trace.delays_ns.get(msg.list) or _default_delay_ns(self.cfg, msg.list)
        t_hit = msg.t_fire_ns + delay + (msg.duration_ms * 500_000 if msg.list == "spray" else 0)
        pose = w.pose((t_hit - w.scenario.t0_ns) / 1e9)
        pv = pose.rotation.T @ (np.array([cx, cy, 0.0]) - pose.translation)
        pred_along = float(pv[0]) - rank.x_mm
        pred_lat = float(pv[1]) - msg.y_mm
        tracking_mm = math.hypot(pred_along, pred_lat)
        timing_mm = abs(along - pred_along)
        cause = "tracking" if tracking_mm > timing_mm else "timing"
        res |= {
            "cause": cause,
            "detail": f"target {tid}: {errs}; prediction off {pred_along:+.1f} mm along, "
            f"{pred_lat:+.1f} mm across; landing off the plan {along - pred_along:+.1f} mm along",
        }
        return res
