"""The loss budget on a hand-built pass: every outcome from a constructed case, one per weed.

The field has only hand-placed plants; the pipeline is a hand-written :class:`PassTrace` (its
detections tied to the plants through hand-written frame truth), the PLC a hand-written coil
trace and a table of fates. The geometry (camera view, tools, shots on the ground) is the
simulator's.
"""

from __future__ import annotations

import json

import pytest

from sim import Scenario, World
from sim.actuators import OutputTransition
from sim.loss_budget import (
    LOSS_ORDER,
    OUTCOMES,
    FateInfo,
    blocking_decision,
    cancelling_decision,
    final_fates,
    loss_budget,
)
from sim.plants import PlantSpec
from sim.scoring import Report, score, score_plants, write_report
from vision.trace import DecisionRecord, DetectionRecord, MessageRecord, PassTrace, TruthPlant

SPEED_MPS = 0.5
_BASE = 900_000


def _plant(pid: int, x: float, y: float, cls: str = "weed", area: float = 100.0) -> PlantSpec:
    species = "broadleaf" if cls == "weed" else "sugar_beet"
    return PlantSpec(_BASE + pid, cls, species, "2-leaf", x, y, 0.0, area, 5.0, pid)


# weeds (stamped: 100 mm2) along the pass, one per constructed case
CASES = {
    "treated": (300.0, 10.0),
    "never_detected": (420.0, -20.0),
    "merged": (540.0, 30.0),  # its detections go to the object of "neighbour"
    "neighbour": (600.0, -40.0),  # treated as well
    "inside_crop": (480.0, -60.0),  # never detected alone: inside a crop's detections
    "labelled_crop": (720.0, 0.0),
    "no_track": (840.0, 20.0),
    "withheld_crop": (960.0, -30.0),
    "no_tool": (1080.0, 5.0),
    "not_planned": (1200.0, -10.0),
    "rejected_plc": (1320.0, 40.0),
    "missed_plc": (1440.0, -50.0),
    "fired_lane": (1560.0, 15.0),
    "fired_timing": (1680.0, -5.0),
    "fired_tracking": (1800.0, 25.0),
    "split": (1900.0, 0.0),  # two objects of its own: one labelled crop, one with no tool free
    "outside_view": (1000.0, 185.0),  # inside the 400 mm width, beside camera 1's 310 mm
}
IDS = {name: k + 1 for k, name in enumerate(CASES)}
CROP_OUTSIDE = 50  # a crop beside camera 1's view, hit by a shot: damage all the same
CROP_INSIDE = 51  # a crop in the scored strip nobody fires at
CROP_BESIDE = 52  # a crop 12 mm from the withheld weed's stem: that weed is untreatable


def pid(name: str) -> int:
    return _BASE + IDS[name]


@pytest.fixture(scope="module")
def world(cfg):
    plants = [_plant(IDS[n], x, y) for n, (x, y) in CASES.items()]
    plants += [
        _plant(CROP_OUTSIDE, 1250.0, -185.0, cls="crop", area=2000.0),
        _plant(CROP_INSIDE, 1620.0, -60.0, cls="crop", area=2000.0),
        _plant(CROP_BESIDE, CASES["withheld_crop"][0] + 12.0, CASES["withheld_crop"][1],
               cls="crop", area=2000.0),
    ]  # fmt: skip
    scenario = Scenario(
        seed=11,
        distance_m=3.0,
        scale=0.25,
        weed_density_per_m2=0.0,
        crop_missing_prob=1.0,
        speed={"speed_mps": SPEED_MPS},
    )
    return World(cfg, scenario, extra_plants=plants)


