"""Plants: what a sugar beet, a broadleaf weed and a grass weed look like from above.

A plant is drawn once, when it first comes into view, as a few *layers*: flat sprites (BGR, NIR,
alpha) at different heights above its stem. The renderer projects each layer with its own
height, so tall plants show parallax and change appearance as the camera passes over them.

Sizes follow the paper's Table 4 (crop 0.5-100 cm^2 at the 2- and 4-leaf stages, 100-900 cm^2
mature; weeds 0.5-60 cm^2). Crops and weeds differ the way they do in the field, in shape
(cotyledon length-to-width, leaf outline, petioles, leaf count, narrow grass blades), colour and
size, but the distributions overlap so that a learned classifier is needed: a large weed is as
big as a small beet, leaf colours vary per plant, and a weed's cotyledons can look like a beet's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from sim.noise import rng_for

__all__ = [
    "OCCUPANCY_BLOCK",
    "PlantLayer",
    "PlantSpec",
    "PlantSprite",
    "draw_plant",
    "occupancy_integral",
    "sample_area_mm2",
    "sample_height_mm",
]

#: Area ranges (cm^2, sampled log-uniformly) per (class, stage): paper Table 4.
AREA_CM2 = {
    ("crop", "2-leaf"): (0.5, 8.0),
    ("crop", "4-leaf"): (6.0, 100.0),
    ("crop", "mature"): (100.0, 900.0),
    ("weed", "2-leaf"): (0.5, 4.0),
    ("weed", "4-leaf"): (2.0, 30.0),
    ("weed", "mature"): (10.0, 60.0),
}
#: Plant height ranges (mm) per (class, stage); mature beets are tall enough for parallax.
HEIGHT_MM = {
    ("crop", "2-leaf"): (8.0, 20.0),
    ("crop", "4-leaf"): (20.0, 60.0),
    ("crop", "mature"): (120.0, 250.0),
    ("weed", "2-leaf"): (4.0, 15.0),
    ("weed", "4-leaf"): (10.0, 40.0),
    ("weed", "mature"): (30.0, 100.0),
}


@dataclass(frozen=True, slots=True)
class PlantSpec:
    """A plant in the field: where it stands and what it is (all that is needed to draw it)."""

    plant_id: int
    cls: str  # "crop" | "weed"
    species: str  # "sugar_beet" | "broadleaf" | "grass"
    stage: str
    x_mm: float  # stem, field frame
    y_mm: float
    angle_rad: float
    area_mm2: float  # target leaf area (the drawn area is reported by the sprite)
    height_mm: float
    seed: int


@dataclass(frozen=True, slots=True)
class PlantLayer:
    """One flat layer of a plant at ``z_mm`` above the stem base.

    ``bgra`` is HxWx4 uint8: B, G, R premultiplied by coverage, and the coverage (alpha);
    ``nir`` is HxW uint8, premultiplied likewise. Premultiplied colour filters correctly when
    the layer is resampled, and composites with one multiply-add. Pixel (col i, row j) is at
    ``(x, y) = stem + (a0_mm + i*res, b0_mm + j*res)`` in the field frame (the plant's angle is
    already applied to the drawing).
    """

    z_mm: float
    bgra: np.ndarray
    nir: np.ndarray
    a0_mm: float
    b0_mm: float
    radius_mm: float  # farthest leaf point from the stem in this layer
    #: Integral image (int32, ``(ceil(H/b) + 3) x (ceil(W/b) + 3)``, b = ``OCCUPANCY_BLOCK``) of
    #: the blocks of b x b texels where any channel is non-zero, with one empty block of border
    #: all round: the renderer skips the image blocks that sample only empty texels (their
    #: composite would change nothing).
    occupancy: np.ndarray | None = None

    @property
    def nbytes(self) -> int:
        occ = 0 if self.occupancy is None else self.occupancy.nbytes
        return self.bgra.nbytes + self.nir.nbytes + occ


@dataclass(frozen=True, slots=True)
class PlantSprite:
    spec: PlantSpec
    layers: tuple[PlantLayer, ...]  # sorted by z_mm
    mm_per_px: float
    area_mm2: float  # drawn leaf area seen from above (union of layers)
    radius_mm: float
    base_z_mm: float = 0.0  # ground height at the stem (set by the world)
    centroid_local_mm: tuple[float, float] = (
        0.0,
        0.0,
    )  # top-view area centroid minus stem, field axes

    def centroid_field_mm(self) -> tuple[float, float]:
        """Centre of the plant's top-view area in the field frame (what a detector reports)."""
        a, b = self.centroid_local_mm
        return (self.spec.x_mm + a, self.spec.y_mm + b)

    @property
    def nbytes(self) -> int:
        return sum(ly.nbytes for ly in self.layers)


