"""Fixtures of the PLC application tests: the application on the soft PLC, virtual time.

Loading (parse, check, compile) takes about 2 s, so one runtime is loaded per session and each
test starts from a cold restart of it with an all-zero process image: every variable at its
initial value, nothing forced, as after a power cycle with a fresh gateway.
"""

from __future__ import annotations

from typing import Any

import pytest

from plc.runtime.image import TABLES
from testkit.appdriver import AppPlc, load_app


@pytest.fixture(scope="session")
def _runtime() -> Any:
    return load_app().rt


@pytest.fixture
def plc(_runtime: Any) -> AppPlc:
    """The application after a cold restart (SAFE, nothing pending, image zeroed)."""
    rt = _runtime
    with rt.io_lock:
        rt.unforce()
        for name in TABLES:
            table = rt.image.table(name)
            table[:] = [type(table[0])()] * len(table)
    rt.set_clock(offset_us=0, drift_ppm=0.0)
    rt.cold_restart()
    return AppPlc(rt)


@pytest.fixture
def auto(plc: AppPlc) -> AppPlc:
    """The application in AUTO: machine ready and moving, heartbeat running, clock sync valid."""
    plc.start_auto()
    return plc
