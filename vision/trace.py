"""What the pipeline did with every plant of a pass, for the simulator's loss budget.

:class:`PassTrace` is an observer of :class:`vision.sidecar.Sidecar`: it records, per camera-1
detection, the frame (id, exposure time), the pixel centroid, box and label and the tracker
object the detection went to; the tracker's decisions (weed, crop) and drops with their time;
every target message, with the object it was planned for; and the predictive controller's
decision for every weed object (planned, withheld next to a crop with the distance, no tool
free, late, standstill, cancelled). With the truth of camera 1's frames (``on_frame``, or a
source wrapped by :meth:`PassTrace.watch`) the simulator's scorer (``sim.loss_budget``) follows
each weed from the camera to the ground and says where it was lost.

It is cheap enough to run on every pass (a few tuples per detection and per message) and
serialises to JSON (:meth:`PassTrace.to_dict`, :meth:`PassTrace.save`, :meth:`PassTrace.load`).

Usage::

    trace = PassTrace()
    sidecar = Sidecar(cfg, detector, observer=trace)
    trace.bind(sidecar)                         # reads sidecar.control and the detection camera
    for frame in trace.watch(source).frames():  # records camera 1's truth on the way
        sidecar.process(frame)

The trace never influences the pipeline: it only reads what the observer hooks hand it and
the controller's public queries (``decision_of``, ``target_of``).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

__all__ = [
    "DecisionRecord",
    "DetectionRecord",
    "MessageRecord",
    "Observers",
    "PassTrace",
    "TracedSource",
    "TruthPlant",
]

#: Target lists by the name the controller's ranks have (``PredictiveController.front`` ...).
_RANK_ATTRS = {"front_stamp": "front", "rear_stamp": "rear", "spray": "spray"}


@dataclass(frozen=True, slots=True)
class DetectionRecord:
    """One camera-1 detection and the tracker object it went to.

    Attributes
    ----------
    frame_id : int
        Camera-1 frame the detection was computed on.
    t_exposure_ns : int
        Exposure time of that frame, PC monotonic clock, ns.
    centroid_px : tuple[float, float]
        Centre of mass ``(u, v)``, pixels of the frame.
    box_px : tuple[int, int, int, int]
        Bounding box ``(x, y, width, height)``, pixels.
    label : str
        The detector's label (``"weed"`` or ``"crop"``).
    object_id : int or None
        Tracker object created or updated by it; None when the tracker rejected it or skipped
        it (a partial view at the image border with no object to give its label to).
    """

    frame_id: int
    t_exposure_ns: int
    centroid_px: tuple[float, float]
    box_px: tuple[int, int, int, int]
    label: str
    object_id: int | None


@dataclass(frozen=True, slots=True)
class TruthPlant:
    """One plant of a camera-1 frame's ground truth (``cameras.frame.PlantTruth``, trimmed).

    Attributes
    ----------
    plant_id : int
        The simulator's plant id.
    cls : str
        ``"weed"`` or ``"crop"``.
    centroid_px : tuple[float, float]
        Centroid of the visible mask, pixels.
    box_px : tuple[int, int, int, int]
        ``(u0, v0, u1, v1)`` of the visible mask, pixels, u1/v1 exclusive.
    visible : float
        Visible fraction of the plant, 0..1.
    """

    plant_id: int
    cls: str
    centroid_px: tuple[float, float]
    box_px: tuple[int, int, int, int]
    visible: float


@dataclass(frozen=True, slots=True)
class MessageRecord:
    """One target message as published, with the tracker object it was planned for.

    Attributes
    ----------
    t_ns : int
        Pipeline time (``now``) when it was published, PC monotonic clock, ns.
    target_id : int
        Target id.
    object_id : int or None
        Tracker object of the target (None when the controller could not tell).
    action : str
        ``"add"``, ``"update"`` or ``"cancel"``.
    list : str
        Target list (``"front_stamp"``, ``"rear_stamp"``, ``"spray"``).
    lane : int
        Lane of the rank.
    t_fire_ns : int
        Fire time, PC monotonic clock, ns.
    duration_ms : int
        Spray time, ms (0 for cylinders).
    x_mm, y_mm : float
        Planned hit point in the vehicle frame: the tool's x and the weed's predicted lateral
        position when it is under the tool, mm.
    seq : int
        Publisher sequence number.
    """

    t_ns: int
    target_id: int
    object_id: int | None
    action: str
    list: str
    lane: int
    t_fire_ns: int
    duration_ms: int
    x_mm: float
    y_mm: float
    seq: int


@dataclass(frozen=True, slots=True)
class DecisionRecord:
    """The controller's decision for one weed object (``ControlDecision``), when it changed.

    Attributes
    ----------
    t_ns : int
        Time of the decision, PC monotonic clock, ns.
    kind : str
        ``planned``, ``withheld_crop``, ``no_tool``, ``late``, ``standstill``,
        ``cancelled_no_tool`` or ``cancelled_crop``.
    target_id : int or None
        Target of a planned (or cancelled) weed.
    crop_distance_mm : float or None
        Distance to the crop that withheld the tool, mm.
    detail : str
        The controller's words.
    """

    t_ns: int
    kind: str
    target_id: int | None = None
    crop_distance_mm: float | None = None
    detail: str = ""


def _opt_int(v: Any) -> int | None:
    return None if v is None else int(v)


def _opt_float(v: Any) -> float | None:
    return None if v is None else float(v)


class Observers:
    """Several sidecar observers as one: each hook goes to every observer that has it, in the
    order given (None entries are skipped)."""

    def __init__(self, *observers: Any) -> None:
        self.observers = [o for o in observers if o is not None]

    def _each(self, name: str, *args: Any) -> None:
        for o in self.observers:
            f = getattr(o, name, None)
            if f is not None:
                f(*args)

    def on_detections(self, result: Any, object_ids: Sequence[int | None], now_ns: int) -> None:
        self._each("on_detections", result, object_ids, now_ns)

    def on_tracker_events(self, events: Any, now_ns: int) -> None:
        self._each("on_tracker_events", events, now_ns)

    def on_messages(self, msgs: Sequence[Any], now_ns: int) -> None:
        self._each("on_messages", msgs, now_ns)


class TracedSource:
    """A camera source whose frames pass through :meth:`PassTrace.on_frame` on the way.

    Everything else (``close``, ``camera_ids`` ...) is the wrapped source's.
    """

    def __init__(self, source: Any, trace: PassTrace) -> None:
        self._source = source
        self._trace = trace

    def frames(self, *args: Any, **kwargs: Any) -> Iterator[Any]:
        for f in self._source.frames(*args, **kwargs):
            self._trace.on_frame(f)
            yield f

    def __getattr__(self, name: str) -> Any:
        return getattr(self._source, name)


@dataclass
class PassTrace:
    """Observer of the sidecar that records the path of every plant through the pipeline.

    Parameters
    ----------
    controller : PredictiveController or None
        The sidecar's controller (``sidecar.control``): asked for ``decision_of(object_id)``
        and ``target_of(object_id)`` to tie targets and decisions to objects. Without it the
        trace has no targets per object (the loss budget then stops at the tracker).
    detection_camera_id : int
        Camera whose detections and truth are recorded. Defaults to 1.
    """

    controller: Any = field(default=None, repr=False, compare=False)
    detection_camera_id: int = 1
    detections: list[DetectionRecord] = field(default_factory=list)
    truth: dict[int, tuple[TruthPlant, ...]] = field(default_factory=dict)  # frame id ->
    frame_times: dict[int, int] = field(default_factory=dict)  # frame id -> exposure ns
    weeds: dict[int, int] = field(default_factory=dict)  # object id -> t_ns decided weed
    crops: dict[int, int] = field(default_factory=dict)  # object id -> t_ns decided crop
    dropped: dict[int, int] = field(default_factory=dict)  # object id -> t_ns dropped
    messages: list[MessageRecord] = field(default_factory=list)
    target_object: dict[int, int] = field(default_factory=dict)  # target id -> object id
    decisions: dict[int, list[DecisionRecord]] = field(default_factory=dict)  # object id ->
    delays_ns: dict[str, int] = field(default_factory=dict)  # list -> fire-to-ground delay
    _seen: dict[int, Any] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.controller is not None and not self.delays_ns:
            self.delays_ns = self._controller_delays(self.controller)

    # ------------------------------------------------------------------ set-up
    def bind(self, sidecar: Any) -> PassTrace:
        """Read ``sidecar``'s controller and detection camera (the sidecar creates its controller,
        so a trace given to it as ``observer`` is bound after); returns the trace."""
        self.controller = sidecar.control
        self.detection_camera_id = int(sidecar.tracker.detection_camera_id)
        self.delays_ns = self._controller_delays(self.controller)
        return self

    @staticmethod
    def _controller_delays(controller: Any) -> dict[str, int]:
        out = {}
        for name, attr in _RANK_ATTRS.items():
            rank = getattr(controller, attr, None)
            delay = getattr(rank, "delay_ns", None)
            if isinstance(delay, int | float):
                out[name] = int(delay)
        return out

    def watch(self, source: Any) -> TracedSource:
        """``source`` (anything with ``frames()``) with its frames recorded by :meth:`on_frame`."""
        return TracedSource(source, self)

    def watch_frames(self, frames: Iterable[Any]) -> Iterator[Any]:
        """The frames, each recorded by :meth:`on_frame` on the way."""
        for f in frames:
            self.on_frame(f)
            yield f

    # ------------------------------------------------------------------ hooks
    def on_frame(self, frame: Any) -> None:
        """Record the ground truth of a detection-camera frame (no-op for other cameras and
        for frames without truth)."""
        if int(frame.camera_id) != self.detection_camera_id:
            return
        fid = int(frame.frame_id)
        self.frame_times[fid] = int(frame.t_exposure_ns)
        truth = getattr(frame, "truth", None)
        if truth is None:
            return
        self.truth[fid] = tuple(
            TruthPlant(
                int(p.plant_id),
                str(p.cls),
                (float(p.centroid_px[0]), float(p.centroid_px[1])),
                (int(p.box_px[0]), int(p.box_px[1]), int(p.box_px[2]), int(p.box_px[3])),
                float(p.visible),
            )
            for p in truth.plants
        )

    def on_detections(self, result: Any, object_ids: Sequence[int | None], now_ns: int) -> None:
        """A detection result (``FrameDetections``) and the object id of each detection, as
        ``Tracker.add_detections`` returned them."""
        if int(result.camera_id) != self.detection_camera_id:
            return
        dets = result.detections
        if len(object_ids) != len(dets):
            # the tracker rejected the whole result (frame not in its buffer): no objects
            object_ids = [None] * len(dets)
        fid, t_exp = int(result.frame_id), int(result.t_exposure_ns)
        self.frame_times.setdefault(fid, t_exp)
        for d, oid in zip(dets, object_ids, strict=True):
            self.detections.append(
                DetectionRecord(
                    fid,
                    t_exp,
                    (float(d.centroid_px[0]), float(d.centroid_px[1])),
                    (int(d.box_px[0]), int(d.box_px[1]), int(d.box_px[2]), int(d.box_px[3])),
                    str(d.label),
                    None if oid is None else int(oid),
                )
            )
        self._poll_decisions(now_ns)

    def on_tracker_events(self, events: Any, now_ns: int) -> None:
        """``TrackerEvents`` of one tracker update: weeds, crops and drops with the time."""
        for oid in events.weeds:
            self.weeds.setdefault(int(oid), int(now_ns))
        for oid in events.crops:
            self.crops.setdefault(int(oid), int(now_ns))
        # decisions of objects about to be forgotten are read before they are
        self._poll_decisions(now_ns)
        for oid in events.dropped:
            self.dropped.setdefault(int(oid), int(now_ns))

    def on_messages(self, msgs: Sequence[Any], now_ns: int) -> None:
        """Target messages (``TargetMessage``) published at ``now_ns``."""
        self._poll_decisions(now_ns)
        for m in msgs:
            tid = int(m.id)
            oid = self.target_object.get(tid)
            if oid is None:
                oid = self._object_of(tid)
                if oid is not None:
                    self.target_object[tid] = oid
            self.messages.append(
                MessageRecord(
                    int(now_ns),
                    tid,
                    oid,
                    str(getattr(m.action, "value", m.action)),
                    str(getattr(m.list, "value", m.list)),
                    int(m.lane),
                    int(m.t_fire_ns),
                    int(m.duration_ms),
                    float(m.x_mm),
                    float(m.y_mm),
                    int(m.seq),
                )
            )

    # ------------------------------------------------------------------ controller state
    def _live_weeds(self) -> list[int]:
        return [o for o in self.weeds if o not in self.dropped]

    def _object_of(self, target_id: int) -> int | None:
        """The object a (new) target belongs to, from the controller's public queries."""
        c = self.controller
        if c is None:
            return None
        target_of = getattr(c, "target_of", None)
        for oid in self._live_weeds():
            d = self._decision(oid)
            if d is not None and d.target_id == target_id:
                return oid
            if target_of is not None:
                m = target_of(oid)
                if m is not None and int(m.id) == target_id:
                    return oid
        return None

    def _decision(self, oid: int) -> DecisionRecord | None:
        get = getattr(self.controller, "decision_of", None)
        if get is None:
            return None
        return self._record(get(oid))

    @staticmethod
    def _record(d: Any) -> DecisionRecord | None:
        if d is None:
            return None
        return DecisionRecord(
            int(getattr(d, "t_ns", 0) or 0),
            str(getattr(d, "kind", "")),
            _opt_int(getattr(d, "target_id", None)),
            _opt_float(getattr(d, "crop_distance_mm", None)),
            str(getattr(d, "detail", "") or ""),
        )

    def _poll_decisions(self, now_ns: int) -> None:
        """Record the controller's decision of every live weed object when it changed."""
        if self.controller is None or getattr(self.controller, "decision_of", None) is None:
            return
        get = self.controller.decision_of
        for oid in self._live_weeds():
            raw = get(oid)
            if raw is None or raw is self._seen.get(oid):
                continue  # the controller's decision object is the one seen last time
            self._seen[oid] = raw
            d = self._record(raw)
            assert d is not None
            hist = self.decisions.setdefault(oid, [])
            if hist and (hist[-1].kind, hist[-1].target_id) == (d.kind, d.target_id):
                continue
            hist.append(d)
            if d.target_id is not None:
                self.target_object.setdefault(d.target_id, oid)

    # ------------------------------------------------------------------ queries
    def last_decision(self, object_id: int) -> DecisionRecord | None:
        hist = self.decisions.get(object_id)
        return hist[-1] if hist else None

    def targets_of(self, object_id: int) -> list[int]:
        """Target ids planned for an object, in the order they were first published."""
        seen: dict[int, None] = {}
        for m in self.messages:
            if self.target_object.get(m.target_id, m.object_id) == object_id:
                seen.setdefault(m.target_id, None)
        return list(seen)

    def last_message(self, target_id: int) -> MessageRecord | None:
        """The message of a target with the highest sequence number."""
        best = None
        for m in self.messages:
            if m.target_id == target_id and (best is None or m.seq >= best.seq):
                best = m
        return best

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        """Everything recorded, as JSON-ready lists and dicts (no controller)."""
        return {
            "detection_camera_id": self.detection_camera_id,
            "detections": [list(_det_row(d)) for d in self.detections],
            "truth": {
                str(k): [[p.plant_id, p.cls, *p.centroid_px, *p.box_px, p.visible] for p in v]
                for k, v in self.truth.items()
            },
            "frame_times": {str(k): v for k, v in self.frame_times.items()},
            "weeds": {str(k): v for k, v in self.weeds.items()},
            "crops": {str(k): v for k, v in self.crops.items()},
            "dropped": {str(k): v for k, v in self.dropped.items()},
            "messages": [asdict(m) for m in self.messages],
            "target_object": {str(k): v for k, v in self.target_object.items()},
            "decisions": {str(k): [asdict(d) for d in v] for k, v in self.decisions.items()},
            "delays_ns": dict(self.delays_ns),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PassTrace:
        """A trace from :meth:`to_dict` (without a controller)."""
        t = cls(None, int(d.get("detection_camera_id", 1)))
        t.detections = [
            DetectionRecord(
                int(r[0]),
                int(r[1]),
                (float(r[2]), float(r[3])),
                (int(r[4]), int(r[5]), int(r[6]), int(r[7])),
                str(r[8]),
                _opt_int(r[9]),
            )
            for r in d.get("detections", [])
        ]
        t.truth = {
            int(k): tuple(
                TruthPlant(
                    int(p[0]),
                    str(p[1]),
                    (float(p[2]), float(p[3])),
                    (int(p[4]), int(p[5]), int(p[6]), int(p[7])),
                    float(p[8]),
                )
                for p in v
            )
            for k, v in d.get("truth", {}).items()
        }
        t.frame_times = {int(k): int(v) for k, v in d.get("frame_times", {}).items()}
        t.weeds = {int(k): int(v) for k, v in d.get("weeds", {}).items()}
        t.crops = {int(k): int(v) for k, v in d.get("crops", {}).items()}
        t.dropped = {int(k): int(v) for k, v in d.get("dropped", {}).items()}
        t.messages = [MessageRecord(**m) for m in d.get("messages", [])]
        t.target_object = {int(k): int(v) for k, v in d.get("target_object", {}).items()}
        t.decisions = {
            int(k): [DecisionRecord(**r) for r in v] for k, v in d.get("decisions", {}).items()
        }
        t.delays_ns = {str(k): int(v) for k, v in d.get("delays_ns", {}).items()}
        return t

    def save(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as JSON; returns the path."""
        p = Path(path)
        p.write_text(json.dumps(self.to_dict()), encoding="utf-8")
        return p

    @classmethod
    def load(cls, path: str | Path) -> PassTrace:
        return cls.from_dict(json.loads(Path(path).read_text(encoding="utf-8")))

    def summary(self) -> dict[str, int]:
        """Sizes of what was recorded (for logs)."""
        return {
            "detections": len(self.detections),
            "frames_with_truth": len(self.truth),
            "weeds": len(self.weeds),
            "crops": len(self.crops),
            "dropped": len(self.dropped),
            "messages": len(self.messages),
            "targets": len({m.target_id for m in self.messages}),
            "objects_with_decisions": len(self.decisions),
        }


def _det_row(d: DetectionRecord) -> tuple[Any, ...]:
    """A detection record as one flat row (the JSON form)."""
    return (d.frame_id, d.t_exposure_ns, *d.centroid_px, *d.box_px, d.label, d.object_id)
