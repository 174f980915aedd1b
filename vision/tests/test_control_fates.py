"""The controller and the sidecar read the gateway's fates: a refused ADD is planned again on
another lane or rank, a refused UPDATE leaves the controller with the version the PLC holds."""

from __future__ import annotations

import pytest

from gateway.messages import Action, Fate, FateMessage, TargetList
from unitconfig import load_unit_config
from vision.predictive_control import PredictiveController, Velocity, WeedState

MS = 1_000_000
S = 1_000_000_000


@pytest.fixture(scope="module")
def cfg():
    return load_unit_config()


def small(obj: int, t_ns: int, x: float, y: float = 0.0) -> WeedState:
    return WeedState(object_id=obj, t_ns=t_ns, x_mm=x, y_mm=y, area_mm2=50.0)


def test_a_busy_add_is_planned_again_on_the_other_rank(cfg) -> None:
    v = Velocity(0.2)
    pc = PredictiveController(cfg)
    # y = 10: front lane 4 (10 mm off) nearer than rear lane 3 (12.2 mm)
    [a] = pc.plan(small(1, 0, -400.0, y=10.0), v, now_ns=0)
    assert (a.action, a.list, a.lane) == (Action.ADD, TargetList.FRONT_STAMP, 4)
    pc.on_fate(a.id, a.seq, "busy", now_ns=1 * MS)
    assert pc.target_of(1) is None
    d = pc.decision_of(1)
    assert d is not None and d.kind == "no_tool" and "refused" in d.detail
    # the next re-plan: the front lane 4 at that time counts as busy: the rear rank takes it
    [b] = pc.plan(small(1, 50 * MS, -410.0, y=10.0), v, now_ns=50 * MS)
    assert (b.action, b.list, b.lane) == (Action.ADD, TargetList.REAR_STAMP, 3)
    assert b.id != a.id
    # fates of messages it no longer plans change nothing
    pc.on_fate(a.id, a.seq, "busy", now_ns=60 * MS)
    assert pc.target_of(1) == b


def test_a_refused_update_restores_the_version_the_plc_holds(cfg) -> None:
    v = Velocity(0.2)
    pc = PredictiveController(cfg)
    [a] = pc.plan(small(1, 0, -400.0, y=0.0), v, now_ns=0)
    pc.on_fate(a.id, a.seq, "accepted", now_ns=1 * MS)
    # 1 s later the weed is 30 mm further on than predicted: an UPDATE to a later fire time
    [u] = pc.plan(small(1, 1 * S, -570.0, y=0.0), v, now_ns=1 * S)
    assert (u.action, u.id) == (Action.UPDATE, a.id) and u.t_fire_ns > a.t_fire_ns
    pc.on_fate(u.id, u.seq, "busy", now_ns=1 * S + MS)
    held = pc.target_of(1)
    assert held is not None and (held.seq, held.t_fire_ns) == (a.seq, a.t_fire_ns)
    # the same estimate again: the UPDATE is sent again (the PLC still holds the old version)
    [u2] = pc.plan(small(1, 1 * S + 2 * MS, -570.4, y=0.0), v, now_ns=1 * S + 2 * MS)
    assert (u2.action, u2.id) == (Action.UPDATE, a.id) and u2.seq > u.seq


def test_the_sidecar_passes_fates_of_its_unit_to_the_controller(cfg) -> None:
    from sim.truth_detector import TruthDetector
    from vision.sidecar import Sidecar

    car = Sidecar(cfg, TruthDetector(seed=1), first_target_id=1, clock=lambda: 0)
    [a] = car.control.plan(small(1, 0, -400.0, y=10.0), Velocity(0.2), now_ns=0)
    other = FateMessage(unit="unit9", id=a.id, seq=a.seq, fate=Fate.BUSY, final=True, t_ns=0)
    car.on_fate(other)
    assert car.control.target_of(1) is not None
    mine = FateMessage(unit=cfg.unit.name, id=a.id, seq=a.seq, fate=Fate.BUSY, final=True, t_ns=0)
    car.on_fate(mine.model_dump(mode="json"))
    assert car.control.target_of(1) is None
    car.close()
