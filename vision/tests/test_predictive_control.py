"""Predictive control (Eq. 8) against cases computed by hand on the default unit, and against a
constant-rate turn integrated in the simulator's frame convention.

Default unit: front rank x = -1000 mm, rear -1050, nozzles -1150; stamp delay = valve latency 8 ms +
extend 40 ms = 48 ms; spray delay = open 5 ms + travel 20 ms = 25 ms, 30 ms default spray; lanes
y = 177.78 - 44.44 l (front and spray), rear 155.56 - 44.44 l; spray from 300 mm^2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from gateway.messages import Action, TargetList, decode_target, encode
from unitconfig import load_unit_config
from vision.predictive_control import (
    ControlDecision,
    CropZone,
    PredictiveController,
    Velocity,
    WeedState,
    ground_point_after,
    time_to_tool_ms,
)
from vision.tracker.config import ControlSection
from vision.tracker.motion import to_vehicle

#: The crop rule with a flat margin of 10 mm (the unit file's grows with the travel left).
FLAT_10 = ControlSection(crop_margin_mm=10.0, crop_margin_per_m_mm=0.0)

MS = 1_000_000
S = 1_000_000_000


@pytest.fixture(scope="module")
def cfg():
    return load_unit_config()


def small(obj: int, t_ns: int, x: float, y: float = 0.0) -> WeedState:
    return WeedState(object_id=obj, t_ns=t_ns, x_mm=x, y_mm=y, area_mm2=50.0)


def test_stamp_front_rank_hand_computed(cfg) -> None:
    pc = PredictiveController(cfg, first_target_id=100)
    # 600 mm to the front rank at 0.2 m/s = 3000 ms; minus 48 ms of delay.
    [m] = pc.plan(small(1, 1 * S, -400.0), Velocity(0.2), now_ns=1 * S)
    assert m.action == Action.ADD and m.list == TargetList.FRONT_STAMP
    assert m.id == 100 and m.lane == 4 and m.unit == "unit1"
    assert m.t_fire_ns == 1 * S + 3000 * MS - 48 * MS
    assert decode_target(encode(m)) == m  # validates against the gateway's schema


def test_lane_from_lateral_position_and_drift(cfg) -> None:
    pc = PredictiveController(cfg)
    # y = 120 mm: front (177.78 - 120) / 44.44 = 1.3 -> lane 1 at 133.3 (13.3 mm off); rear
    # (155.56 - 120) / 44.44 = 0.8 -> lane 1 at 111.1 (8.9 mm off): the rear rank is nearer
    [m] = pc.plan(small(1, 0, -400.0, y=120.0), Velocity(0.2), now_ns=0)
    assert (m.list, m.lane) == (TargetList.REAR_STAMP, 1)
    # y = 130 mm: front lane 1 (3.3 mm off) beats rear lane 1 (18.9 mm off)
    [f] = pc.plan(small(2, 0, -300.0, y=130.0), Velocity(0.2), now_ns=0)
    assert (f.list, f.lane) == (TargetList.FRONT_STAMP, 1)
    # Same weed, vehicle drifting left at 0.02 m/s: in the 3 s to the front rank the weed moves
    # 60 mm to the right, y = 60 -> front (177.78 - 60) / 44.44 = 2.65 -> lane 3 (15.5 mm off);
    # in the 3.25 s to the rear rank 65 mm, y = 55 -> (155.56 - 55) / 44.44 = 2.26 -> lane 2
    # (11.7 mm off): rear
    pc2 = PredictiveController(cfg)
    [m2] = pc2.plan(small(1, 0, -400.0, y=120.0), Velocity(0.2, 0.02), now_ns=0)
    assert (m2.list, m2.lane) == (TargetList.REAR_STAMP, 2)
    assert m2.y_mm == pytest.approx(55.0)


def test_rear_rank_when_front_cylinder_busy(cfg) -> None:
    pc = PredictiveController(cfg)
    # y = 10 mm: front lane 4 (y = 0) is 10 mm off, rear lane 3 (y = 22.2) 12.2 mm: both within
    # the reach of bolt radius 5 + reach margin 10 = 15 mm
    [a] = pc.plan(small(1, 0, -400.0, y=10.0), Velocity(0.2), now_ns=0)
    # 5 mm behind: fires 25 ms later, but the front cylinder is busy 8+40+40 = 88 ms.
    [b] = pc.plan(small(2, 0, -405.0, y=10.0), Velocity(0.2), now_ns=0)
    assert a.list == TargetList.FRONT_STAMP and a.lane == 4
    assert b.list == TargetList.REAR_STAMP
    # rear: 645 mm / 0.2 = 3225 ms - 48 ms; y = 10 -> (155.56 - 10) / 44.44 = 3.275 -> lane 3
    assert b.t_fire_ns == 3225 * MS - 48 * MS
    assert b.lane == 3
    # 30 mm behind (150 ms later): the front cylinder is free again.
    [c] = pc.plan(small(3, 0, -430.0, y=10.0), Velocity(0.2), now_ns=0)
    assert c.list == TargetList.FRONT_STAMP
    # A weed in another lane at the same time also uses the front rank.
    [d] = pc.plan(small(4, 0, -400.0, y=100.0), Velocity(0.2), now_ns=0)
    assert d.list == TargetList.FRONT_STAMP and d.lane != a.lane
    # Both ranks busy: no target, counted.
    [e] = pc.plan(small(5, 0, -406.0, y=10.0), Velocity(0.2), now_ns=0) or [None]
    assert e is None and pc.counters.busy == 1
    assert pc.decision_of(5) == ControlDecision(
        "no_tool", 0, detail="both cylinder ranks busy at that time"
    )


def test_no_tool_free_when_the_only_free_lane_cannot_reach_the_weed(cfg) -> None:
    """The front cylinder of lane 4 (y = 0) is busy; a weed at y = 0 just behind the first is
    22.2 mm from the nearest rear lane (y = -22.2 or 22.2): beyond the bolt radius 5 + reach
    margin 10 mm, so it is not fired at (a shot beside the weed) but decided ``no_tool``."""
    pc = PredictiveController(cfg)
    [a] = pc.plan(small(1, 0, -400.0), Velocity(0.2), now_ns=0)
    assert a.list == TargetList.FRONT_STAMP and a.lane == 4
    assert pc.plan(small(2, 0, -405.0), Velocity(0.2), now_ns=0) == []
    d = pc.decision_of(2)
    assert d is not None and d.kind == "no_tool" and d.target_id is None
    assert "no tool free" in d.detail and "22.2 mm" in d.detail and "reach 15.0 mm" in d.detail
    assert pc.counters.out_of_reach == 1 and pc.counters.busy == 0
    # the reach margin is a [tracker.control] key: 20 mm lets the rear rank take it again
    wide = PredictiveController(cfg, ControlSection(reach_margin_mm=20.0))
    wide.plan(small(1, 0, -400.0), Velocity(0.2), now_ns=0)
    [b] = wide.plan(small(2, 0, -405.0), Velocity(0.2), now_ns=0)
    assert b.list == TargetList.REAR_STAMP
    # a published rear target whose re-plan finds its weed out of reach is cancelled, not fired
    # beside it: weed 3 at y = 12 (rear lane 3 at 22.2 is 10.2 mm off) while the front lane 4
    # is busy with weed 1; it then drifts to y = 2 (rear 20.2 mm off, front still busy)
    [r] = pc.plan(small(3, 0, -405.0, y=12.0), Velocity(0.2), now_ns=0)
    assert r.list == TargetList.REAR_STAMP
    [x] = pc.plan(small(3, 1 * S, -605.0, y=2.0), Velocity(0.2), now_ns=1 * S)
    assert x.action == Action.CANCEL and x.id == r.id
    assert pc.decision_of(3).kind == "cancelled_no_tool"  # type: ignore[union-attr]


def test_spray_large_weed_centred_over_its_length(cfg) -> None:
    pc = PredictiveController(cfg)
    w = WeedState(object_id=1, t_ns=0, x_mm=-400.0, y_mm=0.0, area_mm2=400.0, length_mm=20.0)
    [m] = pc.plan(w, Velocity(0.2), now_ns=0)
    # 750 mm / 0.2 = 3750 ms; delay 25 ms; a 20 mm weed fits in the 30 mm spot: 30 ms, centred.
    assert m.list == TargetList.SPRAY and m.lane == 4
    assert m.duration_ms == 30
    assert m.t_fire_ns == 3750 * MS - 25 * MS - 15 * MS
    # A 70 mm weed: 30 ms + (70 - 30) mm / 0.2 m/s = 230 ms.
    long = WeedState(object_id=2, t_ns=0, x_mm=-500.0, y_mm=0.0, area_mm2=900.0, length_mm=70.0)
    [n] = pc.plan(long, Velocity(0.2), now_ns=0)
    assert n.duration_ms == 230
    assert n.t_fire_ns == 3250 * MS - 25 * MS - 115 * MS
    # A 120 mm grass blade: 30 + 90 / 0.2 = 480 ms would be INVALID at the PLC (SprayMaxMs
    # 250 ms; the demo lost 5 of its 14 sprays so): capped at 250 ms, still centred on the weed.
    blade = WeedState(object_id=3, t_ns=0, x_mm=-300.0, y_mm=0.0, area_mm2=900.0, length_mm=120.0)
    [b] = pc.plan(blade, Velocity(0.2), now_ns=0)
    assert b.duration_ms == 250
    assert b.t_fire_ns == 4250 * MS - 25 * MS - 125 * MS


def test_update_when_speed_changes_and_not_for_small_moves(cfg) -> None:
    pc = PredictiveController(cfg)
    [a] = pc.plan(small(1, 0, -400.0), Velocity(0.2), now_ns=0)
    # 1 s later the weed is at -600 (as predicted) but the vehicle now goes 0.25 m/s:
    # 400 mm / 0.25 = 1600 ms -> fire at 1 s + 1.6 s - 48 ms.
    [u] = pc.plan(small(1, 1 * S, -600.0), Velocity(0.25), now_ns=1 * S)
    assert u.action == Action.UPDATE and u.id == a.id and u.seq > a.seq
    assert u.t_fire_ns == 1 * S + 1600 * MS - 48 * MS
    # A 1 mm change of the position (below the 2 mm threshold): nothing to publish.
    assert pc.plan(small(1, 2 * S, -850.0 + 1.0), Velocity(0.25), now_ns=2 * S) == []
    # 3 mm: UPDATE.
    [u2] = pc.plan(small(1, 2 * S, -850.0 + 3.0), Velocity(0.25), now_ns=2 * S)
    assert u2.action == Action.UPDATE
    assert u2.t_fire_ns == 2 * S + round((153.0 / 0.25) * MS) - 48 * MS


def test_freeze_late_standstill(cfg) -> None:
    ctl = ControlSection(freeze_before_fire_ms=100.0, min_lead_ms=20.0)
    pc = PredictiveController(cfg, control=ctl)
    [a] = pc.plan(small(1, 0, -400.0), Velocity(0.2), now_ns=0)
    # 60 ms before the fire time: frozen, even though the speed doubled.
    now = a.t_fire_ns - 60 * MS
    assert pc.plan(small(1, now, -990.0), Velocity(0.4), now_ns=now) == []
    # A weed 4 mm before the front rank at 0.2 m/s: 20 ms - 48 ms < 20 ms lead: late, and the
    # rear rank (54 mm: 270 - 48 = 222 ms) is not tried because the front was free: counted late.
    assert pc.plan(small(2, 0, -996.0, y=100.0), Velocity(0.2), now_ns=0) == []
    assert pc.counters.late == 1
    assert pc.plan(small(3, 0, -500.0), Velocity(0.0), now_ns=0) == []
    assert pc.counters.standstill == 1


def test_cancel_on_drop_and_expiry(cfg) -> None:
    pc = PredictiveController(cfg)
    [a] = pc.plan(small(1, 0, -400.0), Velocity(0.2), now_ns=0)
    [c] = pc.drop(1, now_ns=1 * S)
    assert c.action == Action.CANCEL and c.id == a.id and c.seq > a.seq
    assert pc.drop(1, now_ns=1 * S) == []
    # After a target fired and its cylinder is free, the object is done and never re-planned.
    [b] = pc.plan(small(2, 0, -400.0), Velocity(0.2), now_ns=0)
    assert pc.expire(b.t_fire_ns + 100 * MS) == [2]
    assert pc.is_done(2)
    assert pc.plan(small(2, b.t_fire_ns + 100 * MS, -1100.0), Velocity(0.2), 0) == []
    assert pc.drop(2, now_ns=b.t_fire_ns + 200 * MS) == []
    # ids are never reused
    [d] = pc.plan(small(3, 0, -400.0), Velocity(0.2), now_ns=0)
    assert d.id > b.id > a.id


def test_delay_override(cfg) -> None:
    pc = PredictiveController(cfg, control=ControlSection(delay_front_ms=0.0))
    [m] = pc.plan(small(1, 0, -400.0), Velocity(0.2), now_ns=0)
    assert m.t_fire_ns == 3000 * MS


def test_eager_checks(cfg) -> None:
    with pytest.raises(ValueError, match="first_target_id"):
        PredictiveController(cfg, first_target_id=0)
    with pytest.raises(ValueError, match="control"):
        PredictiveController(cfg, control={"min_lead_ms": 1})  # type: ignore[arg-type]


def test_standstill_withdraws_and_moving_again_replans(cfg) -> None:
    pc = PredictiveController(cfg)
    [a] = pc.plan(small(1, 0, -400.0), Velocity(0.2), now_ns=0)
    # the vehicle stops 1 s later (the weed at -600): the target would fire on a stopped unit
    [c] = pc.plan(small(1, 1 * S, -600.0), Velocity(0.0), now_ns=1 * S)
    assert c.action == Action.CANCEL and c.id == a.id
    assert pc.plan(small(1, 2 * S, -600.0), Velocity(0.0), now_ns=2 * S) == []
    # moving again at 0.1 m/s: a new target (ids are never reused), 400 mm / 0.1 = 4 s - 48 ms
    [b] = pc.plan(small(1, 3 * S, -600.0), Velocity(0.1), now_ns=3 * S)
    assert b.action == Action.ADD and b.id > a.id
    assert b.t_fire_ns == 3 * S + 4000 * MS - 48 * MS
    # a target that has already fired is not cancelled by a stop
    [d] = pc.plan(small(2, 0, -1000.0 + 20.0), Velocity(0.2), now_ns=0)  # fires at 100 - 48 ms
    assert pc.plan(small(2, d.t_fire_ns + MS, -995.0), Velocity(0.0), d.t_fire_ns + MS) == []


def test_crop_protection_is_about_the_crop_centre(cfg) -> None:
    """A shot is withheld when its footprint would come within crop_heart_radius_mm (10) +
    crop_margin_mm (10 here, flat: no growth with the travel left) of a crop's centre; the
    crop's leaves (radius_mm) do not matter (the leaf radius withheld weeds a median 70 mm from
    any crop centre)."""
    pc = PredictiveController(cfg, control=FLAT_10)
    assert pc.crop_keepout_mm == 20.0
    # a small weed 30 mm beside a crop whose leaves (40 mm) cover it: the bolt (lane 4 at
    # y = 0.02, radius 5) stays 25 mm from the centre: stamped
    crop = CropZone(x_mm=-400.0, y_mm=30.0, radius_mm=40.0)
    [m] = pc.plan(small(1, 0, -400.0, y=0.0), Velocity(0.2), now_ns=0, crops=[crop])
    assert (m.list, m.lane) == (TargetList.FRONT_STAMP, 4)
    assert pc.decision_of(1) == ControlDecision("planned", 0, m.id, detail="front_stamp")
    # a large weed there: the 30 mm spot would reach 15 mm from the centre: stamped instead
    big = WeedState(object_id=2, t_ns=0, x_mm=-500.0, y_mm=0.0, area_mm2=400.0, length_mm=20.0)
    crop2 = CropZone(x_mm=-500.0, y_mm=30.0, radius_mm=40.0)
    [b] = pc.plan(big, Velocity(0.2), now_ns=0, crops=[crop2])
    assert b.list == TargetList.FRONT_STAMP and pc.counters.sprays_stamped == 1
    # 40 mm from the centre the spot's edge is 25 mm away: sprayed
    big3 = WeedState(object_id=3, t_ns=0, x_mm=-600.0, y_mm=0.0, area_mm2=400.0, length_mm=20.0)
    [s3] = pc.plan(big3, Velocity(0.2), now_ns=0, crops=[CropZone(-600.0, 40.0, 60.0)])
    assert s3.list == TargetList.SPRAY
    # a weed 12 mm behind a crop's centre, midway between a front and a rear lane (11.1 mm from
    # each): both bolts would come within 10 mm of the centre: withheld, and said why
    under = small(4, 0, -700.0, y=-11.1)
    crop4 = CropZone(x_mm=-688.0, y_mm=-11.1, radius_mm=5.0)
    assert pc.plan(under, Velocity(0.2), now_ns=0, crops=[crop4]) == []
    assert pc.plan(under, Velocity(0.2), now_ns=0, crops=[crop4]) == []
    assert pc.counters.protected == 1  # counted once per weed
    d = pc.decision_of(4)
    assert d is not None and d.kind == "withheld_crop" and d.target_id is None
    assert d.crop_distance_mm == pytest.approx(12.0)
    # a crop decided later, next to a published spray target: no tool is left (the bolts are
    # within reach too): the target is cancelled
    far = WeedState(object_id=5, t_ns=0, x_mm=-800.0, y_mm=-100.0, area_mm2=400.0)
    [f] = pc.plan(far, Velocity(0.2), now_ns=0)
    assert f.list == TargetList.SPRAY
    [c] = pc.plan(far, Velocity(0.2), now_ns=0, crops=[CropZone(-800.0, -108.0, 20.0)])
    assert c.action == Action.CANCEL and c.id == f.id
    d5 = pc.decision_of(5)
    assert d5 is not None and (d5.kind, d5.target_id) == ("cancelled_crop", f.id)
    assert d5.crop_distance_mm == pytest.approx(8.0)


def test_crop_heart_radius_and_margin_come_from_the_unit_file(cfg) -> None:
    tc = cfg.tool_choice.model_copy(update={"crop_heart_radius_mm": 25.0})
    wide = cfg.model_copy(update={"tool_choice": tc})
    pc = PredictiveController(
        wide, control=ControlSection(crop_margin_mm=2.0, crop_margin_per_m_mm=0.0)
    )
    assert pc.crop_keepout_mm == 27.0
    # a weed midway between a front and a rear lane (11.1 mm from each), a crop centre 28 mm
    # ahead of it: either bolt (dragged 2 mm forward while down) would come 28.3 - 5 = 23.3 mm
    # from the centre: planned with 10 + 10 mm, withheld with 25 + 2 mm
    weed = small(1, 0, -400.0, y=-11.1)
    crop = CropZone(x_mm=-372.0, y_mm=-11.1)
    [m] = PredictiveController(cfg, control=FLAT_10).plan(
        weed, Velocity(0.2), now_ns=0, crops=[crop]
    )
    assert m.action == Action.ADD
    assert pc.plan(weed, Velocity(0.2), now_ns=0, crops=[crop]) == []
    assert pc.decision_of(1).kind == "withheld_crop"  # type: ignore[union-attr]
    with pytest.raises(ValidationError):
        ControlSection(crop_margin_mm="10")  # type: ignore[arg-type]


def test_a_published_target_whose_replan_finds_no_tool_is_cancelled(cfg) -> None:
    """A re-plan that finds both ranks busy used to keep the published target on its old plan
    (it fired seconds later, 26-51 mm off); now it is cancelled."""
    pc = PredictiveController(cfg)
    [a] = pc.plan(small(1, 0, -400.0, y=0.0), Velocity(0.2), now_ns=0)  # front 4, 2952 ms
    [c] = pc.plan(small(2, 0, -370.0, y=0.0), Velocity(0.2), now_ns=0)  # front 4, 3102 ms
    # rear lane 4 (y = -22.2): (1050 - 370) / 0.2 - 48 = 3352 ms
    [b] = pc.plan(small(3, 0, -370.0, y=-22.2), Velocity(0.2), now_ns=0)
    assert (a.list, c.list, b.list) == (TargetList.FRONT_STAMP,) * 2 + (TargetList.REAR_STAMP,)
    assert (c.t_fire_ns, b.t_fire_ns) == (3102 * MS, 3352 * MS)
    # 1 s later weed 1 is 30 mm short of its prediction: front 1000 + 430 / 0.2 - 48 = 3102 ms
    # (weed 2's cylinder), rear 1000 + 480 / 0.2 - 48 = 3352 ms (weed 3's): no tool is left
    [x] = pc.plan(small(1, 1 * S, -570.0, y=0.0), Velocity(0.2), now_ns=1 * S)
    assert (x.action, x.id) == (Action.CANCEL, a.id)
    d = pc.decision_of(1)
    assert d is not None and (d.kind, d.target_id) == ("cancelled_no_tool", a.id)
    assert "busy" in d.detail
    assert pc.target_of(1) is None and pc.counters.busy == 1
    # a stamp a crop comes near is cancelled as well
    [e] = pc.plan(small(4, 0, -300.0, y=100.0), Velocity(0.2), now_ns=0)
    [y] = pc.plan(small(4, 0, -300.0, y=100.0), Velocity(0.2), 0, crops=[CropZone(-300.0, 95.0)])
    assert (y.action, y.id) == (Action.CANCEL, e.id)
    assert pc.decision_of(4).kind == "cancelled_crop"  # type: ignore[union-attr]


def test_rank_is_chosen_again_on_every_replan(cfg) -> None:
    """The first estimate favours the front rank, later ones the rear rank: the target ends on
    the rear rank (the old 6 mm hysteresis kept the front lane 13.5 mm off the weed, though the
    rear lane was 8.7 mm off); a 1.8 mm difference does not switch back (no flapping)."""
    pc = PredictiveController(cfg)
    [a] = pc.plan(small(1, 0, -400.0, y=0.0), Velocity(0.2), now_ns=0)
    assert (a.list, a.lane) == (TargetList.FRONT_STAMP, 4)
    # y = -8: front lane 4 (8 mm) still nearer than rear lane 4 (-22.2: 14.2 mm)
    msgs = pc.plan(small(1, 1 * S, -600.0, y=-8.0), Velocity(0.2), now_ns=1 * S)
    assert all(m.list == TargetList.FRONT_STAMP for m in msgs)
    # y = -13.5: rear lane 4 is 8.7 mm off, front lane 4 13.5 mm: moved to the rear rank
    cancel, add = pc.plan(small(1, 2 * S, -800.0, y=-13.5), Velocity(0.2), now_ns=2 * S)
    assert (cancel.action, cancel.id) == (Action.CANCEL, a.id)
    assert (add.action, add.list, add.lane) == (Action.ADD, TargetList.REAR_STAMP, 4)
    # y = -12: front 12 mm, rear 10.2 mm: within the hysteresis, stays on the rear rank
    msgs = pc.plan(small(1, 2500 * MS, -900.0, y=-12.0), Velocity(0.2), now_ns=2500 * MS)
    assert all(m.list == TargetList.REAR_STAMP for m in msgs)
    assert pc.target_of(1).list == TargetList.REAR_STAMP  # type: ignore[union-attr]
    assert pc.counters.rank_switches == 1
    assert pc.decision_of(1).target_id == add.id  # type: ignore[union-attr]


def _turn_truth(x0: float, y0: float, v: Velocity, x_tool: float) -> tuple[float, float]:
    """Time (ms) and vehicle-frame y at which a ground point first seen at (x0, y0) is under
    ``x_tool``, by integrating the vehicle's pose in the world (1 ms midpoint steps, the
    simulator's convention: field = R(yaw) vehicle + position) and bisecting."""
    from sim.machine import VehiclePose

    def vehicle_xy(t_ms: float) -> tuple[float, float]:
        n = max(1, math.ceil(abs(t_ms)))
        h = t_ms / n
        px = py = yaw = 0.0
        for _ in range(n):
            mid = yaw + 0.5 * h * v.yaw_rate_rad_s / 1000.0
            px += h * (math.cos(mid) * v.vx_mps - math.sin(mid) * v.vy_mps)
            py += h * (math.sin(mid) * v.vx_mps + math.cos(mid) * v.vy_mps)
            yaw += h * v.yaw_rate_rad_s / 1000.0
        pose = VehiclePose(t_ms / 1000, px, py, 0.0, 0.0, 0.0, math.degrees(yaw), v.vx_mps)
        p = pose.rotation.T @ (np.array([x0, y0, 0.0]) - pose.translation)  # field -> vehicle
        # the tracker's to_vehicle agrees with the simulator's frame
        assert to_vehicle((px, py, yaw), x0, y0) == pytest.approx((p[0], p[1]), abs=1e-9)
        return float(p[0]), float(p[1])

    lo, hi = 0.0, 2 * (x0 - x_tool) / v.vx_mps
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if vehicle_xy(mid)[0] > x_tool else (lo, mid)
    return 0.5 * (lo + hi), vehicle_xy(0.5 * (lo + hi))[1]


