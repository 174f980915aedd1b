"""The vision sidecar: camera frames in, targets out (docs/architecture.md, the data path).

    frames -> detection (camera 1, delayed labels) -> tracker (frame buffer, intra-camera motion,
    object updater, hand-over) -> biased naive Bayes -> predictive control -> targets on Zenoh

:class:`Sidecar` is the pipeline object: give it every frame (``process``), it returns and
publishes the target messages (ADD, UPDATE, CANCEL; ``gateway.messages.TargetMessage``) on
``weeder/<unit>/targets``. ``python -m vision.sidecar`` runs it on a camera source (the unit's
cameras, or a replayed recording) with a Zenoh session from the unit configuration;
``python -m sim.sidecar`` runs the same on the simulator's cameras (and its truth detector).

Detection runs in one of two modes. ``threaded`` hands camera-1 frames to the asynchronous
:class:`vision.detection_service.DetectionService` (live cameras: the labels arrive when they
arrive). ``frame-clock`` labels in line and releases each result when the frame clock has advanced
by the classification delay drawn from ``[delays]`` (a simulated or replayed pass, run as fast as
the machine allows, with the delays the paper measured; results are the same on every run).

Time. Fire times are on the clock of the frames' exposure stamps, which on the machine is the PC
monotonic clock. ``now`` is the newest exposure stamp plus the time spent since it arrived when
``clock="monotonic"``; with ``clock="frame"`` (simulated passes faster than real time) it is the
newest exposure stamp; with a callable ``clock`` (a virtual-time run, ``demo.virtual``) it is what
the callable returns, ns on the frames' clock. In the frame-clock mode a result is released once
``now`` has passed its exposure stamp plus its delay, checked at every frame (as the threaded mode
polls its results at every frame).

Observer. An optional ``observer`` sees what the pipeline decides, without changing it: each
of its methods is called when the observer has it, with ``now_ns`` the sidecar's ``now``:

- ``on_detections(result, object_ids, now_ns)``: a detection result (``FrameDetections``) given to
  the tracker, ``object_ids`` what ``Tracker.add_detections`` returned for it;
- ``on_tracker_events(events, now_ns)``: the ``TrackerEvents`` of each ``Tracker.update``;
- ``on_messages(msgs, now_ns)``: the target messages of one control step (also when empty),
  before they are published.

Fates. ``on_fate(fate)`` takes the gateway's fates (``weeder/<unit>/fates``): the controller then
knows which version of a target the PLC holds, and a weed whose ADD the PLC refused (BUSY, LATE,
FULL, ...) is planned again at the next step on another lane or rank instead of being lost.
"""

from __future__ import annotations

import argparse
import heapq
import json
import logging
import queue
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gateway.messages import (
    FateMessage,
    MessageError,
    TargetMessage,
    decode,
    encode,
    key_fates,
    key_targets,
)
from vision.delays import DelayInjector
from vision.detection import FrameDetections
from vision.predictive_control import PredictiveController
from vision.sensors import feed_sensors
from vision.tracker.config import TrackerConfig
from vision.tracker.tracker import Tracker

logger = logging.getLogger(__name__)

Publisher = Callable[[TargetMessage], None]
Clock = Callable[[], int]
"""A clock: ns on the frames' exposure clock."""


@dataclass
class SidecarCounters:
    frames: int = 0
    rejected_frames: int = 0
    results: int = 0
    published: int = 0
    publish_errors: int = 0
    by_action: dict[str, int] = field(default_factory=dict)


