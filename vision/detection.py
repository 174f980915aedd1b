"""What the detector delivers: one :class:`Detection` per plant, grouped per frame."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class Detection:
    """One plant found in one camera-1 frame.

    Attributes
    ----------
    centroid_px : tuple[float, float]
        Centre of mass ``(x, y)`` in pixels of the frame (x = column, y = row).
    box_px : tuple[int, int, int, int]
        Bounding box ``(x, y, width, height)`` in pixels.
    area_px : int
        Vegetation pixels of the plant.
    label : str
        The most probable class of the model (``"crop"`` or ``"weed"`` for the default model).
    confidence : float
        Probability of ``label``, in ``[0, 1]``.
    t_exposure_ns : int
        Capture (exposure) time of the frame it was computed on, the camera's monotonic clock.
    frame_id : int
        Id of that frame.
    camera_id : int
        Camera that took it. Defaults to 1.
    area_mm2 : float
        ``area_px`` on the ground at the camera's nominal height. Defaults to 0.0.
    stem_px : tuple[float, float] or None
        Where the plant's stem meets the ground, ``(x, y)`` in pixels of the frame, when the
        detector locates it (only inside the image); None when it does not (the default, and
        what the learned detectors report for now). The paper's detection system "has to provide
        the exact stem location": the tracker places and follows an object at its stem when its
        detections carry one (a ground point: unprojected at the ground's height), else at
        ``centroid_px``, and the tools aim there.
    """

    centroid_px: tuple[float, float]
    box_px: tuple[int, int, int, int]
    area_px: int
    label: str
    confidence: float
    t_exposure_ns: int
    frame_id: int
    camera_id: int = 1
    area_mm2: float = 0.0
    stem_px: tuple[float, float] | None = None


@dataclass(frozen=True, slots=True)
class FrameDetections:
    """The detections of one frame, with the capture stamp and when the result became ready.

    Attributes
    ----------
    camera_id, frame_id, t_exposure_ns : int
        Copied from the frame the result was computed on (never the time of delivery).
    detections : tuple[Detection, ...]
        One per plant.
    image_size_px : tuple[int, int]
        ``(width, height)`` of the frame.
    t_submitted_ns, t_started_ns, t_done_ns : int
        ``time.monotonic_ns()`` when the service accepted the frame, began labelling it and
        delivered the result (0 when run outside the service).
    timings_ms : dict[str, float]
        Time of each stage (``mask``, ``components``, ``classify``, ``delay``).
    """

    camera_id: int
    frame_id: int
    t_exposure_ns: int
    detections: tuple[Detection, ...]
    image_size_px: tuple[int, int]
    t_submitted_ns: int = 0
    t_started_ns: int = 0
    t_done_ns: int = 0
    timings_ms: dict[str, float] = field(default_factory=dict)

    @property
    def weeds(self) -> tuple[Detection, ...]:
        return tuple(d for d in self.detections if d.label == "weed")

    @property
    def crops(self) -> tuple[Detection, ...]:
        return tuple(d for d in self.detections if d.label == "crop")
