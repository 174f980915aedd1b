"""Deterministic randomness: seeded generators per named stream, and lattice value noise.

Everything random in the world is a function of the scenario seed and *where* or *what* it is
(a tile index, a plant index), never of the order in which things are rendered. So a tile or a
plant comes out the same whether it is generated first or last, and tiles join without seams.
"""

from __future__ import annotations

import math
import zlib

import cv2
import numpy as np

__all__ = ["ValueNoise", "rng_for", "stream_seed"]

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def stream_seed(seed: int, *keys: int | str) -> int:
    """A 63-bit seed for the stream named by ``keys`` under ``seed``."""
    h = zlib.crc32(repr((int(seed),) + tuple(keys)).encode())
    return (int(seed) * 0x9E3779B97F4A7C15 + h * 0xD1B54A32D192ED03) & 0x7FFF_FFFF_FFFF_FFFF


def rng_for(seed: int, *keys: int | str) -> np.random.Generator:
    """A numpy generator for the stream ``keys`` (same seed and keys, same numbers)."""
    return np.random.default_rng(stream_seed(seed, *keys))


def _hash2(ix: np.ndarray, iy: np.ndarray, salt: int) -> np.ndarray:
    """Uniform [0, 1) per integer lattice point (splitmix64 finaliser)."""
    if np.shape(ix) != np.shape(iy):
        ix, iy = np.broadcast_arrays(ix, iy)
    with np.errstate(over="ignore"):
        z = ix.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)
        z ^= iy.astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F)
        z ^= np.uint64(salt & 0xFFFF_FFFF_FFFF_FFFF)
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
        z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


_MASK64 = 0xFFFF_FFFF_FFFF_FFFF


def _hash2_int(ix: int, iy: int, salt: int) -> float:
    """:func:`_hash2` of one lattice point in Python integers (the same bits, no array overhead)."""
    z = ((ix * 0x9E3779B97F4A7C15) ^ (iy * 0xC2B2AE3D27D4EB4F) ^ salt) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    z ^= z >> 31
    return float(z >> 11) * (1.0 / (1 << 53))


class ValueNoise:
    """Smooth noise in [-1, 1] on the plane, from values hashed on a square lattice.

    Parameters
    ----------
    seed
        Stream seed.
    cell_mm
        Lattice spacing (the feature size of the noise), mm.
    """

    def __init__(self, seed: int, cell_mm: float) -> None:
        if cell_mm <= 0:
            raise ValueError(f"cell_mm must be > 0, got {cell_mm}")
        self.salt = stream_seed(seed, "value-noise", float(cell_mm).hex())
        self.cell_mm = float(cell_mm)

    def lattice(self, ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
        return _hash2(ix, iy, self.salt) * 2.0 - 1.0

    def at(self, x_mm: np.ndarray, y_mm: np.ndarray) -> np.ndarray:
        """Noise at arbitrary points (smoothstep-bilinear between lattice values)."""
        gx = np.asarray(x_mm, dtype=np.float64) / self.cell_mm
        gy = np.asarray(y_mm, dtype=np.float64) / self.cell_mm
        x0 = np.floor(gx)
        y0 = np.floor(gy)
        fx = gx - x0
        fy = gy - y0
        fx = fx * fx * (3 - 2 * fx)
        fy = fy * fy * (3 - 2 * fy)
        ix = x0.astype(np.int64)
        iy = y0.astype(np.int64)
        if ix.shape != iy.shape:
            ix, iy = np.broadcast_arrays(ix, iy)
            fx, fy = np.broadcast_arrays(fx, fy)
        # The four corners hashed in one call (fewer small-array operations than four calls).
        v = self.lattice(np.stack([ix, ix + 1, ix, ix + 1]), np.stack([iy, iy, iy + 1, iy + 1]))
        v00, v10, v01, v11 = v[0], v[1], v[2], v[3]
        a = v00 + (v10 - v00) * fx
        b = v01 + (v11 - v01) * fx
        return a + (b - a) * fy

    def at_point(self, x_mm: float, y_mm: float) -> float:
        """:meth:`at` of one point, in Python floats (bit for bit the same value, far cheaper)."""
        gx = float(x_mm) / self.cell_mm
        gy = float(y_mm) / self.cell_mm
        x0 = math.floor(gx)
        y0 = math.floor(gy)
        fx = gx - x0
        fy = gy - y0
        fx = fx * fx * (3 - 2 * fx)
        fy = fy * fy * (3 - 2 * fy)
        salt = self.salt & _MASK64
        v00 = _hash2_int(x0, y0, salt) * 2.0 - 1.0
        v10 = _hash2_int(x0 + 1, y0, salt) * 2.0 - 1.0
        v01 = _hash2_int(x0, y0 + 1, salt) * 2.0 - 1.0
        v11 = _hash2_int(x0 + 1, y0 + 1, salt) * 2.0 - 1.0
        a = v00 + (v10 - v00) * fx
        b = v01 + (v11 - v01) * fx
        return a + (b - a) * fy

    def raster(
        self, x0_mm: float, y0_mm: float, rows: int, cols: int, mm_per_px: float
    ) -> np.ndarray:
        """Noise on a pixel grid (float32 rows x cols): row r at x0 + r*res, col c at y0 + c*res.

        Cheap: lattice values are hashed on the coarse grid and upsampled by ``cv2.resize``
        (bicubic), with the grid aligned to the global lattice so adjacent rasters join.
        """
        cell_px = self.cell_mm / mm_per_px
        if cell_px < 2.0:
            xs = x0_mm + np.arange(rows) * mm_per_px
            ys = y0_mm + np.arange(cols) * mm_per_px
            return self.at(xs[:, None], ys[None, :]).astype(np.float32)
        # Lattice indices covering the raster with two cells of border for the bicubic kernel.
        ix0 = int(np.floor(x0_mm / self.cell_mm)) - 2
        iy0 = int(np.floor(y0_mm / self.cell_mm)) - 2
        nx = int(np.ceil(rows * mm_per_px / self.cell_mm)) + 5
        ny = int(np.ceil(cols * mm_per_px / self.cell_mm)) + 5
        ix, iy = np.meshgrid(np.arange(ix0, ix0 + nx), np.arange(iy0, iy0 + ny), indexing="ij")
        lat = self.lattice(ix, iy).astype(np.float32)
        # Map: pixel (r, c) -> lattice coords ((x0 + r*res)/cell - ix0, ...); do it with an
        # affine warp of the small lattice (bicubic), which keeps the global alignment exact.
        s = mm_per_px / self.cell_mm
        m = np.array(
            [[s, 0.0, y0_mm / self.cell_mm - iy0], [0.0, s, x0_mm / self.cell_mm - ix0]],
            dtype=np.float64,
        )
        return cv2.warpAffine(
            lat,
            m,
            (cols, rows),
            flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REPLICATE,
        )
