"""The sidecar's injected clock and its observer: what a virtual-time run and a loss budget use."""

from __future__ import annotations

from typing import Any

import pytest

from sim.truth_detector import TruthDetector
from unitconfig import load_unit_config
from vision.delays import DelayInjector
from vision.sidecar import Sidecar

SCALE = 0.25


@pytest.fixture(scope="module")
def frames() -> list[Any]:
    from sim import Scenario, World

    sc = Scenario.model_validate({"seed": 5, "distance_m": 0.5, "scale": SCALE, "t0_ns": 0})
    with World(load_unit_config(), sc) as world:
        return list(world.frames())


class Recorder:
    def __init__(self) -> None:
        self.calls: list[tuple[str, int]] = []
        self.detections: list[tuple[Any, list[int | None]]] = []
        self.messages: list[Any] = []

    def on_detections(self, result: Any, object_ids: list[int | None], now_ns: int) -> None:
        self.calls.append(("detections", now_ns))
        self.detections.append((result, object_ids))

    def on_tracker_events(self, events: Any, now_ns: int) -> None:
        self.calls.append(("events", now_ns))

    def on_messages(self, msgs: list[Any], now_ns: int) -> None:
        self.calls.append(("messages", now_ns))
        self.messages += msgs


def _run(frames: list[Any], clock: Any, observer: Any = None) -> tuple[Sidecar, list[Any]]:
    cfg = load_unit_config()
    car = Sidecar(
        cfg, TruthDetector(seed=1), camera_scale=SCALE, clock=clock, first_target_id=1,
        delay=DelayInjector(0.1), observer=observer,
    )  # fmt: skip
    out = []
    for f in frames:
        out += car.process(f)
    car.close()
    return car, out


def test_injected_clock_releases_results_after_the_delay_and_stamps_now(frames) -> None:
    """A callable clock is ``now``: a result is released once it passed exposure + delay."""
    late_ns = 20_000_000  # every frame handled 20 ms after its exposure
    state = {"now": 0}

    def clock() -> int:
        return state["now"]

    rec = Recorder()
    cfg = load_unit_config()
    car = Sidecar(
        cfg, TruthDetector(seed=1), camera_scale=SCALE, clock=clock, first_target_id=1,
        delay=DelayInjector(0.1), observer=rec,
    )  # fmt: skip
    released: list[tuple[int, int]] = []  # (now, exposure of the result)
    for f in frames:
        state["now"] = f.t_exposure_ns + late_ns
        n, c = len(rec.detections), len(rec.calls)
        car.process(f)
        released += [(state["now"], r.t_exposure_ns) for r, _ in rec.detections[n:]]
        assert {now for _, now in rec.calls[c:]} == {state["now"]}  # the observer sees the clock
    car.close()
    assert released, "no detection result released"
    assert all(now >= t + 100_000_000 for now, t in released)
    assert car.now_ns() == state["now"]
    with pytest.raises(ValueError, match="clock"):
        Sidecar(cfg, TruthDetector(), clock="sundial")


@pytest.mark.slow
def test_observer_sees_every_result_event_and_message_without_changing_them(frames) -> None:
    rec = Recorder()
    _, plain = _run(frames, "frame")
    car, observed = _run(frames, "frame", rec)
    assert [m.model_dump() for m in observed] == [m.model_dump() for m in plain]
    assert len(rec.detections) == car.counters.results > 0
    # object ids as the tracker returned them, one per detection
    assert all(len(ids) == len(r.detections) for r, ids in rec.detections)
    assert [m.model_dump() for m in rec.messages] == [m.model_dump() for m in observed]
    kinds = [k for k, _ in rec.calls]
    assert kinds.count("events") == kinds.count("messages") == car.counters.frames
