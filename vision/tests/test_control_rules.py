"""The predictive controller's rules against the PLC's and the scorer's (default unit).

Default unit: front rank x = -1000 mm (lanes y = 177.78 - 44.44 l), rear -1050 (155.56 - 44.44 l),
nozzles -1150; stamp delay 8 + 40 = 48 ms; spray delay 5 + 20 = 25 ms, 30 ms default spray,
min_off 20 ms; a cylinder is busy for the PLC ceil(extend 40 + dwell 10) + ceil(retract 40) = 90 ms
from its fire time; bolt radius 5 + reach margin 10 = 15 mm reach.
"""

from __future__ import annotations

import pytest

from gateway.messages import Action, TargetList
from unitconfig import load_unit_config
from vision.predictive_control import (
    HOLD_MARGIN_MM,
    HYSTERESIS_BEYOND_MM,
    OCCUPANCY_GUARD_MS,
    CropZone,
    PredictiveController,
    Velocity,
    WeedState,
)
from vision.tracker.config import ControlSection

#: The crop rule with a flat margin of 10 mm (the unit file's grows with the travel left).
FLAT_10 = ControlSection(crop_margin_mm=10.0, crop_margin_per_m_mm=0.0)

MS = 1_000_000
S = 1_000_000_000
STAMPS = (TargetList.FRONT_STAMP, TargetList.REAR_STAMP)


@pytest.fixture(scope="module")
def cfg():
    return load_unit_config()


def small(obj: int, t_ns: int, x: float, y: float = 0.0) -> WeedState:
    return WeedState(object_id=obj, t_ns=t_ns, x_mm=x, y_mm=y, area_mm2=50.0)


def large(obj: int, t_ns: int, x: float, length: float, y: float = 0.0) -> WeedState:
    return WeedState(object_id=obj, t_ns=t_ns, x_mm=x, y_mm=y, area_mm2=400.0, length_mm=length)


def test_cylinder_occupancy_is_the_plcs(cfg) -> None:
    """The PLC answers BUSY to a second shot of a lane within ceil(extend + dwell) +
    ceil(retract) = 90 ms of the first's fire time (F_OccupancyUs); the controller used valve
    latency + extend + retract = 88 ms, so a target 88-90 ms behind another was refused."""
    pc = PredictiveController(cfg)
    [a] = pc.plan(small(1, 0, -400.0, y=10.0), Velocity(0.2), now_ns=0)
    assert (a.list, a.lane, a.t_fire_ns) == (TargetList.FRONT_STAMP, 4, 2952 * MS)
    # y = 10: front lane 4 is 10 mm off, rear lane 3 (22.2) 12.2 mm: both within reach.
    # 89 ms behind (17.8 mm at 0.2 m/s): inside the PLC's 90 ms, so the rear rank takes it
    [b] = pc.plan(small(2, 0, -400.0 + 0.2 * 89, y=10.0), Velocity(0.2), now_ns=0)
    assert b.list == TargetList.REAR_STAMP
    # 90 ms + the guard behind: the front cylinder is free again
    gap_ms = 90 + OCCUPANCY_GUARD_MS + 0.5
    [c] = pc.plan(small(3, 0, -400.0 + 0.2 * gap_ms, y=10.0), Velocity(0.2), now_ns=0)
    assert c.list == TargetList.FRONT_STAMP and c.lane == 4
    assert c.t_fire_ns - a.t_fire_ns >= (90 + OCCUPANCY_GUARD_MS) * MS


