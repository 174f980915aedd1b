"""Every step through ``python -m calibrate`` on the simulated unit, from a perturbed unit file."""

from __future__ import annotations

import csv
import io
import math
import shutil

import pytest

from calibrate.cli import main
from calibrate.compare import TOOL_QUANTITIES, errors, tool_errors
from calibrate.unitfile import apply_updates
from sim.calib_rehearsal import perturbation
from unitconfig import load_unit_config, parse_unit_config

pytestmark = pytest.mark.slow

FOCAL = 0.005  # fraction
POSITION_MM = 2.0
ANGLE_DEG = 0.2
TOOL_MM = 1.0
LATENCY_MS = 1.0


@pytest.fixture(scope="module")
def calibrated(rehearsal):
    """Run every step in order; (truth, before, after, outputs)."""
    before = load_unit_config(rehearsal.unit)
    outputs = []
    for args in rehearsal.step_args():
        out = io.StringIO()
        rc = main(args, out=out)
        assert rc == 0, args
        outputs.append((args[0], out.getvalue()))
    return load_unit_config(rehearsal.truth), before, load_unit_config(rehearsal.unit), outputs


def test_the_perturbed_file_is_off_by_more_than_the_bounds(calibrated):
    truth, before, _, _ = calibrated
    for cid, e in errors(truth, before).items():
        assert abs(e["fx_px"]) > 2 * FOCAL
        assert abs(e["height_mm"]) > POSITION_MM and abs(e["yaw_deg"]) > ANGLE_DEG
        assert abs(e["roll_deg"]) > ANGLE_DEG and abs(e["pitch_deg"]) > ANGLE_DEG
        if cid != 1:
            assert abs(e["x_mm"]) > POSITION_MM and abs(e["y_mm"]) > POSITION_MM


def test_every_camera_is_recovered_within_the_bounds(calibrated, rehearsal):
    truth, _, after, _ = calibrated
    for cid, e in errors(truth, after).items():
        assert abs(e["fx_px"]) < FOCAL and abs(e["fy_px"]) < FOCAL, (cid, e)
        for k in ("height_mm", "x_mm", "y_mm"):
            assert abs(e[k]) < POSITION_MM, (cid, k, e)
        for k in ("roll_deg", "pitch_deg", "yaw_deg"):
            assert abs(e[k]) < ANGLE_DEG, (cid, k, e)
        # the sonar offset: its readings' noise averaged (3 sigma) plus the height's bound
        with (rehearsal.out / "height" / f"cam{cid}" / "manifest.csv").open() as f:
            n = sum(1 for _ in csv.DictReader(f))
        sigma = truth.odometry.sonar_noise_mm / math.sqrt(n)
        assert abs(e["sonar_offset_mm"]) < POSITION_MM + 3 * sigma, (cid, e)


def test_every_tool_rank_is_recovered_within_the_bounds(calibrated):
    truth, before, after, _ = calibrated
    for e in tool_errors(truth, before).values():
        assert abs(e["x_mm"]) > 2 * TOOL_MM and abs(e["y0_mm"]) > 2 * TOOL_MM
    for table, e in tool_errors(truth, after).items():
        for key in TOOL_QUANTITIES[table]:
            if key.endswith("_ms"):
                assert abs(e[key]) < LATENCY_MS, (table, key, e)
            elif key == "pitch_mm":  # lane 8 within the offset bound
                assert abs(e[key]) < TOOL_MM / (truth.unit.lanes - 1), (table, key, e)
            else:
                assert abs(e[key]) < TOOL_MM, (table, key, e)


