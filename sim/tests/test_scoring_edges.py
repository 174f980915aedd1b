"""The exact edge of the scorer's tolerance: the module docstring says a plant is covered when the
distance from its centre to the streak's centre line is *at most* the radius plus the tolerance.
Distances here are exact in binary floating point (axis-aligned, small integers), so a plant
exactly on the edge is covered and one a single ulp beyond it is not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.actuators import Actuation
from sim.plants import PlantSpec
from sim.scoring import score_plants, shot_outcomes

RADIUS_MM = 5.0


def _spec(pid: int, cls: str, x: float, y: float) -> PlantSpec:
    species = "broadleaf" if cls == "weed" else "sugar_beet"
    return PlantSpec(pid, cls, species, "2-leaf", x, y, 0.0, 100.0, 5.0, pid)


def _shot(length_mm: float = 0.0) -> Actuation:
    path = np.array([[0.0, 0.0], [length_mm, 0.0]])
    return Actuation("front", 0, 0, 1, 0, 1, RADIUS_MM, path, (0.0, 0.0))


def _covered(cls: str, x: float, y: float, tol: float, heart: float | None = None) -> bool:
    plants = [(_spec(1, cls, x, y), (x, y))]
    (res,) = score_plants(plants, [_shot(60.0)], 300.0, tolerance_mm=tol, crop_heart_mm=heart)
    return res.covered


@pytest.mark.parametrize("tol", [0.0, 3.0, 10.0])
def test_a_weed_exactly_at_radius_plus_tolerance_is_covered(tol: float) -> None:
    edge = RADIUS_MM + tol
    assert _covered("weed", 30.0, edge, tol)  # beside the streak's middle
    assert _covered("weed", 0.0, -edge, tol)  # beside its first point
    assert _covered("weed", 60.0 + edge, 0.0, tol)  # beyond its end, along the line
    beyond = math.nextafter(edge, math.inf)
    assert not _covered("weed", 30.0, beyond, tol)
    assert not _covered("weed", math.nextafter(60.0 + edge, math.inf), 0.0, tol)


def test_a_crop_exactly_at_radius_plus_crop_heart_is_damaged() -> None:
    edge = RADIUS_MM + 10.0
    assert _covered("crop", 30.0, edge, tol=0.0, heart=10.0)
    assert not _covered("crop", 30.0, math.nextafter(edge, math.inf), tol=0.0, heart=10.0)


def test_shot_outcomes_use_the_same_closed_edge() -> None:
    tol, heart = 3.0, 10.0
    s = _shot(60.0)
    on_edge = [(1, (30.0, RADIUS_MM + tol))]
    off_edge = [(2, (30.0, math.nextafter(RADIUS_MM + tol, math.inf)))]
    crop_edge = [(3, (30.0, -(RADIUS_MM + heart)))]
    (hit,) = shot_outcomes([s], on_edge, [], [], tol, heart)
    assert hit.outcome == "hit_scored_weed" and hit.weeds == (1,)
    (other,) = shot_outcomes([s], off_edge, on_edge, [], tol, heart)
    assert other.outcome == "hit_other_weed" and other.weeds == (1,)
    (crop,) = shot_outcomes([s], off_edge, [], crop_edge, tol, heart)
    assert crop.outcome == "hit_crop" and crop.crops == (3,)
    (none,) = shot_outcomes([s], off_edge, [], [], tol, heart)
    assert none.outcome == "hit_nothing"