@pytest.mark.parametrize("yaw_rate", [0.05, -0.03])
def test_eq8_with_yaw_hits_a_constant_rate_turn(cfg, yaw_rate: float) -> None:
    """Full Eq. 8: under a constant yaw rate the ground swings sideways at the tools (they are
    1 m behind the origin: 50 mm/s at 50 mrad/s); the predicted lateral hit must match the true
    one (computed in the simulator's frame convention) within ~1 mm, where the planar formula
    is off by tens of mm."""
    v = Velocity(0.25, 0.004, yaw_rate)
    w = small(1, 0, -150.0, y=30.0)
    pc = PredictiveController(cfg, ControlSection(yaw_horizon_mm=None))  # the exact turn
    [m] = pc.plan(w, v, now_ns=0)
    t_true, y_true = _turn_truth(w.x_mm, w.y_mm, v, m.x_mm)
    t_hit_ms = (m.t_fire_ns + 48 * MS) / MS
    assert t_hit_ms == pytest.approx(t_true, abs=0.1)
    assert m.y_mm == pytest.approx(y_true, abs=1.0)
    # the planar formula (no yaw rate) is far off: what the controller did before
    [p] = PredictiveController(cfg).plan(w, Velocity(v.vx_mps, v.vy_mps), now_ns=0)
    assert abs(p.y_mm - y_true) > 40.0
    # the closed form is exact: the hit time solves x(t) = x_tool
    dt = time_to_tool_ms(w.x_mm, w.y_mm, v, m.x_mm)
    assert dt is not None
    assert ground_point_after(w.x_mm, w.y_mm, v, dt)[0] == pytest.approx(m.x_mm, abs=1e-6)


