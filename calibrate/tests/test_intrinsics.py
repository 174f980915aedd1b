"""Step 1: intrinsics from rendered board views, starting from a perturbed unit file."""

from __future__ import annotations

import numpy as np
import pytest

from calibrate.errors import CalibrationRefused
from calibrate.intrinsics import calibrate_intrinsics
from calibrate.targets import CharucoSpec, ChessboardSpec
from calibrate.tests.conftest import truth_text
from calibrate.unitfile import apply_updates
from sim.calib_rehearsal import BOARD, perturbation
from sim.calib_targets import board_views
from unitconfig import parse_unit_config
from unitconfig.camera import CameraModel


def perturbed(camera_id: int):
    cfg = parse_unit_config(truth_text())
    return parse_unit_config(apply_updates(truth_text(), perturbation(cfg, seed=7))).camera(
        camera_id
    )


def named(views):
    return [(f"view{k:02d}", v.image) for k, v in enumerate(views)]


def max_distortion_gap_px(a: CameraModel, b: CameraModel) -> float:
    """Largest distance between where the two models' distortions put a pixel of ``a``'s ideal
    image, over a grid of the image (both with ``a``'s pinhole)."""
    u, v = np.meshgrid(np.linspace(0, a.width_px - 1, 17), np.linspace(0, a.height_px - 1, 13))
    px = np.column_stack([u.ravel(), v.ravel()])
    rays = a.camera_rays(px)
    b_same = CameraModel(
        0,
        a.width_px,
        a.height_px,
        a.fx_px,
        a.fy_px,
        a.cx_px,
        a.cy_px,
        b.distortion,
        np.eye(3),
        np.zeros(3),
    )
    back = b_same.project(rays * 500.0)
    return float(np.max(np.hypot(*(back - px).T)))


def test_focal_length_within_half_a_percent_at_the_units_resolution(truth_cfg):
    """Camera 3 (the strongest distortion), 10 ChArUco views at 1296 x 966 px."""
    true = truth_cfg.camera(3)
    start = perturbed(3)
    assert abs(start.fx_px / true.fx_px - 1) > 0.01  # the file starts 1-2 % off
    res = calibrate_intrinsics(named(board_views(true, BOARD, 10, seed=11)), BOARD, start)
    assert abs(res.fx_px / true.fx_px - 1) < 0.005
    assert abs(res.fy_px / true.fy_px - 1) < 0.005
    assert abs(res.cx_px - true.cx_px) < 5 and abs(res.cy_px - true.cy_px) < 5
    fitted = CameraModel.from_config(
        true.model_copy(update=res.values() | {"distortion": res.distortion})
    )
    assert max_distortion_gap_px(CameraModel.from_config(true), fitted) < 0.5
    assert res.rms_px < 0.2 and all(v.used for v in res.views)


@pytest.mark.slow
def test_chessboard_at_half_resolution_is_scaled_to_the_unit_file(truth_cfg):
    true = truth_cfg.camera(1)
    spec = ChessboardSpec(9, 6, 20.0)
    views = board_views(true, spec, 12, seed=5, scale=0.5)
    assert views[0].image.shape == (483, 648)
    res = calibrate_intrinsics(named(views), spec, perturbed(1))
    assert res.image_scale == 0.5 and res.width_px == true.width_px
    assert abs(res.fx_px / true.fx_px - 1) < 0.005
    assert abs(res.fy_px / true.fy_px - 1) < 0.005


def test_too_few_views_are_refused_naming_camera_and_step(truth_cfg):
    views = board_views(truth_cfg.camera(2), BOARD, 3, seed=2, scale=0.5)
    with pytest.raises(CalibrationRefused) as e:
        calibrate_intrinsics(named(views), BOARD, perturbed(2))
    msg = str(e.value)
    assert msg.startswith("camera 2, intrinsics: refused: 3 usable views of 3 (at least 6 needed)")
    assert "\n" not in msg


def test_a_board_out_of_focus_is_refused(truth_cfg):
    views = board_views(truth_cfg.camera(1), BOARD, 8, seed=3, scale=0.5, blur_px=2.0)
    with pytest.raises(CalibrationRefused) as e:
        calibrate_intrinsics(named(views), BOARD, perturbed(1))
    msg = str(e.value)
    assert msg.startswith("camera 1, intrinsics: refused: 0 usable views of 8")
    assert "out of focus" in msg and "edge width" in msg and "\n" not in msg


def test_no_board_found_is_refused(truth_cfg):
    views = board_views(truth_cfg.camera(1), BOARD, 6, seed=3, scale=0.5)
    other = CharucoSpec(11, 8, 20.0, 15.0, "DICT_6X6_250")  # the operator named the wrong board
    with pytest.raises(
        CalibrationRefused,
        match=r"^camera 1, intrinsics: refused: 0 usable views of 6 \(at least 6 needed\): 6 no board found$",
    ):
        calibrate_intrinsics(named(views), other, perturbed(1))


def test_sharp_views_pass_the_focus_check_and_a_slight_blur_too(truth_cfg):
    sharp = board_views(truth_cfg.camera(1), BOARD, 6, seed=8, scale=0.5)
    soft = board_views(truth_cfg.camera(1), BOARD, 6, seed=8, scale=0.5, blur_px=0.6)
    res = calibrate_intrinsics(named(sharp + soft), BOARD, perturbed(1), max_focal_std=1.0)
    assert all(v.used for v in res.views)
    assert max(v.edge_width_px for v in res.views[:6]) < min(v.edge_width_px for v in res.views[6:])
