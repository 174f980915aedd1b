"""Shared fixtures of the soft PLC's tests (keep this file small)."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from testkit import ports


@pytest.fixture
def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (``testkit.ports``)."""
    return ports.free_port()


@pytest.fixture
def write_st(tmp_path: Path) -> Callable[[str, str], Path]:
    """Write ST source text to ``tmp_path/name`` and return the path."""

    def write(name: str, text: str) -> Path:
        p = tmp_path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
        return p

    return write


@pytest.fixture
def pty_pair(tmp_path: Path) -> Iterator[tuple[str, str]]:
    """Two linked pseudo-terminals (socat), as the two ends of a serial line."""
    if shutil.which("socat") is None:
        pytest.fail(
            "socat is needed for the RTU test (make test installs it: apt-get install socat)"
        )
    a, b = str(tmp_path / "ttyA"), str(tmp_path / "ttyB")
    proc = subprocess.Popen(
        ["socat", "-d", "-d", f"pty,raw,echo=0,link={a}", f"pty,raw,echo=0,link={b}"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # socat reports "starting data transfer loop" once both ends exist
        assert proc.stderr is not None
        for line in proc.stderr:
            if "starting data transfer loop" in line:
                break
        assert os.path.exists(a) and os.path.exists(b)
        yield a, b
    finally:
        proc.terminate()
        proc.wait(10)
