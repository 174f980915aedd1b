"""The truth detector is a perfect detector: every plant a camera sees enough of, from its
visible part; never a hidden one."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cameras.frame import PlantTruth
from sim.truth_detector import TRUTH_MIN_VISIBLE_MM2, TruthDetector


def _plant(pid: int, cls: str, visible: float, area_mm2: float, centroid=(100.0, 200.0),
           stem=(90.0, 190.0), area_px: int = 500) -> PlantTruth:  # fmt: skip
    u, v = centroid
    return PlantTruth(
        plant_id=pid, cls=cls, species="broadleaf", stage="4-leaf",
        centroid_px=centroid, box_px=(int(u) - 10, int(v) - 8, int(u) + 10, int(v) + 8),
        area_px=area_px, visible=visible, stem_px=stem, field_xy_mm=(0.0, 0.0),
        area_mm2=area_mm2, height_mm=20.0,
    )  # fmt: skip


def _frame(*plants: PlantTruth) -> SimpleNamespace:
    return SimpleNamespace(
        camera_id=1, frame_id=7, t_exposure_ns=1_000_000_000,
        image=np.zeros((966, 1296, 3), np.uint8), truth=SimpleNamespace(plants=plants),
    )  # fmt: skip


def test_a_weed_partly_under_a_crop_leaf_is_reported_from_its_visible_part() -> None:
    # 70 % of a 200 mm^2 weed shows beside a crop leaf: reported as the camera sees it
    weed = _plant(2, "weed", visible=0.7, area_mm2=200.0, centroid=(321.5, 412.25))
    crop = _plant(3, "crop", visible=1.0, area_mm2=900.0, centroid=(360.0, 420.0))
    fd = TruthDetector().detect_frame(_frame(weed, crop))
    assert [d.label for d in fd.detections] == ["weed", "crop"]
    d = fd.detections[0]
    assert d.centroid_px == (321.5, 412.25)  # the visible part's centroid, not the stem
    assert d.box_px == (311, 404, 20, 16)
    assert d.area_mm2 == pytest.approx(140.0)  # what shows, not the whole plant


def test_a_plant_with_too_little_showing_is_not_reported() -> None:
    half_hidden = _plant(4, "weed", visible=0.25, area_mm2=200.0)  # under the 30 % floor
    assert TruthDetector().detect_frame(_frame(half_hidden)).detections == ()
    assert TruthDetector(min_visible=0.6).detect_frame(_frame(_plant(5, "weed", visible=0.4,
                                                                     area_mm2=200.0))).detections == ()  # fmt: skip
    # without the fraction floor, what shows decides: 50 mm^2 is seen, 10 mm^2 and 0 are not
    hidden = _plant(2, "weed", visible=0.05, area_mm2=200.0)
    assert 200.0 * 0.05 < TRUTH_MIN_VISIBLE_MM2
    none = _plant(3, "weed", visible=0.0, area_mm2=200.0, area_px=0)
    fd = TruthDetector(min_visible=0.0).detect_frame(_frame(half_hidden, hidden, none))
    assert [d.area_mm2 for d in fd.detections] == [pytest.approx(50.0)]


def test_bad_floors_are_refused() -> None:
    with pytest.raises(ValueError, match="min_area_mm2"):
        TruthDetector(min_area_mm2=0.0)
    with pytest.raises(ValueError, match="min_visible"):
        TruthDetector(min_visible=1.5)


def test_the_stem_is_reported_where_it_lies_inside_the_image() -> None:
    # a weed partly under a crop leaf: its stem is where it grows, whatever covers it
    weed = _plant(2, "weed", visible=0.7, area_mm2=200.0, centroid=(321.5, 412.25),
                  stem=(330.0, 405.5))  # fmt: skip
    # a weed over the side edge: its stem lies outside the image, nothing locates it
    edge = _plant(3, "weed", visible=0.8, area_mm2=200.0, centroid=(5.0, 300.0), stem=(-4.0, 300.0))
    fd = TruthDetector().detect_frame(_frame(weed, edge))
    assert [d.stem_px for d in fd.detections] == [(330.0, 405.5), None]
    assert fd.detections[0].centroid_px == (321.5, 412.25)  # the centroid stays the visible part's
    assert [
        d.stem_px for d in TruthDetector(stems=False).detect_frame(_frame(weed)).detections
    ] == [None]