#: Texels per side of the blocks of a layer's occupancy image.
OCCUPANCY_BLOCK = 4


def occupancy_integral(bgra: np.ndarray, nir: np.ndarray) -> np.ndarray:
    """Integral image of the ``OCCUPANCY_BLOCK``-texel blocks where any channel is non-zero."""
    b = OCCUPANCY_BLOCK
    h, w = nir.shape
    px = np.ascontiguousarray(bgra).view(np.uint32).reshape(h, w)  # B, G, R, A as one word
    nz = ((px != 0) | (nir != 0)).view(np.uint8)
    # Maximum over each b x b block: dilate with the kernel anchored at its corner, subsample.
    blocks = cv2.dilate(nz, np.ones((b, b), np.uint8), anchor=(0, 0))[::b, ::b]
    # One empty block of border all round: block ranges clamped into it count nothing.
    return cv2.integral(
        cv2.copyMakeBorder(blocks, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0), sdepth=cv2.CV_32S
    )


def sample_area_mm2(rng: np.random.Generator, cls: str, stage: str) -> float:
    lo, hi = AREA_CM2[(cls, stage)]
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))) * 100.0)


def sample_height_mm(rng: np.random.Generator, cls: str, stage: str, area_mm2: float) -> float:
    lo, hi = HEIGHT_MM[(cls, stage)]
    alo, ahi = AREA_CM2[(cls, stage)]
    # Larger plants of a stage tend to be taller; keep some scatter.
    f = (math.log(area_mm2 / 100.0) - math.log(alo)) / max(1e-9, math.log(ahi) - math.log(alo))
    f = min(1.0, max(0.0, 0.7 * f + 0.3 * rng.uniform()))
    return lo + (hi - lo) * f


# ------------------------------------------------------------------------------------ leaves
@dataclass(slots=True)
class _Leaf:
    angle: float  # direction from the stem, rad (plant-local)
    start: float  # distance of the leaf base from the stem, relative units
    length: float
    width: float
    shape: str  # oval | ovate | spatulate | rhombic | blade
    bend: float  # lateral bend of the midline (fraction of length)
    elevation: float  # 0..1: height of the leaf as a fraction of the plant height
    hsv: tuple[float, float, float]
    petiole_hsv: tuple[float, float, float] | None = None
    serration: float = 0.0
    teeth: int = 0


def _half_width(shape: str, t: np.ndarray, serration: float, teeth: int) -> np.ndarray:
    if shape == "oval":
        w = np.sin(np.pi * t) ** 0.6
    elif shape == "ovate":
        w = np.sin(np.pi * t**0.8) ** 0.75
    elif shape == "spatulate":
        p = 0.32
        blade = np.clip((t - p) / (1 - p), 0, 1)
        w = np.where(t < p, 0.12, 0.12 + 0.88 * np.sin(np.pi * blade**0.75) ** 0.7)
        w = np.where(t > 0.995, 0.0, w)
    elif shape == "rhombic":
        w = np.where(t < 0.45, t / 0.45, (1 - t) / 0.55) ** 0.8
        w = np.where(t < 0.12, w * t / 0.12 * 0.8 + 0.2 * w, w)
    elif shape == "blade":
        w = np.clip(1.0 - t, 0, 1) ** 0.5 * np.clip(t * 8 + 0.5, 0, 1)
    else:
        raise ValueError(f"unknown leaf shape {shape!r}")
    if serration > 0 and teeth > 0:
        w = w * (1.0 + serration * np.abs(np.sin(np.pi * teeth * t)))
    return w


