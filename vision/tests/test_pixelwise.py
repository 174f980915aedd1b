"""Contract v2 inputs and label maps: resampling, channel order, scaling, padding, weed share."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vision.pixelwise import model_input, weed_share


def _images(h=966, w=1296, seed=0):
    rng = np.random.default_rng(seed)
    return (
        rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
        rng.integers(0, 256, (h, w), dtype=np.uint8),
    )


def test_input_is_rgbn_scaled_resampled_by_area_and_zero_padded():
    image, nir = _images()
    x, (w, h) = model_input(image, nir, 0.5, 8)
    assert x.dtype == np.float32 and x.shape == (1, 4, 488, 648) and (w, h) == (648, 483)
    small = cv2.resize(image, (648, 483), interpolation=cv2.INTER_AREA)
    small_nir = cv2.resize(nir, (648, 483), interpolation=cv2.INTER_AREA)
    np.testing.assert_allclose(x[0, 0, :483], small[:, :, 2] / 255.0, atol=1e-6)  # R
    np.testing.assert_allclose(x[0, 1, :483], small[:, :, 1] / 255.0, atol=1e-6)  # G
    np.testing.assert_allclose(x[0, 2, :483], small[:, :, 0] / 255.0, atol=1e-6)  # B
    np.testing.assert_allclose(x[0, 3, :483], small_nir / 255.0, atol=1e-6)
    assert not x[0, :, 483:].any()  # padding rows


def test_input_without_nir_has_a_zero_nir_channel_and_factor_one_keeps_the_size():
    image, _ = _images(100, 150)
    x, (w, h) = model_input(image, None, 1.0, 16)
    assert x.shape == (1, 4, 112, 160) and (w, h) == (150, 100)
    assert not x[0, 3].any()
    np.testing.assert_allclose(x[0, 1, :100, :150], image[:, :, 1] / 255.0, atol=1e-6)


def test_bad_arguments_are_refused():
    image, nir = _images(20, 20)
    with pytest.raises(ValueError, match="factor"):
        model_input(image, nir, 0.0, 8)
    with pytest.raises(ValueError, match="multiple"):
        model_input(image, nir, 1.0, 0)


def test_weed_share_reads_the_valid_part_and_maps_it_onto_the_image():
    # 3 classes (soil, crop, weed) at stride 2 of a padded 8x16 input whose valid part is 6x12:
    # weed on the left half of the valid part, crop on the right; padding says weed (ignored)
    scores = np.zeros((1, 3, 4, 8), np.float32)
    scores[0, 2, :, :3] = 0.9
    scores[0, 1, :, :3] = 0.1
    scores[0, 1, :, 3:6] = 0.8
    scores[0, 2, :, 3:6] = 0.2
    scores[0, 2, :, 6:] = 1.0
    share = weed_share(scores, (12, 6), 2, 1, 2, (24, 12))
    assert share.shape == (12, 24) and share.dtype == np.float32
    assert np.all(share[:, :10] > 0.85) and np.all(share[:, 14:] < 0.25)
