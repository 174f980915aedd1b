"""PassTrace: the sidecar's observer for the loss budget (records, controller queries, JSON)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import pytest

from sim.truth_detector import TruthDetector
from unitconfig import load_unit_config
from vision.delays import DelayInjector
from vision.detection import Detection, FrameDetections
from vision.sidecar import Sidecar
from vision.trace import Observers, PassTrace
from vision.tracker.tracker import TrackerEvents

pytestmark = pytest.mark.slow

SCALE = 0.25


def _det(u: float, v: float, label: str = "weed", frame_id: int = 7) -> Detection:
    return Detection((u, v), (int(u) - 3, int(v) - 3, 6, 6), 30, label, 0.9, 1_000, frame_id)


def _result(dets: list[Detection], camera_id: int = 1, frame_id: int = 7) -> FrameDetections:
    return FrameDetections(camera_id, frame_id, 1_000, tuple(dets), (320, 240))


@dataclass
class _Decision:
    kind: str
    t_ns: int
    target_id: int | None = None
    crop_distance_mm: float | None = None
    detail: str = ""


class _Controller:
    """The controller's public queries, by hand."""

    def __init__(self) -> None:
        self.decisions: dict[int, _Decision] = {}
        self.targets: dict[int, Any] = {}
        self.front = SimpleNamespace(delay_ns=48_000_000)
        self.rear = SimpleNamespace(delay_ns=48_000_000)
        self.spray = SimpleNamespace(delay_ns=25_000_000)

    def decision_of(self, oid: int) -> _Decision | None:
        return self.decisions.get(oid)

    def target_of(self, oid: int) -> Any:
        return self.targets.get(oid)


def _msg(tid: int, action: str = "add", seq: int = 1) -> Any:
    from gateway.messages import Action, TargetList, TargetMessage

    return TargetMessage(id=tid, unit="u", list=TargetList.FRONT_STAMP, lane=3, t_fire_ns=5_000,
                         duration_ms=0, action=Action(action), y_mm=12.5, seq=seq)  # fmt: skip


def test_detections_with_their_objects_and_rejected_results() -> None:
    t = PassTrace()
    t.on_detections(_result([_det(10, 20), _det(50, 60, "crop")]), [4, None], 2_000)
    t.on_detections(_result([_det(10, 20)], frame_id=8), [], 3_000)  # whole result rejected
    t.on_detections(_result([_det(1, 2)], camera_id=2), [9], 3_000)  # not the detection camera
    assert [(d.frame_id, d.label, d.object_id) for d in t.detections] == [
        (7, "weed", 4),
        (7, "crop", None),
        (8, "weed", None),
    ]
    assert t.detections[0].centroid_px == (10.0, 20.0)
    assert t.frame_times == {7: 1_000, 8: 1_000}


def test_frame_truth_of_camera_1_only() -> None:
    plant = SimpleNamespace(plant_id=5, cls="weed", centroid_px=(1.5, 2.5), box_px=(0, 0, 4, 5),
                            visible=0.8)  # fmt: skip
    f1 = SimpleNamespace(camera_id=1, frame_id=3, t_exposure_ns=99,
                         truth=SimpleNamespace(plants=(plant,)))  # fmt: skip
    f2 = SimpleNamespace(camera_id=2, frame_id=3, t_exposure_ns=99,
                         truth=SimpleNamespace(plants=(plant,)))  # fmt: skip
    t = PassTrace()
    src = SimpleNamespace(frames=lambda: iter([f1, f2]), close=lambda: None)
    assert list(t.watch(src).frames()) == [f1, f2]
    assert t.truth[3][0].plant_id == 5 and t.truth[3][0].box_px == (0, 0, 4, 5)
    assert len(t.truth) == 1 and t.frame_times == {3: 99}