def _fire(world, plant_id: int, lane_shift: int = 0, late_ms: float = 0.0):
    """A bolt pulse at a plant's centre from the cylinder rank whose lane is nearer it:
    (transitions, list, lane, t_on_ns, ideal t_on_ns, vehicle y of the plant under the rank)."""
    spec = next(p for p in world.field.plants_between(-1e4, 1e5) if p.plant_id == plant_id)
    cx, cy = world.plant_centre_mm(spec)
    lanes = world.cfg.unit.lanes
    best = None
    for k, (lst, rk) in enumerate(
        (("front_stamp", world.cfg.tools.front_stamp), ("rear_stamp", world.cfg.tools.rear_stamp))
    ):
        t_hit, y_v = world.machine.pass_over(cx, cy, rk.x_mm, world.end_s)
        lane = rk.nearest_lane(y_v, lanes)
        off = abs(rk.lane_y_mm(lane) - y_v)
        if best is None or off < best[0]:
            best = (off, lst, rk, k * lanes, lane, t_hit, y_v)
    _, lst, rk, base, lane, t_hit, y_v = best
    lane += lane_shift
    ideal = world.scenario.t0_ns + round((t_hit - (rk.valve_latency_ms + rk.extend_ms) / 1e3) * 1e9)
    on = ideal + round(late_ms * 1e6)
    off = on + round((rk.extend_ms + rk.dwell_ms) * 1e6)
    tr = [OutputTransition(on, base + lane, True), OutputTransition(off, base + lane, False)]
    return tr, lst, lane, on, ideal, y_v


class _Builder:
    """A hand-written pipeline trace."""

    def __init__(self) -> None:
        self.trace = PassTrace()
        self.frame = 0
        self.seq = 0

    def detect(self, plant_id: int, object_id: int | None, n: int = 3, cls: str = "weed",
               also: tuple[int, int | None] | None = None) -> None:  # fmt: skip
        """``n`` frames with the plant in their truth, each with a detection of it going to
        ``object_id``; ``also = (plant, object)`` puts a second plant in the same frames."""
        for _ in range(n):
            fid = self.frame
            self.frame += 1
            truth = [TruthPlant(plant_id, cls, (50.0, 50.0), (40, 40, 60, 60), 1.0)]
            dets = [DetectionRecord(fid, fid * 10**8, (51.0, 49.0), (41, 41, 18, 18), "weed",
                                    object_id)]  # fmt: skip
            if also is not None:
                truth.append(TruthPlant(also[0], "weed", (110.0, 110.0), (100, 100, 120, 120), 1.0))
                dets.append(DetectionRecord(fid, fid * 10**8, (109.0, 111.0), (101, 101, 18, 18),
                                            "weed", also[1]))  # fmt: skip
            self.trace.truth[fid] = tuple(truth)
            self.trace.frame_times[fid] = fid * 10**8
            self.trace.detections.extend(dets)

    def weed(self, oid: int) -> None:
        self.trace.weeds[oid] = 0

    def decide(self, oid: int, kind: str, tid: int | None = None, dist: float | None = None):
        self.trace.decisions.setdefault(oid, []).append(DecisionRecord(0, kind, tid, dist, ""))

    def target(self, oid: int, tid: int, lane: int, t_fire_ns: int, y_mm: float = 0.0,
               lst: str = "front_stamp", action: str = "add") -> None:  # fmt: skip
        self.seq += 1
        x = -1000.0
        self.trace.messages.append(
            MessageRecord(0, tid, oid, action, lst, lane, t_fire_ns, 0, x, y_mm, self.seq)
        )
        self.trace.target_object[tid] = oid


