"""The parameter list (GVL_Param in the CONFIGURATION) agrees with the literal array bounds and the
task interval that IEC 61131-3 / MatIEC make us write out, and its limits are ordered so that no
legal command can trip a safety limit."""

from __future__ import annotations

import re

from plc.sources import ST_SRC
from testkit.appdriver import AppPlc


def test_array_bounds_match_the_parameters(plc: AppPlc) -> None:
    rt = plc.rt
    lists = rt.get("ListCount")
    assert len(rt.get("Main.Lists")) == lists == len(rt.get("Main.Banks")) == 3
    for i in range(lists):
        assert len(rt.get(f"Main.Lists[{i}].Slot")) == rt.get("ListCapacity")
        assert len(rt.get(f"Main.Lists[{i}].Recent")) == rt.get("RecentIdCount")
        assert len(rt.get(f"Main.Banks[{i}].Act")) == rt.get("LanesPerRank")
    lanes = rt.get("LanesPerRank")
    assert len(rt.get("CylinderValve")) == len(rt.get("CylRetracted")) == 2 * lanes
    assert len(rt.get("NozzleValve")) == lanes
    assert len(rt.get("ShotCount")) == len(rt.get("Main.ValveState")) == 3 * lanes
    assert len(rt.get("ListCounters")) == lists * rt.get("CountersPerList")
    records = rt.get("MbxMaxRecords")
    assert len(rt.get("MbxRequest")) == rt.get("MbxHeaderWords") + records * rt.get(
        "MbxRecordWords"
    )
    assert len(rt.get("MbxResult")) == rt.get("MbxHeaderWords") + records
    ring = rt.get("OutcomeHeaderWords") + rt.get("OutcomeRingSize") * rt.get("OutcomeEntryWords")
    assert len(rt.get("OutcomeRing")) == ring
    assert ring <= 125  # the gateway reads the whole ring in one FC3 (one consistent snapshot)


def test_task_interval_matches_the_parameter(plc: AppPlc) -> None:
    rt = plc.rt
    assert [t.interval_us for t in rt.tasks] == [rt.get("TaskIntervalUs")]
    assert rt.get("TaskInterval") == rt.get("TaskIntervalUs")  # TIME read as microseconds
    plc.scan(1)
    before = plc.clock_us()
    plc.scan(10)
    assert plc.clock_us() - before == 10 * rt.get("TaskIntervalUs")
    # the OpenPLC adapter multiplies cycles by the same interval (a FUNCTION cannot read globals)
    text = (ST_SRC / "platform" / "openplc" / "F_PlcClockUs.st").read_text()
    cycle_us = re.search(r"CycleUs\s*:\s*LINT\s*:=\s*(\d+)", text)
    assert cycle_us and int(cycle_us.group(1)) == rt.get("TaskIntervalUs")


def test_limits_are_ordered(plc: AppPlc) -> None:
    g = plc.rt.get
    assert g("CylExtendMaxMs") < g("CylMaxOnMs")  # a configured extend never trips the guard
    assert g("SprayMaxMs") < g("NozzleMaxOnMs")  # nor does the longest spray a target may ask
    assert g("ManualMaxPulseMs") < min(g("CylMaxOnMs"), g("NozzleMaxOnMs"))
    for name in ("CylExtend", "CylRetract", "NozzleMinOff"):
        assert g(f"{name}MinMs") <= g(f"{name}DefaultMs") <= g(f"{name}MaxMs")
    assert g("CylSensorTimeoutMs") > g("CylRetractDefaultMs")
    assert g("FireToleranceUs") >= g(
        "TaskIntervalUs"
    )  # a busy actuator gets at least one more scan
    assert g("WatchdogTimeoutMs") > 100  # the gateway beats at least every 100 ms
