"""The renderer's shortcuts change nothing: culled plant layers, cached poses, point heights."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import sim.plants as plants
import sim.render as render
from sim import Scenario, World
from sim.noise import ValueNoise


def _frames(cfg, n, **kw):
    scen = Scenario(**({"seed": 21, "duration_s": 2.0, "scale": 0.5} | kw))
    return list(itertools.islice(World(cfg, scen).frames(), n))


@pytest.mark.parametrize(
    ("kw", "occupancy_block"),
    [
        ({"stage": "mature", "terrain": "rough", "speed": {"speed_mps": 1.0}}, None),
        ({"stage": "4-leaf", "weed_density_per_m2": 60.0}, None),
        ({"stage": "2-leaf", "weed_density_per_m2": 80.0, "terrain": "rough"}, 1),
        ({"stage": "4-leaf", "weed_density_per_m2": 40.0}, 1),
    ],
)
def test_block_culling_gives_the_frames_of_whole_layer_regions(
    cfg, monkeypatch, kw, occupancy_block
):
    """Skipping the blocks of a layer that sample only empty texels is exact: every pixel, NIR,
    label and truth value equals the frame drawn with each layer's whole region remapped."""
    monkeypatch.setattr(render, "_CULL_MIN_PX", 0)  # cull every layer, however small
    if occupancy_block:  # texel-sized occupancy blocks: no slack left around the leaves
        monkeypatch.setattr(plants, "OCCUPANCY_BLOCK", occupancy_block)
        monkeypatch.setattr(render, "OCCUPANCY_BLOCK", occupancy_block)
    culled = _frames(cfg, 9, **kw)
    monkeypatch.setattr(render, "_CULL_MIN_PX", 1 << 40)  # never cull
    whole = _frames(cfg, 9, **kw)
    assert any(f.truth.plants for f in whole)
    for a, b in zip(culled, whole, strict=True):
        assert np.array_equal(a.image, b.image)
        assert (a.nir is None) == (b.nir is None)
        if a.nir is not None:
            assert np.array_equal(a.nir, b.nir)
        assert np.array_equal(a.truth.label, b.truth.label)
        assert a.truth.plants == b.truth.plants


def test_rectangles_cover_every_occupied_block():
    rng = np.random.default_rng(3)
    for _ in range(50):
        blocks = rng.uniform(size=(rng.integers(1, 40), rng.integers(1, 40))) < rng.uniform()
        covered = np.zeros_like(blocks)
        for r0, r1, c0, c1 in render.CameraRenderer._rects(blocks):
            assert 0 <= r0 < r1 <= blocks.shape[0] and 0 <= c0 < c1 <= blocks.shape[1]
            covered[r0:r1, c0:c1] = True
        assert not (blocks & ~covered).any()


def test_footprint_is_the_camera_models(cfg):
    world = World(cfg, Scenario(seed=2, duration_s=1.0, scale=0.5, terrain="rough"))
    for cid in world.camera_ids:
        ren = world._cams[cid].renderer
        cam = ren.pose_in_field(world.pose(0.4))
        assert np.array_equal(ren.footprint(cam), cam.ground_footprint(0.0, steps=4))
        assert ren.pose_in_field(world.pose(0.4)) is cam  # same pose: kept
        assert ren.pose_in_field(world.pose(0.45)) is not cam


def test_point_noise_and_heights_are_the_array_values(cfg):
    rng = np.random.default_rng(5)
    xs, ys = rng.uniform(-3000, 3000, 200), rng.uniform(-800, 800, 200)
    for cell in (900.0, 45.0, 2.5):
        noise = ValueNoise(17, cell)
        assert np.array_equal(
            noise.at(xs, ys), [noise.at_point(x, y) for x, y in zip(xs, ys, strict=True)]
        )
    field = World(cfg, Scenario(seed=2, duration_s=1.0, terrain="rough")).field
    many = field.height_mm(xs, ys)  # the vectorised path (more than a few points)
    assert np.array_equal(field.height_mm(xs[:4], ys[:4]), many[:4])
    assert all(float(field.height_mm(x, y)) == h for x, y, h in zip(xs, ys, many, strict=True))
