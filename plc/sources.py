"""Where the PLC program lives in a checkout, and the one list of sources the soft PLC runs."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
ST_SRC = REPO / "plc" / "st_src"
APP_DIR = ST_SRC / "app"
"""The PLC application (portable IEC 61131-3 ST)."""
SOFTPLC_DIR = ST_SRC / "platform" / "softplc"
"""The soft PLC's platform adapter (each runtime has its own under ``plc/st_src/platform``)."""


def softplc_program() -> list[Path]:
    """The sources of the PLC program as the soft PLC runs it: the application plus the soft
    PLC's platform adapter (a new list each call)."""
    return [APP_DIR, SOFTPLC_DIR]
