"""A short simulated pass through the sidecar with the field log as its observer: plants,
targets, fates and shots logged, located on the ground from simulated GNSS fixes (GGA sentences
of the simulator's true antenna position), exported as RFC 7946 GeoJSON, CSV and a weed map."""

from __future__ import annotations

import csv
import json
import math

import cv2
import pynmea2
import pytest

from fieldlog import FieldLog, NmeaParser, read_journal
from fieldlog.__main__ import main as cli
from fieldlog.export import CSV_COLUMNS, load, to_geojson
from fieldlog.gnss import from_enu, to_enu
from gateway.messages import Fate, FateMessage
from sim import Scenario, World
from sim.truth_detector import TruthDetector
from unitconfig import load_unit_config
from vision.delays import DelayInjector
from vision.sidecar import Sidecar
from vision.trace import Observers, PassTrace

pytestmark = pytest.mark.slow

SCALE = 0.25
ORIGIN = (52.2, 10.5)  # where the field frame's origin lies (lat, lon)
HEADING = math.radians(35.0)  # the field's x axis, counter-clockwise from east
ANTENNA_MM = (-300.0, 150.0)  # vehicle frame


def field_to_latlon(x_mm: float, y_mm: float) -> tuple[float, float]:
    c, s = math.cos(HEADING), math.sin(HEADING)
    return from_enu((c * x_mm - s * y_mm) / 1000, (s * x_mm + c * y_mm) / 1000, ORIGIN)


def latlon_to_field(lat: float, lon: float) -> tuple[float, float]:
    e, n = to_enu(lat, lon, ORIGIN)
    c, s = math.cos(HEADING), math.sin(HEADING)
    return (c * e + s * n) * 1000, (-s * e + c * n) * 1000


def _nmea_angle(v: float, pos: str, neg: str, width: int) -> tuple[str, str]:
    a = abs(v)
    d = int(a)
    return f"{d:0{width}d}{(a - d) * 60:010.7f}", pos if v >= 0 else neg


def gga(lat: float, lon: float, k: int) -> str:
    """A GGA sentence (RTK fixed) with its checksum, as a receiver sends it."""
    la, ns = _nmea_angle(lat, "N", "S", 2)
    lo, ew = _nmea_angle(lon, "E", "W", 3)
    fields = (f"1200{k // 10:02d}.{k % 10}0", la, ns, lo, ew, "4", "12", "0.7", "80.0", "M",
              "47.0", "M", "", "")  # fmt: skip
    return str(pynmea2.GGA("GN", "GGA", fields))


@pytest.fixture(scope="module")
def simulated_pass(tmp_path_factory):
    d = tmp_path_factory.mktemp("pass")
    cfg = load_unit_config()
    scen = Scenario.model_validate({"seed": 5, "distance_m": 2.0, "scale": SCALE,
                                    "speed": {"kind": "constant", "speed_mps": 0.5}})  # fmt: skip
    flog = FieldLog(d / "pass.jsonl", unit=cfg.unit.name, antenna_mm=ANTENNA_MM)
    trace = PassTrace()
    parser = NmeaParser()
    truth: dict[int, tuple[str, tuple[float, float]]] = {}
    k = 0
    with World(cfg, scen) as world:
        car = Sidecar(cfg, TruthDetector(), camera_scale=SCALE, delay=DelayInjector(0.1),
                      first_target_id=1, observer=Observers(trace, flog))  # fmt: skip
        flog.bind(car)
        trace.bind(car)
        for f in flog.watch(world).frames():
            if f.camera_id == 1:
                truth |= {p.plant_id: (p.cls, p.field_xy_mm) for p in f.truth.plants}
                if f.frame_id % 2 == 0:  # a 10 Hz receiver on the true antenna position
                    vx, vy, _ = f.truth.pose.vehicle_xyz_mm
                    yaw = math.radians(f.truth.pose.vehicle_rpy_deg[2])
                    c, s = math.cos(yaw), math.sin(yaw)
                    ax = vx + c * ANTENNA_MM[0] - s * ANTENNA_MM[1]
                    ay = vy + s * ANTENNA_MM[0] + c * ANTENNA_MM[1]
                    flog.on_fix(parser.parse(gga(*field_to_latlon(ax, ay), k), f.t_exposure_ns))
                    k += 1
            car.process(f)
            t_end = f.t_exposure_ns
        # the gateway's answers: a target is fired at its fire time (the ones whose tool comes
        # down before the pass ends, and one after it: placed at its weed)
        last = {m.target_id: m for m in trace.messages}
        live = [m for m in last.values() if m.action != "cancel"]
        fired = {m.target_id: m for m in live if m.t_fire_ns + trace.delays_ns[m.list] < t_end}
        after = [m for m in live if m.target_id not in fired]
        fired |= {m.target_id: m for m in after[:1]}
        for tid, m in fired.items():
            flog.on_fate(FateMessage(unit=cfg.unit.name, id=tid, seq=m.seq, fate=Fate.FIRED,
                                     final=True, t_ns=m.t_fire_ns, plc_code=1))  # fmt: skip
        flog.close()
        car.close()
    return d / "pass.jsonl", truth, trace, fired