def _leaf_polygon(leaf: _Leaf, scale_mm: float, n: int = 28) -> tuple[np.ndarray, np.ndarray]:
    """Outline (Kx2, plant-local mm) and midline (nx2) of a leaf."""
    if leaf.shape == "disc":  # a circle of diameter `length` centred on the stem
        a = np.linspace(0.0, 2 * np.pi, 4 * n, endpoint=False)
        ring = 0.5 * leaf.length * np.column_stack([np.cos(a), np.sin(a)])
        return ring * scale_mm, np.zeros((2, 2))
    t = np.linspace(0.0, 1.0, n)
    hw = 0.5 * leaf.width * _half_width(leaf.shape, t, leaf.serration, leaf.teeth)
    along = leaf.start + t * leaf.length
    side = leaf.bend * leaf.length * t**2
    ca, sa = math.cos(leaf.angle), math.sin(leaf.angle)
    # Leaf frame: e1 along the leaf, e2 to its left.
    mid = np.column_stack([along * ca - side * sa, along * sa + side * ca])
    nrm = np.array([-sa, ca])
    left = mid + hw[:, None] * nrm
    right = mid - hw[:, None] * nrm
    outline = np.concatenate([left, right[::-1]]) * scale_mm
    return outline, mid * scale_mm


def _leaf_area(leaf: _Leaf) -> float:
    outline, _ = _leaf_polygon(leaf, 1.0)
    return float(cv2.contourArea(outline.astype(np.float32)))


def _hsv_bgr(hsv: tuple[float, float, float]) -> tuple[int, int, int]:
    h, s, v = hsv
    px = np.array([[[h / 2.0 % 180, np.clip(s, 0, 1) * 255, np.clip(v, 0, 1) * 255]]], np.float32)
    bgr = cv2.cvtColor(px.astype(np.uint8), cv2.COLOR_HSV2BGR)[0, 0]
    return int(bgr[0]), int(bgr[1]), int(bgr[2])


def _jitter(
    rng: np.random.Generator, hsv: tuple[float, float, float], dh: float, ds: float, dv: float
):
    return (
        hsv[0] + rng.normal(0, dh),
        float(np.clip(hsv[1] + rng.normal(0, ds), 0.15, 1.0)),
        float(np.clip(hsv[2] + rng.normal(0, dv), 0.18, 0.95)),
    )


def _plant_colour(rng: np.random.Generator, species: str) -> tuple[float, float, float]:
    """Base leaf colour (hue deg, sat, value); the ranges of species overlap on purpose."""
    if species == "sugar_beet":
        base = (rng.uniform(88, 112), rng.uniform(0.45, 0.75), rng.uniform(0.38, 0.6))
    elif species == "broadleaf":
        # Chenopodium (greyish, bluish) to Amaranthus (lighter, yellowish green).
        base = (rng.uniform(72, 118), rng.uniform(0.3, 0.7), rng.uniform(0.4, 0.68))
    elif species == "disc":
        base = (95.0, 0.6, 0.5)
    elif species == "leaf":  # picked leaves: green to yellowish, some wilted
        base = (rng.uniform(60, 110), rng.uniform(0.35, 0.75), rng.uniform(0.35, 0.65))
    else:  # grass
        base = (rng.uniform(70, 105), rng.uniform(0.4, 0.75), rng.uniform(0.42, 0.66))
    return base


