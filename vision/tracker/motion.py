"""Intra-camera motion estimation on the near-planar ground, with absolute scale (sonar) and
wheel-odometry fusion (paper section 4.2.3).

Between two consecutive frames of one camera, the ground moves rigidly in the image (a nadir
camera over near-planar ground; the yaw change of one frame interval, a few mrad, is left to the
fusion of the cameras' steps in :class:`PoseTrack`). The shift is found directly from the intensities at
a reduced resolution: phase correlation for a robust start, then a Gauss-Newton refinement of the
photometric error (``cv2.findTransformECC`` with a translation model: the ECC criterion is also
invariant to an affine change of brightness). The shift in pixels becomes a vehicle displacement
in mm through the camera model at the filtered sonar height, and is fused with the wheel odometry
by inverse variance. A shift the images cannot support (low phase-correlation peak, ECC failure,
or a disagreement with odometry beyond the gate) is rejected and odometry is used alone.

The plug point is ``method``: ``"ecc"`` (default), ``"phase"`` (phase correlation only), or any
callable ``(prev, cur) -> (du, dv, quality)`` working on float32 grey images at work scale.
"""

from __future__ import annotations

import bisect
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import cv2
import numpy as np

from vision.tracker.geometry import GroundCamera

logger = logging.getLogger(__name__)

ShiftFn = Callable[[np.ndarray, np.ndarray], tuple[float, float, float]]

_ECC_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 10, 1e-3)  # converges in a few
_ECC_MARGIN_PX = 12
_EXG_VEGETATION = 0.08  # excess green (2g - r - b) / (r + g + b) above this is a plant
_DILATE = np.ones((5, 5), np.uint8)


def to_work_gray(
    image: np.ndarray, scale: float, flatten: bool = True, soil_only: bool = True
) -> np.ndarray:
    """BGR (H, W, 3) or grey (H, W) uint8 -> float32 grey at ``scale`` (INTER_AREA).

    ``flatten`` divides by a low-pass of the image: the vignetting and the uneven lighting, which
    stay fixed in the image while the ground moves, would otherwise pull the estimated shift
    toward zero. ``soil_only`` (BGR only) replaces the vegetation (excess green) by a flat grey:
    plants stand above the ground, so they move faster in the image than the soil does and would
    make the ground motion read long (a few % with 4-leaf beets)."""
    if image.ndim not in (2, 3):
        raise ValueError(f"image of shape {image.shape}: expected (H, W) or (H, W, 3)")
    small = image
    if scale != 1.0:
        w = max(8, round(image.shape[1] * scale))
        h = max(8, round(image.shape[0] * scale))
        small = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    gray = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY) if small.ndim == 3 else small
    out = gray.astype(np.float32)
    veg = None
    if soil_only and small.ndim == 3:
        b, g, r = (small[:, :, i].astype(np.float32) for i in range(3))
        exg = (2 * g - r - b) / (r + g + b + 1.0)
        veg = cv2.dilate((exg > _EXG_VEGETATION).astype(np.uint8), _DILATE) > 0
    if flatten:
        h, w = out.shape
        tiny = cv2.resize(out, (8, 6), interpolation=cv2.INTER_AREA)
        low = cv2.resize(tiny, (w, h), interpolation=cv2.INTER_CUBIC)
        out = out / np.maximum(low, 1.0) * 128.0
    if veg is not None and veg.any():
        out[veg] = float(out[~veg].mean()) if (~veg).any() else 128.0
    return out


class PhaseShift:
    """Phase correlation with a Hanning window: ``(prev, cur) -> (du, dv, peak response)``."""

    def __init__(self) -> None:
        self._win: np.ndarray | None = None

    def __call__(self, prev: np.ndarray, cur: np.ndarray) -> tuple[float, float, float]:
        if self._win is None or self._win.shape != prev.shape:
            self._win = cv2.createHanningWindow(prev.shape[::-1], cv2.CV_32F)
        (du, dv), response = cv2.phaseCorrelate(prev, cur, self._win)
        return float(du), float(dv), float(response)