@pytest.fixture(scope="module")
def case(world):
    """The constructed pass: (report, transitions, trace, fates)."""
    b = _Builder()
    trans: list[OutputTransition] = []
    fates: dict[int, object] = {}
    # treated: detected, decided weed, planned, fired on the spot
    tr, lst, lane, on, _, y = _fire(world, pid("treated"))
    trans += tr
    b.detect(pid("treated"), 1)
    b.weed(1)
    b.target(1, 101, lane, on, y, lst)
    fates[101] = [{"fate": "accepted", "final": True}, {"fate": "fired", "final": True}]
    # merged: its detections went to the neighbour's object (which the neighbour owns: more
    # of its detections); the neighbour is treated
    tr, lst, lane, on, _, y = _fire(world, pid("neighbour"))
    trans += tr
    b.detect(pid("neighbour"), 2, n=3, also=(pid("merged"), 2))
    b.detect(pid("neighbour"), 2, n=1)
    b.weed(2)
    b.target(2, 102, lane, on, y, lst)
    fates[102] = "fired"
    # inside a crop's detections (one blob of both): merged at the detector
    for _ in range(2):
        fid = b.frame
        b.frame += 1
        b.trace.truth[fid] = (
            TruthPlant(_BASE + CROP_INSIDE, "crop", (50.0, 50.0), (40, 40, 60, 60), 1.0),
            TruthPlant(pid("inside_crop"), "weed", (55.0, 55.0), (50, 50, 60, 60), 1.0),
        )
        b.trace.detections.append(
            DetectionRecord(fid, fid * 10**8, (48.0, 48.0), (38, 38, 25, 25), "crop", 14)
        )
    b.trace.crops[14] = 0
    # labelled crop
    b.detect(pid("labelled_crop"), 3)
    b.trace.crops[3] = 0
    # no track: detections, no object
    b.detect(pid("no_track"), None, n=4)
    # withheld next to a crop, 8.5 mm
    b.detect(pid("withheld_crop"), 4)
    b.weed(4)
    b.decide(4, "withheld_crop", dist=8.5)
    b.decide(4, "late")  # held back by the crop until its time had passed
    # no tool free
    b.detect(pid("no_tool"), 5)
    b.weed(5)
    b.decide(5, "no_tool")
    # decided weed, too late to plan
    b.detect(pid("not_planned"), 6)
    b.weed(6)
    b.decide(6, "late")
    # rejected by the PLC: busy
    _, lst, lane, on, _, y = _fire(world, pid("rejected_plc"))
    b.detect(pid("rejected_plc"), 7)
    b.weed(7)
    b.target(7, 107, lane, on, y, lst)
    fates[107] = {"fate": "busy", "plc_code": 4, "final": True, "detail": "cylinder busy"}
    # accepted, then missed by the PLC
    _, lst, lane, on, _, y = _fire(world, pid("missed_plc"))
    b.detect(pid("missed_plc"), 8)
    b.weed(8)
    b.target(8, 108, lane, on, y, lst)
    fates[108] = [{"fate": "accepted", "final": True}, {"fate": "missed", "final": True}]
    # fired and missed: two lanes off (the lane's centre 89 mm beside the weed) ...
    tr, lst, lane, on, _, y = _fire(world, pid("fired_lane"), lane_shift=-2)
    trans += tr
    b.detect(pid("fired_lane"), 9)
    b.weed(9)
    b.target(9, 109, lane, on, y, lst)
    add_seq = b.seq
    # ... and an UPDATE to the right lane that the PLC refused (busy): it fired the ADD's lane
    b.target(9, 109, lane + 2, on, y, lst, action="update")
    fates[109] = [
        {"fate": "accepted", "seq": add_seq, "final": True},
        {"fate": "busy", "seq": b.seq, "final": True, "plc_code": 8},
        {"fate": "fired", "seq": add_seq, "final": True},
    ]
    # fired and missed: planned right, fired 38 ms late (19 mm at 0.5 m/s)
    tr, lst, lane, on, ideal, y = _fire(world, pid("fired_timing"), late_ms=38.0)
    trans += tr
    b.detect(pid("fired_timing"), 10)
    b.weed(10)
    b.target(10, 110, lane, ideal, y, lst)
    fates[110] = "fired"
    # fired and missed: the prediction put the weed 20 mm ahead of where it was (fire time
    # 40 ms early), the PLC fired exactly when told
    tr, lst, lane, on, ideal, y = _fire(world, pid("fired_tracking"), late_ms=-40.0)
    trans += tr
    b.detect(pid("fired_tracking"), 11)
    b.weed(11)
    b.target(11, 111, lane, on, y, lst)
    fates[111] = "fired"
    # split track: object 12 decided crop, object 13 weed with no tool free
    b.detect(pid("split"), 12, n=2)
    b.detect(pid("split"), 13, n=2)
    b.trace.crops[12] = 0
    b.weed(13)
    b.decide(13, "no_tool")
    # shots at a weed outside camera 1's view and at a crop outside the scored strip
    trans += _fire(world, pid("outside_view"))[0]
    trans += _fire(world, _BASE + CROP_OUTSIDE)[0]
    rep = score(world, trans, tolerance_mm=10.0, trace=b.trace, fates=fates)
    return rep, trans, b.trace, fates


