"""Step 4: tool lanes, along-track positions and latencies from rendered shot marks."""

from __future__ import annotations

import csv
import shutil

import pytest

from calibrate.compare import TOOL_QUANTITIES, tool_errors
from calibrate.errors import CalibrationRefused
from calibrate.tests.conftest import truth_text
from calibrate.tools import calibrate_tools
from calibrate.unitfile import apply_updates
from sim.calib_rehearsal import perturbation
from sim.calib_targets import write_tool_set
from unitconfig import parse_unit_config

pytestmark = pytest.mark.slow

OFFSET_MM = 1.0
LATENCY_MS = 1.0

#: the simulated unit's tools off their nominal values
TOOL_TRUTH = {
    ("tools.front_stamp", None): {
        "x_mm": -1003.4,
        "y0_mm": 179.1,
        "pitch_mm": 44.3,
        "valve_latency_ms": 11.5,
    },
    ("tools.rear_stamp", None): {"x_mm": -1047.2, "y0_mm": 153.9, "valve_latency_ms": 6.2},
    ("tools.spray", None): {
        "x_mm": -1152.6,
        "y0_mm": 176.4,
        "pitch_mm": 44.6,
        "open_latency_ms": 7.8,
    },
}


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    truth = apply_updates(truth_text(), TOOL_TRUTH)
    cfg = parse_unit_config(truth)
    d = write_tool_set(tmp_path_factory.mktemp("tools"), cfg, seed=3, scale=0.5)
    # the unit file to calibrate: true cameras (their poses are the pose step's), tools perturbed
    tools_only = {k: v for k, v in perturbation(cfg, seed=5).items() if k[0].startswith("tools.")}
    start_text = apply_updates(truth, tools_only)
    return cfg, (parse_unit_config(start_text), start_text), d


def test_tools_are_recovered_within_1_mm_and_1_ms(shots):
    truth, (start, start_text), d = shots
    before = tool_errors(truth, start)
    assert all(abs(e["x_mm"]) > 2 and abs(e["y0_mm"]) > 2 for e in before.values())
    res = calibrate_tools(d, start)
    assert res.marks_found == 6 * truth.unit.lanes
    calibrated = parse_unit_config(
        apply_updates(start_text, {(t, None): v for t, v in res.values().items()})
    )
    for table, e in tool_errors(truth, calibrated).items():
        for key in TOOL_QUANTITIES[table]:
            bound = LATENCY_MS if key.endswith("_ms") else OFFSET_MM
            if key == "pitch_mm":
                bound = OFFSET_MM / (truth.unit.lanes - 1)  # lane 8 within the offset bound
            assert abs(e[key]) < bound, (table, key, e)


def test_without_moving_shots_the_latency_is_refused(shots, tmp_path):
    _, (start, _), d = shots
    d2 = tmp_path / "standing"
    shutil.copytree(d, d2)
    rows = list(csv.DictReader((d / "shots.csv").open()))
    first = {(r["rank"], r["lane"]) for r in rows}
    keep, seen = [], set()
    for r in rows:  # the first shot of every lane and rank: the standing one
        if (r["rank"], r["lane"]) not in seen:
            keep.append(r)
            seen.add((r["rank"], r["lane"]))
    assert len(keep) == len(first)
    with (d2 / "shots.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, ["rank", "lane", "t_on_ms", "t_off_ms"])
        w.writeheader()
        w.writerows(keep)
    with pytest.raises(CalibrationRefused) as e:
        calibrate_tools(d2, start)
    assert str(e.value) == (
        "camera 1, tools: refused: rank front_stamp: 9 of 9 standing and 0 of 0 moving shots "
        "left a mark matched to them (one of each is needed)"
    )
