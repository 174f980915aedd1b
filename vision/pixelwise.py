"""Model inputs and label maps of contract v2: one whole image in, class scores per pixel out.

See ``docs/vision-model-contract.md``. The input is the camera-1 image as one ``[1, 4, H, W]``
float32 tensor, channels R, G, B, NIR scaled to ``[0, 1]`` (grey level / 255; NIR 0 when the
camera has none), resampled by pixel-area averaging to the ground sampling distance the model
states (``input_mm_per_px``) and padded with zeros at the right and bottom to a multiple of
``size_multiple``. The output ``[1, K, H / s, W / s]`` holds class probabilities per pixel
(``s = output_stride``), in the metadata's class order.
"""

from __future__ import annotations

import logging
import math

import cv2
import numpy as np

logger = logging.getLogger(__name__)

CHANNELS_V2 = ("R", "G", "B", "NIR")


def model_size(width_px: int, height_px: int, factor: float) -> tuple[int, int]:
    """``(w, h)`` of an image of this size resampled by ``factor`` (at least 1 x 1)."""
    return max(1, round(width_px * factor)), max(1, round(height_px * factor))


def model_input(
    image_bgr: np.ndarray, nir: np.ndarray | None, factor: float, multiple: int
) -> tuple[np.ndarray, tuple[int, int]]:
    """The v2 input tensor of one image.

    Parameters
    ----------
    image_bgr : np.ndarray
        ``HxWx3 uint8`` BGR image.
    nir : np.ndarray or None
        ``HxW uint8`` NIR image registered to it, or None (the NIR channel is then 0).
    factor : float
        Resampling factor: the image's mm per pixel / the model's ``input_mm_per_px``
        (0.5 halves the image; 1 keeps it).
    multiple : int
        Height and width are padded with zeros (right and bottom) to a multiple of this.

    Returns
    -------
    tuple
        The ``[1, 4, Hp, Wp] float32`` tensor and ``(w, h)``, the size of the resampled image
        inside it (the rest is padding).
    """
    if factor <= 0:
        raise ValueError(f"factor must be > 0, got {factor}")
    if multiple < 1:
        raise ValueError(f"multiple must be >= 1, got {multiple}")
    h0, w0 = image_bgr.shape[:2]
    w, h = model_size(w0, h0, factor)
    if (w, h) != (w0, h0):
        interp = cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR
        image_bgr = cv2.resize(image_bgr, (w, h), interpolation=interp)
        nir = cv2.resize(nir, (w, h), interpolation=interp) if nir is not None else None
    hp, wp = math.ceil(h / multiple) * multiple, math.ceil(w / multiple) * multiple
    x = np.zeros((1, len(CHANNELS_V2), hp, wp), np.float32)
    for c in range(3):  # R, G, B from BGR
        np.multiply(image_bgr[:, :, 2 - c], 1.0 / 255.0, out=x[0, c, :h, :w])
    if nir is not None:
        np.multiply(nir, 1.0 / 255.0, out=x[0, 3, :h, :w])
    return x, (w, h)


def weed_share(
    scores: np.ndarray,
    valid_wh: tuple[int, int],
    stride: int,
    crop_index: int,
    weed_index: int,
    out_wh: tuple[int, int],
    blur_px: float = 0.0,
) -> np.ndarray:
    """``P(weed) / (P(crop) + P(weed))`` per pixel of the original image.

    Parameters
    ----------
    scores : np.ndarray
        The model output ``[1, K, Hp / s, Wp / s]``.
    valid_wh : tuple[int, int]
        ``(w, h)`` of the resampled image inside the padded input (:func:`model_input`).
    stride : int
        The model's ``output_stride``.
    crop_index, weed_index : int
        Positions of ``crop`` and ``weed`` in the class order.
    out_wh : tuple[int, int]
        ``(W, H)`` of the original image.
    blur_px : float, optional
        Gaussian sigma, in output pixels, of a smoothing of the share before it is resized
        (0: none). Defaults to 0.

    Returns
    -------
    np.ndarray
        ``HxW float32`` in ``[0, 1]``; > 0.5 where weed is the more probable plant class.
    """
    w = min(scores.shape[3], math.ceil(valid_wh[0] / stride))
    h = min(scores.shape[2], math.ceil(valid_wh[1] / stride))
    pc = scores[0, crop_index, :h, :w]
    pw = scores[0, weed_index, :h, :w]
    share = (pw / (pc + pw + 1e-6)).astype(np.float32)
    if blur_px > 0:
        share = cv2.GaussianBlur(share, (0, 0), blur_px)
    return cv2.resize(share, out_wh, interpolation=cv2.INTER_LINEAR)
