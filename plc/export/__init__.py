"""plc.export: the PLC application for other runtimes (``softplc export --target ...``).

Targets (each takes the application directory and one platform adapter)::

    openplc      one .st file for OpenPLC v3's build (iec2c, glue, C compile)   adapter openplc
    plcopen-xml  PLCopen TC6 XML (Beremiz, the OpenPLC Editor)                   adapter openplc
    codesys      PLCopen TC6 XML for CODESYS V3 (Project > Import PLCopenXML)   adapter codesys
    twincat      PLCopen TC6 XML for TwinCAT 3 (PLC project > Import PLCopenXML) adapter twincat

``export(target)`` returns the text; :class:`ExportError` lists every problem as
``file:line: what; expected ...``. How an integrator loads each: ``docs/plc-export.md``.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from . import openplc, plcopen
from .sources import ExportError, Source, dependency_order, read
from .targets import TARGET_NAMES

ST_SRC = Path(__file__).resolve().parents[1] / "st_src"
APP_DIR = ST_SRC / "app"
PLATFORM_DIR = ST_SRC / "platform"


@dataclass(frozen=True)
class Target:
    name: str
    platform: str  # default adapter: a folder of plc/st_src/platform
    suffix: str  # of the output file
    summary: str


TARGETS = {
    t.name: t
    for t in (
        Target("openplc", "openplc", ".st", "one .st file for OpenPLC v3"),
        Target("plcopen-xml", "openplc", ".xml", "PLCopen TC6 XML (Beremiz, OpenPLC Editor)"),
        Target("codesys", "codesys", ".xml", "PLCopen TC6 XML for CODESYS V3"),
        Target("twincat", "twincat", ".xml", "PLCopen TC6 XML for TwinCAT 3"),
    )
}
assert list(TARGETS) == TARGET_NAMES


def platform_dirs() -> list[str]:
    return sorted(p.name for p in PLATFORM_DIR.iterdir() if p.is_dir() and any(p.glob("*.st")))


def sources_for(
    app: Path = APP_DIR, platform: str | Path = "openplc", extra: Sequence[Path] = ()
) -> list[Source]:
    """The application plus one adapter (a name under plc/st_src/platform or a directory)."""
    pdir = Path(platform)
    if not pdir.is_dir():
        pdir = PLATFORM_DIR / str(platform)
    if not pdir.is_dir() or not any(pdir.glob("*.st")):
        raise ExportError(
            [f"{platform}: no platform adapter there; expected one of {', '.join(platform_dirs())} "
             "or a directory of .st files"]
        )  # fmt: skip
    return read([Path(app), pdir, *extra])


def export(
    target: str,
    app: Path = APP_DIR,
    platform: str | Path | None = None,
    when: dt.datetime | None = None,
) -> str:
    """The application exported for ``target`` (a key of :data:`TARGETS`)."""
    if target not in TARGETS:
        raise ExportError([f"unknown target {target!r}; expected one of {', '.join(TARGETS)}"])
    srcs = sources_for(app, platform or TARGETS[target].platform)
    if target == "openplc":
        return openplc.export(srcs)
    return plcopen.export(srcs, when=when)


__all__ = [
    "APP_DIR",
    "TARGETS",
    "ExportError",
    "Source",
    "Target",
    "dependency_order",
    "export",
    "read",
    "sources_for",
]
