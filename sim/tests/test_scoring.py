"""Actuators and scoring on hand-built cases, and end to end with the all-knowing controller."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim import Scenario, World
from sim.actuators import Actuation, OutputTransition, actuations, load_transitions, parse_coil
from sim.oracle import oracle_transitions
from sim.plants import PlantSpec
from sim.scoring import (
    CENTRE_RULES,
    Report,
    combine_table5,
    score,
    score_plants,
    write_report,
)


def _spec(pid, cls="weed", area=100.0, x=0.0, y=0.0):
    return PlantSpec(
        pid,
        cls,
        "broadleaf" if cls == "weed" else "sugar_beet",
        "2-leaf",
        x,
        y,
        0.0,
        area,
        5.0,
        pid,
    )


def _bolt(x, y, length_mm=0.0, radius=5.0):
    path = np.array([[x, y], [x + length_mm, y]])
    return Actuation("front", 0, 0, 1, 0, 1, radius, path, (x, y))


def _score(plants, shots, tol=0.0):
    return score_plants(
        [(p, (p.x_mm, p.y_mm)) for p in plants], shots, spray_min_area_mm2=300.0, tolerance_mm=tol
    )


def test_hit_miss_and_crop_damage():
    weeds = [_spec(1, x=100.0, y=0.0), _spec(3, x=200.0, y=0.0)]
    crop = _spec(2, cls="crop", area=5000.0, x=300.0, y=10.0)
    shots = [_bolt(102.0, 1.0), _bolt(220.0, 0.0), _bolt(300.0, 12.0)]
    res = {p.plant_id: p for p in _score([*weeds, crop], shots)}
    assert res[1].covered and res[1].covered_by == ("stamping",)
    assert res[1].error_mm == pytest.approx((-2.0, -1.0))
    assert not res[3].covered and res[3].miss_distance_mm == pytest.approx(15.0)
    assert res[2].covered  # a crop covered by a bolt: damage
    rep = Report(
        plants=list(res.values()),
        shots=shots,
        tolerance_mm=0.0,
        meta={"terrain": "flat", "mean_speed_mps": 0.2},
    )
    assert rep.table5()["stamping"]["cell"] == "1/2"
    assert rep.crop_damage() == {"damaged": 1, "total": 1}


@pytest.mark.parametrize("tol", [0.0, 3.0])
def test_edge_of_the_tolerance(tol):
    r = 5.0
    inside = _spec(1, x=0.0, y=r + tol - 0.01)
    outside = _spec(3, x=0.0, y=r + tol + 0.01)
    res = {p.plant_id: p.covered for p in _score([inside, outside], [_bolt(0.0, 0.0)], tol)}
    assert res == {1: True, 3: False}


def test_streak_covers_along_its_length():
    res = _score([_spec(1, x=30.0, y=4.0)], [_bolt(0.0, 0.0, length_mm=60.0)])
    assert res[0].covered  # dragged bolt: the whole streak counts


def test_size_rule_assigns_the_tool():
    res = _score([_spec(1, area=299.0), _spec(3, area=300.0)], [])
    assert [p.tool for p in res] == ["stamping", "spraying"]
    assert all(not p.covered and p.error_mm is None for p in res)


def test_parse_coil_names():
    assert parse_coil(0, 9) == ("front", 0)
    assert parse_coil(17, 9) == ("rear", 8)
    assert parse_coil(20, 9) == ("spray", 2)
    assert parse_coil("rear:4", 9) == ("rear", 4)
    assert parse_coil("Spray[3]", 9) == ("spray", 3)
    assert parse_coil("NozzleValve3", 9, {"NozzleValve3": ("spray", 3)}) == ("spray", 3)
    assert parse_coil("CylinderValve[12]", 9) == ("rear", 3)  # the PLC program's names
    assert parse_coil("CylinderValve_4", 9) == ("front", 4)  # OpenPLC export
    assert parse_coil("NozzleValve[8]", 9) == ("spray", 8)
    with pytest.raises(ValueError, match="coil index 27"):
        parse_coil(27, 9)
    with pytest.raises(ValueError, match="'valve'"):
        parse_coil("valve", 9)


class _Straight:
    """Vehicle moving along +x at a constant speed, no wobble."""

    def __init__(self, speed_mps):
        self.v = speed_mps * 1000.0

    def v2f(self, t_s, p_v):
        t = np.asarray(t_s, float)
        return np.asarray(p_v, float)[None, :] + np.column_stack([self.v * t, 0 * t, 0 * t])

    def vel(self, t_s):
        t = np.asarray(t_s, float)
        return np.column_stack([np.full_like(t, self.v), 0 * t])


def test_cylinder_physics(cfg):
    m = _Straight(0.5)
    ms = 1_000_000
    fr = cfg.tools.front_stamp
    tr = [
        OutputTransition(100 * ms, 3, True),
        OutputTransition(160 * ms, 3, False),
        OutputTransition(300 * ms, 4, True),
        OutputTransition(330 * ms, 4, False),
    ]  # too short
    shots = actuations(tr, cfg.tools, 9, m.v2f, m.vel, 0)
    by_lane = {s.lane: s for s in shots}
    s = by_lane[3]
    t_contact = 0.1 + (fr.valve_latency_ms + fr.extend_ms) / 1000
    assert s.t_contact_ns == pytest.approx(t_contact * 1e9)
    assert s.aim_xy_mm == pytest.approx((fr.x_mm + 500.0 * t_contact, fr.lane_y_mm(3)))
    streak = 500.0 * (0.16 + fr.valve_latency_ms / 1000 - t_contact)
    assert s.path_xy_mm[-1, 0] - s.path_xy_mm[0, 0] == pytest.approx(streak, abs=1e-6)
    assert by_lane[4].aim_xy_mm is None and by_lane[4].t_contact_ns is None  # bolt never landed


def test_nozzle_physics(cfg):
    m = _Straight(1.0)
    ms = 1_000_000
    sp = cfg.tools.spray
    gap = sp.min_off_ms - 5
    tr = [
        OutputTransition(100 * ms, 20, True),
        OutputTransition(130 * ms, 20, False),
        OutputTransition(int((130 + gap) * ms), 20, True),
        OutputTransition(200 * ms, 20, False),
    ]
    shots = actuations(tr, cfg.tools, 9, m.v2f, m.vel, 0)
    assert len(shots) == 1  # the short off time did not close the valve
    s = shots[0]
    a = 0.1 + sp.open_latency_ms / 1000
    b = 0.2 + sp.close_latency_ms / 1000
    travel = sp.spray_travel_ms / 1000
    assert s.t_contact_ns == pytest.approx((a + travel) * 1e9)
    assert s.path_xy_mm[0, 0] == pytest.approx(sp.x_mm + 1000.0 * (a + travel))
    assert s.path_xy_mm[-1, 0] == pytest.approx(sp.x_mm + 1000.0 * (b + travel))
    assert s.radius_mm == sp.spot_diameter_mm / 2


def test_transitions_file_round_trip_and_errors(tmp_path):
    p = tmp_path / "coils.jsonl"
    p.write_text(
        '{"t_ns": 5, "coil": "front:1", "value": 1}\n# comment\n{"t_ns": 9, "coil": 1, "value": 0}\n'
    )
    assert load_transitions(p) == [
        OutputTransition(5, "front:1", True),
        OutputTransition(9, 1, False),
    ]
    p.write_text('{"t_ns": 5, "value": 1}\n')
    with pytest.raises(ValueError, match=r"coils\.jsonl:1:"):
        load_transitions(p)


@pytest.fixture(scope="module")
def pass_world(cfg):
    scen = Scenario(
        seed=21,
        distance_m=3.0,
        speed={"speed_mps": 0.6},
        weed_density_per_m2=25.0,
        stage="4-leaf",
        scale=0.25,
    )
    return World(cfg, scen)


@pytest.mark.slow
def test_oracle_treats_every_weed_and_spares_crops(pass_world, tmp_path):
    """With the paper's 10 mm target radius as tolerance, perfect timing treats every weed.

    Lanes are 44.4 mm apart (two stamp ranks offset by half a pitch: 22.2 mm), so a weed is at
    most 11.1 mm beside a bolt and 22.2 mm beside a spray spot: within radius + 10 mm.
    """
    rep = score(pass_world, oracle_transitions(pass_world), tolerance_mm=10.0)
    t5 = rep.table5()
    assert t5["stamping"]["total"] >= 2 and t5["spraying"]["total"] >= 8
    assert t5["stamping"]["treated"] == t5["stamping"]["total"]
    assert t5["spraying"]["treated"] == t5["spraying"]["total"]
    errs = np.array([w.error_mm for w in rep.weeds()])
    assert np.abs(errs[:, 0]).max() < 1.0  # along track: timing is perfect
    assert np.abs(errs[:, 1]).max() <= 22.3  # across: the lane grid
    # Without tolerance only the weeds within a bolt/spot radius of a lane's centre line count.
    strict = {
        p.plant_id: p
        for p in score(pass_world, oracle_transitions(pass_world), tolerance_mm=0.0).weeds()
    }
    for w in rep.weeds():
        r = 5.0 if w.tool == "stamping" else 15.0
        assert (
            strict[w.plant_id].covered == (abs(w.error_mm[1]) <= r - 1e-6)
            or abs(abs(w.error_mm[1]) - r) < 0.05
        )
    paths = write_report(rep, tmp_path)
    d = json.loads(paths["json"].read_text())
    assert d["table5"]["stamping"]["cell"] == t5["stamping"]["cell"]
    assert "Table 5" in paths["md"].read_text()
    assert paths["errors"].stat().st_size > 1000
    assert "| flat |" in combine_table5([rep])


def test_firing_at_crops_is_damage(pass_world):
    rep = score(pass_world, oracle_transitions(pass_world, include_crops=True), tolerance_mm=10.0)
    cd = rep.crop_damage()
    assert cd["total"] >= 5 and cd["damaged"] == cd["total"]


def test_uncompensated_latency_misses_small_weeds_at_speed(pass_world):
    rep = score(pass_world, oracle_transitions(pass_world, compensate=False), tolerance_mm=10.0)
    t5 = rep.table5()
    fr = pass_world.cfg.tools.front_stamp
    lag_mm = 600.0 * (fr.valve_latency_ms + fr.extend_ms) / 1000  # 0.6 m/s * 48 ms
    assert t5["stamping"]["treated"] < t5["stamping"]["total"]
    err = rep.hit_errors()["stamping"]
    assert err["mean_dx_mm"] == pytest.approx(-lag_mm, abs=1.0)  # the bolt lands ahead of the weed


def test_weeds_camera_1_never_saw_do_not_count():
    """The unit is 400 mm wide but camera 1 sees about 310 mm: a weed beside its view cannot be
    detected, so it is not in the rates; one inside it is, with the same perfect controller."""
    from unitconfig import load_unit_config

    cfg = load_unit_config()
    scenario = Scenario(
        seed=11, distance_m=2.0, scale=0.25, weed_density_per_m2=0.0, crop_missing_prob=1.0
    )
    inside = _spec(900_001, area=100.0, x=600.0, y=120.0)  # camera half-width ~155 mm
    beside = _spec(900_002, area=100.0, x=700.0, y=185.0)  # inside the 200 mm half-width
    world = World(cfg, scenario, extra_plants=[inside, beside])
    rep = score(world, oracle_transitions(world), tolerance_mm=10.0)
    ids = {p.plant_id for p in rep.plants}
    assert 900_001 in ids
    assert 900_002 not in ids
    assert rep.table5()["stamping"]["cell"] == "1/1"


def test_the_stem_rule_scores_weeds_at_their_stems():
    """``centre="stem"`` (the closed loop's rule): a weed is treated when a streak covers its stem.
    Shots aimed at the stems treat every weed by that rule; the report says which rule it used."""
    from unitconfig import load_unit_config

    cfg = load_unit_config()
    scenario = Scenario(
        seed=11, distance_m=2.0, scale=0.25, weed_density_per_m2=0.0, crop_missing_prob=1.0
    )
    weeds = [
        _spec(900_001 + i, area=100.0, x=500.0 + 150.0 * i, y=-60.0 + 40.0 * i) for i in range(4)
    ]
    world = World(cfg, scenario, extra_plants=weeds)
    centroids = {s.plant_id: world.plant_centre_mm(s) for s in weeds}
    # an oracle that aims at the stems: it locates plants by plant_centre_mm
    world.plant_centre_mm = lambda spec: (spec.x_mm, spec.y_mm)  # type: ignore[method-assign]
    at_stems = oracle_transitions(world)
    del world.plant_centre_mm
    rep = score(world, at_stems, tolerance_mm=10.0, centre="stem")
    assert {p.plant_id: p.centre_xy_mm for p in rep.plants} == {
        s.plant_id: (s.x_mm, s.y_mm) for s in weeds
    }
    assert rep.table5()["stamping"]["cell"] == "4/4"
    assert CENTRE_RULES["stem"] in rep.markdown()
    by_centroid = score(world, at_stems, tolerance_mm=10.0)
    for p in by_centroid.plants:
        assert p.centre_xy_mm == pytest.approx(centroids[p.plant_id])
    assert CENTRE_RULES["centroid"] in by_centroid.markdown()
    with pytest.raises(ValueError, match="centre"):
        score(world, at_stems, centre="middle")


def test_in_view_means_inside_camera_1s_image_columns():
    """A weed counts when its centre lies inside camera 1's image as the camera passes over it:
    a stem 1.5 px beside the image's edge column is out of view, one 1.5 px inside is in view (the
    edge found by projecting through the camera model, distortion included)."""
    from unitconfig import load_unit_config

    cfg = load_unit_config()
    scenario = Scenario(
        seed=11, distance_m=2.0, scale=1.0, weed_density_per_m2=0.0, crop_missing_prob=1.0
    )
    probe = World(cfg, scenario)
    cam1 = cfg.detection_camera
    x = 700.0
    t = probe.machine.pass_over(x, 0.0, cam1.x_mm, probe.end_s)[0]
    cam = probe.camera_in_field(cam1.id, t)

    def u_of(y: float) -> float:
        return float(cam.project(np.array([[x, y, 0.0]]))[0][0])

    # u runs toward -y: find the y of column -5 and of column +5 (left edge, +y side)
    lo, hi = 0.0, 300.0
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if u_of(mid) > 0.0 else (lo, mid)
    y_edge = lo
    mm_per_px = abs(y_edge - next(y for y in np.linspace(y_edge, 0.0, 400) if u_of(y) >= 1.0))
    outside = _spec(900_011, area=100.0, x=x, y=y_edge + 1.5 * mm_per_px)
    inside = _spec(900_012, area=100.0, x=x + 150.0, y=y_edge - 1.5 * mm_per_px)
    assert u_of(outside.y_mm) < 0.0 < u_of(inside.y_mm)
    world = World(cfg, scenario, extra_plants=[outside, inside])
    rep = score(world, oracle_transitions(world), tolerance_mm=10.0, centre="stem")
    assert 900_012 in {p.plant_id for p in rep.plants}
    assert 900_011 in {p.plant_id for p in rep.out_of_view}