def test_overlapping_sprays_on_one_nozzle_are_cut_to_fit(cfg) -> None:
    """The PLC refuses (BUSY) a spray whose window (spray time + min_off) overlaps another's on
    the same nozzle; the controller did not check the nozzle at all. A long weed's spray is cut
    to start after the other has finished and rested, if its centre still gets the default spray
    on both sides; else the weed goes to a cylinder."""
    pc = PredictiveController(cfg)
    v = Velocity(1.0)
    # 100 mm long at 1 m/s: 30 + 70 = 100 ms, centred: hit 750 ms, fire 750 - 25 - 50 = 675 ms
    [a] = pc.plan(large(1, 0, -400.0, 100.0), v, now_ns=0)
    assert (a.list, a.lane, a.t_fire_ns, a.duration_ms) == (TargetList.SPRAY, 4, 675 * MS, 100)
    # 100 mm behind: fire 775 ms, inside a's 675 + 100 + 20 = 795 ms: cut to start at 795 + guard
    # and end where it would have (875 ms); its centre (850 - 25 = 825 ms) keeps 15 ms each side
    [b] = pc.plan(large(2, 0, -300.0, 100.0), v, now_ns=0)
    assert b.list == TargetList.SPRAY and b.lane == 4
    busy_end = a.t_fire_ns + (a.duration_ms + 20) * MS
    assert b.t_fire_ns >= busy_end + OCCUPANCY_GUARD_MS * MS
    assert b.t_fire_ns <= 825 * MS - 15 * MS
    assert b.t_fire_ns + b.duration_ms * MS >= 825 * MS + 15 * MS
    assert b.t_fire_ns + b.duration_ms * MS <= 875 * MS
    # 70 mm behind: its centre (795 ms) is inside a's window: no cut leaves it 15 ms of spray
    # on both sides, so a cylinder takes it
    [c] = pc.plan(large(3, 0, -330.0, 100.0), v, now_ns=0)
    assert c.list in STAMPS
    assert pc.counters.sprays_stamped == 1
    # an UPDATE is checked the same way: b's re-plan 1 mm earlier is cut again, never overlaps
    msgs = pc.plan(large(2, 0, -299.0, 100.0), v, now_ns=0)
    for m in msgs:
        assert m.t_fire_ns >= busy_end + OCCUPANCY_GUARD_MS * MS


def test_rank_hysteresis_only_far_from_the_tools(cfg) -> None:
    """Far from the tools the 3 mm hysteresis keeps the rank (the estimate will change anyway);
    within HYSTERESIS_BEYOND_MM of the front rank the nearer lane of the latest estimate wins
    (one weed: front lane 11.1 mm off, rear 11.0 mm, kept on the front; it passed the front lane
    15.3 mm off and the rear one 1.8 mm)."""
    assert HYSTERESIS_BEYOND_MM == 200.0
    v = Velocity(0.2)
    far = PredictiveController(cfg)
    [a] = far.plan(small(1, 0, -400.0, y=0.0), v, now_ns=0)
    assert (a.list, a.lane) == (TargetList.FRONT_STAMP, 4)
    # 300 mm from the front rank, y = -12: front lane 4 12 mm off, rear lane 4 (-22.2) 10.2 mm
    msgs = far.plan(small(1, 1500 * MS, -700.0, y=-12.0), v, now_ns=1500 * MS)
    assert all(m.list == TargetList.FRONT_STAMP for m in msgs)
    assert far.target_of(1).list == TargetList.FRONT_STAMP  # type: ignore[union-attr]
    # 100 mm from the front rank, the same estimate: moved to the rear rank
    cancel, add = far.plan(small(1, 2500 * MS, -900.0, y=-12.0), v, now_ns=2500 * MS)
    assert (cancel.action, cancel.id) == (Action.CANCEL, a.id)
    assert (add.action, add.list, add.lane) == (Action.ADD, TargetList.REAR_STAMP, 4)
    assert far.counters.rank_switches == 1


def test_a_published_stamp_is_held_when_its_lane_is_marginally_out_of_reach(cfg) -> None:
    """The front lane 4 is busy with weed 1; weed 3 is on the rear lane 3 (y = 22.2), 10.2 mm
    off. Its re-plan puts it 17 mm off: beyond the reach (15 mm) of a new target, but within
    reach + HOLD_MARGIN_MM for a published one, which stays (the re-plan has an error of that
    order); 21.2 mm off is beyond that too: cancelled, not fired beside the weed."""
    assert HOLD_MARGIN_MM == 5.0
    v = Velocity(0.2)
    pc = PredictiveController(cfg)
    [a] = pc.plan(small(1, 0, -400.0), v, now_ns=0)
    assert (a.list, a.lane) == (TargetList.FRONT_STAMP, 4)
    [r] = pc.plan(small(3, 0, -405.0, y=12.0), v, now_ns=0)
    assert (r.list, r.lane) == (TargetList.REAR_STAMP, 3)
    # 17 mm off (y = 5.2), the front lane 4 still busy with weed 1: the target stays
    msgs = pc.plan(small(3, 1 * S, -605.0, y=5.2), v, now_ns=1 * S)
    assert all(m.action != Action.CANCEL for m in msgs)
    assert pc.target_of(3) is not None and pc.target_of(3).id == r.id  # type: ignore[union-attr]
    assert pc.decision_of(3).kind == "planned"  # type: ignore[union-attr]
    # a new weed in the same place is not planned: 17 mm is out of reach for a new target
    assert pc.plan(small(4, 1 * S, -605.0, y=5.2), v, now_ns=1 * S) == []
    assert pc.decision_of(4).kind == "no_tool"  # type: ignore[union-attr]
    # 21.2 mm off (y = 1): cancelled
    [x] = pc.plan(small(3, 2 * S, -805.0, y=1.0), v, now_ns=2 * S)
    assert (x.action, x.id) == (Action.CANCEL, r.id)
    assert pc.decision_of(3).kind == "cancelled_no_tool"  # type: ignore[union-attr]