class EccShift:
    """Phase correlation start, then ECC translation refinement (sub-0.1 px at quarter size).

    Returns quality 0 when ECC does not converge or the overlap is too small."""

    def __init__(self, min_response: float = 0.05) -> None:
        self._phase = PhaseShift()
        self.min_response = min_response

    def __call__(self, prev: np.ndarray, cur: np.ndarray) -> tuple[float, float, float]:
        du, dv, response = self._phase(prev, cur)
        if response < self.min_response:
            return du, dv, response
        h, w = prev.shape
        mx = int(abs(du)) + _ECC_MARGIN_PX
        my = int(abs(dv)) + _ECC_MARGIN_PX
        if w - 2 * mx < 32 or h - 2 * my < 32:
            return du, dv, 0.0
        tmpl = prev[my : h - my, mx : w - mx]
        warp = np.array([[1, 0, du + mx], [0, 1, dv + my]], np.float32)
        try:
            _, warp = cv2.findTransformECC(
                tmpl, cur, warp, cv2.MOTION_TRANSLATION, _ECC_CRITERIA, None, 1
            )
        except cv2.error as exc:
            logger.debug("ECC did not converge (%s); phase correlation kept", exc)
            return du, dv, 0.0
        eu, ev = float(warp[0, 2]) - mx, float(warp[1, 2]) - my
        if math.hypot(eu - du, ev - dv) > 2.0:  # ECC walked away from the correlation peak
            return du, dv, 0.0
        return eu, ev, response


SHIFT_METHODS: dict[str, Callable[[], ShiftFn]] = {"ecc": EccShift, "phase": PhaseShift}


class SonarFilter:
    """Exponentially filtered camera height from one sonar (range minus the calibrated offset)."""

    def __init__(self, nominal_height_mm: float, offset_mm: float, gain: float) -> None:
        if not 0.0 < gain <= 1.0:
            raise ValueError(f"gain = {gain!r}: expected 0 < gain <= 1")
        self.height_mm = nominal_height_mm
        self.offset_mm = offset_mm
        self.gain = gain
        self.readings = 0

    def add(self, range_mm: float) -> float:
        if not math.isfinite(range_mm) or range_mm <= 0:
            logger.warning("sonar range %r mm rejected: expected a positive number", range_mm)
            return self.height_mm
        h = range_mm - self.offset_mm
        self.readings += 1
        # running mean until 1/gain readings, then exponential: no start-up transient
        self.height_mm += max(self.gain, 1.0 / self.readings) * (h - self.height_mm)
        return self.height_mm


class Odometry:
    """Wheel odometry: cumulative forward distance (mm) against time; interpolated."""

    def __init__(self, keep: int = 4096) -> None:
        self._t: list[int] = []
        self._s: list[float] = []
        self._keep = keep

    def add(self, t_ns: int, distance_mm: float) -> None:
        if self._t and t_ns <= self._t[-1]:
            logger.debug("odometry reading at %d ns not after the last one; ignored", t_ns)
            return
        self._t.append(t_ns)
        self._s.append(distance_mm)
        if len(self._t) > self._keep:
            del self._t[: len(self._t) - self._keep]
            del self._s[: len(self._s) - self._keep]

    def distance_at(self, t_ns: int) -> float | None:
        """Distance at ``t_ns``, interpolated (extrapolated by at most one reading interval)."""
        n = len(self._t)
        if n == 0:
            return None
        if n == 1:
            return self._s[0]
        i = bisect.bisect_left(self._t, t_ns)
        i = min(max(i, 1), n - 1)
        t0, t1 = self._t[i - 1], self._t[i]
        span = t1 - t0
        if t_ns > t1 + span or t_ns < t0 - span:
            return None
        return self._s[i - 1] + (self._s[i] - self._s[i - 1]) * (t_ns - t0) / span

    def displacement(self, t_from_ns: int, t_to_ns: int) -> float | None:
        a, b = self.distance_at(t_from_ns), self.distance_at(t_to_ns)
        return None if a is None or b is None else b - a


@dataclass(frozen=True)
class MotionStep:
    """Displacement between two frame times (mm) of the vehicle point under one camera (the
    ground under the camera moved by minus this), the camera's position, and the source."""

    t_from_ns: int
    t_to_ns: int
    dx_mm: float
    dy_mm: float
    var_x_mm2: float
    var_y_mm2: float
    source: str  # "fused", "visual", "odometry", "none"
    quality: float = 0.0
    cam_x_mm: float = 0.0  # where the camera that measured it sits in the vehicle frame
    cam_y_mm: float = 0.0


