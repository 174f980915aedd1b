"""House rules that tooling keeps: the import layers of `.importlinter` (docs/architecture.md)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _lint_imports() -> str:
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.fail("lint-imports (import-linter, the dev extra) is not installed in this venv")
    return exe


def test_import_layers_hold():
    """Every contract of `.importlinter` is kept: layers only point down, production code imports
    no test module (known breaches are listed there, each with the issue that removes it)."""
    run = subprocess.run(
        [_lint_imports(), str(REPO / ".importlinter"), "--no-cache"],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert "0 broken" in run.stdout


def test_a_new_upward_import_breaks_the_layers(tmp_path):
    """The check bites: with clocksync and the PLC link swapped in the layers, clocksync's use of
    the link points up and the same contract file fails, naming the import."""
    strict = (REPO / ".importlinter").read_text(encoding="utf-8")
    assert "    clocksync\n    plclink\n" in strict
    strict = strict.replace("    clocksync\n    plclink\n", "    plclink\n    clocksync\n")
    cfg = tmp_path / "strict.ini"
    cfg.write_text(strict, encoding="utf-8")
    run = subprocess.run(
        [_lint_imports(), str(cfg), "--no-cache"],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode != 0
    assert "clocksync.sync -> plclink.link" in run.stdout


def _ruff() -> str:
    exe = shutil.which("ruff", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.fail("ruff (the dev extra) is not installed in this venv")
    return exe


def test_ruff_check_and_format_are_clean():
    """The lint rules and the format of pyproject.toml hold for the whole tree (`make lint`)."""
    for args in (["check", "."], ["format", "--check", "."]):
        run = subprocess.run(
            [_ruff(), *args], cwd=REPO, capture_output=True, text=True, timeout=300
        )  # fmt: skip
        assert run.returncode == 0, f"ruff {' '.join(args)}:\n{run.stdout[-4000:]}{run.stderr}"


def test_ruff_check_bites(tmp_path):
    """The check finds an unused import in a file of the tree's configuration."""
    bad = tmp_path / "bad.py"
    bad.write_text("import os\n", encoding="utf-8")
    run = subprocess.run(
        [_ruff(), "check", "--config", str(REPO / "pyproject.toml"), str(bad)],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode != 0 and "F401" in run.stdout