def test_a_replan_whose_fire_time_has_just_passed_fires_as_soon_as_it_can(cfg) -> None:
    """A re-plan (outside the freeze window) that puts the fire time sooner than min_lead_ms
    used to cancel the target. It is now moved to now + min_lead_ms when that lands within
    reach of the weed, and cancelled only when it would land beside it."""
    v = Velocity(0.2)
    pc = PredictiveController(cfg)
    [a] = pc.plan(small(1, 0, -400.0), v, now_ns=0)
    assert a.t_fire_ns == 2952 * MS
    now = 2900 * MS  # 52 ms before the published fire time: not frozen (40 ms)
    # the weed is 11.6 mm from the front rank: hit at 2958 ms, fire at 2910 ms, 10 ms before
    # the earliest the PLC can take (now + 20 ms): 2 mm late at 0.2 m/s
    [u] = pc.plan(small(1, now, -988.4), v, now_ns=now)
    assert (u.action, u.id, u.list, u.lane) == (Action.UPDATE, a.id, TargetList.FRONT_STAMP, 4)
    assert u.t_fire_ns == now + 20 * MS
    # a weed whose re-plan says it passed the front rank 100 ms ago (20 mm late): cancelled
    pc2 = PredictiveController(cfg)
    [b] = pc2.plan(small(1, 0, -400.0), v, now_ns=0)
    [x] = pc2.plan(small(1, now, -1006.4), v, now_ns=now)
    assert (x.action, x.id) == (Action.CANCEL, b.id)
    d = pc2.decision_of(1)
    assert d is not None and d.kind == "cancelled_no_tool" and "passed" in d.detail


def test_a_replan_a_hair_inside_the_lead_time_keeps_a_target_that_still_fits(cfg) -> None:
    """With freeze_before_fire_ms = min_lead_ms (20 ms) a re-plan 21 ms before the fire time
    can put the fire time 1-2 ms nearer than the lead: a spray was cancelled for that ("fire
    time has passed, 1 mm late", 4 of 114 isolated leaves at 0.6 m/s). The published target,
    off by less than an UPDATE, is kept."""
    ctl = ControlSection(freeze_before_fire_ms=20.0, min_lead_ms=20.0)
    v = Velocity(0.6)
    pc = PredictiveController(cfg, control=ctl)
    w = large(1, 0, -400.0, length=10.0)  # sprayed: nozzles at -1150 mm
    [a] = pc.plan(w, v, now_ns=0)
    assert a.list == TargetList.SPRAY
    now = a.t_fire_ns - 21 * MS  # not frozen
    # the weed 1.2 mm farther on than planned: fire 2 ms sooner, 19 ms from now (< 20 ms lead)
    travelled = 0.6 * (now / MS) + 1.2
    assert pc.plan(large(1, now, -400.0 - travelled, length=10.0), v, now_ns=now) == []
    assert pc.target_of(1) is not None and pc.target_of(1).id == a.id  # type: ignore[union-attr]
    assert pc.decision_of(1).kind == "planned"  # type: ignore[union-attr]