class Sidecar:
    """Detection service -> tracker -> Bayes -> predictive control -> target publisher.

    Parameters
    ----------
    unit_config : unitconfig.UnitConfig
        The unit (cameras, tools, delays); its ``[tracker]`` table unless ``tracker_config``.
    detector : object with ``detect_frame(frame) -> FrameDetections``
        The plant detector (``vision.Detector`` on a real machine).
    publish : callable
        Called with every target message, in order. Defaults to none (messages only returned).
    tracker_config : TrackerConfig
        Overrides the ``[tracker]`` table. Defaults to the table.
    camera_scale : float
        Size of the frames relative to the calibrated cameras. Defaults to 1.
    detection : str
        ``"frame-clock"`` or ``"threaded"`` (see the module text). Defaults to ``"frame-clock"``.
    clock : str or callable
        ``"frame"``, ``"monotonic"`` or a callable returning ns on the frames' clock (see the
        module text). Defaults to ``"frame"``.
    delay : DelayInjector
        Classification delay of the frame-clock mode. Defaults to the unit's ``[delays]``.
    first_target_id : int
        First target id. Defaults to one derived from the wall clock, so that a restarted sidecar
        does not reuse ids within 2**32 targets (give one for a reproducible run).
    observer : object
        Sees detections, tracker events and messages (see the module text). Defaults to none.
    """

    def __init__(
        self,
        unit_config: Any,
        detector: Any,
        publish: Publisher | None = None,
        tracker_config: TrackerConfig | None = None,
        camera_scale: float = 1.0,
        detection: str = "frame-clock",
        clock: str | Clock = "frame",
        delay: DelayInjector | None = None,
        first_target_id: int | None = None,
        observer: Any = None,
    ) -> None:
        if detection not in ("frame-clock", "threaded"):
            raise ValueError(f"detection = {detection!r}: expected 'frame-clock' or 'threaded'")
        if not callable(clock) and clock not in ("frame", "monotonic"):
            raise ValueError(f"clock = {clock!r}: expected 'frame', 'monotonic' or a callable")
        if not callable(getattr(detector, "detect_frame", None)):
            raise ValueError(f"detector = {detector!r}: expected an object with detect_frame()")
        if publish is not None and not callable(publish):
            raise ValueError(f"publish = {publish!r}: expected a callable or None")
        self.cfg = unit_config
        tcfg = tracker_config or unit_config.section("tracker", TrackerConfig)
        self.tracker = Tracker(unit_config, tcfg, camera_scale=camera_scale)
        if first_target_id is None:
            first_target_id = (int(time.time()) % (2**20)) * 4096 + 1
        self.control = PredictiveController(unit_config, tcfg.control, first_target_id)
        self.publish = publish
        self.detector = detector
        self.detection = detection
        self.clock = clock
        self._clock_fn: Clock | None = clock if callable(clock) else None
        self._on_detections = getattr(observer, "on_detections", None)
        self._on_tracker_events = getattr(observer, "on_tracker_events", None)
        self._on_messages = getattr(observer, "on_messages", None)
        self.delay = delay if delay is not None else DelayInjector.from_config(unit_config.delays)
        self.counters = SidecarCounters()
        self._pending: list[tuple[int, int, FrameDetections]] = []  # (release ns, seq, result)
        self._seq = 0
        self._odo_t = [-1]
        self._last_frame_ns = 0
        self._last_arrival_ns = 0
        self._service: Any = None
        if detection == "threaded":
            from vision.detection_service import DetectionService

            self._service = DetectionService(detector, camera_id=self.tracker.detection_camera_id)
            self._service.start()
        logger.info(
            "sidecar started: unit %s, detection %s, clock %s, first target id %d",
            unit_config.unit.name,
            detection,
            clock if isinstance(clock, str) else "injected",
            first_target_id,
        )

    def close(self) -> None:
        if self._service is not None:
            self._service.stop()
            self._service = None
        logger.info("sidecar stopped: %s; tracker %s", self.counters, self.tracker.counters)

    def __enter__(self) -> Sidecar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def all_counters(self) -> dict[str, Any]:
        """The sidecar's, the tracker's and the controller's counters (JSON-ready)."""
        return {
            "sidecar": vars(self.counters),
            "tracker": vars(self.tracker.counters),
            "control": vars(self.control.counters),
        }

    def on_fate(self, fate: Any) -> None:
        """A gateway fate (``gateway.messages.FateMessage`` or its dict) of a target this sidecar
        published: the controller learns which version the PLC holds, and re-plans a weed whose
        ADD the PLC refused (BUSY, LATE, ...) at its next step (``PredictiveController.on_fate``).
        Fates of other units are ignored."""
        get = fate.get if isinstance(fate, dict) else lambda k, d=None: getattr(fate, k, d)
        if get("unit", self.cfg.unit.name) != self.cfg.unit.name:
            return
        kind = get("fate")
        kind = getattr(kind, "value", kind)
        self.control.on_fate(int(get("id")), int(get("seq", -1)), str(kind), self.now_ns())

    def now_ns(self) -> int:
        """The sidecar's ``now``, ns on the frames' clock (see the module text)."""
        if self._clock_fn is not None:
            return int(self._clock_fn())
        if self.clock == "frame":
            return self._last_frame_ns
        return self._last_frame_ns + (time.monotonic_ns() - self._last_arrival_ns)

    # ------------------------------------------------------------------ one frame
    def process(self, frame: Any) -> list[TargetMessage]:
        """Take one frame; return (and publish) the target messages it leads to."""
        try:
            feed_sensors(self.tracker, frame, self._odo_t)
            self.tracker.add_frame(
                frame.camera_id, frame.frame_id, frame.t_exposure_ns, frame.image
            )
        except (ValueError, AttributeError) as exc:
            self.counters.rejected_frames += 1
            logger.warning("frame rejected: %s", exc)
            return []
        self.counters.frames += 1
        self._last_frame_ns = max(self._last_frame_ns, int(frame.t_exposure_ns))
        if self.clock == "monotonic":
            self._last_arrival_ns = time.monotonic_ns()
        if frame.camera_id == self.tracker.detection_camera_id:
            self._detect(frame)
        for result in self._ready():
            self.counters.results += 1
            ids = self.tracker.add_detections(result)
            if self._on_detections is not None:
                self._on_detections(result, ids, self.now_ns())
        return self._control()

    def _detect(self, frame: Any) -> None:
        if self._service is not None:
            self._service.submit(frame)
            return
        try:
            result = self.detector.detect_frame(frame)
        except Exception:  # a detector bug must not stop the pipeline; logged with its trace
            logger.exception("detection of frame %s failed", getattr(frame, "frame_id", "?"))
            return
        release = int(frame.t_exposure_ns + self.delay.next_delay_s() * 1e9)
        self._seq += 1
        heapq.heappush(self._pending, (release, self._seq, result))

    def _ready(self) -> list[FrameDetections]:
        if self._service is not None:
            return self._service.poll()
        out = []
        now = self.now_ns()
        while self._pending and self._pending[0][0] <= now:
            out.append(heapq.heappop(self._pending)[2])
        return out

    def _control(self) -> list[TargetMessage]:
        now = self.now_ns()
        ev = self.tracker.update(now)
        if self._on_tracker_events is not None:
            self._on_tracker_events(ev, now)
        msgs: list[TargetMessage] = []
        for oid in ev.dropped:
            if not self.control.is_done(oid):
                msgs += self.control.drop(oid, now)
            self.control.forget(oid)
        for oid in ev.crops:
            msgs += self.control.drop(oid, now)
        self.control.expire(now)
        velocity = self.tracker.velocity()
        crops = self.tracker.crop_zones()
        for w in self.tracker.weed_states():
            msgs += self.control.plan(w, velocity, now, crops)
        if self._on_messages is not None:
            self._on_messages(msgs, now)
        for m in msgs:
            self.counters.by_action[m.action.value] = (
                self.counters.by_action.get(m.action.value, 0) + 1
            )
            if self.publish is not None:
                try:
                    self.publish(m)
                    self.counters.published += 1
                except Exception:  # a transport error is logged and counted, never fatal
                    self.counters.publish_errors += 1
                    logger.exception("publishing target %d failed", m.id)
        return msgs

    def run(self, frames: Iterable[Any]) -> list[TargetMessage]:
        """Process every frame of a source; returns every message published."""
        out: list[TargetMessage] = []
        for f in frames:
            out += self.process(f)
        return out


