"""Rendering one camera frame from the field: one remap for the ground, one per plant layer.

The camera's viewing rays are computed once on a coarse pixel grid (every ``GRID_PX`` pixels,
distortion removed). Per frame they are rotated into the field, intersected with the terrain
height field (a few fixed-point steps), turned into texture coordinates and upsampled bilinearly
to a full-resolution map; a single ``cv2.remap`` then renders the ground with perspective, lens
distortion and terrain relief at once. Each plant layer is remapped the same way into its own
image region with its height, so plants show parallax. Then motion blur (along the image rows'
direction of travel), per-camera lighting (gain, colour balance, vignetting, offset) and sensor
noise.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np

from cameras.frame import CameraPose, PlantTruth
from sim.field import Field
from sim.machine import VehiclePose
from sim.plants import OCCUPANCY_BLOCK, PlantLayer, PlantSprite
from sim.scenario import CameraLighting
from unitconfig.camera import CameraModel

log = logging.getLogger(__name__)

__all__ = ["GRID_PX", "CameraRenderer", "RenderedFrame"]

GRID_PX = 8
#: What one more remap-and-composite call sequence costs, in pixels' worth of its per-pixel work
#: (about 30 us against 10 ns per pixel, one thread): plant regions are split into rectangles
#: only where that skips more empty pixels than this.
_RECT_COST_PX = 3000
#: Texture-coordinate margin (texels) of the block culling: the fixed-point maps round to 1/32.
_MAP_MARGIN = 0.05
#: Plant regions smaller than this (pixels) are drawn whole, without the block culling.
_CULL_MIN_PX = 16384
_K3 = np.ones((3, 3), np.uint8)
_REACH = np.float32(1.0 - (1.0 - 3.5 / GRID_PX) ** 2)
_ZERO = cv2.BORDER_CONSTANT


@dataclass(slots=True)
class RenderedFrame:
    image: np.ndarray
    nir: np.ndarray | None
    label: np.ndarray
    plants: tuple[PlantTruth, ...]
    pose: CameraPose


class CameraRenderer:
    """Renders one camera. ``model`` is the camera in the vehicle frame (already scaled)."""

    def __init__(
        self,
        model: CameraModel,
        nir: bool,
        exposure_us: float,
        lighting: CameraLighting,
        field: Field,
        seed: int,
    ) -> None:
        self.model = model
        self.nir = nir
        self.exposure_us = exposure_us
        self.field = field
        w, h = model.width_px, model.height_px
        g = GRID_PX
        self.nu = int(math.ceil(w / g)) + 2
        self.nv = int(math.ceil(h / g)) + 2
        gu = (np.arange(self.nu) - 1 + 0.5) * g - 0.5
        gv = (np.arange(self.nv) - 1 + 0.5) * g - 0.5
        uu, vv = np.meshgrid(gu, gv)
        pts = np.column_stack([uu.ravel(), vv.ravel()])
        self.rays_cam = model.camera_rays(pts).reshape(self.nv, self.nu, 3)
        # Lighting: one multiplicative map (gain, colour balance, vignetting) and a noise bank.
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        rr = ((xx - model.cx_px) / (w / 2)) ** 2 + ((yy - model.cy_px) / (h / 2)) ** 2
        vig = 1.0 - lighting.vignetting * np.clip(rr / 2.0, 0, 1) ** 1.2
        bal = np.array([*lighting.bgr_balance, 1.0], np.float32)
        gmap = vig[..., None] * bal[None, None, :] * lighting.gain * 128.0
        self.gain_map = np.clip(gmap, 0, 255).astype(np.uint8)
        if not nir:
            self.gain_map = np.ascontiguousarray(self.gain_map[:, :, :3])
        rng = np.random.default_rng(seed)
        # Noise plus the camera's offset, split into a positive and a negative part so that two
        # saturating integer operations apply it (cheaper than a float addWeighted).
        ch = 4 if nir else 3
        bank = np.round(rng.normal(lighting.offset, lighting.noise_sigma, (h + 64, w + 64, ch)))
        self.noise_pos = np.clip(bank, 0, 255).astype(np.uint8)
        self.noise_neg = np.clip(-bank, 0, 255).astype(np.uint8)
        self.offset = float(lighting.offset)
        self.noise_rng = np.random.default_rng(seed + 1)
        # Viewing rays through the image border (camera frame, distortion removed), for the
        # footprint: the pixels of CameraModel.ground_footprint(steps=4), undistorted once.
        self._border_rays = model.camera_rays(model.border_pixels(4))
        self._pose: VehiclePose | None = None
        self._cam: CameraModel | None = None
        self._rays: np.ndarray | None = None

    def pose_in_field(self, pose: VehiclePose) -> CameraModel:
        """The camera in the field frame at ``pose`` (the last one is kept: the world asks for
        the visible plants and then renders, both at the same pose)."""
        if pose != self._pose or self._cam is None:
            self._cam = self.model.in_frame(pose.rotation, pose.translation)
            self._rays = None
            self._pose = pose
        return self._cam

    def _field_rays(self, pose: VehiclePose) -> tuple[CameraModel, np.ndarray]:
        cam = self.pose_in_field(pose)
        if self._rays is None:
            self._rays = self.rays_cam @ cam.rotation.T  # field-frame rays on the grid
        return cam, self._rays

    def footprint(self, cam: CameraModel) -> np.ndarray:
        """``cam.ground_footprint(0.0, steps=4)`` (16x3, mm) from the rays kept at start."""
        d = self._border_rays @ cam.rotation.T
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        z = np.zeros(len(d))
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (z - cam.position_mm[2]) / d[:, 2]
        s = np.where(s > 0, s, np.nan)
        return cam.position_mm + s[:, None] * d

    def _ground_points(self, cam: CameraModel, rays: np.ndarray) -> np.ndarray:
        c = cam.position_mm
        z = float(self.field.height_mm(c[0], c[1]))
        dz = rays[..., 2]
        for _ in range(3):
            s = (z - c[2]) / dz
            px = c[0] + s * rays[..., 0]
            py = c[1] + s * rays[..., 1]
            z = self.field.heights_fast(px, py)
        s = (z - c[2]) / dz
        return np.stack([c[0] + s * rays[..., 0], c[1] + s * rays[..., 1], z], axis=-1)

    def _grid_map(self, cam: CameraModel, rays: np.ndarray) -> tuple[int, np.ndarray]:
        """Texture window index and texture coordinates (col, row) on the coarse grid."""
        ground = self._ground_points(cam, rays)
        fld = self.field
        xmin = float(ground[..., 0].min())
        xmax = float(ground[..., 0].max())
        k = fld.tile_index(xmin)
        if xmax >= (k + 2) * fld.tile_mm:
            log.warning(
                "camera %d footprint %.0f..%.0f mm exceeds one texture window",
                cam.camera_id,
                xmin,
                xmax,
            )
        res = fld.mm_per_px
        gmap = np.empty(ground.shape[:2] + (2,), np.float32)
        gmap[..., 0] = (ground[..., 1] - fld.y_min_mm) / res
        gmap[..., 1] = (ground[..., 0] - k * fld.tile_mm) / res
        return k, gmap

    def ground_map(self, pose: VehiclePose) -> tuple[int, np.ndarray]:
        """Full-resolution float map (HxWx2: texture col, row) the ground is rendered with.

        For tests and debugging: texture pixel (col, row) of window k is the field point
        ``x = k*field.tile_mm + row*res``, ``y = y_min_mm + col*res``.
        """
        cam = self.pose_in_field(pose)
        k, gmap = self._grid_map(cam, self.rays_cam @ cam.rotation.T)
        g = GRID_PX
        gh, gw = gmap.shape[:2]
        big = cv2.resize(gmap, (gw * g, gh * g), interpolation=cv2.INTER_LINEAR)
        return k, big[g : g + self.model.height_px, g : g + self.model.width_px]

    @staticmethod
    def _upsample(grid_map: np.ndarray, w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
        """Grid (with one cell of border before) -> full-res fixed-point maps of w x h."""
        g = GRID_PX
        gh, gw = grid_map.shape[:2]
        big = cv2.resize(grid_map, (gw * g, gh * g), interpolation=cv2.INTER_LINEAR)
        big = big[g : g + h, g : g + w]
        return cv2.convertMaps(big, None, cv2.CV_16SC2)

    def render(
        self, pose: VehiclePose, t_true_ns: int, sprites: list[PlantSprite]
    ) -> RenderedFrame:
        model = self.model
        w, h = model.width_px, model.height_px
        cam, rays = self._field_rays(pose)
        k, gmap = self._grid_map(cam, rays)
        fld = self.field
        tex = fld.window(k)
        m1, m2 = self._upsample(gmap, w, h)
        img = cv2.remap(tex, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        label = np.zeros((h, w), np.int32)
        plants = self._draw_plants(img, label, cam, rays, sprites)
        # Motion blur: the ground moves toward +v during the exposure.
        gsd = cam.position_mm[2] / model.fy_px
        blur_px = pose.speed_mps * self.exposure_us * 1e-3 / max(gsd, 1e-6)
        n = int(round(blur_px))
        if n >= 2:
            img = cv2.blur(img, (1, n))
        if not self.nir:  # RGB camera: the NIR channel is dropped before the photometry
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
        # Gain, then noise and offset: in place (img is this frame's own buffer).
        cv2.multiply(img, self.gain_map, dst=img, scale=1.0 / 128.0)
        r0 = int(self.noise_rng.integers(0, 64))
        c0 = int(self.noise_rng.integers(0, 64))
        cv2.subtract(img, self.noise_neg[r0 : r0 + h, c0 : c0 + w], dst=img)
        cv2.add(img, self.noise_pos[r0 : r0 + h, c0 : c0 + w], dst=img)
        if self.nir:
            bgr = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
            nir = cv2.extractChannel(img, 3)
        else:
            bgr, nir = img, None
        rvec, tvec = cam.extrinsics
        ground_z = float(fld.height_mm(cam.position_mm[0], cam.position_mm[1]))
        cpose = CameraPose(
            rvec=tuple(float(v) for v in rvec),  # type: ignore[arg-type]
            tvec_mm=tuple(float(v) for v in tvec),  # type: ignore[arg-type]
            position_mm=tuple(float(v) for v in cam.position_mm),  # type: ignore[arg-type]
            height_above_ground_mm=float(cam.position_mm[2] - ground_z),
            vehicle_xyz_mm=(pose.x_mm, pose.y_mm, pose.z_mm),
            vehicle_rpy_deg=(pose.roll_deg, pose.pitch_deg, pose.yaw_deg),
            t_true_ns=t_true_ns,
        )
        return RenderedFrame(image=bgr, nir=nir, label=label, plants=plants, pose=cpose)

    def _layer_blocks(self, layer: PlantLayer, smap: np.ndarray, nbv: int, nbu: int) -> np.ndarray:
        """Which ``GRID_PX`` image blocks of a layer's region sample a non-empty texel (bool).

        ``smap`` holds the layer's texture coordinates at the region's grid points (one point of
        border before, two after). A block's pixels interpolate the 3 x 3 grid points around
        it, so their texture coordinates lie within those points' range; the block is empty
        when every texel bilinear sampling can touch there (a margin for the fixed-point maps
        included) lies in an empty block of the layer's occupancy image, or off the sprite.
        """
        if not np.isfinite(smap).all():
            return np.ones((nbv, nbu), bool)
        occ = layer.occupancy
        assert occ is not None
        # Block indices in the occupancy image with its empty border (index 0 and the last):
        # ranges off the sprite are clamped into the border and count nothing.
        lim = np.array([occ.shape[1] - 2, occ.shape[0] - 2], np.float32)
        q = np.float32(1.0 / OCCUPANCY_BLOCK)
        # A block's pixels lie within 0.4375 grid steps of the grid point at its centre, so
        # their coordinates are the centre's plus at most 1 - (1 - 0.4375)^2 of the way to the
        # extremes of the 3 x 3 points around it (bilinear weights).
        mid = smap[1 : nbv + 1, 1 : nbu + 1]
        lo = mid + _REACH * (cv2.erode(smap, _K3)[1 : nbv + 1, 1 : nbu + 1] - mid)
        hi = mid + _REACH * (cv2.dilate(smap, _K3)[1 : nbv + 1, 1 : nbu + 1] - mid)
        lo = np.floor((lo - _MAP_MARGIN) * q) + 1  # block of the lowest texel touched
        hi = np.floor((hi + (1 + _MAP_MARGIN)) * q) + 2  # one past the block of the highest
        np.maximum(lo, 0, out=lo)
        np.minimum(lo, lim, out=lo)
        np.maximum(hi, 1, out=hi)
        np.minimum(hi, lim + 1, out=hi)
        # Flat indices of the four integral-image corners of each block's range, one gather.
        stride = np.array([1.0, occ.shape[1]], np.float32)
        lo *= stride
        hi *= stride
        x0, y0 = lo[..., 0], lo[..., 1]
        x1, y1 = hi[..., 0], hi[..., 1]
        idx = np.stack([y1 + x1, y0 + x0, y0 + x1, y1 + x0]).astype(np.intp)
        v = occ.ravel()[idx]
        return (v[0] + v[1] - v[2] - v[3]) > 0

    @staticmethod
    def _rects(blocks: np.ndarray) -> list[tuple[int, int, int, int]]:
        """Cover the true blocks with few rectangles (block units ``r0, r1, c0, c1``, exclusive).

        Rows of blocks are taken top to bottom and joined to the rectangle above while the
        pixels this adds (resampled for nothing) cost less than one more call sequence.
        """
        b8 = blocks.view(np.uint8)
        rows = np.flatnonzero(cv2.reduce(b8, 1, cv2.REDUCE_MAX))
        if rows.size == 0:
            return []
        nbu = blocks.shape[1]
        first = b8[rows].argmax(axis=1)
        last = nbu - b8[rows, ::-1].argmax(axis=1)
        out = []
        r0, r1, c0, c1 = int(rows[0]), int(rows[0]) + 1, int(first[0]), int(last[0])
        for r, f, la in zip(rows[1:].tolist(), first[1:].tolist(), last[1:].tolist(), strict=True):
            nc0, nc1 = min(c0, f), max(c1, la)
            joined = (r + 1 - r0) * (nc1 - nc0)
            apart = (r1 - r0) * (c1 - c0) + (la - f)
            if (joined - apart) * GRID_PX * GRID_PX <= _RECT_COST_PX:
                r1, c0, c1 = r + 1, nc0, nc1
            else:
                out.append((r0, r1, c0, c1))
                r0, r1, c0, c1 = r, r + 1, f, la
        out.append((r0, r1, c0, c1))
        return out

    def _draw_plants(
        self,
        img: np.ndarray,
        label: np.ndarray,
        cam: CameraModel,
        rays: np.ndarray,
        sprites: list[PlantSprite],
    ) -> tuple[PlantTruth, ...]:
        w, h = cam.width_px, cam.height_px
        g = GRID_PX
        c = cam.position_mm
        rvec, tvec = cam.extrinsics
        kmat, dist = cam.camera_matrix, cam.dist_coeffs
        axis = cam.rotation[:, 2]
        jobs = []
        for sp in sprites:
            for layer in sp.layers:
                jobs.append((sp.base_z_mm + layer.z_mm, sp, layer))
        jobs.sort(key=lambda j: (j[0], j[1].spec.plant_id))
        rois: dict[int, list[int]] = {}
        bases: dict[int, float] = {}
        ids: dict[int, np.ndarray] = {}
        # Corners of every layer's rectangle (layers are drawn in field axes, see PlantLayer),
        # projected in one call (each point is projected on its own: the same values).
        corners = np.empty((len(jobs), 4, 3))
        for i, (z_abs, sp, layer) in enumerate(jobs):
            lh, lw = layer.nir.shape
            xa, xb = layer.a0_mm, layer.a0_mm + lw * sp.mm_per_px
            ya, yb = layer.b0_mm, layer.b0_mm + lh * sp.mm_per_px
            x, y = sp.spec.x_mm, sp.spec.y_mm
            corners[i, :, 0] = (x + xa, x + xb, x + xa, x + xb)
            corners[i, :, 1] = (y + ya, y + ya, y + yb, y + yb)
            corners[i, :, 2] = z_abs
        if jobs:
            front = ((corners - c) @ axis > 1.0).all(axis=1)
            uvs, _ = cv2.projectPoints(corners.reshape(-1, 1, 3), rvec, tvec, kmat, dist)
            uvs = uvs.reshape(len(jobs), 4, 2)
        for i, (z_abs, sp, layer) in enumerate(jobs):
            if not front[i]:
                continue
            spec = sp.spec
            res = sp.mm_per_px
            us, vs = uvs[i, :, 0].tolist(), uvs[i, :, 1].tolist()
            u0 = max(0, int(math.floor(min(us))) - 2)
            v0 = max(0, int(math.floor(min(vs))) - 2)
            u1 = min(w, int(math.ceil(max(us))) + 3)
            v1 = min(h, int(math.ceil(max(vs))) + 3)
            if u1 <= u0 or v1 <= v0:
                continue
            gu0, gv0 = u0 // g, v0 // g
            gu1, gv1 = -(-u1 // g), -(-v1 // g)
            sub = rays[gv0 : gv1 + 2, gu0 : gu1 + 2]
            s = (z_abs - c[2]) / sub[..., 2]
            smap = np.empty(sub.shape[:2] + (2,), np.float32)
            smap[..., 0] = (c[0] + s * sub[..., 0] - spec.x_mm - layer.a0_mm) / res
            smap[..., 1] = (c[1] + s * sub[..., 1] - spec.y_mm - layer.b0_mm) / res
            nbv, nbu = gv1 - gv0, gu1 - gu0
            if nbv * nbu * g * g < _CULL_MIN_PX:  # small: culling would cost more than it saves
                rects = [(0, nbv, 0, nbu)]
            else:
                rects = self._rects(self._layer_blocks(layer, smap, nbv, nbu))
            # Remap the non-empty parts of the region; each is exactly what the remap of the
            # whole region would give there (the grid map restricted to the points they use).
            parts = []
            alive = False
            for br0, br1, bc0, bc1 in rects:
                ru0, rv0 = (gu0 + bc0) * g, (gv0 + br0) * g
                rw, rh = min(w, (gu0 + bc1) * g) - ru0, min(h, (gv0 + br1) * g) - rv0
                m1, m2 = self._upsample(smap[br0 : br1 + 2, bc0 : bc1 + 2], rw, rh)
                spr = cv2.remap(layer.bgra, m1, m2, cv2.INTER_LINEAR, borderMode=_ZERO)
                alp = cv2.extractChannel(spr, 3)
                if self.nir:  # the 4th channel of the frame is NIR: composite the layer's NIR
                    nir = cv2.remap(layer.nir, m1, m2, cv2.INTER_LINEAR, borderMode=_ZERO)
                    cv2.insertChannel(nir, spr, 3)
                alive = alive or cv2.countNonZero(alp) > 0
                parts.append((ru0, rv0, rw, rh, spr, alp))
            if not alive:
                continue
            pid = spec.plant_id
            for ru0, rv0, rw, rh, spr, alp in parts:
                # dst = dst * (1 - alpha) + premultiplied layer, in place in the frame
                inv = cv2.bitwise_not(alp)
                dst = img[rv0 : rv0 + rh, ru0 : ru0 + rw]
                cv2.multiply(dst, cv2.merge([inv, inv, inv, inv]), dst=dst, scale=1.0 / 255.0)
                cv2.add(dst, spr, dst=dst)
                # (cv2.copyTo through a mask writes into the view in place, far faster than
                # numpy's boolean assignment)
                mask = cv2.threshold(alp, 127, 255, cv2.THRESH_BINARY)[1]
                full = ids.get(pid)
                if full is None or full.shape[0] < rh or full.shape[1] < rw:
                    full = ids[pid] = np.full((max(rh, 64), max(rw, 64)), pid, np.int32)
                cv2.copyTo(full[:rh, :rw], mask, label[rv0 : rv0 + rh, ru0 : ru0 + rw])
            # The truth is measured over the union of the plant's layer regions (the same
            # origin, so the same floating-point centroids, as measuring in any other box).
            ru0, rv0 = gu0 * g, gv0 * g
            ru1, rv1 = min(w, gu1 * g), min(h, gv1 * g)
            box = rois.setdefault(pid, [ru0, rv0, ru1, rv1])
            box[0], box[1] = min(box[0], ru0), min(box[1], rv0)
            box[2], box[3] = max(box[2], ru1), max(box[3], rv1)
            bases[pid] = sp.base_z_mm
        by_id = {sp.spec.plant_id: sp for sp in sprites}
        seen = []
        for pid, (ru0, rv0, ru1, rv1) in rois.items():
            m = cv2.compare(label[rv0:rv1, ru0:ru1], pid, cv2.CMP_EQ)
            # Area, centroid and box from the mask's column and row sums (exact integers, as
            # cv2.moments would give them, at a fraction of its cost).
            cols = cv2.reduce(m, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel() // 255
            area = int(cols.sum())
            if area == 0:
                continue
            rows = cv2.reduce(m, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel() // 255
            m10 = float(np.dot(cols.astype(np.int64), np.arange(cols.size, dtype=np.int64)))
            m01 = float(np.dot(rows.astype(np.int64), np.arange(rows.size, dtype=np.int64)))
            cnz, rnz = np.flatnonzero(cols), np.flatnonzero(rows)
            box = (
                int(cnz[0]) + ru0,
                int(rnz[0]) + rv0,
                int(cnz[-1]) + 1 + ru0,
                int(rnz[-1]) + 1 + rv0,
            )
            seen.append((pid, area, (m10 / area + ru0, m01 / area + rv0), box))
        stems = np.array([[by_id[p].spec.x_mm, by_id[p].spec.y_mm, bases[p]] for p, *_ in seen])
        if seen:
            st_uv, _ = cv2.projectPoints(stems.reshape(-1, 1, 3), rvec, tvec, kmat, dist)
            st_uv = st_uv.reshape(-1, 2)
        out = []
        for i, (pid, area, centroid, box) in enumerate(seen):
            sp = by_id[pid]
            spec = sp.spec
            depth = float((stems[i] - c) @ axis)
            z_mid = np.mean([ly.z_mm for ly in sp.layers]) if sp.layers else 0.0
            depth_c = max(1.0, depth - z_mid)
            expected = sp.area_mm2 * cam.fx_px * cam.fy_px / (depth_c * depth_c)
            out.append(
                PlantTruth(
                    plant_id=pid,
                    cls=spec.cls,
                    species=spec.species,
                    stage=spec.stage,
                    centroid_px=centroid,
                    box_px=box,
                    area_px=area,
                    visible=float(min(1.0, area / max(1.0, expected))),
                    stem_px=(float(st_uv[i, 0]), float(st_uv[i, 1])),
                    field_xy_mm=(spec.x_mm, spec.y_mm),
                    area_mm2=sp.area_mm2,
                    height_mm=spec.height_mm,
                )
            )
        out.sort(key=lambda p: p.plant_id)
        return tuple(out)