EXPECTED = {
    "treated": "treated",
    "neighbour": "treated",
    "never_detected": "never_detected",
    "merged": "merged",
    "inside_crop": "merged",
    "labelled_crop": "labelled_crop",
    "no_track": "no_track",
    "withheld_crop": "withheld_crop",
    "no_tool": "no_tool",
    "not_planned": "not_planned",
    "rejected_plc": "rejected_plc",
    "missed_plc": "missed_plc",
    "fired_lane": "fired_missed",
    "fired_timing": "fired_missed",
    "fired_tracking": "fired_missed",
    "split": "no_tool",
    "outside_view": "outside_view",
}


def test_every_category_from_its_case(case):
    rep, _, _, _ = case
    got = {w.plant_id: w.outcome for w in rep.loss.weeds}
    assert got == {pid(n): o for n, o in EXPECTED.items()}
    # every outcome of the list but "untraced" is produced by one of the cases
    assert set(got.values()) == set(OUTCOMES) - {"untraced"}


def test_exactly_one_outcome_per_weed_in_reach(case):
    rep, _, _, _ = case
    ids = [w.plant_id for w in rep.loss.weeds]
    assert len(ids) == len(set(ids))
    assert set(ids) == {p.plant_id for p in rep.weeds()} | {p.plant_id for p in rep.out_of_view}
    counts = rep.loss.counts()
    assert sum(c["total"] for c in counts.values()) == len(ids)
    # the Table 5 set is the budget without the weeds outside camera 1's view
    t5 = rep.table5()
    total = sum(int(v["total"]) for v in t5.values())
    assert total == len(ids) - counts["outside_view"]["total"]
    assert sum(int(v["treated"]) for v in t5.values()) == counts["treated"]["total"]


def test_details_of_the_losses(case):
    rep, _, _, _ = case
    w = {o.plant_id: o for o in rep.loss.weeds}
    assert w[pid("withheld_crop")].crop_distance_mm == 8.5
    assert "8.5 mm" in w[pid("withheld_crop")].detail
    # its stem 12 mm from a crop's: within heart 10 + bolt 5 mm, no shot on it spares the crop
    assert w[pid("withheld_crop")].crop_stem_mm == pytest.approx(12.0)
    assert w[pid("withheld_crop")].untreatable
    assert rep.loss.untreatable() == 1  # the other losses are far from any crop
    assert not w[pid("no_tool")].untreatable and w[pid("no_tool")].crop_stem_mm > 15.0
    assert w[pid("merged")].merged_into == pid("neighbour")
    assert w[pid("inside_crop")].merged_into == _BASE + CROP_INSIDE
    assert w[pid("inside_crop")].detections == 0
    assert "inside 2 detections" in w[pid("inside_crop")].detail
    assert w[pid("rejected_plc")].plc_result == "busy"
    assert w[pid("rejected_plc")].plc_code == 4
    assert w[pid("missed_plc")].plc_result == "missed"
    assert w[pid("outside_view")].covered  # the shot covered it, by chance: still outside
    assert w[pid("split")].object_ids == (12, 13)
    lane = w[pid("fired_lane")]
    assert lane.cause == "lane"
    assert abs(lane.lateral_mm) > 44.0  # two lanes over (with the wobble of the pass)
    timing = w[pid("fired_timing")]
    assert timing.cause == "timing"
    assert timing.along_mm == pytest.approx(-19.0, abs=3.0)  # the bolt landed ahead of it
    assert abs(timing.lateral_mm) < 12.0
    tracking = w[pid("fired_tracking")]
    assert tracking.cause == "tracking"
    # 20 mm, less the 5 mm the bolt is dragged forward while it is down
    assert 13.0 < tracking.along_mm < 21.0
    fm = rep.loss.fired_missed()
    assert fm["n"] == 3 and fm["causes"] == {"timing": 1, "lane": 1, "tracking": 1}