# ---------------------------------------------------------------------- entry point
def zenoh_config(endpoint: Any, listen: list[str] | None = None, connect: list[str] | None = None):
    """A ``zenoh.Config`` from the unit's ``endpoints.zenoh`` with optional overrides."""
    import zenoh

    conf = zenoh.Config()
    settings = endpoint.zenoh_config_json5()
    if listen is not None:
        settings["listen/endpoints"] = listen
    if connect is not None:
        settings["connect/endpoints"] = connect
    for key, value in settings.items():
        conf.insert_json5(key, json.dumps(value))
    return conf


def make_detector(kind: str, unit_config: Any, label_flip: float = 0.05) -> Any:
    """The plant detector ``kind``: ``model`` (the unit's ONNX model). The simulator's truth
    detector (``truth``) is ``sim.sidecar.make_detector``'s; ``label_flip`` is its parameter and
    unused here."""
    if kind == "model":
        from vision.detector import Detector

        return Detector.from_unit_config(unit_config)
    raise ValueError(f"detector = {kind!r}: expected 'model'")


def open_source(args: argparse.Namespace, unit_config: Any) -> tuple[Any, float]:
    """(camera source, image scale) for ``--source replay`` or ``camera`` (the unit file's
    ``[camera_source]``: OpenCV or GenICam cameras, docs/cameras.md). The simulator's cameras
    (``--source sim``) are ``sim.sidecar.open_source``'s."""
    if args.source == "camera":
        from cameras.config import open_camera_source

        src = open_camera_source(unit_config, cti=args.gentl_cti)
        logger.info("camera source: %s, cameras %s", type(src).__name__, src.camera_ids)
        return src, 1.0
    if args.source != "replay":
        raise ValueError(f"--source {args.source!r}: expected 'replay' or 'camera'")
    try:
        from cameras.recording import ReplaySource  # type: ignore[import-not-found]
    except ImportError as exc:
        raise SystemExit(
            f"--source replay: no recording support in this checkout ({exc})"
        ) from None
    src = ReplaySource(Path(args.recording))
    logger.info("camera source: replay of %s", args.recording)
    return src, args.scale