def test_a_replan_that_conflicts_only_by_its_own_small_shift_keeps_the_target(cfg) -> None:
    """Weed 2 was planned on the lane 93 ms after weed 1 (free: 90 + 3 ms guard). Weed 1's
    re-plan moves it 1 ms later (0.2 mm: no UPDATE would be sent), which overlaps weed 2 by the
    controller's rule; the PLC still holds weed 1's published target, which fits: kept."""
    v = Velocity(0.2)
    pc = PredictiveController(cfg)
    [a] = pc.plan(small(1, 0, -400.0), v, now_ns=0)
    [b] = pc.plan(small(2, 0, -400.0 + 0.2 * 93.5), v, now_ns=0)
    assert (a.list, b.list) == (TargetList.FRONT_STAMP,) * 2 and a.lane == b.lane == 4
    assert pc.plan(small(1, 0, -400.0 - 0.2 * 1.0), v, now_ns=0) == []
    assert pc.target_of(1) is not None and pc.target_of(1).id == a.id  # type: ignore[union-attr]
    assert pc.decision_of(1).kind == "planned"  # type: ignore[union-attr]


def test_a_published_spray_a_crop_comes_near_is_cancelled_even_when_a_cylinder_is_busy(cfg) -> None:
    """A re-plan whose spray would come near a crop looks for a cylinder; when the only
    crop-safe one is busy the answer is "no tool", but the published spray must still go: it is
    cancelled for the crop (a spray kept on its old plan here hit a beet's heart at 1 m/s)."""
    from vision.predictive_control import CropZone

    v = Velocity(0.2)
    pc = PredictiveController(cfg)
    # a small weed on the front lane 6 (y = -88.9) at the time the large one reaches the front
    [f] = pc.plan(small(1, 0, -800.0, y=-88.9), v, now_ns=0)
    assert (f.list, f.lane) == (TargetList.FRONT_STAMP, 6)
    # the large weed at y = -100: sprayed on nozzle 6 (y = -88.9)
    [s] = pc.plan(large(2, 0, -800.0, 20.0, y=-100.0), v, now_ns=0)
    assert (s.list, s.lane) == (TargetList.SPRAY, 6)
    # a crop decided at y = -120: the spot's edge would pass 31.1 - 15 = 16.1 mm from its centre
    # (keep-out 20); the front bolt 26.1 mm (safe, but busy with weed 1), the rear lane 6
    # (y = -111.1) bolt 3.9 mm (not safe)
    crop = CropZone(x_mm=-800.0, y_mm=-120.0)
    [c] = pc.plan(large(2, 0, -800.0, 20.0, y=-100.0), v, now_ns=0, crops=[crop])
    assert (c.action, c.id) == (Action.CANCEL, s.id)
    d = pc.decision_of(2)
    assert d is not None and (d.kind, d.target_id) == ("cancelled_crop", s.id)
    assert d.crop_distance_mm == pytest.approx(20.0)


def test_a_lane_just_cancelled_is_not_taken_again_in_the_same_step(cfg) -> None:
    """Three camera frames of one exposure time re-plan a weed three times at the same now; a
    stamp that flapped front -> rear -> front was added back on the front lane it had just
    cancelled, and the PLC, still holding the first (its CANCEL waited for the ADD's batch),
    refused it BUSY. A cancelled target keeps its lane for CANCEL_SETTLE_MS."""
    from vision.predictive_control import CANCEL_SETTLE_MS

    v = Velocity(0.2)
    pc = PredictiveController(cfg)
    now = 2500 * MS  # 100 mm before the front rank: no hysteresis
    # y = 10: front lane 4 (10 mm) nearer than rear lane 3 (12.2 mm)
    [a] = pc.plan(small(1, now, -900.0, y=10.0), v, now_ns=now)
    assert (a.list, a.lane) == (TargetList.FRONT_STAMP, 4)
    # y = 12: rear lane 3 (10.2 mm) nearer than front lane 4 (12 mm): moved
    cancel, add = pc.plan(small(1, now, -900.0, y=12.0), v, now_ns=now)
    assert (cancel.id, add.list) == (a.id, TargetList.REAR_STAMP)
    # y = 10 again at the same now: the front lane's cancelled target has not settled: stays
    msgs = pc.plan(small(1, now, -900.0, y=10.0), v, now_ns=now)
    assert all(m.list == TargetList.REAR_STAMP for m in msgs)
    assert pc.target_of(1).list == TargetList.REAR_STAMP  # type: ignore[union-attr]
    # a step later (the CANCEL has settled) the nearer front lane wins again
    later = now + round(CANCEL_SETTLE_MS * MS) + 40 * MS
    msgs = pc.plan(small(1, later, -900.0 - 0.2 * 50, y=10.0), v, now_ns=later)
    assert [m.action for m in msgs] == [Action.CANCEL, Action.ADD]
    assert msgs[1].list == TargetList.FRONT_STAMP