class IntraCameraEstimator:
    """Displacement of the vehicle between consecutive frames of one camera.

    Parameters
    ----------
    camera : GroundCamera
        The camera at full resolution (the shift is scaled back from ``work_scale``).
    work_scale : float
        Resolution of the estimation, e.g. 0.25. Defaults to 0.25.
    method : str or callable
        ``"ecc"``, ``"phase"`` or a callable ``(prev, cur) -> (du, dv, quality)``.
        Defaults to ``"ecc"``.
    min_quality : float
        Below this phase-correlation response the visual estimate is rejected. Defaults to 0.05.
    visual_sigma_px : float
        1-sigma of a visual shift at work scale. Defaults to 0.1.
    odometry_sigma_frac : float
        1-sigma of an odometry step relative to its length. Defaults to 0.03.
    """

    def __init__(
        self,
        camera: GroundCamera,
        work_scale: float = 0.25,
        method: str | ShiftFn = "ecc",
        min_quality: float = 0.05,
        visual_sigma_px: float = 0.1,
        odometry_sigma_frac: float = 0.03,
    ) -> None:
        if not 0.0 < work_scale <= 1.0:
            raise ValueError(f"work_scale = {work_scale!r}: expected 0 < work_scale <= 1")
        if isinstance(method, str):
            if method not in SHIFT_METHODS:
                raise ValueError(f"method = {method!r}: expected one of {sorted(SHIFT_METHODS)}")
            self.shift: ShiftFn = SHIFT_METHODS[method]()
        elif callable(method):
            self.shift = method
        else:
            raise ValueError(f"method = {method!r}: expected a name or a callable")
        if visual_sigma_px <= 0 or odometry_sigma_frac <= 0:
            raise ValueError("visual_sigma_px and odometry_sigma_frac must be > 0")
        self.camera = camera
        self.work_scale = work_scale
        self.min_quality = min_quality
        self.visual_sigma_px = visual_sigma_px
        self.odometry_sigma_frac = odometry_sigma_frac
        self.rejected = 0
        # online wheel-odometry scale (slip): sum of visual over odometry steps, decaying
        self._sum_vis = 0.0
        self._sum_odo = 0.0

    @property
    def odometry_scale(self) -> float:
        """Visual / odometry distance ratio learnt so far (1 before enough visual steps)."""
        if self._sum_odo < 20.0:
            return 1.0
        return self._sum_vis / self._sum_odo

    def visual(
        self, prev: np.ndarray, cur: np.ndarray, height_mm: float
    ) -> tuple[float, float, float] | None:
        """(dx_mm, dy_mm, quality) of the vehicle from two work-scale grey images, or None."""
        if prev.shape != cur.shape:
            raise ValueError(f"frames of different sizes {prev.shape} and {cur.shape}")
        du, dv, quality = self.shift(prev, cur)
        if quality < self.min_quality or not (math.isfinite(du) and math.isfinite(dv)):
            return None
        s = self.work_scale
        cam = self.camera
        c = np.array([[cam.width_px / 2.0, cam.height_px / 2.0]])
        g = cam.unproject(np.vstack([c, c + np.array([[du / s, dv / s]])]), height_mm)
        d = g[0] - g[1]  # the ground point moved by -D in the vehicle frame
        return float(d[0]), float(d[1]), quality

    def step(
        self,
        t_from_ns: int,
        t_to_ns: int,
        prev: np.ndarray,
        cur: np.ndarray,
        height_mm: float,
        odometry_dx_mm: float | None,
        height_sigma_mm: float = 3.0,
    ) -> MotionStep:
        """Fused displacement between two frames of this camera."""
        step = self._step(t_from_ns, t_to_ns, prev, cur, height_mm, odometry_dx_mm, height_sigma_mm)
        return replace(step, cam_x_mm=self.camera.x_mm, cam_y_mm=self.camera.y_mm)

    def _step(
        self,
        t_from_ns: int,
        t_to_ns: int,
        prev: np.ndarray,
        cur: np.ndarray,
        height_mm: float,
        odometry_dx_mm: float | None,
        height_sigma_mm: float,
    ) -> MotionStep:
        vis = self.visual(prev, cur, height_mm)
        mm_per_px = self.camera.mm_per_px(height_mm) / self.work_scale
        raw_odo = odometry_dx_mm
        if odometry_dx_mm is not None:
            odometry_dx_mm *= self.odometry_scale
        if vis is not None and odometry_dx_mm is not None:
            gate = max(3.0, 0.3 * abs(odometry_dx_mm))
            if abs(vis[0] - odometry_dx_mm) > gate:
                self.rejected += 1
                logger.debug(
                    "camera %d: visual step %.2f mm disagrees with odometry %.2f mm; rejected",
                    self.camera.id,
                    vis[0],
                    odometry_dx_mm,
                )
                vis = None
        if vis is not None:
            dx, dy, q = vis
            if raw_odo is not None and abs(raw_odo) > 0.5:
                self._sum_vis = 0.995 * self._sum_vis + dx
                self._sum_odo = 0.995 * self._sum_odo + raw_odo
            scale_var = (height_sigma_mm / height_mm) ** 2
            var_v = (self.visual_sigma_px * mm_per_px) ** 2
            vx_var = var_v + scale_var * dx * dx
            vy_var = var_v + scale_var * dy * dy
            if odometry_dx_mm is None:
                return MotionStep(t_from_ns, t_to_ns, dx, dy, vx_var, vy_var, "visual", q)
            ox_var = (self.odometry_sigma_frac * odometry_dx_mm) ** 2 + 0.01
            w = ox_var / (ox_var + vx_var)
            fx = w * dx + (1 - w) * odometry_dx_mm
            fvar = vx_var * ox_var / (vx_var + ox_var)
            return MotionStep(t_from_ns, t_to_ns, fx, dy, fvar, vy_var, "fused", q)
        if odometry_dx_mm is not None:
            ox_var = (self.odometry_sigma_frac * odometry_dx_mm) ** 2 + 0.01
            return MotionStep(t_from_ns, t_to_ns, odometry_dx_mm, 0.0, ox_var, 1.0, "odometry")
        return MotionStep(t_from_ns, t_to_ns, 0.0, 0.0, 1e6, 1e6, "none")


