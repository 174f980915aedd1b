"""The closed loop on virtual time: the real sidecar, gateway, clock sync and ST program, stepped
by one simulated clock. A short pass runs twice, once through ``python -m demo --clock virtual``
(another process, another hash seed, another folder) and once in process with an observer on the
sidecar: the reports are the same bytes, and weeds were treated by the PLC's shots."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from demo.closed_loop import REPO, DemoOptions
from unitconfig import load_unit_config

PASS = {"seed": 3, "distance_m": 1.5, "scale": 0.5, "detector": "truth"}
FILES = ("report.json", "summary.json", "fates.json", "coils.jsonl", "report.md")


class Counting:
    """A sidecar observer that only counts (it must change nothing)."""

    def __init__(self) -> None:
        self.detections = 0
        self.objects: set[int] = set()
        self.events = 0
        self.messages = 0

    def on_detections(self, result: Any, object_ids: list[int | None], now_ns: int) -> None:
        self.detections += len(result.detections)
        self.objects |= {i for i in object_ids if i is not None}

    def on_tracker_events(self, events: Any, now_ns: int) -> None:
        self.events += 1

    def on_messages(self, msgs: list[Any], now_ns: int) -> None:
        self.messages += len(msgs)


@pytest.fixture(scope="module")
def passes(tmp_path_factory) -> dict[str, Any]:
    from demo.virtual import run_virtual

    a = tmp_path_factory.mktemp("virtual_a")
    b = tmp_path_factory.mktemp("virtual_b")
    env = dict(os.environ, PYTHONHASHSEED="7")
    cli = subprocess.run(
        [sys.executable, "-m", "demo", "--clock", "virtual", "--seed", str(PASS["seed"]),
         "--distance-m", str(PASS["distance_m"]), "--scale", str(PASS["scale"]),
         "--detector", PASS["detector"], "--out", str(a)],
        cwd=REPO, env=env, capture_output=True, text=True,
    )  # fmt: skip
    assert cli.returncode == 0, cli.stderr[-3000:]
    observer = Counting()
    summary = run_virtual(load_unit_config(), DemoOptions(**PASS, out_dir=b), observer=observer)
    return {"a": a, "b": b, "summary": summary, "observer": observer, "cli": cli}


@pytest.mark.process
def test_same_seed_same_report_byte_for_byte(passes) -> None:
    a: Path = passes["a"]
    b: Path = passes["b"]
    for name in FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    summary = json.loads((a / "summary.json").read_text(encoding="utf-8"))
    assert summary == json.loads(json.dumps(passes["summary"], default=str))
    assert summary["clock"] == "virtual"
    # nothing of where the run wrote or when: file names relative to the output folder
    assert summary["files"]["json"] == "report.json"
    assert str(a) not in (a / "summary.json").read_text(encoding="utf-8")


@pytest.mark.process
def test_targets_go_through_the_gateway_and_the_st_program_and_weeds_get_treated(passes) -> None:
    s = passes["summary"]
    table = s["report"]
    # both tools treat weeds, and no crop anywhere in the pass is hit
    assert int(table["stamping"]["treated"]) > 0 and int(table["spraying"]["treated"]) > 0, table
    assert s["crop_damage"]["damaged"] == 0 and s["crop_damage"]["total"] > 0, s["crop_damage"]
    assert s["shot_outcomes"].get("hit_crop", 0) == 0, s["shot_outcomes"]
    assert s["coil_transitions"] > 0  # the PLC switched valves
    fired = sum(c["fired"] for c in s["plc_counters"].values())
    assert fired > 0, s["plc_counters"]
    assert s["clock_sync"]["valid"]
    # every fate message kept per target: the gateway accepted targets into the PLC's lists
    fates = json.loads((passes["b"] / "fates.json").read_text(encoding="utf-8"))
    assert s["fate_messages"] == sum(len(v) for v in fates.values())
    assert any(m["fate"] == "accepted" for v in fates.values() for m in v)
    assert any(len(v) > 1 for v in fates.values())  # accepted, then updated or cancelled
    # the sidecar published every message it planned, and the gateway received each
    sc = s["sidecar"]["sidecar"]
    assert sc["published"] > 0 and sc["publish_errors"] == 0
    assert set(fates) <= {str(i) for i in range(1, 10_000)}  # first target id 1


@pytest.mark.process
def test_the_observer_saw_the_pipeline(passes) -> None:
    obs: Counting = passes["observer"]
    sc = passes["summary"]["sidecar"]
    assert obs.detections == sc["tracker"]["detections"] > 0
    assert obs.events == sc["sidecar"]["frames"]
    assert obs.messages == sc["sidecar"]["published"]
    assert obs.objects
