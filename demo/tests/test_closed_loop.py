"""The demo's plumbing that decides whether a PLC shot can treat anything (no processes run here)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from demo.closed_loop import FateLog, shots_after_pass
from gateway.config import actuator_timing_ms
from sim.actuators import OutputTransition, actuations
from unitconfig import load_unit_config

MS = 1_000_000


@pytest.fixture(scope="module")
def cfg():
    return load_unit_config()


def _contact_ms(cfg, on_ms: float) -> float | None:
    """How long the front bolt of lane 4 stays on the ground for one valve pulse of ``on_ms``."""
    trace = [
        OutputTransition(1_000 * MS, "CylinderValve[4]", True),
        OutputTransition(1_000 * MS + round(on_ms * MS), "CylinderValve[4]", False),
    ]

    def v2f(ts, p):
        ts = np.asarray(ts, dtype=float)
        return np.column_stack([200.0 * ts + p[0], np.full_like(ts, p[1]), np.zeros_like(ts)])

    [shot] = actuations(trace, cfg.tools, cfg.unit.lanes, v2f, lambda ts: None, 0)
    if shot.t_contact_ns is None:
        return None
    return (shot.t_release_ns - shot.t_contact_ns) / MS


def test_cylinder_valve_stays_on_until_the_bolt_has_touched(cfg) -> None:
    """The PLC's default valve-on time is the 40 ms stroke itself: on the simulated ground that
    bolt lifts the instant it arrives (the demo's stamps once treated 0 of 4 weeds). The gateway
    writes ``CylExtendMs`` = stroke + the unit's dwell, so every stamp touches for that dwell."""
    stroke = cfg.tools.front_stamp.extend_ms
    dwell = cfg.tools.front_stamp.dwell_ms
    assert dwell > 0
    assert _contact_ms(cfg, 40.0) is None  # the PLC default with the unit's 40 ms stroke
    on = actuator_timing_ms(cfg.tools)["CylExtendMs"]
    assert on == [math.ceil(stroke + dwell), math.ceil(cfg.tools.rear_stamp.extend_ms + dwell)]
    assert _contact_ms(cfg, on[0]) == pytest.approx(on[0] - stroke)


def test_fate_log_keeps_the_deciding_fate() -> None:
    f = FateLog()
    f.add(1, "accepted")
    f.add(1, "duplicate")
    f.add(2, "duplicate")
    f.add(1, "fired")
    assert f.summary() == {"fired": 1, "duplicate": 1}


def test_prerendered_pass_replays_the_frames_with_stamps_from_the_start_time(cfg) -> None:
    from demo.closed_loop import PassFrames
    from sim import Scenario, World

    sc = Scenario.model_validate({"seed": 3, "duration_s": 0.2, "scale": 0.25, "t0_ns": 0})
    live = list(World(cfg, sc).frames())
    pre = PassFrames.render(World(cfg, sc))
    assert len(pre) == len(live) > 0
    t0 = 5_000_000_000
    replay = list(pre.starting_at(t0).frames())
    assert [(f.camera_id, f.frame_id) for f in replay] == [(f.camera_id, f.frame_id) for f in live]
    assert [f.t_exposure_ns - t0 for f in replay] == [f.t_exposure_ns for f in live]
    assert all(np.array_equal(a.image, b.image) for a, b in zip(replay, live, strict=True))
    # the truth the detector may read is kept, the label image (memory) is not
    assert [p.plant_id for p in replay[0].truth.plants] == [
        p.plant_id for p in live[0].truth.plants
    ]
    assert replay[0].truth.label.size == 1
    assert list(pre.frames())[0].t_exposure_ns == live[0].t_exposure_ns  # the original untouched


def test_shots_after_the_pass_are_counted(cfg) -> None:
    trace = [
        OutputTransition(t * MS, "NozzleValve[2]", on)
        for t, on in ((1_000, True), (1_030, False), (16_000, True), (16_030, False))
    ]

    def v2f(ts, p):
        ts = np.asarray(ts, dtype=float)
        return np.column_stack([200.0 * ts + p[0], np.full_like(ts, p[1]), np.zeros_like(ts)])

    shots = actuations(trace, cfg.tools, cfg.unit.lanes, v2f, lambda ts: np.zeros((len(ts), 2)), 0)
    assert len(shots) == 2
    assert shots_after_pass(shots, t0_ns=0, end_s=15.0) == 1