def test_ground_motion_reduces_to_the_planar_formula_without_yaw() -> None:
    v = Velocity(0.2, 0.02)
    assert ground_point_after(-400.0, 120.0, v, 3000.0) == pytest.approx((-1000.0, 60.0))
    assert time_to_tool_ms(-400.0, 120.0, v, -1000.0) == 3000.0
    # tiny yaw rates use the series: continuous with the planar case
    tiny = Velocity(0.2, 0.02, 1e-9)
    assert ground_point_after(-400.0, 120.0, tiny, 3000.0) == pytest.approx((-1000.0, 60.0))
    # a point on the turn's centre never moves; one the ground never brings to the tool
    turn = Velocity(0.2, 0.0, 0.5)  # centre (0, 400 mm)
    assert ground_point_after(0.0, 400.0, turn, 1234.0) == pytest.approx((0.0, 400.0))
    assert time_to_tool_ms(0.0, 390.0, turn, -1000.0) is None
    with pytest.raises(ValueError, match="vx_mps"):
        time_to_tool_ms(0.0, 0.0, Velocity(0.0), -1000.0)


def test_yaw_rate_horizon_holds_the_turn_then_the_heading(cfg) -> None:
    """``yaw_rate_horizon_ms``: the turn is extrapolated that long, then the heading is held
    (opt-in; by default the yaw rate holds over the whole prediction, as in Eq. 8)."""
    v = Velocity(0.25, 0.0, 0.05)
    x0, y0 = -150.0, 30.0
    t = time_to_tool_ms(x0, y0, v, -1000.0, yaw_rate_horizon_ms=500.0)
    assert t is not None and t > 500.0
    x, y = ground_point_after(x0, y0, v, t, yaw_rate_horizon_ms=500.0)
    assert x == pytest.approx(-1000.0, abs=1e-6)
    x1, y1 = ground_point_after(x0, y0, v, 500.0)  # the turn, then straight on
    assert (x, y) == pytest.approx(ground_point_after(x1, y1, Velocity(0.25), t - 500.0))
    # a horizon of 0 is the planar prediction; one longer than the trip changes nothing
    assert time_to_tool_ms(x0, y0, v, -1000.0, 0.0) == pytest.approx((x0 + 1000.0) / 0.25)
    assert time_to_tool_ms(x0, y0, v, -1000.0, 1e6) == pytest.approx(
        time_to_tool_ms(x0, y0, v, -1000.0)
    )
    # the controller takes it from [tracker.control] as travel: 125 mm at 0.25 m/s is 500 ms
    w = small(1, 0, x0, y=y0)
    [m] = PredictiveController(cfg, ControlSection(yaw_horizon_mm=125.0)).plan(w, v, 0)
    _, y_front = ground_point_after(x0, y0, v, time_to_tool_ms(x0, y0, v, -1000.0, 500.0), 500.0)  # type: ignore[arg-type]
    assert m.y_mm == pytest.approx(y_front)
    # ... and 250 ms at 0.5 m/s
    fast = Velocity(0.5, 0.0, 0.05)
    [f] = PredictiveController(cfg, ControlSection(yaw_horizon_mm=125.0)).plan(w, fast, 0)
    dt_fast = time_to_tool_ms(x0, y0, fast, -1000.0, 250.0)
    assert dt_fast is not None
    assert f.y_mm == pytest.approx(ground_point_after(x0, y0, fast, dt_fast, 250.0)[1])
    assert f.y_mm != pytest.approx(ground_point_after(x0, y0, fast, dt_fast, 500.0)[1])
    # the horizon in ms is gone from the unit file's table (a stale key is an error, not ignored)
    with pytest.raises(ValidationError, match="yaw_rate_horizon_ms"):
        ControlSection(yaw_rate_horizon_ms=500.0)  # type: ignore[call-arg]
    with pytest.raises(ValueError, match="yaw_rate_horizon_ms"):
        ground_point_after(x0, y0, v, 10.0, yaw_rate_horizon_ms=-1.0)


