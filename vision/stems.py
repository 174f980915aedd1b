"""Plants as instances found by their stems: model contract v3 and the decoding of its outputs.

A model of contract v3 (``docs/vision-model-contract.md``) reads the whole camera-1 image like a
v2 model and gives, at ``output_stride`` of its input, three maps:

- ``scores`` ``[1, K, h, w]``: class probabilities per pixel (soil, crop, weed);
- ``stems`` ``[1, C, h, w]``: per stem class (``stem_classes``), a map in ``[0, 1]`` that peaks
  at the stems of the plants of that class;
- ``offsets`` ``[1, 2, h, w]``: for each plant pixel, ``(dx, dy)`` in output pixels from it to the
  stem of the plant it belongs to.

:func:`decode` turns them into plants: the stems are the peaks of the stem maps; each vegetation
pixel votes, through its offset, for the stem it belongs to and joins the stem nearest its vote
(within ``vote_radius_mm``), so a weed that touches a beet leaf votes for its own stem and is a
plant of its own. Weed-class pixels that vote for a crop stem are split off as weeds (a weed is
never given away to a beet); pixels whose vote reaches no stem (a plant whose stem lies outside
the image, or whose peak was missed) form plants by connected components of their class, with the
median of their votes as the stem when it lies inside the image. A plant's class is the mean of
its pixels' weed share, with the same rule as the v2 route: a crop plant less sure than
``min_crop_confidence`` is a weed.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vision.classifier import (
    IMAGE_INPUT,
    SCORES_OUTPUT,
    ContractError,
    _dim_str,
    _probabilities,
    _session,
    _v2_metadata_problems,
    image_input_problems,
    read_metadata,
)
from vision.components import Component
from vision.pixelwise import CHANNELS_V2

logger = logging.getLogger(__name__)

CONTRACT_VERSION = 3
STEMS_OUTPUT = "stems"
OFFSETS_OUTPUT = "offsets"
#: How the outputs are read when the metadata's ``decode`` table does not say.
DECODE_DEFAULTS = {
    "stem_threshold": 0.3,
    "stem_min_distance_mm": 4.0,
    "vote_radius_mm": 8.0,
    "weed_share": 0.5,
    "absorb_mm": 0.0,
}
_DECODE_RANGES = {
    "absorb_mm": (0.0, 100.0),
    "stem_threshold": (0.0, 1.0),
    "weed_share": (0.0, 1.0),
    "stem_min_distance_mm": (0.0, 100.0),
    "vote_radius_mm": (0.0, 100.0),
}


def metadata_problems_v3(meta: dict[str, Any]) -> list[str]:
    """What the metadata of a contract-v3 model lacks (beyond the keys every version needs)."""
    problems = _v2_metadata_problems(meta)
    classes = meta.get("classes") if isinstance(meta.get("classes"), list) else []
    stem_classes = meta.get("stem_classes")
    if (
        not isinstance(stem_classes, list)
        or not stem_classes
        or not all(isinstance(c, str) for c in stem_classes)
        or len(set(stem_classes)) != len(stem_classes)
    ):
        problems.append(
            f"key 'stem_classes': expected a non-empty list of distinct class names, got "
            f"{stem_classes!r}"
        )
    else:
        unknown = [c for c in stem_classes if c not in classes]
        if unknown:
            problems.append(f"key 'stem_classes': {unknown} are not in 'classes' {classes}")
        missing = [c for c in ("crop", "weed") if c not in stem_classes]
        if missing:
            problems.append(f"key 'stem_classes': must contain crop and weed, missing {missing}")
    decode = meta.get("decode", {})
    if not isinstance(decode, dict):
        problems.append(f"key 'decode': expected an object, got {decode!r}")
    else:
        unknown = sorted(set(decode) - set(_DECODE_RANGES))
        if unknown:
            problems.append(
                f"key 'decode': unknown key(s) {unknown} (known: {sorted(_DECODE_RANGES)})"
            )
        for k, (lo, hi) in _DECODE_RANGES.items():
            v = decode.get(k, DECODE_DEFAULTS[k])
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not (lo < v < hi or (k == "absorb_mm" and v == 0))
            ):
                problems.append(f"key 'decode.{k}': expected a number in ({lo}, {hi}), got {v!r}")
    return problems


def check_contract_v3(session: Any, classes: list[str], n_stem: int, source: str) -> None:
    """Check the graph of a loaded model against contract v3.

    Raises
    ------
    ContractError
        With every difference found, naming ``source``.
    """
    problems: list[str] = []
    inputs = {i.name: i for i in session.get_inputs()}
    outputs = {o.name: o for o in session.get_outputs()}
    problems += image_input_problems(inputs)
    for name, channels, what in (
        (SCORES_OUTPUT, len(classes), f"the metadata classes {classes}"),
        (STEMS_OUTPUT, n_stem, "the metadata stem_classes"),
        (OFFSETS_OUTPUT, 2, "(dx, dy)"),
    ):
        if name not in outputs:
            problems.append(f"no output named '{name}' (found {sorted(outputs)})")
            continue
        o = outputs[name]
        if o.type != "tensor(float)":
            problems.append(f"output '{name}' dtype: expected tensor(float), got {o.type}")
        shape = list(o.shape)
        if len(shape) != 4:
            problems.append(f"output '{name}' shape: expected [1, C, h, w], got {_dim_str(shape)}")
        elif isinstance(shape[1], int) and shape[1] >= 0 and shape[1] != channels:
            problems.append(
                f"output '{name}' channels: {shape[1]} in the model, {channels} for {what}"
            )
    if problems:
        raise ContractError(f"{source} does not meet model contract v3: " + "; ".join(problems))


class StemModel:
    """An ONNX model of contract v3: class probabilities, stem maps and stem offsets per pixel.

    Parameters
    ----------
    model_path : str or Path
        The ONNX file.
    metadata_path : str or Path, optional
        Its metadata JSON. Defaults to ``model_path`` with suffix ``.json``.
    intra_op_threads : int, optional
        onnxruntime intra-op threads. Defaults to 1.

    Raises
    ------
    ContractError
        When the model or its metadata does not meet contract v3, or it does not load; the
        message names every difference.
    """

    contract_version = CONTRACT_VERSION

    def __init__(
        self,
        model_path: str | Path,
        metadata_path: str | Path | None = None,
        intra_op_threads: int = 1,
    ) -> None:
        if intra_op_threads < 1:
            raise ValueError(f"intra_op_threads must be >= 1, got {intra_op_threads}")
        self.model_path = Path(model_path)
        self.metadata_path = (
            Path(metadata_path) if metadata_path else self.model_path.with_suffix(".json")
        )
        if not self.model_path.is_file():
            raise ContractError(f"{self.model_path}: model file not found")
        meta = read_metadata(self.metadata_path, (CONTRACT_VERSION,))
        problems = metadata_problems_v3(meta)
        if problems:
            raise ContractError(f"{self.metadata_path}: " + "; ".join(problems))
        self.metadata = meta
        self.classes: list[str] = list(meta["classes"])
        self.stem_classes: list[str] = list(meta["stem_classes"])
        self.input_mm_per_px = float(meta["input_mm_per_px"])
        self.size_multiple = int(meta["size_multiple"])
        self.output_stride = int(meta["output_stride"])
        self.decode = {**DECODE_DEFAULTS, **meta.get("decode", {})}
        self.crop_index = self.classes.index("crop")
        self.weed_index = self.classes.index("weed")
        self._session = _session(self.model_path, intra_op_threads)
        check_contract_v3(self._session, self.classes, len(self.stem_classes), str(self.model_path))
        self._self_test()
        logger.info(
            "loaded model %s (contract v3): input %.4f mm/px, multiple %d, stride %d, classes %s, "
            "stems %s",
            self.model_path,
            self.input_mm_per_px,
            self.size_multiple,
            self.output_stride,
            self.classes,
            self.stem_classes,
        )

    def _self_test(self) -> None:
        """Run a ``[1, 4, 2m, 3m]`` input: every output must be ``[1, C, 2m/s, 3m/s]``; scores
        probabilities, stem maps in [0, 1], offsets finite."""
        m, s = self.size_multiple, self.output_stride
        h, w = 2 * max(m, 8), 3 * max(m, 8)
        x = np.zeros((1, len(CHANNELS_V2), h, w), np.float32)
        x[..., : w // 2] = 0.5
        try:
            scores, stems, offsets = self.predict(x)
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ContractError(f"{self.model_path}: a test image fails to run: {exc}") from None
        src = (
            f"{self.model_path}: for a [1, {len(CHANNELS_V2)}, {h}, {w}] input (output_stride {s})"
        )
        for name, a, c in (
            (SCORES_OUTPUT, scores, len(self.classes)),
            (STEMS_OUTPUT, stems, len(self.stem_classes)),
            (OFFSETS_OUTPUT, offsets, 2),
        ):
            if a.shape != (1, c, h // s, w // s):
                raise ContractError(
                    f"{src} output '{name}' has shape {list(a.shape)}, expected "
                    f"{[1, c, h // s, w // s]}"
                )
        ok, sums = _probabilities(scores)
        if not ok:
            raise ContractError(
                f"{src} output '{SCORES_OUTPUT}' must be probabilities per pixel (in [0, 1], "
                f"summing to 1 over axis 1), got sums in [{float(sums.min()):.3g}, "
                f"{float(sums.max()):.3g}]"
            )
        if not (np.all(np.isfinite(stems)) and stems.min() >= -1e-6 and stems.max() <= 1 + 1e-6):
            raise ContractError(
                f"{src} output '{STEMS_OUTPUT}' must lie in [0, 1], got "
                f"[{float(np.nanmin(stems)):.3g}, {float(np.nanmax(stems)):.3g}]"
            )
        if not np.all(np.isfinite(offsets)):
            raise ContractError(f"{src} output '{OFFSETS_OUTPUT}' must be finite")

    def predict(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``scores``, ``stems`` and ``offsets`` of a ``[1, 4, H, W]`` input (float32)."""
        out = self._session.run(
            [SCORES_OUTPUT, STEMS_OUTPUT, OFFSETS_OUTPUT],
            {IMAGE_INPUT: np.ascontiguousarray(image, np.float32)},
        )
        return tuple(np.asarray(a, np.float32) for a in out)  # type: ignore[return-value]