def main(
    unit_config: Any,
    source: Any,
    scale: float,
    detector: Any,
    zenoh_conf: Any,
    detection: str = "frame-clock",
    clock: str = "frame",
    wait_subscriber_s: float = 0.0,
    realtime: bool = False,
    observer: Any = None,
) -> dict[str, Any]:
    """Run the sidecar over ``source`` and publish on Zenoh; returns the counters.

    ``observer``: the :class:`Sidecar` observer (see its parameters); one with a ``bind``
    method (``vision.trace.PassTrace``, ``fieldlog.FieldLog``) is bound to the running sidecar;
    one with an ``on_fate`` method (``fieldlog.FieldLog``) gets the gateway's fates of the unit.
    The controller gets every fate of the unit between two frames (``Sidecar.on_fate``: a version
    the PLC refused is forgotten, a weed whose ADD was refused is planned again).

    ``realtime``: hold each frame until the PC monotonic clock reaches its exposure stamp (a
    simulated pass stamped from ``time.monotonic_ns()`` then runs at the speed of the machine it
    simulates, so that fire times are in the PLC's future); frames that come late are counted and
    the worst lag is logged.

    ``wait_subscriber_s`` > 0: before the first frame, wait up to that long for a subscriber of
    the targets key to be matched (a replay should not publish into the void)."""
    import threading

    import zenoh

    key = key_targets(unit_config.unit.name)
    with zenoh.open(zenoh_conf) as session:
        pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        logger.info("publishing targets on %s", key)
        if wait_subscriber_s > 0:
            matched = threading.Event()
            listener = pub.declare_matching_listener(
                lambda status: matched.set() if status.matching else None
            )
            if pub.matching_status.matching:
                matched.set()
            if not matched.wait(wait_subscriber_s):
                logger.warning("no subscriber on %s after %.1f s; publishing anyway", key,
                               wait_subscriber_s)  # fmt: skip
            listener.undeclare()

        # The gateway's fates: the controller takes them between frames (from this queue, on
        # this thread: a Zenoh callback runs on another); an observer with on_fate gets them too.
        fates: queue.SimpleQueue[FateMessage] = queue.SimpleQueue()
        on_fate = getattr(observer, "on_fate", None)

        def fate_sample(sample: Any) -> None:
            try:
                fate = decode(FateMessage, bytes(sample.payload.to_bytes()))
            except MessageError as exc:
                logger.warning("fate rejected: %s", exc)
                return
            fates.put(fate)
            if callable(on_fate):
                on_fate(fate)

        fate_sub = session.declare_subscriber(key_fates(unit_config.unit.name), fate_sample)

        def publish(m: TargetMessage) -> None:
            pub.put(encode(m))

        with Sidecar(unit_config, detector, publish, camera_scale=scale, detection=detection,
                     clock=clock, observer=observer) as car:  # fmt: skip
            if callable(getattr(observer, "bind", None)):
                observer.bind(car)
            late_frames, worst_lag_ms = 0, 0.0
            for k, f in enumerate(source.frames()):
                if realtime:
                    ahead_ns = f.t_exposure_ns - time.monotonic_ns()
                    if ahead_ns > 0:
                        time.sleep(ahead_ns / 1e9)  # pacing a source, not synchronisation
                    elif ahead_ns < -50_000_000:
                        late_frames += 1
                        worst_lag_ms = max(worst_lag_ms, -ahead_ns / 1e6)
                while not fates.empty():
                    car.on_fate(fates.get_nowait())
                car.process(f)
                if k % 200 == 0:
                    logger.info("frame %d: %s", k, car.counters)
                    if late_frames:
                        logger.warning(
                            "%d frames more than 50 ms behind real time (worst %.0f ms)",
                            late_frames,
                            worst_lag_ms,
                        )
            counters = car.all_counters()
        fate_sub.undeclare()
        pub.undeclare()
    source.close()
    return counters