def _leaves(spec: PlantSpec, rng: np.random.Generator) -> list[_Leaf]:
    sp, st = spec.species, spec.stage
    col = _plant_colour(rng, sp)
    leaves: list[_Leaf] = []
    phase = rng.uniform(0, 2 * math.pi)

    def add(angle, start, length, width, shape, elev, bend=0.0, dv=0.04, **kw):
        leaves.append(
            _Leaf(
                angle=angle,
                start=start,
                length=length,
                width=width,
                shape=shape,
                bend=bend,
                elevation=float(np.clip(elev, 0.1, 1.0)),
                hsv=_jitter(rng, col, 4.0, 0.05, dv),
                **kw,
            )
        )

    if sp == "sugar_beet":
        cot_ratio = rng.uniform(2.0, 3.2)  # cotyledon length / width
        if st == "2-leaf":
            for k in range(2):
                add(
                    phase + k * math.pi + rng.normal(0, 0.12),
                    0.05,
                    1.0,
                    1.0 / cot_ratio,
                    "oval",
                    rng.uniform(0.6, 1.0),
                )
            if rng.uniform() < 0.6:  # first true leaves emerging
                for k in range(2):
                    add(phase + math.pi / 2 + k * math.pi, 0.03, 0.35, 0.22, "ovate", 1.0)
        elif st == "4-leaf":
            for k in range(2):
                add(
                    phase + k * math.pi + rng.normal(0, 0.1),
                    0.05,
                    0.7,
                    0.7 / cot_ratio,
                    "oval",
                    rng.uniform(0.3, 0.5),
                    dv=0.03,
                )
            for k in range(2):
                add(
                    phase + math.pi / 2 + k * math.pi + rng.normal(0, 0.15),
                    0.05,
                    rng.uniform(1.3, 1.7),
                    rng.uniform(0.6, 0.8),
                    "spatulate",
                    rng.uniform(0.7, 1.0),
                    petiole_hsv=_jitter(
                        rng, (col[0] - 20, col[1] * 0.7, col[2] * 1.2), 6, 0.05, 0.05
                    ),
                )
            if rng.uniform() < 0.7:
                for k in range(2):
                    add(
                        phase + math.pi / 4 + k * math.pi,
                        0.02,
                        rng.uniform(0.5, 0.8),
                        0.4,
                        "ovate",
                        1.0,
                    )
        else:  # mature: spiral rosette, outer leaves older, larger and lower
            n = int(rng.integers(9, 16))
            for k in range(n):
                age = 1.0 - k / n
                add(
                    phase + k * 2.39996 + rng.normal(0, 0.08),
                    0.05,
                    (0.6 + 0.9 * age) * rng.uniform(0.85, 1.15),
                    (0.45 + 0.35 * age) * rng.uniform(0.85, 1.1),
                    "spatulate",
                    0.35 + 0.65 * (1 - age) + rng.normal(0, 0.08),
                    bend=rng.normal(0, 0.08),
                    serration=0.04,
                    teeth=int(rng.integers(5, 9)),
                    petiole_hsv=_jitter(
                        rng, (col[0] - 25, col[1] * 0.6, col[2] * 1.25), 8, 0.05, 0.05
                    ),
                )
    elif sp == "broadleaf":
        cot_ratio = rng.uniform(2.6, 5.0)  # narrower than a beet's on average; overlaps
        if st == "2-leaf":
            for k in range(2):
                add(
                    phase + k * math.pi + rng.normal(0, 0.15),
                    0.04,
                    1.0,
                    1.0 / cot_ratio,
                    "oval" if rng.uniform() < 0.5 else "ovate",
                    rng.uniform(0.6, 1.0),
                )
            if rng.uniform() < 0.5:
                for k in range(2):
                    add(phase + math.pi / 2 + k * math.pi, 0.03, 0.3, 0.25, "rhombic", 1.0)
        else:
            pairs = 2 if st == "4-leaf" else int(rng.integers(3, 6))
            for k in range(2):
                add(phase + k * math.pi, 0.04, 0.55, 0.55 / cot_ratio, "oval", 0.3)
            for p in range(pairs):
                size = 1.0 - 0.5 * p / max(1, pairs)
                ang = phase + math.pi / 2 * (p + 1) + rng.normal(0, 0.2)
                shape = "rhombic" if rng.uniform() < 0.6 else "ovate"
                serr = rng.uniform(0.0, 0.12)
                for k in range(2):
                    add(
                        ang + k * math.pi,
                        0.12,
                        size * rng.uniform(0.9, 1.3),
                        size * rng.uniform(0.5, 0.8),
                        shape,
                        0.4 + 0.6 * p / max(1, pairs) + rng.normal(0, 0.05),
                        serration=serr,
                        teeth=int(rng.integers(4, 9)),
                    )
    elif sp == "leaf":  # a single leaf lying on the soil, centred on its "stem" point
        length = 1.0
        width = rng.uniform(0.45, 0.7)
        add(phase, -0.5 * length, length, width, "ovate", 1.0, bend=rng.normal(0, 0.05))
    elif sp == "disc":  # a flat round target (the paper's fake leaf targets; geometry tests)
        leaves.append(
            _Leaf(
                angle=0.0,
                start=0.0,
                length=1.0,
                width=1.0,
                shape="disc",
                bend=0.0,
                elevation=1.0,
                hsv=col,
            )
        )
    else:  # grass: long narrow blades from one point
        n = {"2-leaf": int(rng.integers(1, 3)), "4-leaf": int(rng.integers(3, 6))}.get(
            st, int(rng.integers(5, 11))
        )
        for _k in range(n):
            add(
                phase + rng.normal(0, 1.2) if n > 1 else phase,
                0.0,
                rng.uniform(0.7, 1.3),
                rng.uniform(0.03, 0.065),
                "blade",
                rng.uniform(0.4, 1.0),
                bend=rng.normal(0, 0.18),
                dv=0.05,
            )
    return leaves


