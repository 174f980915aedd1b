"""Calibrated pinhole camera with radial-tangential distortion (OpenCV's model).

Frames and conventions
----------------------
Vehicle frame: x forward, y left, z up, millimetres, origin on the ground under camera 1.
Camera frame (OpenCV): x toward image columns (u), y toward image rows (v), z along the optical
axis. With ``roll = pitch = yaw = 0`` the camera looks straight down (optical axis = vehicle -z),
``u`` runs toward vehicle -y (right) and ``v`` toward vehicle -x (backwards): a plant enters the
frame at the top (small ``v``) while the machine drives forward and leaves at the bottom.

The mounting angles rotate that downward-looking camera about the *vehicle* axes, applied in the
order roll (about x), then pitch (about y), then yaw (about z):
``R_vehicle_from_camera = Rz(yaw) @ Ry(pitch) @ Rx(roll) @ R_down``. The rotations are
right-handed: a positive pitch tilts the optical axis backward (toward -x), a positive roll tilts
it to the left (toward +y), a positive yaw turns the image counter-clockwise seen from above.

Pixels are those of OpenCV: ``(0, 0)`` is the centre of the top-left pixel.

>>> from unitconfig import load_unit_config
>>> from unitconfig.camera import CameraModel
>>> cam = CameraModel.from_config(load_unit_config().cameras[0])
>>> uv = cam.project([[10.0, 0.0, 0.0]])      # 10 mm ahead of camera 1, on the ground
>>> bool(uv[0, 1] < cam.cy_px)                  # ahead = toward the top of the image
True
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike

log = logging.getLogger(__name__)

__all__ = ["R_DOWN", "CameraModel", "rotation_rpy"]

#: Rotation vehicle-from-camera of a camera looking straight down with u -> -y and v -> -x
#: (its columns are the camera axes expressed in the vehicle frame).
R_DOWN = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


#: Iterate the inverse distortion to convergence (OpenCV's default stops after 5 iterations).
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-10)


def rotation_rpy(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)``: roll about x first, then pitch about y, then yaw about z."""
    r, p, y = (math.radians(a) for a in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]], dtype=float)
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]], dtype=float)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]], dtype=float)
    return rz @ ry @ rx


def _points3(points: ArrayLike, what: str) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{what}: expected an Nx3 array of points in mm, got shape {arr.shape}")
    return arr