@dataclass(frozen=True)
class CliKinds:
    """What a sidecar entry point offers: its program name, camera sources and detectors (the
    first of each is the default), the functions that open them and a hook adding its own flags.
    ``python -m vision.sidecar`` has the unit's cameras, replay and the model;
    ``python -m sim.sidecar`` adds the simulator's cameras and truth detector."""

    prog: str = "python -m vision.sidecar"
    sources: tuple[str, ...] = ("camera", "replay")
    detectors: tuple[str, ...] = ("model",)
    open_source: Callable[[argparse.Namespace, Any], tuple[Any, float]] = open_source
    make_detector: Callable[[str, Any], Any] = make_detector
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None
    check_arguments: Callable[[argparse.ArgumentParser, argparse.Namespace], None] | None = None


def cli(argv: list[str] | None = None, kinds: CliKinds | None = None) -> int:
    from unitconfig import ConfigError, load_unit_config

    kinds = kinds or CliKinds()
    ap = argparse.ArgumentParser(prog=kinds.prog, description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", help="unit configuration file (default: the embedded one)")
    ap.add_argument("--source", choices=kinds.sources, default=kinds.sources[0],
                    help="camera: the real cameras of the unit file's [camera_source]")  # fmt: skip
    ap.add_argument("--gentl-cti", action="append",
                    help="GenTL producer (.cti) of the camera vendor, for GenICam cameras "
                    "(default: [camera_source] cti, then GENICAM_GENTL64_PATH)")  # fmt: skip
    ap.add_argument("--field-log", metavar="DIR",
                    help="write the field log of the pass into DIR (the unit file's [fieldlog] "
                    "table for GNSS and images; docs/fieldlog.md)")  # fmt: skip
    ap.add_argument("--recording", help="recording to replay (--source replay)")
    ap.add_argument("--scale", type=float, default=0.5, help="image scale of the source")
    if kinds.add_arguments is not None:
        kinds.add_arguments(ap)
    ap.add_argument("--detector", choices=kinds.detectors, default=kinds.detectors[0])
    ap.add_argument("--detection", choices=("frame-clock", "threaded"), default="frame-clock")
    ap.add_argument("--clock", choices=("frame", "monotonic"), default="frame")
    ap.add_argument("--listen", action="append", help="override: Zenoh locator to listen on")
    ap.add_argument("--connect", action="append", help="override: Zenoh locator to connect to")
    ap.add_argument("--wait-subscriber-s", type=float, default=0.0,
                    help="wait this long for a subscriber of the targets before starting")  # fmt: skip
    ap.add_argument("--log-level", default="INFO")
    args = ap.parse_args(argv)
    logging.basicConfig(
        level=args.log_level, format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    try:
        cfg = load_unit_config(args.config)
    except ConfigError as exc:
        logger.error("%s", exc)
        return 2
    if args.source == "replay" and not args.recording:
        ap.error("--source replay needs --recording PATH")
    if kinds.check_arguments is not None:
        kinds.check_arguments(ap, args)
    try:
        cfg.section("tracker", TrackerConfig)  # a bad [tracker] table: one clear message
        conf = zenoh_config(cfg.endpoints.zenoh, args.listen, args.connect)
        source, scale = kinds.open_source(args, cfg)
        detector = kinds.make_detector(args.detector, cfg)
    except (ConfigError, ValueError, OSError) as exc:  # OSError: a camera that cannot be opened
        logger.error("%s", exc)
        return 2
    field_log = gnss = None
    if args.field_log:
        from fieldlog.config import open_field_log

        try:
            field_log, gnss = open_field_log(cfg, args.field_log)
        except (ConfigError, ValueError, OSError) as exc:
            source.close()
            logger.error("%s", exc)
            return 2
        source = field_log.watch(source)
        logger.info("field log: %s", field_log.path)
    try:
        counters = main(
            cfg, source, scale, detector, conf, args.detection, args.clock,
            args.wait_subscriber_s, getattr(args, "realtime", False), observer=field_log,
        )  # fmt: skip
    finally:
        if gnss is not None:
            gnss.close()
        if field_log is not None:
            field_log.close()
    logger.info("done: %s", counters)
    return 0


if __name__ == "__main__":
    raise SystemExit(cli())
