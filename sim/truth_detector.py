"""A perfect detector for tests and measurements: the simulator's ground truth of each frame as
detections (a real camera has no truth)."""

from __future__ import annotations

from typing import Any

import numpy as np

from vision.detection import Detection, FrameDetections

#: Least visible area (mm² on the ground) of a plant the truth detector reports: what the
#: learned detector's evaluation counts for recall (``min_visible_mm2`` of
#: ``vision.training``), so that "every plant a perfect detector finds" means the same there.
TRUTH_MIN_VISIBLE_MM2 = 20.0


class TruthDetector:
    """A perfect detector: it reads the simulator's ground truth of each frame (for tests and
    measurements only; a real camera has no truth), so that a pass with it measures the rest of
    the pipeline (tracker, Bayes filter, control, PLC, tools) and not the detector.

    It reports the plants a camera sees well enough to locate, as a camera sees them: the
    *visible part* of the plant in this frame (the frame's label image: the pixels where no other
    plant's leaves lie over it and inside the image), with that part's centroid, box and area,
    and the plant's true class. A plant is left out when less than ``min_visible`` of it shows
    (30 %: the rest is under taller leaves or outside the image) or less than ``min_area_mm2``;
    nothing of a hidden plant is ever reported. It does not split or merge plants (each truth
    plant is one detection, even when its leaves touch a neighbour's). ``label_flip`` is the chance of the wrong label.

    With ``stems`` (the default) each detection also carries the plant's stem: the projection of
    the point where the stem meets the ground (``PlantTruth.stem_px``), whenever that point lies
    inside the image, and None outside it (nothing can be seen there). A stem under another
    plant's leaves is reported too: the plant grows from there whatever covers it, and a
    stem-finding detector infers it from the leaves it sees, as the paper's does (Wu et al.,
    section 2: the detection system "has to provide the exact stem location"); only a plant that
    shows too little of itself to be reported at all (the floors above) gives no stem. The
    tracker then follows the stem and the tools aim at it (``stems=False``: the centroid of the
    visible part, as before stems were reported).

    The floor was 60 % while the tools aimed at the visible part's centroid, which for a plant
    partly hidden or cut lies 20-25 mm from the plant: ``min_visible=0`` then found more weeds
    but treated hardly more (stamping flat 1 m/s, seed 101, 10.5 m, centroid rule: never
    detected 12 -> 1 of 111, treated 69 -> 70, shots on nothing 19 -> 51). Aiming at the stems,
    the same pass scored at the stems (``centre="stem"``) gives, for the floors 0.6 / 0.3 / 0:
    treated 83 / 88 / 88 of 110, never detected 10 / 0 / 0, fired and missed 4 / 5 / 6, not
    planned 5 / 7 / 8, shots on nothing 8 / 8 / 31 (the column for 0 measured before the
    tracker's rule for partial views matched by their stem). So the floor is 30 %: every weed is
    found and the misses and wasted shots hardly rise; below it the glimpses of plants mostly
    under leaves add shots on nothing.

    Parameters
    ----------
    label_flip : float
        Probability of swapping crop and weed. Defaults to 0.
    min_visible : float
        Plants whose visible fraction (visible area over the whole plant's) is below this are not
        reported. Defaults to 0.3.
    seed : int
        Seed of the label flips. Defaults to 0.
    min_area_mm2 : float
        Plants with less than this visible on the ground (mm²) are not reported. Defaults to
        :data:`TRUTH_MIN_VISIBLE_MM2` (20 mm²).
    stems : bool
        Report each plant's stem pixel (``Detection.stem_px``) where it lies inside the image.
        Defaults to True.
    """

    def __init__(
        self,
        label_flip: float = 0.0,
        min_visible: float = 0.3,
        seed: int = 0,
        min_area_mm2: float = TRUTH_MIN_VISIBLE_MM2,
        stems: bool = True,
    ) -> None:
        if not 0.0 <= label_flip <= 1.0:
            raise ValueError(f"label_flip = {label_flip!r}: expected a probability")
        if not 0.0 <= min_visible <= 1.0:
            raise ValueError(f"min_visible = {min_visible!r}: expected a fraction in [0, 1]")
        if not min_area_mm2 > 0.0:
            raise ValueError(f"min_area_mm2 = {min_area_mm2!r}: expected > 0 (a hidden plant is "
                             "never seen)")  # fmt: skip
        self.label_flip = label_flip
        self.min_visible = min_visible
        self.min_area_mm2 = min_area_mm2
        self.stems = bool(stems)
        self.rng = np.random.default_rng(seed)

    def detect_frame(self, frame: Any) -> FrameDetections:
        """The detections of one simulated frame (``frame.truth`` must be set).

        Parameters
        ----------
        frame : cameras.Frame
            A frame of ``sim.World`` with its truth.

        Returns
        -------
        FrameDetections
            One detection per plant seen enough (see the class), in the truth's order.
        """
        truth = getattr(frame, "truth", None)
        if truth is None:
            raise ValueError(f"frame {frame.frame_id} has no ground truth: not a simulated frame")
        h, w = frame.image.shape[:2]
        dets = []
        for p in truth.plants:
            visible_mm2 = float(p.area_mm2 * p.visible)
            if p.area_px <= 0 or p.visible < self.min_visible or visible_mm2 < self.min_area_mm2:
                continue
            label = p.cls
            if self.label_flip and self.rng.random() < self.label_flip:
                label = "crop" if label == "weed" else "weed"
            u0, v0, u1, v1 = p.box_px
            stem = None
            if self.stems:
                su, sv = float(p.stem_px[0]), float(p.stem_px[1])
                if 0.0 <= su < w and 0.0 <= sv < h:
                    stem = (su, sv)
            dets.append(
                Detection(
                    centroid_px=(float(p.centroid_px[0]), float(p.centroid_px[1])),
                    box_px=(int(u0), int(v0), int(u1 - u0), int(v1 - v0)),
                    area_px=int(p.area_px),
                    label=label,
                    confidence=1.0,
                    t_exposure_ns=int(frame.t_exposure_ns),
                    frame_id=int(frame.frame_id),
                    camera_id=int(frame.camera_id),
                    area_mm2=visible_mm2,
                    stem_px=stem,
                )
            )
        return FrameDetections(
            frame.camera_id, frame.frame_id, frame.t_exposure_ns, tuple(dets), (w, h)
        )