def test_the_log_holds_plants_targets_fates_and_shots(simulated_pass):
    path, truth, trace, fired = simulated_pass
    recs = read_journal(path)
    kinds = [r["type"] for r in recs]
    assert kinds[0] == "header" and kinds[-1] == "end"
    plants = [r for r in recs if r["type"] == "plant"]
    assert {"weed", "crop"} <= {p["cls"] for p in plants} <= {"weed", "crop", "undecided"}
    detected = {d.object_id for d in trace.detections if d.object_id is not None}
    assert {p["object_id"] for p in plants} == detected  # every detected plant, once
    assert len(plants) == len(detected)
    assert {p["object_id"] for p in plants if p["cls"] == "weed"} == set(trace.weeds)
    assert {p["object_id"] for p in plants if p["cls"] == "crop"} == set(trace.crops)
    targets = [r for r in recs if r["type"] == "target"]
    assert len(targets) == len(trace.messages) > 0
    assert [t["target_id"] for t in targets] == [m.target_id for m in trace.messages]
    weeds = {p["object_id"] for p in plants if p["cls"] == "weed"}
    assert all(t["object_id"] in weeds for t in targets)
    fates = {r["object_id"]: r["kind"] for r in recs if r["type"] == "fate"
             and r["source"] == "control"}  # fmt: skip
    assert set(fates) == weeds
    assert fates == {o: trace.last_decision(o).kind for o in weeds}
    shots = [r for r in recs if r["type"] == "shot"]
    assert {s["target_id"] for s in shots} == set(fired)
    # a shot lands where the plan aimed the tool: at its weed, give or take the plan's prediction
    # error (the weed's y under the tool predicted at the last re-plan; measured up to 14 mm)
    where = {p["object_id"]: (p["x_w_mm"], p["y_w_mm"]) for p in plants}
    assert len([s for s in shots if "at_plant" not in s]) >= 3
    for s in shots:
        px, py = where[s["object_id"]]
        if s.get("at_plant"):
            assert (s["x_w_mm"], s["y_w_mm"]) == (px, py)
        else:
            assert math.hypot(s["x_w_mm"] - px, s["y_w_mm"] - py) < 20.0, s
    assert all(p["row_mm"] == p["x_w_mm"] and "odometry_mm" in p for p in plants)
    assert any("lat" in p for p in plants)  # located live once the fixes span a metre


def test_every_plant_is_located_where_the_simulator_put_it(simulated_pass):
    path, truth, _, _ = simulated_pass
    plog = load(path)
    assert plog.plants and all("lat" in p for p in plog.plants.values())
    for p in plog.plants.values():
        x, y = latlon_to_field(p["lat"], p["lon"])
        err, pid = min((math.hypot(x - v[1][0], y - v[1][1]), i) for i, v in truth.items())
        assert err < 5.0, (p, err)  # mm: tracker error plus GGA rounding
        assert truth[pid][0] == p["cls"] or p["cls"] == "undecided"


def test_geojson_is_rfc7946(simulated_pass, tmp_path):
    path, *_ = simulated_pass
    plog = load(path)
    fc = to_geojson(plog)
    geojson = pytest.importorskip("geojson")
    obj = geojson.loads(json.dumps(fc))
    assert obj.is_valid, obj.errors()
    # by hand: a FeatureCollection of Features, [lon, lat] positions, no crs member
    assert fc["type"] == "FeatureCollection" and "crs" not in fc
    kinds = {f["properties"]["kind"] for f in fc["features"]}
    assert kinds == {"plant", "shot", "track"}
    for f in fc["features"]:
        assert f["type"] == "Feature" and set(f) == {"type", "geometry", "properties"}
        g = f["geometry"]
        pts = [g["coordinates"]] if g["type"] == "Point" else g["coordinates"]
        for lon, lat in pts:
            assert abs(lon - ORIGIN[1]) < 1e-3 and abs(lat - ORIGIN[0]) < 1e-3
    lo0, la0, lo1, la1 = fc["bbox"]
    assert lo0 <= lo1 and la0 <= la1


def test_export_command_writes_geojson_csv_and_map(simulated_pass, tmp_path):
    path, *_ = simulated_pass
    out = tmp_path / "out"
    out.mkdir()
    rc = cli(["export", str(path), "--geojson", str(out / "p.geojson"), "--csv",
              str(out / "p.csv"), "--map", str(out / "p.png")])  # fmt: skip
    assert rc == 0
    plog = load(path)
    fc = json.loads((out / "p.geojson").read_text())
    assert len([f for f in fc["features"] if f["properties"]["kind"] == "plant"]) == len(
        plog.plants
    )
    with (out / "p.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len([r for r in rows if r["type"] == "plant"]) == len(plog.plants)
    assert len([r for r in rows if r["type"] == "shot"]) == len(plog.shots)
    treated = {r["object_id"] for r in rows if r["type"] == "plant" and r["treated"] == "True"}
    assert treated == {str(s["object_id"]) for s in plog.shots}
    img = cv2.imread(str(out / "p.png"))
    assert img is not None and img.shape[0] > 100 and img.shape[1] > 100
    assert cli(["export", str(tmp_path / "missing.jsonl"), "--csv", str(out / "x.csv")]) == 2