def test_decisions_are_kept_until_forget(cfg) -> None:
    pc = PredictiveController(cfg)
    assert pc.decision_of(1) is None
    [a] = pc.plan(small(1, 5 * MS, -400.0), Velocity(0.2), now_ns=5 * MS)
    d = pc.decision_of(1)
    assert d == ControlDecision("planned", 5 * MS, a.id, None, "front_stamp")
    # late: 4 mm before the front rank
    assert pc.plan(small(2, 0, -996.0), Velocity(0.2), now_ns=0) == []
    assert pc.decision_of(2).kind == "late"  # type: ignore[union-attr]
    # standstill withdraws the pending target
    [c] = pc.plan(small(1, 1 * S, -600.0), Velocity(0.0), now_ns=1 * S)
    assert pc.decision_of(1) == ControlDecision(
        "standstill", 1 * S, a.id, detail="vehicle stopped: target cancelled"
    )
    # dropped by the tracker: cancelled
    [b] = pc.plan(small(3, 0, -300.0, y=100.0), Velocity(0.2), now_ns=0)
    [x] = pc.drop(3, now_ns=1 * S)
    assert (x.action, pc.decision_of(3).kind) == (Action.CANCEL, "cancelled_no_tool")  # type: ignore[union-attr]
    pc.forget(1)
    assert pc.decision_of(1) is None
    with pytest.raises(ValueError, match="kind"):
        ControlDecision("fired", 0)