def draw_plant(spec: PlantSpec, mm_per_px: float) -> PlantSprite:
    """Draw the layers of a plant at ``mm_per_px`` (deterministic in ``spec.seed``)."""
    rng = rng_for(spec.seed, "plant")
    leaves = _leaves(spec, rng)
    rel_area = sum(_leaf_area(lf) for lf in leaves)
    # Overlaps make the seen area smaller than the sum; 0.85 is the typical rosette overlap.
    overlap = 1.0 if spec.species == "disc" else 0.85
    scale_mm = math.sqrt(spec.area_mm2 / max(1e-9, rel_area * overlap))
    res = float(mm_per_px)
    if spec.area_mm2 > 20000:  # very large rosettes: coarser sprite (memory), still < 0.4 mm/px
        res = mm_per_px * 1.5
    # Drawn already turned by the plant's angle: layer axes are the field axes, so a layer's
    # image region is as tight as its content (no rotated-rectangle waste when rendering).
    ca, sa = math.cos(spec.angle_rad), math.sin(spec.angle_rad)
    rot = np.array([[ca, sa], [-sa, ca]])  # row vectors: p @ rot = R(angle) p
    polys = [(o @ rot, m @ rot) for o, m in (_leaf_polygon(lf, scale_mm) for lf in leaves)]
    radius = max(float(np.max(np.hypot(p[:, 0], p[:, 1]))) for p, _ in polys) + 2.0
    n_layers = 1 if spec.height_mm < 25 else (2 if spec.height_mm < 80 else 3)
    elev = np.array([lf.elevation for lf in leaves])
    bins = np.minimum((np.clip(elev, 0, 0.999) * n_layers).astype(int), n_layers - 1)
    if n_layers == 1:
        bins[:] = 0
    size = int(math.ceil(2 * radius / res)) + 4
    a0 = b0 = -radius - 2 * res
    cv2.setRNGSeed(int(spec.seed) & 0x7FFFFFFF)
    layers = []
    union = np.zeros((size, size), np.uint8)
    for li in range(n_layers):
        idx = [i for i in range(len(leaves)) if bins[i] == li]
        if not idx:
            continue
        idx.sort(key=lambda i: leaves[i].elevation)
        bgrn = np.zeros((size, size, 4), np.uint8)
        alpha = np.zeros((size, size), np.uint8)
        for i in idx:
            lf = leaves[i]
            outline, mid = polys[i]
            pts = np.round(((outline - (a0, b0)) / res) * 16).astype(np.int32)
            mpts = np.round(((mid - (a0, b0)) / res) * 16).astype(np.int32)
            b, g, r = _hsv_bgr(lf.hsv)
            nir = int(np.clip(rng.normal(218, 10) * (0.92 + 0.16 * lf.hsv[2]), 170, 250))
            cv2.fillPoly(bgrn, [pts], (b, g, r, nir), cv2.LINE_AA, shift=4)
            cv2.fillPoly(alpha, [pts], 255, cv2.LINE_AA, shift=4)
            edge = _hsv_bgr((lf.hsv[0], lf.hsv[1] * 1.05, lf.hsv[2] * 0.78))
            cv2.polylines(bgrn, [pts], True, (*edge, max(0, nir - 25)), 1, cv2.LINE_AA, shift=4)
            thick = max(1, round(lf.width * scale_mm * 0.06 / res))
            if lf.petiole_hsv is not None:
                pb, pg, pr = _hsv_bgr(lf.petiole_hsv)
                k = max(2, len(mpts) * 2 // 5)
                cv2.polylines(
                    bgrn, [mpts[:k]], False, (pb, pg, pr, nir), thick + 1, cv2.LINE_AA, shift=4
                )
                cv2.polylines(alpha, [mpts[:k]], False, 255, thick + 1, cv2.LINE_AA, shift=4)
            if lf.shape not in ("blade", "disc"):
                vein = _hsv_bgr((lf.hsv[0] - 5, lf.hsv[1] * 0.8, min(0.95, lf.hsv[2] * 1.12)))
                cv2.polylines(
                    bgrn, [mpts], False, (*vein, nir), max(1, thick // 2), cv2.LINE_AA, shift=4
                )
        x, y, w, h = cv2.boundingRect(alpha)
        if w == 0 or h == 0:
            continue
        np.maximum(union, alpha, out=union)
        bgrn = bgrn[y : y + h, x : x + w]
        alpha = np.ascontiguousarray(alpha[y : y + h, x : x + w])
        # Leaf texture: smooth shading and fine grain, so that leaves are not flat colour. The
        # drawing is premultiplied already (anti-aliased edges were drawn over black).
        shade = np.empty((max(2, h // 6), max(2, w // 6)), np.float32)
        cv2.randn(shade, 0.0, 0.07)
        shade = cv2.resize(shade, (w, h), interpolation=cv2.INTER_CUBIC)
        grain = np.empty((h, w), np.float32)
        cv2.randn(grain, 1.0, 0.03)
        gain = grain + shade
        bgrn = cv2.multiply(bgrn, cv2.merge([gain, gain, gain, gain]), dtype=cv2.CV_8U)
        b_, g_, r_, n_ = cv2.split(bgrn)
        bgra = cv2.merge([b_, g_, r_, alpha])
        z_mm = float(np.mean([leaves[i].elevation for i in idx]) * spec.height_mm)
        lrad = max(float(np.max(np.hypot(polys[i][0][:, 0], polys[i][0][:, 1]))) for i in idx)
        layers.append(
            PlantLayer(
                z_mm=z_mm,
                bgra=bgra,
                nir=n_,
                a0_mm=a0 + x * res,
                b0_mm=b0 + y * res,
                radius_mm=lrad + 2.0,
                occupancy=occupancy_integral(bgra, n_),
            )
        )
    layers.sort(key=lambda ly: ly.z_mm)
    area = float(union.sum(dtype=np.int64)) / 255.0 * res * res
    mom = cv2.moments(union)
    cen = (0.0, 0.0)
    if mom["m00"] > 0:
        cen = (a0 + mom["m10"] / mom["m00"] * res, b0 + mom["m01"] / mom["m00"] * res)
    return PlantSprite(
        spec=spec,
        layers=tuple(layers),
        mm_per_px=res,
        area_mm2=area,
        radius_mm=radius,
        centroid_local_mm=cen,
    )