def test_each_step_shows_its_diff_keeps_a_backup_and_writes_a_report(calibrated, rehearsal):
    _, _, _, outputs = calibrated
    steps = [s for s, _ in outputs]
    assert steps == ["intrinsics"] * 3 + ["height"] * 3 + ["poses", "tools"]
    for step, text in outputs:
        assert text.startswith("--- ") and "+++ " in text, step
    assert "+fx_px = " in outputs[0][1] and "+sonar_offset_mm = " in outputs[3][1]
    assert "+yaw_deg = " in outputs[-2][1]
    assert "+valve_latency_ms = " in outputs[-1][1] and "+open_latency_ms = " in outputs[-1][1]
    assert (rehearsal.out / "unit.toml.bak").exists()
    reports = rehearsal.out / "reports"
    for name in ["intrinsics-cam1", "intrinsics-cam3", "height-cam2", "poses", "tools"]:
        md = (reports / f"{name}.md").read_text()
        assert "## Acceptance" in md and f"![residuals]({name}.png)" in md
        assert (reports / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _refused(args, unit, capsys):
    before = unit.read_text()
    rc = main(args, out=io.StringIO())
    err = capsys.readouterr().err
    assert rc == 2
    assert unit.read_text() == before
    lines = err.strip().splitlines()
    assert len(lines) == 1
    return lines[0]


def test_height_with_too_few_sonar_readings_is_refused(rehearsal, tmp_path, capsys):
    src = rehearsal.out / "height" / "cam2"
    d = tmp_path / "few"
    shutil.copytree(src, d)
    rows = list(csv.DictReader((src / "manifest.csv").open()))
    with (d / "manifest.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, ["image", "sonar_mm"])
        w.writeheader()
        w.writerows(rows[:: len(rows) // 15][:15])
    unit = tmp_path / "unit.toml"
    shutil.copy(rehearsal.truth, unit)
    line = _refused(
        [
            "height",
            "--unit",
            str(unit),
            "--camera",
            "2",
            "--images",
            str(d),
            "--field",
            str(rehearsal.out / "field-height.toml"),
            "--report-dir",
            str(tmp_path / "r"),
        ],
        unit,
        capsys,
    )
    assert line.startswith("camera 2, height: refused: sonar offset uncertain to ")
    assert "from 15 readings (at most 1 mm): take at least" in line
    assert not (tmp_path / "unit.toml.bak").exists()


def test_height_without_markers_is_refused(rehearsal, tmp_path, capsys):
    fld = tmp_path / "other.toml"
    fld.write_text(
        (rehearsal.out / "field-height.toml").read_text().replace("DICT_4X4_250", "DICT_6X6_250")
    )
    unit = tmp_path / "unit.toml"
    shutil.copy(rehearsal.truth, unit)
    line = _refused(
        [
            "height",
            "--unit",
            str(unit),
            "--camera",
            "1",
            "--images",
            str(rehearsal.out / "height" / "cam1"),
            "--field",
            str(fld),
            "--report-dir",
            str(tmp_path / "r"),
        ],
        unit,
        capsys,
    )
    assert line.startswith("camera 1, height: refused: no image of 3 shows 4 markers of ")


def test_poses_with_a_camera_that_never_saw_the_field_is_refused(rehearsal, tmp_path, capsys):
    src = rehearsal.out / "drive"
    d = tmp_path / "drive"
    shutil.copytree(src, d)
    rows = [r for r in csv.DictReader((src / "manifest.csv").open()) if r["camera"] != "3"]
    with (d / "manifest.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, ["camera", "image", "odometry_mm"])
        w.writeheader()
        w.writerows(rows)
    unit = tmp_path / "unit.toml"
    shutil.copy(rehearsal.truth, unit)
    line = _refused(
        [
            "poses",
            "--unit",
            str(unit),
            "--images",
            str(d),
            "--field",
            str(rehearsal.out / "field-drive.toml"),
            "--report-dir",
            str(tmp_path / "r"),
        ],
        unit,
        capsys,
    )
    assert line == (
        f"camera 3, poses: refused: no frame shows 2 markers of {rehearsal.out / 'field-drive.toml'}: "
        "drive the field under this camera"
    )


def test_compare_prints_every_camera_and_tool_rank(calibrated, rehearsal):
    out = io.StringIO()
    assert (
        main(["compare", "--truth", str(rehearsal.truth), "--unit", str(rehearsal.unit)], out=out)
        == 0
    )
    lines = out.getvalue().splitlines()
    assert sum(1 for ln in lines if ln.startswith(("| 1 |", "| 2 |", "| 3 |"))) == 3
    assert (
        sum(1 for ln in lines if ln.startswith(("| front_stamp", "| rear_stamp", "| spray"))) == 12
    )


def test_a_dry_run_shows_the_diff_and_writes_nothing(rehearsal, tmp_path):
    unit = tmp_path / "unit.toml"
    truth = rehearsal.truth.read_text()
    unit.write_text(apply_updates(truth, perturbation(parse_unit_config(truth), seed=2)))
    before = unit.read_text()
    out = io.StringIO()
    args = [
        "height",
        "--unit",
        str(unit),
        "--camera",
        "2",
        "--images",
        str(rehearsal.out / "height" / "cam2"),
        "--field",
        str(rehearsal.out / "field-height.toml"),
        "--report-dir",
        str(tmp_path / "r"),
        "--dry-run",
    ]
    assert main(args, out=out) == 0
    assert "+sonar_offset_mm = " in out.getvalue() and "dry run" in out.getvalue()
    assert unit.read_text() == before and not (tmp_path / "unit.toml.bak").exists()


def test_height_from_images_at_two_heights_is_refused(rehearsal, tmp_path, capsys):
    # camera 2 photographed at its height and 3 mm higher, as if the unit had moved between
    from sim.calib_rehearsal import HEIGHT_FIELD
    from sim.calib_targets import write_height_set

    truth = rehearsal.truth.read_text()
    cfg = parse_unit_config(truth)
    raised = parse_unit_config(
        apply_updates(truth, {("cameras", 2): {"height_mm": cfg.camera(2).height_mm + 3.0}})
    )
    d = tmp_path / "moved"
    d.mkdir()
    rows = []
    for k, c in enumerate((cfg, raised)):
        sub = tmp_path / f"set{k}"
        write_height_set(sub, c, 2, HEIGHT_FIELD, 2, 60, seed=4 + k, scale=0.5)
        for r in csv.DictReader((sub / "manifest.csv").open()):
            name = f"s{k}_{r['image']}"
            if not (d / name).exists():
                shutil.copy(sub / r["image"], d / name)
            rows.append({"image": name, "sonar_mm": r["sonar_mm"]})
    with (d / "manifest.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, ["image", "sonar_mm"])
        w.writeheader()
        w.writerows(rows)
    HEIGHT_FIELD.dump(tmp_path / "field.toml")
    unit = tmp_path / "unit.toml"
    shutil.copy(rehearsal.truth, unit)
    line = _refused(
        [
            "height",
            "--unit",
            str(unit),
            "--camera",
            "2",
            "--images",
            str(d),
            "--field",
            str(tmp_path / "field.toml"),
            "--report-dir",
            str(tmp_path / "r"),
        ],
        unit,
        capsys,
    )
    assert line.startswith("camera 2, height: refused: the camera's height varies by 1.")
    assert line.endswith("(at most 1 mm): the unit moved or the sheet did")
