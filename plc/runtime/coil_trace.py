"""Coil trace: every change of a located BOOL output (%QX) with the PLC clock that published it.

A hardware-free run records what the valves would have done, so that the simulator can play the
outputs on the ground (``sim.actuators``) and score the treatment. The trace is a JSON-lines file,
one object per transition::

    {"t_plc_us": 1234567, "t_mono_ns": 98765432100, "name": "NozzleValve[4]", "coil": 28,
     "value": true}

``t_plc_us`` is the PLC clock (``SOFTPLC_CLOCK_US``) at the end of the scan that published the
change, which is when a real PLC's output card switches; ``t_mono_ns`` is the host's monotonic
clock at that moment (``time.monotonic_ns()``, the same clock in every process of the machine), the
physical time a simulator plays the output at (a virtual-time run gives the trace its simulated PC
clock instead: ``clock``). ``coil`` is the Modbus coil address.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

log = logging.getLogger(__name__)

__all__ = ["CoilTrace", "coil_names"]


def coil_names(rt: Any) -> dict[int, str]:
    """Modbus coil address -> element name (``CylinderValve[3]``) of every located %QX BOOL."""
    names: dict[int, str] = {}
    for lv in rt.located:
        if lv.area != "QX":
            continue
        first = lv.address * 8 + (lv.bit or 0)
        if lv.count == 1:
            names[first] = lv.name
        else:
            lo = _array_low_bound(lv.type_name)
            for k in range(lv.count):
                names[first + k] = f"{lv.name}[{lo + k}]"
    return names


def _array_low_bound(type_name: str) -> int:
    # "ARRAY[0..17] OF BOOL" -> 0; a named array type gives 0 (the register map says more)
    if "[" in type_name and ".." in type_name:
        try:
            return int(type_name.split("[", 1)[1].split("..", 1)[0])
        except ValueError:
            return 0
    return 0


class CoilTrace:
    """After-scan hook that writes each coil transition; attach with ``rt.after_scan.append``.

    Parameters
    ----------
    rt
        The runtime whose image is observed (the hook runs with ``rt.io_lock`` held).
    sink
        A path (the file is created, one JSON object per line, flushed per scan with changes)
        or a callable taking each transition dict.
    clock
        The PC clock of ``t_mono_ns``, a callable returning ns. Defaults to
        ``time.monotonic_ns``.
    """

    def __init__(
        self,
        rt: Any,
        sink: str | Path | Callable[[dict[str, Any]], None],
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self._rt = rt
        self._clock = clock
        self._names = coil_names(rt)
        if not self._names:
            raise ValueError("coil trace: the program has no located %QX BOOL output")
        self._addrs = sorted(self._names)
        self._last = [rt.image.coils[a] for a in self._addrs]
        self._file: IO[str] | None = None
        if callable(sink):
            self._emit = sink
        else:
            self._file = open(sink, "w", encoding="utf-8")  # noqa: SIM115 (closed in close())
            self._emit = self._write
        self.transitions = 0

    def _write(self, rec: dict[str, Any]) -> None:
        assert self._file is not None
        self._file.write(json.dumps(rec) + "\n")

    def __call__(self) -> None:
        coils = self._rt.image.coils
        changed = False
        t_us: int | None = None
        t_ns = 0
        for i, a in enumerate(self._addrs):
            v = coils[a]
            if v != self._last[i]:
                if t_us is None:
                    t_us = int(self._rt.plc_clock_us())
                    t_ns = self._clock()
                self._last[i] = v
                self._emit(
                    {
                        "t_plc_us": t_us,
                        "t_mono_ns": t_ns,
                        "name": self._names[a],
                        "coil": a,
                        "value": bool(v),
                    }
                )
                self.transitions += 1
                changed = True
        if changed and self._file is not None:
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