def test_stamp_moves_to_the_other_rank_when_the_weed_drifts_sideways(cfg) -> None:
    """The vehicle yaws between camera 1 and the tools, so a weed drifts sideways in the vehicle
    frame (20-30 mm on the simulator). An UPDATE keeps its list, so a stamp whose rank's lane is
    no longer the nearer one is cancelled and added again on the other rank."""
    pc = PredictiveController(cfg)
    # y = 0: front lane 4 sits on it (rear lanes 3 and 4 are 22.2 mm beside it)
    [a] = pc.plan(small(1, 0, -400.0, y=0.0), Velocity(0.2), now_ns=0)
    assert (a.list, a.lane) == (TargetList.FRONT_STAMP, 4)
    # 1 s later it is at y = -4: front lane 4 still nearer; an UPDATE at most, no switch
    assert all(m.list == TargetList.FRONT_STAMP for m in
               pc.plan(small(1, 1 * S, -600.0, y=-4.0), Velocity(0.2), now_ns=1 * S))  # fmt: skip
    # at y = -20 the rear lane 4 (-22.2) is 2.2 mm off, the front lanes 20 / 24.4 mm: switch
    cancel, add = pc.plan(small(1, 2 * S, -800.0, y=-20.0), Velocity(0.2), now_ns=2 * S)
    assert (cancel.action, cancel.id) == (Action.CANCEL, a.id)
    assert (add.action, add.list, add.lane) == (Action.ADD, TargetList.REAR_STAMP, 4)
    assert add.id > a.id
    assert add.t_fire_ns == 2 * S + round(250 / 0.2 * MS) - 48 * MS
    assert pc.counters.rank_switches == 1
    # further updates go to the new target (5 mm further on than predicted)
    [u] = pc.plan(small(1, 3 * S, -995.0, y=-26.0), Velocity(0.2), now_ns=3 * S)
    assert (u.action, u.id, u.list) == (Action.UPDATE, add.id, TargetList.REAR_STAMP)
    # a switch that would fire too soon is not made: the front rank is 1 mm away at 0.2 m/s
    pc2 = PredictiveController(cfg)
    [b] = pc2.plan(small(1, 0, -900.0, y=-22.0), Velocity(0.2), now_ns=0)
    assert b.list == TargetList.REAR_STAMP
    now = 505 * MS  # the weed is at -1001 mm: the front fire time has passed
    msgs = pc2.plan(small(1, now, -1001.0, y=0.0), Velocity(0.2), now_ns=now)
    assert all(m.list == TargetList.REAR_STAMP for m in msgs)