def _points2(points: ArrayLike, what: str) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{what}: expected an Nx2 array of pixels (u, v), got shape {arr.shape}")
    return arr


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics, distortion and pose of one camera.

    Parameters
    ----------
    camera_id
        The camera's id in the unit configuration.
    width_px, height_px
        Image size.
    fx_px, fy_px, cx_px, cy_px
        Pinhole intrinsics (OpenCV's camera matrix).
    distortion
        ``(k1, k2, p1, p2, k3)`` in OpenCV's order.
    rotation
        3x3 ``R_frame_from_camera``: the camera axes expressed in the reference frame (the vehicle
        frame for a model built from the configuration).
    position_mm
        Optical centre in the reference frame, mm.
    """

    camera_id: int
    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    distortion: tuple[float, float, float, float, float]
    rotation: np.ndarray
    position_mm: np.ndarray

    def __post_init__(self) -> None:
        rot = np.asarray(self.rotation, dtype=float)
        if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6):
            raise ValueError(f"camera {self.camera_id}: rotation must be a 3x3 rotation matrix")
        object.__setattr__(self, "rotation", rot)
        object.__setattr__(
            self, "position_mm", np.asarray(self.position_mm, dtype=float).reshape(3)
        )
        if self.fx_px <= 0 or self.fy_px <= 0 or self.width_px <= 0 or self.height_px <= 0:
            raise ValueError(f"camera {self.camera_id}: focal lengths and image size must be > 0")

    # ----------------------------------------------------------------------------- construction
    @classmethod
    def from_config(cls, cam: Any) -> CameraModel:
        """Build from a ``unitconfig.CameraConfig`` (vehicle frame)."""
        rot = rotation_rpy(cam.roll_deg, cam.pitch_deg, cam.yaw_deg) @ R_DOWN
        return cls(
            camera_id=int(cam.id),
            width_px=int(cam.width_px),
            height_px=int(cam.height_px),
            fx_px=float(cam.fx_px),
            fy_px=float(cam.fy_px),
            cx_px=float(cam.cx_px),
            cy_px=float(cam.cy_px),
            distortion=tuple(float(d) for d in cam.distortion),  # type: ignore[arg-type]
            rotation=rot,
            position_mm=np.array([cam.x_mm, cam.y_mm, cam.height_mm], dtype=float),
        )

    def scaled(self, factor: float) -> CameraModel:
        """The same camera with images resized by ``factor`` (0.5: half width and height)."""
        if not 0 < factor <= 4:
            raise ValueError(f"scale factor must be in (0, 4], got {factor}")
        w = max(1, round(self.width_px * factor))
        h = max(1, round(self.height_px * factor))
        sx, sy = w / self.width_px, h / self.height_px
        return replace(
            self,
            width_px=w,
            height_px=h,
            fx_px=self.fx_px * sx,
            fy_px=self.fy_px * sy,
            cx_px=(self.cx_px + 0.5) * sx - 0.5,
            cy_px=(self.cy_px + 0.5) * sy - 0.5,
        )

    def in_frame(self, rotation: np.ndarray, translation_mm: ArrayLike) -> CameraModel:
        """Re-express the pose in another frame F, given ``R_F_from_ref`` and ``t_F_from_ref``.

        For the simulator: the vehicle pose in the field (``x_field = R x_vehicle + t``) turns the
        vehicle-frame camera into a field-frame camera.
        """
        rot = np.asarray(rotation, dtype=float)
        t = np.asarray(translation_mm, dtype=float).reshape(3)
        return replace(self, rotation=rot @ self.rotation, position_mm=rot @ self.position_mm + t)

    # ----------------------------------------------------------------------------- matrices
    @property
    def camera_matrix(self) -> np.ndarray:
        return np.array(
            [[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]]
        )

    @property
    def dist_coeffs(self) -> np.ndarray:
        return np.asarray(self.distortion, dtype=float)

    @property
    def extrinsics(self) -> tuple[np.ndarray, np.ndarray]:
        """OpenCV ``(rvec, tvec)``: ``x_cam = R(rvec) x_ref + tvec``."""
        r_cam_from_ref = self.rotation.T
        rvec, _ = cv2.Rodrigues(r_cam_from_ref)
        tvec = -r_cam_from_ref @ self.position_mm
        return rvec.reshape(3), tvec

    @property
    def optical_axis(self) -> np.ndarray:
        """Unit vector of the optical axis in the reference frame."""
        return self.rotation[:, 2].copy()

    # ----------------------------------------------------------------------------- geometry
    def to_camera(self, points_mm: ArrayLike) -> np.ndarray:
        """Reference-frame points (Nx3, mm) in camera coordinates (Nx3, mm)."""
        pts = _points3(points_mm, "to_camera")
        return (pts - self.position_mm) @ self.rotation

    def project(self, points_mm: ArrayLike) -> np.ndarray:
        """Pixels (Nx2 ``u, v``) of reference-frame points (Nx3, mm), with distortion.

        Points behind the camera come out as NaN.
        """
        pts = _points3(points_mm, "project")
        rvec, tvec = self.extrinsics
        uv, _ = cv2.projectPoints(
            pts.reshape(-1, 1, 3), rvec, tvec, self.camera_matrix, self.dist_coeffs
        )
        uv = uv.reshape(-1, 2)
        behind = self.to_camera(pts)[:, 2] <= 0
        uv[behind] = np.nan
        return uv

    def camera_rays(self, pixels: ArrayLike) -> np.ndarray:
        """Viewing rays (Nx3, camera frame, z = 1) through pixels (Nx2), distortion removed."""
        px = _points2(pixels, "rays")
        norm = cv2.undistortPoints(
            px.reshape(-1, 1, 2),
            self.camera_matrix,
            self.dist_coeffs,
            R=None,
            P=None,
            criteria=_UNDISTORT_CRITERIA,
        ).reshape(-1, 2)
        return np.column_stack([norm, np.ones(len(norm))])

    def rays(self, pixels: ArrayLike) -> np.ndarray:
        """Unit viewing rays (Nx3, reference frame) through pixels (Nx2), distortion removed."""
        d = self.camera_rays(pixels) @ self.rotation.T
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def pixel_to_ground(
        self, pixels: ArrayLike, ground_z_mm: float | ArrayLike = 0.0
    ) -> np.ndarray:
        """Points (Nx3, mm) where the rays through ``pixels`` meet the plane ``z = ground_z_mm``.

        ``ground_z_mm`` is a scalar or one height per pixel (e.g. a plant's canopy height). Rays
        that never reach the plane (parallel or pointing away) give NaN.
        """
        d = self.rays(pixels)
        z = np.broadcast_to(np.asarray(ground_z_mm, dtype=float), (len(d),))
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (z - self.position_mm[2]) / d[:, 2]
        s = np.where(s > 0, s, np.nan)
        return self.position_mm + s[:, None] * d

    def border_pixels(self, steps: int = 8) -> np.ndarray:
        """Pixels (4*steps x 2) around the image border, clockwise from the top-left corner."""
        w, h = self.width_px - 1, self.height_px - 1
        t = np.linspace(0.0, 1.0, steps, endpoint=False)
        return np.concatenate(
            [
                np.column_stack([t * w, np.zeros_like(t)]),
                np.column_stack([np.full_like(t, w), t * h]),
                np.column_stack([w - t * w, np.full_like(t, h)]),
                np.column_stack([np.zeros_like(t), h - t * h]),
            ]
        )

    def ground_footprint(self, ground_z_mm: float = 0.0, steps: int = 8) -> np.ndarray:
        """Outline (Mx3) of the image border on the plane ``z = ground_z_mm``."""
        return self.pixel_to_ground(self.border_pixels(steps), ground_z_mm)

    @property
    def mm_per_px(self) -> float:
        """Ground sampling distance at the optical centre's height above z = 0 (nadir view)."""
        return float(self.position_mm[2] / self.fx_px)
