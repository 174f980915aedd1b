"""The command line, run in-process (render, show, oracle, score) and its errors."""

from __future__ import annotations

import json

import cv2
import pytest

from cameras.recording import ReplaySource
from sim.cli import main

SMALL = ["--scale", "0.25", "--seed", "3", "--density", "30"]


@pytest.mark.slow
def test_render_show_oracle_score(tmp_path, capsys):
    rec = tmp_path / "rec"
    assert main(["render", *SMALL, "--duration", "0.3", "--out", str(rec)]) == 0
    frames = list(ReplaySource(rec).frames())
    assert 3 * 6 <= len(frames) <= 3 * 7 and {f.camera_id for f in frames} == {1, 2, 3}
    png = tmp_path / "show.png"
    assert (
        main(
            [
                "show",
                *SMALL,
                "--duration",
                "1",
                "--all-cameras",
                "--frame",
                "5",
                "--nir",
                "--out",
                str(png),
            ]
        )
        == 0
    )
    img = cv2.imread(str(png))
    assert img.shape[0] == 3 * 242 + 2 * 6 and img.shape[1] == 2 * 324
    coils = tmp_path / "coils.jsonl"
    assert main(["oracle", *SMALL, "--distance", "2.5", "--speed", "0.5", "--out", str(coils)]) == 0
    assert coils.read_text().count("\n") > 4
    out = tmp_path / "report"
    assert (
        main(
            [
                "score",
                *SMALL,
                "--distance",
                "2.5",
                "--speed",
                "0.5",
                "--transitions",
                str(coils),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rep = json.loads((out / "report.json").read_text())
    for tool in ("stamping", "spraying"):
        assert rep["table5"][tool]["treated"] == rep["table5"][tool]["total"]
    assert "Treatment rates" in capsys.readouterr().out


def test_errors_name_the_key(tmp_path, capsys):
    bad = tmp_path / "s.toml"
    bad.write_text("duration_s = 1.0\nweed_density_per_m2 = -1\n")
    assert main(["show", "--scenario", str(bad), "--out", str(tmp_path / "x.png")]) == 2
    assert "s.toml: weed_density_per_m2:" in capsys.readouterr().err
    assert main(["render", *SMALL, "--speed", "3", "--out", str(tmp_path / "r")]) == 2
    assert "speed.speed_mps" in capsys.readouterr().err