def test_shot_outcomes(case):
    rep, _, _, _ = case
    assert rep.shot_counts() == {
        "hit_scored_weed": 2,  # treated, neighbour
        "hit_other_weed": 1,  # the weed outside camera 1's view
        "hit_crop": 1,  # the crop beside the strip
        "hit_nothing": 3,  # lane, timing, tracking misses
    }
    d = rep.to_dict()["shots"]
    assert d["outcomes"] == rep.shot_counts()
    assert "wasted" not in d
    assert {s.get("target_id") for s in d["list"]} >= {101, 102, 109, 110, 111}


def test_crop_damage_outside_the_scored_strip(case):
    rep, _, _, _ = case
    assert _BASE + CROP_OUTSIDE not in {p.plant_id for p in rep.plants}  # not in the strip
    cd = rep.crop_damage()
    assert cd == {"damaged": 1, "total": 3}
    assert rep.to_dict()["crop_damage"]["damaged_ids"] == [_BASE + CROP_OUTSIDE]
    # the old figure, crops of the scored strip only, missed it
    assert sum(1 for p in rep.plants if p.cls == "crop" and p.covered) == 0


def test_table5_does_not_depend_on_the_trace(case, world):
    rep, trans, _, _ = case
    bare = score(world, trans, tolerance_mm=10.0)
    assert bare.table5() == rep.table5()
    assert [(p.plant_id, p.covered_by) for p in bare.plants] == [
        (p.plant_id, p.covered_by) for p in rep.plants
    ]
    # without a trace the losses are untraced, the rest is the same
    got = {w.plant_id: w.outcome for w in bare.loss.weeds}
    assert got[pid("treated")] == "treated" and got[pid("outside_view")] == "outside_view"
    assert got[pid("no_tool")] == "untraced"
    assert "No pipeline trace" in bare.markdown()


def test_report_json_markdown_png(case, tmp_path):
    rep, _, trace, _ = case
    paths = write_report(rep, tmp_path)
    d = json.loads(paths["json"].read_text())
    lb = d["loss_budget"]
    assert lb["order"] == list(OUTCOMES)
    assert lb["outcomes"]["fired_missed"]["stamping"] == 3
    assert len(lb["weeds"]) == len(rep.loss.weeds)
    md = paths["md"].read_text()
    assert "## Loss budget" in md and "withheld to protect a crop" in md
    assert "a crop 8.5 mm away" in md
    assert paths["budget"].stat().st_size > 5000
    # the trace itself round-trips through JSON
    again = PassTrace.from_dict(json.loads(json.dumps(trace.to_dict())))
    assert again.to_dict() == trace.to_dict()


def test_final_fates_forms():
    from gateway.messages import Fate, FateMessage

    msg = FateMessage(unit="u", id=5, seq=1, fate=Fate.BUSY, final=True, plc_code=4, t_ns=1)
    got = final_fates(
        {
            "1": "late",
            2: [{"fate": "accepted", "final": True}, {"fate": "duplicate", "final": True}],
            3: [{"fate": "accepted", "final": True}, {"fate": "resent", "final": False}],
            4: [{"fate": "updated", "final": False}, {"fate": "accepted", "final": True},
                {"fate": "updated", "final": False}],
            5: msg,
            6: [msg.model_dump()],
        }
    )  # fmt: skip
    assert got[1] == FateInfo("late")
    assert got[2].fate == "accepted" and got[3].fate == "accepted"
    assert got[4].fate == "accepted"  # a later non-final fate does not undo a final one
    assert got[5] == FateInfo("busy", 4) and got[6] == FateInfo("busy", 4)
    assert final_fates(None) == {}


def test_loss_order_is_the_pipeline_tail():
    assert list(LOSS_ORDER) == [o for o in OUTCOMES if o in LOSS_ORDER]