@dataclass(frozen=True)
class Instances:
    """The plants :func:`decode` found in one image.

    Attributes
    ----------
    labels : np.ndarray
        ``HxW int32`` of the image: the plant's index (1..n) on its pixels, 0 elsewhere.
    components : list[Component]
        The plants, index ``i + 1`` for entry ``i``.
    weed_share : list[float]
        Mean ``P(weed) / (P(crop) + P(weed))`` over each plant's pixels.
    stems_px : list[tuple[float, float] | None]
        Each plant's stem ``(x, y)`` in pixels of the image, None when it lies outside.
    from_peak : list[bool]
        Whether the stem is a peak of the stem maps (else the median of the plant's votes).
    stem_class : list[str | None]
        The class of the stem map that peaks there (None for a stem from votes).
    """

    labels: np.ndarray
    components: list[Component]
    weed_share: list[float]
    stems_px: list[tuple[float, float] | None]
    from_peak: list[bool]
    stem_class: list[str | None]


def find_peaks(
    stems: np.ndarray, threshold: float, min_distance_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stem peaks of ``[C, h, w]`` maps: local maxima above ``threshold``, at least
    ``min_distance_px`` apart over all classes (the higher kept), refined to sub-pixel by the
    centroid of the map around them. Returns ``x``, ``y`` (float, output pixels) and class."""
    r = max(1, int(round(min_distance_px)))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    best = stems.max(axis=0)
    mx = cv2.dilate(best, kernel)
    ys, xs = np.nonzero((best >= mx) & (best > threshold))
    if len(xs) == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0, np.int64)
    cls = stems[:, ys, xs].argmax(axis=0)
    # plateaus: keep one pixel of equal neighbours
    order = np.argsort(-best[ys, xs], kind="stable")
    keep: list[int] = []
    taken = np.zeros(best.shape, bool)
    for i in order:
        if taken[ys[i], xs[i]]:
            continue
        keep.append(i)
        y0, y1 = max(ys[i] - r, 0), ys[i] + r + 1
        x0, x1 = max(xs[i] - r, 0), xs[i] + r + 1
        taken[y0:y1, x0:x1] = True
    k = np.array(keep, np.int64)
    ys, xs, cls = ys[k], xs[k], cls[k]
    h, w = best.shape
    fx, fy = xs.astype(np.float64), ys.astype(np.float64)
    for j in range(len(k)):
        y0, y1 = max(ys[j] - 1, 0), min(ys[j] + 2, h)
        x0, x1 = max(xs[j] - 1, 0), min(xs[j] + 2, w)
        win = stems[cls[j], y0:y1, x0:x1].astype(np.float64)
        win = np.maximum(win - 0.5 * win.max(), 0.0)
        s = win.sum()
        if s > 0:
            gy, gx = np.mgrid[y0:y1, x0:x1]
            fx[j], fy[j] = (gx * win).sum() / s, (gy * win).sum() / s
    return fx, fy, cls


def decode(
    scores: np.ndarray,
    stems: np.ndarray,
    offsets: np.ndarray,
    mask: np.ndarray,
    *,
    valid_wh: tuple[int, int],
    image_wh: tuple[int, int],
    stride: int,
    crop_index: int,
    weed_index: int,
    stem_classes: list[str],
    out_mm_per_px: float,
    decode_params: dict[str, float],
    min_area_px: int,
) -> Instances:
    """The plants of one image from a v3 model's outputs and the image's vegetation mask.

    Parameters
    ----------
    scores, stems, offsets : np.ndarray
        The model's outputs (``[1, C, h, w]``).
    mask : np.ndarray
        ``HxW uint8`` vegetation mask of the image (1 on vegetation).
    valid_wh : tuple[int, int]
        ``(w, h)`` of the resampled image inside the model's padded input.
    image_wh : tuple[int, int]
        ``(W, H)`` of the image.
    stride : int
        The model's ``output_stride``.
    crop_index, weed_index : int
        Positions of crop and weed in the class order.
    stem_classes : list[str]
        The stem maps' classes.
    out_mm_per_px : float
        Ground size of an output pixel.
    decode_params : dict[str, float]
        ``stem_threshold``, ``stem_min_distance_mm``, ``vote_radius_mm`` and ``weed_share``
        (a pixel is weed where ``P(weed) / (P(crop) + P(weed))`` exceeds it; default 0.5).
    min_area_px : int
        Plants with fewer image pixels are dropped (noise).
    """
    W, H = image_wh
    wo = min(scores.shape[3], math.ceil(valid_wh[0] / stride))
    ho = min(scores.shape[2], math.ceil(valid_wh[1] / stride))
    fx, fy = valid_wh[0] / W, valid_wh[1] / H
    pc = scores[0, crop_index, :ho, :wo]
    pw = scores[0, weed_index, :ho, :wo]
    share = pw / (pc + pw + 1e-6)
    heat = np.ascontiguousarray(stems[0, :, :ho, :wo])
    px, py, pcls = find_peaks(
        heat,
        decode_params["stem_threshold"],
        decode_params["stem_min_distance_mm"] / out_mm_per_px,
    )
    n_peaks = len(px)
    # vegetation at the output resolution: any vegetation under the output pixel
    frac_map = cv2.resize(cv2.multiply(mask, 255), (wo, ho), interpolation=cv2.INTER_AREA).astype(
        np.float32
    ) * np.float32(1.0 / 255.0)
    veg = frac_map > 0
    vy, vx = np.nonzero(veg)
    tx = vx + offsets[0, 0, vy, vx]
    ty = vy + offsets[0, 1, vy, vx]
    owner = np.zeros(len(vx), np.int64)  # 1..n_peaks, 0: no stem reached
    if n_peaks:
        seeds = np.full((ho, wo), 255, np.uint8)
        iy = np.clip(np.round(py).astype(np.int64), 0, ho - 1)
        ix = np.clip(np.round(px).astype(np.int64), 0, wo - 1)
        seeds[iy, ix] = 0
        dist, lab = cv2.distanceTransformWithLabels(
            seeds, cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
        )
        peak_of_label = np.zeros(int(lab.max()) + 1, np.int64)
        peak_of_label[lab[iy, ix]] = np.arange(1, n_peaks + 1)
        inside = (tx > -0.5) & (tx < wo - 0.5) & (ty > -0.5) & (ty < ho - 0.5)
        rx = np.clip(np.round(tx).astype(np.int64), 0, wo - 1)
        ry = np.clip(np.round(ty).astype(np.int64), 0, ho - 1)
        near = inside & (dist[ry, rx] <= decode_params["vote_radius_mm"] / out_mm_per_px)
        owner[near] = peak_of_label[lab[ry[near], rx[near]]]
    weed_px = share[vy, vx] > decode_params.get("weed_share", 0.5)
    crop_stem = np.zeros(n_peaks + 1, bool)
    crop_stem[1:] = np.array([stem_classes[c] != "weed" for c in pcls], bool)
    # a weed pixel is never given to a crop stem: it joins the weeds without a stem
    owner[weed_px & crop_stem[owner]] = 0
    inst = np.zeros((ho, wo), np.int32)
    inst[vy, vx] = owner
    n = n_peaks
    stem_out: list[tuple[float, float] | None] = [
        (float(a), float(b)) for a, b in zip(px, py, strict=True)
    ]
    from_peak = [True] * n_peaks
    free = owner == 0
    stemless: list[int] = []
    if n_peaks:
        iy = np.clip(np.round(py).astype(np.int64), 0, ho - 1)
        ix = np.clip(np.round(px).astype(np.int64), 0, wo - 1)
    for is_weed in (True, False):
        sel = free & (weed_px == is_weed)
        if not sel.any():
            continue
        m = np.zeros((ho, wo), np.uint8)
        m[vy[sel], vx[sel]] = 1
        k, cc = cv2.connectedComponents(m, connectivity=8)
        if k <= 1:
            continue
        ids = cc[vy[sel], vx[sel]]
        sx, sy = tx[sel], ty[sel]
        qx, qy = vx[sel], vy[sel]
        # peaks inside each component (a weed component takes weed stems only)
        inside_of = cc[iy, ix] if n_peaks else np.zeros(0, np.int32)
        ok_peak = ~crop_stem[1:] if is_weed else np.ones(n_peaks, bool)
        order = np.argsort(ids, kind="stable")
        bounds = np.searchsorted(ids[order], np.arange(1, k + 1))
        target = np.zeros(len(ids), np.int64)
        for j in range(1, k):
            part = order[bounds[j - 1] : bounds[j]]
            mine = np.flatnonzero((inside_of == j) & ok_peak) if n_peaks else []
            if len(mine):
                # no vote reached a stem, but the component holds stems: nearest of them
                d2 = (qx[part, None] - px[None, mine]) ** 2 + (qy[part, None] - py[None, mine]) ** 2
                target[part] = mine[np.argmin(d2, axis=1)] + 1
                continue
            n += 1
            target[part] = n
            stem_out.append((float(np.median(sx[part])), float(np.median(sy[part]))))
            from_peak.append(False)
            if not is_weed:
                stemless.append(n)
        inst[qy, qx] = target
    absorb_px = decode_params.get("absorb_mm", 0.0) / out_mm_per_px
    if stemless and absorb_px >= 1:
        # crop fragments without a stem of their own join the plant they touch (a fragment of
        # crop pixels on a weed is part of that weed), up to absorb_mm from it
        free_map = np.isin(inst, stemless)
        grown = np.where(free_map, 0, inst)
        kernel = np.ones((3, 3), np.uint8)
        for _ in range(int(absorb_px)):
            reach = free_map & (grown == 0)
            if not reach.any():
                break
            dil = cv2.dilate(grown.astype(np.float32), kernel).astype(np.int32)
            take = reach & (dil > 0)
            if not take.any():
                break
            grown[take] = dil[take]
        joined = free_map & (grown > 0)
        inst[joined] = grown[joined]
    # sizes from the share of vegetation under each output pixel (no pass over the image)
    px_area = (W / wo) * (H / ho)
    veg_ids = inst[vy, vx]
    frac = frac_map[vy, vx]
    area = np.bincount(veg_ids, weights=frac, minlength=n + 1) * px_area
    sum_x = np.bincount(veg_ids, weights=frac * vx, minlength=n + 1)
    sum_y = np.bincount(veg_ids, weights=frac * vy, minlength=n + 1)
    share_sum = np.bincount(veg_ids, weights=share[vy, vx], minlength=n + 1)
    share_cnt = np.maximum(np.bincount(veg_ids, minlength=n + 1), 1)
    keep = np.flatnonzero(area[1:] >= max(1, min_area_px)) + 1
    remap = np.zeros(n + 1, np.int32)
    remap[keep] = np.arange(1, len(keep) + 1, dtype=np.int32)
    inst = remap[inst]
    # to the image: each image pixel takes the plant of the output pixel it lies in
    full = cv2.resize(inst, (W, H), interpolation=cv2.INTER_NEAREST)
    labels = np.zeros((H, W), np.int32)
    cv2.copyTo(full, mask, labels)
    comps: list[Component] = []
    shares: list[float] = []
    stems_px: list[tuple[float, float] | None] = []
    peaks: list[bool] = []
    stem_cls: list[str | None] = []
    if len(keep):
        from scipy import ndimage

        boxes = ndimage.find_objects(inst, max_label=len(keep))
        sx_, sy_ = W / wo, H / ho
        for new, old in enumerate(keep, start=1):
            sl = boxes[new - 1]
            a = float(area[old]) / px_area
            cx, cy = from_output_px(sum_x[old] / a, sum_y[old] / a, fx, fy, stride)
            x0, y0 = int(sl[1].start * sx_), int(sl[0].start * sy_)
            x1, y1 = min(W, math.ceil(sl[1].stop * sx_)), min(H, math.ceil(sl[0].stop * sy_))
            comps.append(
                Component(new, (float(cx), float(cy)), (x0, y0, x1 - x0, y1 - y0), int(area[old]))
            )
            shares.append(float(share_sum[old] / share_cnt[old]))
            s = stem_out[old - 1]
            sxf, syf = from_output_px(s[0], s[1], fx, fy, stride)
            inside = 0 <= sxf < W and 0 <= syf < H
            stems_px.append((float(sxf), float(syf)) if inside else None)
            peaks.append(from_peak[old - 1])
            stem_cls.append(stem_classes[int(pcls[old - 1])] if old <= n_peaks else None)
    return Instances(labels, comps, shares, stems_px, peaks, stem_cls)


def label_instances(
    inst: Instances, weed_share: float, min_crop_confidence: float, weed_stems_decide: bool
) -> tuple[list[str], list[float]]:
    """Class and confidence of each plant: weed when the mean weed share of its pixels exceeds
    ``weed_share``, when its crop share is under ``min_crop_confidence`` (an uncertain plant is
    a weed) or, with ``weed_stems_decide``, when it grows from a stem of the weed stem map."""
    labels, conf = [], []
    for q, sc in zip(inst.weed_share, inst.stem_class, strict=True):
        is_weed = (
            q > weed_share or 1.0 - q < min_crop_confidence or (weed_stems_decide and sc == "weed")
        )
        labels.append("weed" if is_weed else "crop")
        conf.append(q if is_weed else 1.0 - q)
    return labels, conf


def from_output_px(x: Any, y: Any, fx: float, fy: float, stride: int) -> tuple[Any, Any]:
    """An output pixel ``(x, y)`` of a model that resampled the image by ``(fx, fy)`` and
    outputs at ``stride``, in pixels of the image (integers at pixel centres)."""
    return (x + 0.5) * stride / fx - 0.5, (y + 0.5) * stride / fy - 0.5


def load_any_model(
    model_path: str | Path, metadata_path: str | Path | None = None, intra_op_threads: int = 1
) -> Any:
    """The model of the contract version its metadata states (v1, v2 or v3)."""
    from vision.classifier import load_model

    model_path = Path(model_path)
    meta_path = Path(metadata_path) if metadata_path else model_path.with_suffix(".json")
    if not model_path.is_file():
        raise ContractError(f"{model_path}: model file not found")
    meta = read_metadata(meta_path, (1, 2, 3))
    if meta["contract_version"] == CONTRACT_VERSION:
        return StemModel(model_path, meta_path, intra_op_threads)
    return load_model(model_path, meta_path, intra_op_threads)


def score_frames(detector: Any, frames: Any, mm_per_px: float, min_visible_mm2: float = 20.0):
    """Object-wise scores and stem errors (mm) of ``detector`` on rendered frames.

    The stem error of a plant is the distance, on the ground, between its truth stem and the
    stem of the detection that covers most of its pixels, when that detection is the plant
    (most of its pixels are the plant's) and reports a stem, and the truth stem lies in the image.
    """
    from vision.evaluation import ObjectScores, majority_id, overlaps, truth_tables

    scores = ObjectScores()
    errors: list[float] = []
    for f in frames:
        a = detector.analyse(f.image, f.nir)
        ovs = overlaps(a.labels, a.components, f.truth.label)
        cls, area, counted = truth_tables(f.truth.plants, mm_per_px, min_visible_mm2)
        scores.add_frame(a.predicted, ovs, cls, area, counted)
        if a.stems_px is None:
            continue
        best: dict[int, tuple[int, int]] = {}
        for i, ov in enumerate(ovs):
            pid = majority_id(ov)
            if pid and (pid not in best or ov[pid] > best[pid][1]):
                best[pid] = (i, ov[pid])
        h, w = f.truth.label.shape
        for p in f.truth.plants:
            if p.plant_id not in best or p.plant_id not in counted:
                continue
            sx, sy = p.stem_px
            if not (0 <= sx < w and 0 <= sy < h):
                continue
            s = a.stems_px[best[p.plant_id][0]]
            if s is not None:
                errors.append(math.hypot(s[0] - sx, s[1] - sy) * mm_per_px)
    return scores, errors


def validation_figures(unit_config: Any, model_path: Path, spec: Any) -> dict[str, Any]:
    """Object-wise scores and stem errors per stage on the validation seeds of ``spec``."""
    from vision.detector import Detector
    from vision.evaluation import ObjectScores
    from vision.training.dataset import scenario_frames
    from vision.training.train import pass_variation

    cam = unit_config.detection_camera
    det = Detector(classifier=StemModel(model_path), mm_per_px=cam.mm_per_px, width_px=cam.width_px)
    per: dict[str, tuple[ObjectScores, list[float]]] = {}
    for i, seed in enumerate(spec.val_seeds):
        stage = spec.stages[i % len(spec.stages)]
        scale = spec.scales[(i // len(spec.stages)) % len(spec.scales)]
        var = pass_variation(spec.seed, seed)
        frames = list(scenario_frames(unit_config, seed, stage, scale, spec.frames_per_seed, **var))
        s, e = score_frames(det, frames, cam.mm_per_px / scale, spec.min_visible_mm2)
        acc = per.setdefault(stage, (ObjectScores(), []))
        acc[0].merge(s)
        acc[1].extend(e)
    out: dict[str, Any] = {}
    for stage, (s, e) in sorted(per.items()):
        out[stage] = {
            **s.summary(),
            "stem_error_median_mm": round(float(np.median(e)), 2) if e else None,
            "stem_error_p90_mm": round(float(np.percentile(e, 90)), 2) if e else None,
            "stems_scored": len(e),
        }
    return {"objectwise_percent_and_stems": out, "seeds": list(spec.val_seeds)}
