"""The OpenPLC adapter on the soft PLC: the PLC clock is OpenPLC's cycle counter (special register
%ML1025) times the task interval, and the application fires on it, both as application + adapter
directories and as the single file `softplc export --target openplc` makes for OpenPLC (located
arrays expanded into located scalars at the same addresses, the resource's programs run as one
generated program that owns the non-located globals).

The soft PLC accepts %ML0..%ML1023 only (OpenPLC's special registers from %ML1024 on are not
modelled), so the test loads a copy of platform/openplc with the counter moved to %ML1000 and
writes that register as OpenPLC's runtime would, once per cycle."""

from __future__ import annotations

from pathlib import Path

import pytest

from plc.export import export
from plc.regmap import registers_of
from plc.runtime import load
from plc.sources import APP_DIR, ST_SRC
from testkit.appdriver import (
    ACCEPTED,
    CMD_AUTO,
    DUPLICATE,
    MODE_AUTO,
    SPRAY,
    AppPlc,
    add,
    load_app,
)

OPENPLC_DIR = ST_SRC / "platform" / "openplc"
SPECIAL = "%ML1025"
EMULATED = "%ML1000"


@pytest.fixture(scope="module")
def openplc(tmp_path_factory: pytest.TempPathFactory) -> AppPlc:
    dst: Path = tmp_path_factory.mktemp("openplc")
    sources = sorted(OPENPLC_DIR.glob("*.st"))
    assert any(SPECIAL in p.read_text() for p in sources)
    for p in sources:
        (dst / p.name).write_text(p.read_text().replace(SPECIAL, EMULATED))
    return load_app(sources=[APP_DIR, dst])


@pytest.fixture(scope="module")
def exported(openplc: AppPlc, tmp_path_factory: pytest.TempPathFactory) -> AppPlc:
    """The single-file OpenPLC export (located arrays expanded), driven at the original addresses."""
    path = tmp_path_factory.mktemp("export") / "weeder.st"
    path.write_text(export("openplc").replace(SPECIAL, EMULATED))
    plc = AppPlc(load([str(path)], clock="virtual"))
    plc.exported_regs = plc.regs  # type: ignore[attr-defined]
    plc.regs = openplc.regs  # same addresses, the names of the application
    return plc


def _cycle(plc: AppPlc, count: int) -> None:
    plc.write("CycleCount", count)
    plc.scan(1)


def test_clock_is_cycle_count_times_interval(openplc: AppPlc) -> None:
    interval = openplc.rt.get("TaskIntervalUs")
    for count in (0, 1, 2, 12_345, 4_000_000_000):
        _cycle(openplc, count)
        assert openplc.clock_us() == count * interval
    assert openplc.read1("ScanTimeUs") == 0  # the counter does not move inside a scan


@pytest.fixture(params=["adapter", "export"])
def target(request: pytest.FixtureRequest, openplc: AppPlc) -> AppPlc:
    return openplc if request.param == "adapter" else request.getfixturevalue("exported")


def test_export_has_the_same_modbus_map_without_located_arrays(
    openplc: AppPlc, exported: AppPlc
) -> None:
    located = exported.rt.located
    assert all(v.count == 1 for v in located)

    def cells(regs):
        return {(r.table, a) for r in regs for a in range(r.first, r.last + 1)}

    assert cells(registers_of(located)) == cells(openplc.regs.values())


def test_application_fires_on_the_openplc_clock(target: AppPlc) -> None:
    openplc = target
    count = 10_000
    _cycle(openplc, count)
    openplc.set_input("EStopOk", True)
    openplc.set_input("MachineEnable", True)
    openplc.write("ClockSyncValid", 1)
    for bits in (0, CMD_AUTO, 0):
        openplc.write("CommandWord", bits)
        count += 1
        openplc.beat()
        _cycle(openplc, count)
    assert openplc.read1("Mode") == MODE_AUTO
    fire_us = (count + 20) * 1000
    openplc.send([add(SPRAY, 77, fire_us, 6, 15)])
    count += 1
    _cycle(openplc, count)
    assert openplc.read("MbxResult")[2] == ACCEPTED
    while not openplc.nozzles()[6]:
        count += 1
        _cycle(openplc, count)
        assert count * 1000 <= fire_us
    assert openplc.clock_us() == fire_us
    assert openplc.read("LastFireId")[SPRAY] == 77
    openplc.send([add(SPRAY, 77, fire_us + 500_000, 6, 15)])  # a retry in a new batch
    count += 1
    _cycle(openplc, count)
    assert openplc.read("MbxResult")[2] == DUPLICATE
