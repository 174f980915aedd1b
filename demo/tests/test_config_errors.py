"""A bad table of a part (gateway, tracker) stops ``python -m demo`` before anything starts: one
message naming file, line and key, exit 2, no traceback, no process left behind."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from unitconfig import DEFAULT_CONFIG_PATH

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.process
@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda t: t + "\n[gateway]\npace_writes = 3\n", "gateway.pace_writes"),
        (
            lambda t: t.replace("update_threshold_mm = 2.0", "update_threshold_mm = true"),
            "tracker.control.update_threshold_mm",
        ),
    ],
)
def test_a_bad_part_table_is_one_message(tmp_path: Path, edit, key: str) -> None:
    text = DEFAULT_CONFIG_PATH.read_text(encoding="utf-8")
    bad = edit(text)
    assert bad != text
    path = tmp_path / "unit.toml"
    path.write_text(bad, encoding="utf-8")
    for clock in ("wall", "virtual"):
        r = subprocess.run(
            [sys.executable, "-m", "demo", "--config", str(path), "--clock", clock,
             "--out", str(tmp_path / "out")],
            cwd=REPO, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert r.returncode == 2, r.stderr[-2000:]
        assert "Traceback" not in r.stderr
        assert f"{path}:" in r.stderr and key in r.stderr
        assert not (tmp_path / "out").exists()  # nothing started, nothing written