def test_decisions_and_targets_from_the_controller() -> None:
    c = _Controller()
    t = PassTrace(c)
    assert t.delays_ns == {"front_stamp": 48_000_000, "rear_stamp": 48_000_000,
                           "spray": 25_000_000}  # fmt: skip
    t.on_tracker_events(TrackerEvents(weeds=[1, 2]), 100)
    c.decisions[1] = _Decision("planned", 100, target_id=11)
    c.decisions[2] = _Decision("withheld_crop", 100, crop_distance_mm=7.5, detail="crop")
    c.targets[1] = _msg(11)
    t.on_messages([_msg(11)], 100)
    t.on_messages([], 150)  # nothing changed: no new decision records
    assert t.messages[0].object_id == 1 and t.target_object == {11: 1}
    assert [d.kind for d in t.decisions[1]] == ["planned"]
    assert t.last_decision(2).crop_distance_mm == 7.5
    # the object is dropped and forgotten by the controller in the same step: its last
    # decision was read from the events hook, before the sidecar told the controller
    c.decisions[1] = _Decision("cancelled_crop", 200, target_id=11, crop_distance_mm=4.0)
    t.on_tracker_events(TrackerEvents(dropped=[1]), 200)
    del c.decisions[1]
    t.on_messages([_msg(11, "cancel", seq=2)], 200)
    assert [d.kind for d in t.decisions[1]] == ["planned", "cancelled_crop"]
    assert t.targets_of(1) == [11]
    assert t.last_message(11).action == "cancel"
    assert t.dropped == {1: 200}


def test_target_found_by_target_of_when_decisions_say_nothing() -> None:
    c = _Controller()
    t = PassTrace(c)
    t.on_tracker_events(TrackerEvents(weeds=[3]), 10)
    c.targets[3] = _msg(21)
    t.on_messages([_msg(21)], 10)
    assert t.messages[0].object_id == 3


def test_without_controller_messages_have_no_object() -> None:
    t = PassTrace()
    t.on_tracker_events(TrackerEvents(weeds=[3], crops=[4]), 10)
    t.on_messages([_msg(21)], 10)
    assert t.messages[0].object_id is None and t.crops == {4: 10}


@pytest.fixture(scope="module")
def traced_run() -> tuple[Sidecar, PassTrace, list[Any]]:
    from sim import Scenario, World

    cfg = load_unit_config()
    sc = Scenario.model_validate(
        {"seed": 5, "distance_m": 1.3, "scale": SCALE, "weed_density_per_m2": 30.0,
         "speed": {"kind": "constant", "speed_mps": 0.4}}
    )  # fmt: skip
    trace = PassTrace()
    car = Sidecar(cfg, TruthDetector(seed=1), camera_scale=SCALE, first_target_id=1,
                  delay=DelayInjector(0.1), observer=trace)  # fmt: skip
    trace.bind(car)
    msgs: list[Any] = []
    with World(cfg, sc) as world:
        for f in trace.watch(world).frames():
            msgs += car.process(f)
    car.close()
    return car, trace, msgs


def test_trace_of_a_sidecar_pass(traced_run) -> None:
    car, trace, msgs = traced_run
    assert len(trace.detections) == car.tracker.counters.detections > 0
    assert trace.truth and set(trace.frame_times) >= {d.frame_id for d in trace.detections}
    assert trace.weeds and len(trace.messages) == len(msgs)
    created = {d.object_id for d in trace.detections if d.object_id is not None}
    assert set(trace.weeds) | set(trace.crops) <= created
    # every target is tied to the object it was planned for
    adds = [m for m in trace.messages if m.action == "add"]
    assert adds and all(m.object_id in trace.weeds for m in adds)
    if hasattr(car.control, "decision_of"):
        assert set(trace.decisions) <= set(trace.weeds)
        assert any(d.kind == "planned" for h in trace.decisions.values() for d in h)
    assert trace.delays_ns.keys() == {"front_stamp", "rear_stamp", "spray"}


def test_trace_json_round_trip(traced_run, tmp_path) -> None:
    _, trace, _ = traced_run
    path = trace.save(tmp_path / "trace.json")
    again = PassTrace.load(path)
    assert again.to_dict() == trace.to_dict()
    assert again.detections == trace.detections and again.messages == trace.messages
    assert json.loads(path.read_text())["detection_camera_id"] == 1
    assert again.summary() == trace.summary()


def test_observers_forward_to_each() -> None:
    class Count:
        def __init__(self) -> None:
            self.n = 0

        def on_messages(self, msgs: Any, now_ns: int) -> None:
            self.n += len(msgs)

    t, c = PassTrace(), Count()
    both = Observers(t, None, c)
    both.on_detections(_result([_det(1, 2)]), [3], 5)
    both.on_tracker_events(TrackerEvents(weeds=[3]), 5)
    both.on_messages([_msg(4)], 6)
    assert c.n == 1 and len(t.messages) == 1 and t.weeds == {3: 5} and len(t.detections) == 1