def test_a_crop_blocking_the_only_reaching_lane_is_the_reason(cfg) -> None:
    """A weed whose reaching lane would put the bolt near a crop, with only an out-of-reach lane
    free, is withheld to protect the crop (it was counted as "no tool free")."""
    pc = PredictiveController(cfg, control=FLAT_10)  # keep-out 10 + 10 mm
    # front lane 4 (y = 0.02) on the weed; the rear lanes 22.2 mm off (out of reach); a crop
    # 18 mm ahead: the front bolt would come ~12 mm from its centre, a rear one ~23 mm
    crop = CropZone(x_mm=-382.0, y_mm=0.0)
    assert pc.plan(small(1, 0, -400.0, y=0.0), Velocity(0.2), now_ns=0, crops=[crop]) == []
    d = pc.decision_of(1)
    assert d is not None and d.kind == "withheld_crop" and "in reach" in d.detail
    assert d.crop_distance_mm == pytest.approx(18.0)


def test_a_long_spray_that_would_reach_a_crop_is_shortened(cfg) -> None:
    """A long weed's streak (its length at 0.2 m/s) would reach a crop 45 mm ahead of its
    centre; the default 30 ms spray on its centre does not: sprayed short, not stamped."""
    pc = PredictiveController(cfg, control=FLAT_10)
    w = large(1, 0, -500.0, length=100.0, y=0.0)
    crop = CropZone(x_mm=-455.0, y_mm=0.0)
    [m] = pc.plan(w, Velocity(0.2), now_ns=0, crops=[crop])
    assert m.list == TargetList.SPRAY and m.duration_ms == 30
    assert pc.counters.sprays_shortened == 1 and pc.counters.sprays_stamped == 0
    # with no crop near it gets the whole streak
    [full] = PredictiveController(cfg).plan(w, Velocity(0.2), now_ns=0)
    assert full.list == TargetList.SPRAY and full.duration_ms == 250  # max_spray_ms


def test_the_crop_margin_grows_with_the_travel_left(cfg) -> None:
    """crop_margin_mm at the tool + crop_margin_per_m_mm per metre of travel left: a shot far
    from the tools is held back by the wider margin, and planned once the weed is near."""
    ctl = ControlSection(crop_margin_mm=4.0, crop_margin_per_m_mm=50.0)
    pc = PredictiveController(cfg, control=ctl)

    # front lane 4 on the weed; a crop 24 mm to its side: the bolt's edge is ~19 mm from the
    # crop's centre, above the 10 + 4 mm at the tool, below 10 + 4 + 30 mm at 600 mm of travel
    def at(t_ms: float) -> WeedState:
        return small(1, round(t_ms * MS), -400.0 - 0.2 * t_ms, y=0.0)

    crop_dy = 24.0

    def crops(t_ms: float) -> list[CropZone]:
        return [CropZone(x_mm=-400.0 - 0.2 * t_ms, y_mm=crop_dy)]

    assert pc.plan(at(0), Velocity(0.2), 0, crops(0)) == []
    assert pc.decision_of(1).kind == "withheld_crop"  # type: ignore[union-attr]
    t = 2600.0  # 80 mm before the front rank: 10 + 4 + 4 mm
    [m] = pc.plan(at(t), Velocity(0.2), round(t * MS), crops(t))
    assert (m.action, m.list, m.lane) == (Action.ADD, TargetList.FRONT_STAMP, 4)
    # without the growth term the same shot is planned at once; the margin at the tool alone
    # decides there
    flat = PredictiveController(
        cfg, control=ControlSection(crop_margin_mm=4.0, crop_margin_per_m_mm=0.0)
    )
    [m0] = flat.plan(at(0), Velocity(0.2), 0, crops(0))
    assert m0.action == Action.ADD