class PoseTrack:
    """The vehicle's planar pose (x, y in mm, heading in rad) in the world frame (the vehicle
    frame at the first pose) against time, built from motion steps.

    The steps of one interval measured by several cameras are fused by weighted least squares
    into a translation and a yaw change: a camera at (x_k, y_k) in the vehicle frame sees
    ``(dx - dtheta * y_k, dy + dtheta * x_k)``, so cameras apart along x observe the yaw change. A
    zero-mean prior on the yaw change (``yaw_sigma_rad`` per step) keeps it defined with one camera.
    """

    def __init__(
        self, keep_s: float = 10.0, same_time_ns: int = 2_000_000, yaw_sigma_rad: float = 2e-3
    ) -> None:
        self.same_time_ns = same_time_ns  # steps whose ends agree this well are one interval
        self.yaw_sigma_rad = yaw_sigma_rad
        self._t: list[int] = []
        self._p: list[tuple[float, float, float]] = []
        self._meas: list[list[MotionStep]] = []
        self._keep_ns = int(keep_s * 1e9)

    def __len__(self) -> int:
        return len(self._t)

    @property
    def last_t_ns(self) -> int | None:
        return self._t[-1] if self._t else None

    def start(self, t_ns: int, x_mm: float = 0.0, y_mm: float = 0.0, yaw: float = 0.0) -> None:
        self._t, self._p, self._meas = [t_ns], [(x_mm, y_mm, yaw)], [[]]

    def _solve(self, meas: list[MotionStep]) -> tuple[float, float, float]:
        a = np.zeros((3, 3))
        b = np.zeros(3)
        a[2, 2] = 1.0 / self.yaw_sigma_rad**2
        for m in meas:
            wx, wy = 1.0 / m.var_x_mm2, 1.0 / m.var_y_mm2
            jx = np.array([1.0, 0.0, -m.cam_y_mm])
            jy = np.array([0.0, 1.0, m.cam_x_mm])
            a += wx * np.outer(jx, jx) + wy * np.outer(jy, jy)
            b += wx * jx * m.dx_mm + wy * jy * m.dy_mm
        dx, dy, dth = np.linalg.solve(a, b)
        return float(dx), float(dy), float(dth)

    @staticmethod
    def _compose(p: tuple[float, float, float], d: tuple[float, float, float]):
        x, y, th = p
        c, s = math.cos(th), math.sin(th)
        return (x + c * d[0] - s * d[1], y + s * d[0] + c * d[1], th + d[2])

    def add(self, step: MotionStep) -> None:
        """Integrate a step ending at ``step.t_to_ns``; a step of the last interval from another
        camera is fused with it; a step overlapping the last pose adds its remaining part."""
        if not self._t:
            self.start(step.t_from_ns)
        last = self._t[-1]
        tol = self.same_time_ns
        if (
            len(self._t) >= 2
            and abs(step.t_to_ns - last) <= tol
            and abs(step.t_from_ns - self._t[-2]) <= tol
        ):
            self._meas[-1].append(step)
            self._p[-1] = self._compose(self._p[-2], self._solve(self._meas[-1]))
            return
        if step.t_to_ns <= last:
            return  # an old interval: the pose there is already integrated
        if step.t_from_ns < last - tol:
            frac = (step.t_to_ns - last) / (step.t_to_ns - step.t_from_ns)
            step = replace(
                step,
                dx_mm=step.dx_mm * frac,
                dy_mm=step.dy_mm * frac,
                var_x_mm2=step.var_x_mm2 * frac,
                var_y_mm2=step.var_y_mm2 * frac,
            )
        elif step.t_from_ns > last + tol:
            logger.debug("pose track gap %d -> %d ns", last, step.t_from_ns)
        self._t.append(step.t_to_ns)
        self._meas.append([step])
        self._p.append(self._compose(self._p[-1], self._solve([step])))
        while len(self._t) > 2 and self._t[-1] - self._t[0] > self._keep_ns:
            del self._t[0], self._p[0], self._meas[0]

    def pose_at(self, t_ns: int) -> tuple[float, float, float] | None:
        """(x_mm, y_mm, yaw_rad) at ``t_ns``, interpolated (extrapolated past the last pose)."""
        n = len(self._t)
        if n == 0 or t_ns < self._t[0]:
            return None
        if n == 1:
            return self._p[0]
        i = bisect.bisect_left(self._t, t_ns)
        if i < n and self._t[i] == t_ns:
            return self._p[i]
        i = min(max(i, 1), n - 1)
        t0, t1 = self._t[i - 1], self._t[i]
        a = (t_ns - t0) / (t1 - t0)
        p0, p1 = self._p[i - 1], self._p[i]
        return tuple(p0[j] + a * (p1[j] - p0[j]) for j in range(3))  # type: ignore[return-value]

    def _last_complete(self, lookback: int = 8) -> int:
        """Index of the newest pose whose interval was measured by as many cameras as the
        recent intervals were (the cameras of one interval arrive one after the other: until
        the last has, a single camera behind the origin reads its share of the yaw change as a
        sideways step, and the newest pose is provisional)."""
        n = len(self._meas)
        recent = range(max(1, n - lookback), n)
        full = max((len(self._meas[j]) for j in recent), default=0)
        for j in reversed(recent):
            if len(self._meas[j]) >= full:
                return j
        return n - 1

    def _window(self, window_s: float, complete_only: bool) -> tuple[int, int]:
        """Indices ``(i, k)`` of the poses that bound the last ``window_s`` (see
        :meth:`velocity_mps`); needs at least two poses."""
        k = self._last_complete() if complete_only else len(self._t) - 1
        if k < 1:
            k = len(self._t) - 1
        t1 = self._t[k]
        t0 = max(self._t[0], t1 - int(window_s * 1e9))
        i = min(bisect.bisect_left(self._t, t0), k - 1)
        return i, k

    def velocity_mps(
        self, window_s: float = 0.25, complete_only: bool = False
    ) -> tuple[float, float]:
        """Mean velocity over the last ``window_s`` in the vehicle frame (m/s = mm/ms); (0, 0)
        with no history. ``complete_only``: end at the newest interval that all cameras have
        measured (see ``_last_complete``), not at a provisional pose.

        The displacement over the window is expressed in the vehicle frame at the window's mean
        heading: for a constant-rate turn the chord of the arc points that way, so the velocity
        comes out without the sideways part ``v_x * yaw_rate * window / 2`` that the frame at the
        window's end would give it (0.75 mm/s at 0.2 m/s, 50 mrad/s and 0.15 s)."""
        if len(self._t) < 2:
            return 0.0, 0.0
        i, k = self._window(window_s, complete_only)
        dt_ms = (self._t[k] - self._t[i]) / 1e6
        dxw = self._p[k][0] - self._p[i][0]
        dyw = self._p[k][1] - self._p[i][1]
        th = 0.5 * (self._p[i][2] + self._p[k][2])
        c, s = math.cos(th), math.sin(th)
        return (c * dxw + s * dyw) / dt_ms, (-s * dxw + c * dyw) / dt_ms

    def yaw_rate_rad_s(self, window_s: float = 0.25, complete_only: bool = False) -> float:
        """Mean yaw rate over the last ``window_s`` (rad/s, counter-clockwise positive); 0 with
        no history. ``complete_only`` as for :meth:`velocity_mps` (a provisional pose, measured
        by one camera so far, has only the prior's share of the yaw change)."""
        if len(self._t) < 2:
            return 0.0
        i, k = self._window(window_s, complete_only)
        return (self._p[k][2] - self._p[i][2]) / ((self._t[k] - self._t[i]) / 1e9)

    def yaw_rate_fit_rad_s(
        self, window_s: float = 0.2, complete_only: bool = False, degree: int = 2
    ) -> float:
        """Yaw rate at the newest pose (rad/s, counter-clockwise positive) from a least-squares
        polynomial fit of the heading against time over the last ``window_s``; 0 with no history.

        The window mean of :meth:`yaw_rate_rad_s` is the rate half a window ago: against the
        simulator's ~0.9 Hz steering wobble at 1 m/s a 0.15 s mean lagged by ~75 ms and was off
        by 35-38 mrad/s RMS (of a true ~60). A quadratic (``degree = 2``) fit of the heading
        differentiated at the newest pose has no such lag for a rate that changes linearly; its
        bias against a sinusoid grows with the window, its noise shrinks: over 0.2 s it was off
        by 15-19 mrad/s on the same passes (0.15 s: 19-29, 0.25 s: 18-23, 0.4 s: 33-38). With
        fewer poses than the fit needs the degree drops (a line: the mean rate; two poses: their
        difference).

        Parameters
        ----------
        window_s : float
            Length of the fitted history, s. Defaults to 0.2.
        complete_only : bool
            As for :meth:`velocity_mps`: end at the newest interval every camera has measured.
            Defaults to False.
        degree : int
            1 (a line: the mean rate over the window) or 2 (a parabola, differentiated at the
            newest pose). Defaults to 2.

        Returns
        -------
        float
            rad/s.
        """
        if degree not in (1, 2):
            raise ValueError(f"degree = {degree!r}: expected 1 or 2")
        if len(self._t) < 2:
            return 0.0
        i, k = self._window(window_s, complete_only)
        t = (np.asarray(self._t[i : k + 1], dtype=float) - self._t[k]) / 1e9  # s, newest = 0
        th = np.array([p[2] for p in self._p[i : k + 1]])
        span = -t[0]  # > 0: the window holds at least two poses
        deg = max(1, min(degree, len(t) - 2))  # a parabola from 4 poses, a line below
        # scaled time keeps the fit well conditioned; the rate at t = 0 is coef[1] / span
        coef = np.polynomial.polynomial.polyfit(t / span, th - th[-1], deg)
        return float(coef[1] / span)


def to_vehicle(pose: tuple[float, float, float], xw: np.ndarray, yw: np.ndarray):
    """World points -> vehicle frame at ``pose``."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = np.asarray(xw) - x, np.asarray(yw) - y
    return c * dx + s * dy, -s * dx + c * dy


def to_world(pose: tuple[float, float, float], xv: float, yv: float) -> tuple[float, float]:
    """A vehicle-frame point at ``pose`` -> world frame."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return x + c * xv - s * yv, y + s * xv + c * yv
