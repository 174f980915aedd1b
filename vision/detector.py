"""Plant detection and classification of one frame: mask, model, components.

Two routes, by the model's contract version (``docs/vision-model-contract.md``):

- v2 (the default model): the model labels every pixel of the image; the plants are the connected
  components of the vegetation pixels (NDVI mask) labelled crop and, separately, of those
  labelled weed, so that a weed that touches a beet leaf is a plant of its own;
- v1: the plants are the components of the vegetation mask, and the model labels each one from
  its patch.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from vision.classifier import Classifier, PixelClassifier
from vision.components import Component, find_components
from vision.config import VisionConfig
from vision.detection import Detection, FrameDetections
from vision.mask import vegetation_mask
from vision.patches import extract_patches
from vision.pixelwise import model_input, weed_share
from vision.stems import StemModel, decode, label_instances, load_any_model

logger = logging.getLogger(__name__)

DEFAULT_MM_PER_PX = 800.0 / 3340.0  # default camera 1: 800 mm above ground, fx = 3340 px
DEFAULT_WIDTH_PX = 1296


class FrameLike(Protocol):
    """What the detector reads of a frame (``sim.cameras.Frame`` or a real camera's)."""

    camera_id: int
    frame_id: int
    t_exposure_ns: int
    image: np.ndarray
    nir: np.ndarray | None


@dataclass(frozen=True)
class Analysis:
    """Everything the detector found in one image (what :meth:`Detector.detect` reports, and
    what the quality tests score).

    Attributes
    ----------
    mask : np.ndarray
        ``HxW uint8`` vegetation mask (1 on vegetation).
    labels : np.ndarray
        ``HxW int32``: the index of the plant component on its pixels, 0 elsewhere.
    components : list[Component]
        The plants, in label order.
    predicted : list[str]
        The class of each component.
    confidence : list[float]
        The probability of that class, in ``[0, 1]``.
    timings_ms : dict[str, float]
        Time of each stage (``mask``, ``classify``, ``components``).
    stems_px : list[tuple[float, float] | None] or None
        Each plant's stem ``(x, y)`` in pixels (None where it lies outside the image); None
        for models that give no stems (contract v1 and v2).
    """

    mask: np.ndarray
    labels: np.ndarray
    components: list[Component]
    predicted: list[str]
    confidence: list[float]
    timings_ms: dict[str, float]
    stems_px: list[tuple[float, float] | None] | None = None


def _size_px(config: VisionConfig, mm_per_px: float) -> tuple[int, int, float]:
    """Minimum area, grouping diameter and split core distance in pixels."""
    return (
        int(np.ceil(config.min_area_mm2 / (mm_per_px * mm_per_px))),
        round(config.group_mm / mm_per_px),
        config.split_core_mm / mm_per_px,
    )


def segment_image(
    image_bgr: np.ndarray, nir: np.ndarray | None, config: VisionConfig, mm_per_px: float
) -> tuple[np.ndarray, np.ndarray, list[Component], dict[str, float]]:
    """Vegetation mask, label image and plant components of one image, without a model.

    Returns
    -------
    tuple
        ``mask`` (``HxW uint8``), ``labels`` (``HxW int32``), the components, and the time of
        each stage in ms (``mask``, ``components``).
    """
    t0 = time.perf_counter()
    mask = vegetation_mask(image_bgr, nir, config, mm_per_px)
    t1 = time.perf_counter()
    min_area_px, group_px, core_px = _size_px(config, mm_per_px)
    labels, comps = find_components(mask, min_area_px, config.border_margin_px, group_px, core_px)
    t2 = time.perf_counter()
    return mask, labels, comps, {"mask": (t1 - t0) * 1e3, "components": (t2 - t1) * 1e3}


class Detector:
    """Finds the plants of a camera-1 frame and labels each as crop or weed.

    Parameters
    ----------
    config : VisionConfig, optional
        Thresholds, morphology, sizes and model. Defaults to ``VisionConfig()``.
    classifier : Classifier, PixelClassifier or StemModel, optional
        A loaded model of contract v1, v2 or v3; defaults to the one ``config`` names (the
        committed model if none).
    mm_per_px : float, optional
        Ground sampling distance at ``width_px``. Defaults to camera 1 of the default unit.
    width_px : int, optional
        Image width at which ``mm_per_px`` holds; frames of another width (a scaled simulator or
        a binned camera) are scaled accordingly. Defaults to 1296.
    base_dir : Path, optional
        Directory that a relative ``config.model_path`` is relative to. Defaults to the working
        directory.
    """

    def __init__(
        self,
        config: VisionConfig | None = None,
        *,
        classifier: Classifier | PixelClassifier | StemModel | None = None,
        mm_per_px: float = DEFAULT_MM_PER_PX,
        width_px: int = DEFAULT_WIDTH_PX,
        base_dir: Path | None = None,
    ) -> None:
        if mm_per_px <= 0:
            raise ValueError(f"mm_per_px must be > 0, got {mm_per_px}")
        if width_px <= 0:
            raise ValueError(f"width_px must be > 0, got {width_px}")
        self.config = config if config is not None else VisionConfig()
        if not isinstance(self.config, VisionConfig):
            raise ValueError(f"config must be a VisionConfig, got {type(config).__name__}")
        self.classifier = classifier or load_any_model(
            self.config.resolved_model_path(base_dir),
            self.config.resolved_metadata_path(base_dir),
            intra_op_threads=self.config.intra_op_threads,
        )
        self.mm_per_px_ref = mm_per_px
        self.width_px_ref = width_px
        #: contract v3: a plant that grows from a stem of the weed stem map is a weed
        self.weed_stems_decide = True

    @classmethod
    def from_unit_config(cls, unit_config: Any) -> Detector:
        """Build from a :class:`unitconfig.UnitConfig`: its ``[vision]`` table and camera 1."""
        config = unit_config.section("vision", VisionConfig)
        cam = unit_config.detection_camera
        source = unit_config.source
        return cls(
            config,
            mm_per_px=cam.mm_per_px,
            width_px=cam.width_px,
            base_dir=source.parent if source is not None else None,
        )

    def mm_per_px(self, image_width_px: int) -> float:
        """Ground sampling distance of an image of this width."""
        return self.mm_per_px_ref * self.width_px_ref / image_width_px

    def segment(
        self, image_bgr: np.ndarray, nir: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, list[Component], dict[str, float]]:
        """Vegetation mask, label image, plant components and stage times (ms) of one image."""
        return segment_image(image_bgr, nir, self.config, self.mm_per_px(image_bgr.shape[1]))

    @property
    def pixelwise(self) -> bool:
        """True when the model labels pixels (contract v2), False when it labels components."""
        return isinstance(self.classifier, PixelClassifier)

    @property
    def stemwise(self) -> bool:
        """True when the model finds plants by their stems (contract v3)."""
        return isinstance(self.classifier, StemModel)

    def classify(
        self,
        image_bgr: np.ndarray,
        nir: np.ndarray | None,
        labels: np.ndarray,
        components: list[Component],
    ) -> np.ndarray:
        """Class probabilities ``[N, K]`` of the components (the model's class order); contract
        v1 models only (a v2 model labels pixels: :meth:`analyse`)."""
        if self.pixelwise or self.stemwise:
            raise TypeError("classify() needs a contract v1 model; use analyse() for v2 and v3")
        patch, geometry = extract_patches(
            image_bgr,
            nir,
            labels,
            components,
            self.classifier.patch_size,
            self.config.patch_margin,
            self.mm_per_px(image_bgr.shape[1]),
        )
        return self.classifier.predict(patch, geometry)

    def analyse(self, image_bgr: np.ndarray, nir: np.ndarray | None) -> Analysis:
        """Mask, plant components, their classes and confidences, and stage times of one image."""
        if self.stemwise:
            return self._analyse_stems(image_bgr, nir)
        if self.pixelwise:
            return self._analyse_pixelwise(image_bgr, nir)
        mask, labels, comps, timings = self.segment(image_bgr, nir)
        t0 = time.perf_counter()
        probs = self.classify(image_bgr, nir, labels, comps)
        timings["classify"] = (time.perf_counter() - t0) * 1e3
        classes = self.classifier.classes
        best = probs.argmax(axis=1) if len(comps) else np.zeros(0, np.int64)
        return Analysis(
            mask,
            labels,
            comps,
            [classes[int(k)] for k in best],
            [float(probs[i, k]) for i, k in enumerate(best)],
            timings,
        )

    def _analyse_pixelwise(self, image_bgr: np.ndarray, nir: np.ndarray | None) -> Analysis:
        model = self.classifier
        h, w = image_bgr.shape[:2]
        mmpp = self.mm_per_px(w)
        t0 = time.perf_counter()
        mask = vegetation_mask(image_bgr, nir, self.config, mmpp)
        t1 = time.perf_counter()
        x, valid = model_input(image_bgr, nir, mmpp / model.input_mm_per_px, model.size_multiple)
        scores = model.predict(x)
        cfg = self.config
        blur_px = cfg.share_blur_mm / (model.input_mm_per_px * model.output_stride)
        share = weed_share(
            scores, valid, model.output_stride, model.crop_index, model.weed_index, (w, h), blur_px
        )
        weed = cv2.bitwise_and(cv2.compare(share, cfg.weed_share_threshold, cv2.CMP_GT), mask)
        crop = cv2.subtract(mask, weed)
        t2 = time.perf_counter()
        min_area_px, group_px, core_px = _size_px(self.config, mmpp)
        margin = self.config.border_margin_px
        weed_labels, weed_comps = find_components(weed, min_area_px, margin, group_px, core_px)
        if cfg.min_weed_confidence > 0 and weed_comps:
            weed_comps = self._absorb_doubtful_weeds(share, weed, crop, weed_labels, weed_comps)
        crop_labels, crop_comps = find_components(crop, min_area_px, margin, group_px, core_px)
        offset = int(crop_labels.max())
        labels = crop_labels
        np.add(weed_labels, offset, out=labels, where=weed_labels > 0)
        comps = crop_comps + [replace(c, index=c.index + offset) for c in weed_comps]
        on = mask > 0
        lab_on = labels[on]
        n = int(labels.max()) + 1
        weed_sum = np.bincount(lab_on, weights=share[on], minlength=n)
        count = np.maximum(np.bincount(lab_on, minlength=n), 1)
        mean_weed = weed_sum / count
        predicted, confidence = [], []
        for i, c in enumerate(comps):
            q = float(mean_weed[c.index])
            # a crop plant the model is unsure of is treated as a weed (min_crop_confidence)
            is_weed = i >= len(crop_comps) or 1.0 - q < cfg.min_crop_confidence
            predicted.append("weed" if is_weed else "crop")
            confidence.append(q if is_weed else 1.0 - q)
        t3 = time.perf_counter()
        timings = {
            "mask": (t1 - t0) * 1e3,
            "classify": (t2 - t1) * 1e3,
            "components": (t3 - t2) * 1e3,
        }
        return Analysis(mask, labels, comps, predicted, confidence, timings)

    def _analyse_stems(self, image_bgr: np.ndarray, nir: np.ndarray | None) -> Analysis:
        """Contract v3: the plants are the stems the model finds and the pixels that vote for
        them (``vision.stems.decode``)."""
        model = self.classifier
        h, w = image_bgr.shape[:2]
        mmpp = self.mm_per_px(w)
        cfg = self.config
        t0 = time.perf_counter()
        mask = vegetation_mask(image_bgr, nir, cfg, mmpp)
        t1 = time.perf_counter()
        x, valid = model_input(image_bgr, nir, mmpp / model.input_mm_per_px, model.size_multiple)
        scores, stems, offsets = model.predict(x)
        t2 = time.perf_counter()
        min_area_px = _size_px(cfg, mmpp)[0]
        inst = decode(
            scores,
            stems,
            offsets,
            mask,
            valid_wh=valid,
            image_wh=(w, h),
            stride=model.output_stride,
            crop_index=model.crop_index,
            weed_index=model.weed_index,
            stem_classes=model.stem_classes,
            out_mm_per_px=model.input_mm_per_px * model.output_stride,
            decode_params=model.decode,
            min_area_px=min_area_px,
        )
        comps, stems_px = inst.components, inst.stems_px
        margin = cfg.border_margin_px
        if margin > 0:
            keep = [
                i
                for i, c in enumerate(comps)
                if c.box_px[0] >= margin
                and c.box_px[1] >= margin
                and c.box_px[0] + c.box_px[2] <= w - margin
                and c.box_px[1] + c.box_px[3] <= h - margin
            ]
        else:
            keep = list(range(len(comps)))
        predicted, confidence = label_instances(
            inst, model.decode["weed_share"], cfg.min_crop_confidence, self.weed_stems_decide
        )
        predicted = [predicted[i] for i in keep]
        confidence = [confidence[i] for i in keep]
        t3 = time.perf_counter()
        timings = {
            "mask": (t1 - t0) * 1e3,
            "classify": (t2 - t1) * 1e3,
            "components": (t3 - t2) * 1e3,
        }
        return Analysis(
            mask,
            inst.labels,
            [comps[i] for i in keep],
            predicted,
            confidence,
            timings,
            [stems_px[i] for i in keep],
        )

    def _absorb_doubtful_weeds(
        self,
        share: np.ndarray,
        weed: np.ndarray,
        crop: np.ndarray,
        weed_labels: np.ndarray,
        weed_comps: list[Component],
    ) -> list[Component]:
        """Weed plants whose mean weed share is under ``min_weed_confidence`` and that touch crop
        pixels become crop pixels (a doubtful fragment on a beet leaf is part of the beet); the
        masks and label image are updated in place; returns the weed plants kept."""
        on = weed > 0
        n = int(weed_labels.max()) + 1
        mean = np.bincount(weed_labels[on], weights=share[on], minlength=n) / np.maximum(
            np.bincount(weed_labels[on], minlength=n), 1
        )
        doubtful = [c for c in weed_comps if mean[c.index] < self.config.min_weed_confidence]
        if not doubtful:
            return weed_comps
        near_crop = cv2.dilate(crop, np.ones((3, 3), np.uint8))
        absorbed = np.zeros(n, bool)
        for c in doubtful:
            x, y, bw, bh = c.box_px
            own = weed_labels[y : y + bh, x : x + bw] == c.index
            absorbed[c.index] = bool(near_crop[y : y + bh, x : x + bw][own].any())
        if not absorbed.any():
            return weed_comps
        moved = absorbed[weed_labels]
        crop[moved] = 1
        weed[moved] = 0
        weed_labels[moved] = 0
        return [c for c in weed_comps if not absorbed[c.index]]

    def detect(
        self,
        image_bgr: np.ndarray,
        nir: np.ndarray | None,
        *,
        frame_id: int = 0,
        t_exposure_ns: int = 0,
        camera_id: int = 1,
    ) -> FrameDetections:
        """Detect and label the plants of one image.

        Parameters
        ----------
        image_bgr : np.ndarray
            ``HxWx3 uint8`` BGR image.
        nir : np.ndarray or None
            ``HxW uint8`` NIR image registered to it, or None (excess green is used).
        frame_id, t_exposure_ns, camera_id : int
            Copied into every detection.
        """
        a = self.analyse(image_bgr, nir)
        mmpp = self.mm_per_px(image_bgr.shape[1])
        dets = tuple(
            Detection(
                centroid_px=c.centroid_px,
                box_px=c.box_px,
                area_px=c.area_px,
                label=label,
                confidence=conf,
                t_exposure_ns=int(t_exposure_ns),
                frame_id=int(frame_id),
                camera_id=int(camera_id),
                area_mm2=c.area_px * mmpp * mmpp,
                stem_px=stem,
            )
            for c, label, conf, stem in zip(
                a.components,
                a.predicted,
                a.confidence,
                a.stems_px if a.stems_px is not None else [None] * len(a.components),
                strict=True,
            )
        )
        h, w = image_bgr.shape[:2]
        return FrameDetections(
            camera_id=int(camera_id),
            frame_id=int(frame_id),
            t_exposure_ns=int(t_exposure_ns),
            detections=dets,
            image_size_px=(w, h),
            timings_ms=a.timings_ms,
        )

    def detect_frame(self, frame: FrameLike) -> FrameDetections:
        """:meth:`detect` on a camera frame object (``image``, ``nir``, ids and stamp)."""
        return self.detect(
            frame.image,
            frame.nir,
            frame_id=frame.frame_id,
            t_exposure_ns=frame.t_exposure_ns,
            camera_id=frame.camera_id,
        )