def test_hand_built_report_without_world():
    """A report made by hand (no world) still gives shot outcomes and crop damage."""
    from sim.tests.test_scoring import _bolt, _spec

    weeds = [_spec(1, x=100.0), _spec(3, x=200.0)]
    crop = _spec(2, cls="crop", area=5000.0, x=300.0, y=10.0)
    shots = [_bolt(102.0, 1.0), _bolt(300.0, 12.0), _bolt(500.0, 0.0)]
    plants = score_plants([(p, (p.x_mm, p.y_mm)) for p in [*weeds, crop]], shots, 300.0, 0.0)
    rep = Report(plants=plants, shots=shots, tolerance_mm=0.0)
    assert [s.outcome for s in rep.shot_outcomes()] == [
        "hit_scored_weed",
        "hit_crop",
        "hit_nothing",
    ]
    assert rep.crop_damage() == {"damaged": 1, "total": 1}
    assert rep.loss is None and "Loss budget" not in rep.markdown()


def test_budget_of_a_report_without_trace_is_untraced(case, world):
    rep, _, _, _ = case
    lb = loss_budget(world, rep, None)
    assert not lb.traced
    assert {w.outcome for w in lb.weeds} == {"treated", "outside_view", "untraced"}


def test_frames_without_recorded_truth_use_the_projected_plants(cfg):
    """A trace recorded without camera 1's truth (an observer alone, no watched source): the
    detections are tied to the plants projected into the frame at its exposure."""
    weed = _plant(1, 400.0, 20.0)
    scenario = Scenario(seed=12, distance_m=1.6, scale=0.25, weed_density_per_m2=0.0,
                        crop_missing_prob=1.0, speed={"speed_mps": SPEED_MPS})  # fmt: skip
    world = World(cfg, scenario, extra_plants=[weed])
    cam1 = cfg.detection_camera.id
    trace = PassTrace()
    for k in range(10, 22):  # camera 1 sees the weed whole at about 0.6..1.0 s
        t, _, _, stamp = world.exposure(cam1, k)
        frame = world.render_frame(cam1, k, t, stamp)
        seen = [p for p in frame.truth.plants if p.plant_id == weed.plant_id and p.visible > 0.95]
        if seen:
            u, v = seen[0].centroid_px
            trace.detections.append(
                DetectionRecord(k, frame.t_exposure_ns, (u, v), (0, 0, 1, 1), "crop", 7)
            )
    assert len(trace.detections) >= 2 and not trace.truth
    trace.crops[7] = 0
    rep = score(world, [], tolerance_mm=10.0, trace=trace)
    (w,) = rep.loss.weeds
    assert (w.plant_id, w.outcome, w.detections) == (
        weed.plant_id,
        "labelled_crop",
        len(trace.detections),
    )


def _d(t: int, kind: str, tid: int | None = None, dist: float | None = None) -> DecisionRecord:
    return DecisionRecord(t, kind, tid, dist, "")


def test_blocking_decision_looks_past_late():
    """A weed held back (crop, no tool) until its time had passed is lost to what held it."""
    hist = [_d(1, "no_tool"), _d(2, "withheld_crop", dist=15.7), _d(3, "no_tool"), _d(4, "late")]
    assert blocking_decision(hist).t_ns == 3
    assert blocking_decision(hist[:2]).kind == "withheld_crop"
    assert blocking_decision([_d(1, "late"), _d(2, "late")]).t_ns == 2  # late and nothing else
    assert blocking_decision([_d(1, "planned"), _d(2, "late")]).t_ns == 2
    assert blocking_decision([]) is None


def test_cancelling_decision_is_the_re_plan_that_cancelled():
    hist = [
        _d(1, "planned", 35), _d(2, "cancelled_no_tool", 35), _d(2, "no_tool"),
        _d(3, "planned", 36), _d(4, "cancelled_crop", 36, 15.7), _d(5, "withheld_crop"),
        _d(6, "late"),
    ]  # fmt: skip
    assert cancelling_decision(hist, 4).kind == "cancelled_crop"
    assert cancelling_decision(hist, 2).kind == "cancelled_no_tool"
    assert cancelling_decision(hist, 6).kind == "late"  # the re-plan found it late
    assert cancelling_decision(hist, 9).kind == "withheld_crop"  # no decision at that time
