"""Train the stem model (contract v3): pixel classes and plant stems from one network.

Design (after the joint stem and pixel-class network of Lottes et al., 2018, that the paper's
detection uses): a small fully-convolutional network reads the camera-1 image (R, G, B, NIR) at
``downsample`` times camera 1's ground sampling distance and gives, at ``output_stride`` of that:

- ``scores``: soil / crop / weed probabilities per pixel (softmax);
- ``stems``: one heat map per plant class (crop, weed), 1 at a plant's stem, a Gaussian of
  ``stem_sigma_px`` around it (sigmoid; focal loss as in CenterNet);
- ``offsets``: for every plant pixel, the vector (dx, dy) in output pixels from it to the stem of
  the plant it belongs to, even when the stem is hidden under another plant's leaf or lies
  outside the image.

The detector (:mod:`vision.stems`) takes the peaks of the heat maps as stems and lets every
vegetation pixel vote, through its offset, for the stem it belongs to: a weed that touches a beet
leaf points at its own stem, not at the beet's, and becomes an instance of its own.

The receptive field reaches 255 input pixels (122 mm at the default resolution) through a 1/16
level with dilated convolutions, so that a pixel of a large beet leaf sees the beet's centre.

Data: rendered by the simulator (``sim.World``, camera 1) from the seeds of :class:`StemSpec`; the
truth label image gives each pixel's plant, the truth plants their class and stem pixel
(``PlantTruth.stem_px``). Nothing is downloaded; the same spec renders the same frames and draws
the same batches (torch is seeded and runs deterministically on one thread), so a full run
reproduces the committed model up to floating-point summation order (``python -m
vision.training.stems --check`` trains again and compares against the committed figures).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from vision.pixelwise import CHANNELS_V2, model_input
from vision.training.dataset import scenario_frames
from vision.training.train import HELD_OUT_FROM, STAGES, pass_variation, repository_state

logger = logging.getLogger(__name__)

CONTRACT_VERSION = 3
CLASSES = ["soil", "crop", "weed"]
STEM_CLASSES = ["crop", "weed"]
SIZE_MULTIPLE = 16
OUTPUT_STRIDE = 2
OFFSET_UNIT_PX = 16.0  # the network's offset channels are in units of 16 output pixels
OPSET = 17
NAME = "crop_weed_v3"


@dataclass(frozen=True)
class StemSpec:
    """What the stem-model training does; everything it draws derives from ``seed``."""

    seed: int = 0
    train_seeds: tuple[int, ...] = tuple(range(1, 121))
    val_seeds: tuple[int, ...] = tuple(range(500, 512))
    stages: tuple[str, ...] = STAGES
    scales: tuple[float, ...] = (0.5, 1.0)
    frames_per_seed: int = 4
    #: the model's input ground sampling distance, as a multiple of camera 1's full resolution
    downsample: int = 2
    widths: tuple[int, int, int, int] = (16, 32, 48, 64)
    crop_px: int = 256
    batch: int = 8
    steps: int = 4000
    lr: float = 3e-3
    weight_decay: float = 1e-4
    soil_weight: float = 0.1
    #: visible plant area (output pixels) whose pixels weigh 1 in the class and offset losses; a
    #: plant of area A weighs (ref / A) ** 0.5 per pixel, within [0.3, 4]: small plants count more
    ref_area_px: float = 500.0
    #: plants with less visible area than this (mm^2) get no stem peak (too little to see)
    min_visible_mm2: float = 20.0
    stem_sigma_px: float = 1.5
    stem_weight: float = 1.0
    offset_weight: float = 1.0
    threads: int = 1

    def __post_init__(self) -> None:
        bad = [s for s in self.train_seeds + self.val_seeds if s >= HELD_OUT_FROM]
        if bad:
            raise ValueError(f"seeds >= {HELD_OUT_FROM} are held out for testing, got {bad}")
        if set(self.train_seeds) & set(self.val_seeds):
            raise ValueError("train_seeds and val_seeds overlap")
        unknown = [s for s in self.stages if s not in STAGES]
        if unknown:
            raise ValueError(f"unknown stages {unknown}; known: {list(STAGES)}")
        if self.crop_px % SIZE_MULTIPLE:
            raise ValueError(f"crop_px must be a multiple of {SIZE_MULTIPLE}, got {self.crop_px}")
        if not self.scales or any(not 0.05 < s <= 1.0 for s in self.scales):
            raise ValueError(f"scales must be in (0.05, 1], got {self.scales}")


@dataclass
class StemFrame:
    """One training frame: the model input and, at the output resolution, each pixel's plant.

    ``plants`` has one row per truth plant of the frame: ``(class index, stem x, stem y, weight,
    has_peak)``, the stem in output pixels (x = column), the per-pixel loss weight of the plant,
    and whether it gets a stem peak; ``index`` gives each output pixel's row in ``plants`` + 1
    (0: soil).
    """

    x: np.ndarray  # [4, H, W] uint8 R G B NIR, H and W even
    index: np.ndarray  # [H/2, W/2] int32
    plants: np.ndarray  # [n, 5] float32
    plant_px: np.ndarray  # [m, 2] (row, col) at the output of some plant pixels, for sampling
    weed_px: np.ndarray  # the same, weeds
    stage: str


def to_output_px(xy: tuple[float, float], fx: float, fy: float, stride: int) -> tuple[float, float]:
    """A pixel of the camera image (x = column; integers at pixel centres) in output pixels of a
    model that resampled the image by ``(fx, fy)`` and outputs at ``stride``."""
    return (xy[0] + 0.5) * fx / stride - 0.5, (xy[1] + 0.5) * fy / stride - 0.5


def from_output_px(x: np.ndarray, y: np.ndarray, fx: float, fy: float, stride: int) -> tuple:
    """Inverse of :func:`to_output_px` (arrays)."""
    return (x + 0.5) * stride / fx - 0.5, (y + 0.5) * stride / fy - 0.5


def frame_targets(frame: Any, factor: float, spec: StemSpec, out_mm_per_px: float) -> StemFrame:
    """Input, plant index map and plant table of one simulated frame."""
    h0, w0 = frame.image.shape[:2]
    x, (w, h) = model_input(frame.image, frame.nir, factor, OUTPUT_STRIDE)
    xu8 = np.round(x[0] * 255.0).astype(np.uint8)
    hp, wp = xu8.shape[1:]
    ho, wo = hp // OUTPUT_STRIDE, wp // OUTPUT_STRIDE
    fx, fy = w / w0, h / h0
    # each output pixel takes the truth plant at its centre
    cols = np.clip(np.round(from_output_px(np.arange(wo), np.zeros(1), fx, fy, 2)[0]), 0, w0 - 1)
    rows = np.clip(np.round(from_output_px(np.zeros(1), np.arange(ho), fx, fy, 2)[1]), 0, h0 - 1)
    ids = frame.truth.label[rows.astype(np.int64)[:, None], cols.astype(np.int64)[None, :]]
    # outside the resampled image (padding) is soil
    ids = ids.copy()
    ids[math.ceil(h / OUTPUT_STRIDE) :, :] = 0
    ids[:, math.ceil(w / OUTPUT_STRIDE) :] = 0
    plants = [p for p in frame.truth.plants if p.cls in STEM_CLASSES]
    row_of = {p.plant_id: i + 1 for i, p in enumerate(plants)}
    uniq, inv = np.unique(ids, return_inverse=True)
    lut = np.array([row_of.get(int(u), 0) for u in uniq], np.int32)
    index = lut[inv.reshape(ids.shape)]
    area_out = np.bincount(index.ravel(), minlength=len(plants) + 1)
    table = np.zeros((len(plants), 5), np.float32)
    min_area_out = spec.min_visible_mm2 / out_mm_per_px**2
    for i, p in enumerate(plants):
        sx, sy = to_output_px(p.stem_px, fx, fy, OUTPUT_STRIDE)
        a = float(area_out[i + 1])
        inside = 0 <= sx < w / OUTPUT_STRIDE and 0 <= sy < h / OUTPUT_STRIDE
        table[i] = (
            1 + STEM_CLASSES.index(p.cls),
            sx,
            sy,
            np.clip(math.sqrt(spec.ref_area_px / max(a, 1.0)), 0.3, 4.0),
            float(inside and a >= min_area_out),
        )
    return StemFrame(xu8, index, table, np.zeros((0, 2), np.int32), np.zeros((0, 2), np.int32), "")


def collect(unit_config: Any, spec: StemSpec, seeds: tuple[int, ...]) -> list[StemFrame]:
    """Render the passes of ``seeds`` and their targets (the dataset; deterministic)."""
    rng = np.random.default_rng([spec.seed, 1])
    cam = unit_config.detection_camera
    out_mm_per_px = cam.mm_per_px * spec.downsample * OUTPUT_STRIDE
    out: list[StemFrame] = []
    t0 = time.perf_counter()
    for i, seed in enumerate(seeds):
        stage = spec.stages[i % len(spec.stages)]
        scale = spec.scales[(i // len(spec.stages)) % len(spec.scales)]
        factor = 1.0 / (scale * spec.downsample)
        var = pass_variation(spec.seed, seed)
        for f in scenario_frames(unit_config, seed, stage, scale, spec.frames_per_seed, **var):
            sf = frame_targets(f, factor, spec, out_mm_per_px)

            def some(sel: np.ndarray, n: int = 3000) -> np.ndarray:
                pts = np.argwhere(sel)
                if len(pts) > n:
                    pts = pts[rng.choice(len(pts), n, replace=False)]
                return pts.astype(np.int32)

            cls = np.concatenate([[0], sf.plants[:, 0]]).astype(np.int64)[sf.index]
            sf.plant_px, sf.weed_px, sf.stage = some(cls > 0), some(cls == 2), stage
            out.append(sf)
        if (i + 1) % 10 == 0 or i + 1 == len(seeds):
            logger.info(
                "rendered pass %d/%d (%d frames, %.0f s)",
                i + 1,
                len(seeds),
                len(out),
                time.perf_counter() - t0,
            )
    return out


def dataset_digest(frames: list[StemFrame]) -> str:
    """SHA-256 over every frame's input, index map and plant table (the dataset's identity)."""
    h = hashlib.sha256()
    for f in frames:
        for a in (f.x, f.index, f.plants):
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def crop_targets(
    index: np.ndarray, plants: np.ndarray, spec: StemSpec
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Class map, class weights, stem heat maps and offsets (with their weight) of a crop.

    ``index`` is the crop's plant index map (0 soil) and ``plants`` the frame's plant table with
    the stems already in the crop's output coordinates.
    """
    ho, wo = index.shape
    table = np.concatenate([np.zeros((1, 5), np.float32), plants])
    cls = table[:, 0].astype(np.int64)[index]
    weight = table[:, 3][index]
    weight[index == 0] = spec.soil_weight
    heat = np.zeros((len(STEM_CLASSES), ho, wo), np.float32)
    s = spec.stem_sigma_px
    r = int(math.ceil(3 * s))
    for c, sx, sy, _, peak in plants:
        if not peak:
            continue
        ix, iy = int(round(sx)), int(round(sy))
        if not (-r <= ix < wo + r and -r <= iy < ho + r):
            continue
        x0, x1 = max(ix - r, 0), min(ix + r + 1, wo)
        y0, y1 = max(iy - r, 0), min(iy + r + 1, ho)
        if x1 <= x0 or y1 <= y0:
            continue
        gx = np.arange(x0, x1, dtype=np.float32) - sx
        gy = np.arange(y0, y1, dtype=np.float32) - sy
        g = np.exp(-(gy[:, None] ** 2 + gx[None, :] ** 2) / (2 * s * s))
        ch = heat[int(c) - 1]
        np.maximum(ch[y0:y1, x0:x1], g, out=ch[y0:y1, x0:x1])
        if 0 <= ix < wo and 0 <= iy < ho:
            ch[iy, ix] = 1.0
    gy, gx = np.mgrid[0:ho, 0:wo].astype(np.float32)
    off = np.stack([table[:, 1][index] - gx, table[:, 2][index] - gy]) / OFFSET_UNIT_PX
    off_w = np.where(index > 0, table[:, 3][index], 0.0).astype(np.float32)
    return cls, weight.astype(np.float32), heat, (off.astype(np.float32), off_w)


def _batch(frames: list[StemFrame], spec: StemSpec, rng: np.random.Generator) -> tuple:
    """Random crops, biased to weeds and plants, rotated/mirrored, with a brightness gain."""
    s = spec.crop_px
    so = s // OUTPUT_STRIDE
    xs = np.zeros((spec.batch, 4, s, s), np.float32)
    ys = np.zeros((spec.batch, so, so), np.int64)
    ws = np.zeros((spec.batch, so, so), np.float32)
    hs = np.zeros((spec.batch, len(STEM_CLASSES), so, so), np.float32)
    os_ = np.zeros((spec.batch, 2, so, so), np.float32)
    ows = np.zeros((spec.batch, so, so), np.float32)
    for b in range(spec.batch):
        f = frames[int(rng.integers(len(frames)))]
        ho, wo = f.index.shape
        u = rng.random()
        pool = f.weed_px if u < 0.5 and len(f.weed_px) else f.plant_px if u < 0.85 else None
        if pool is not None and len(pool):
            r, c = pool[int(rng.integers(len(pool)))]
            r0 = int(r) - so // 2 + int(rng.integers(-so // 4, so // 4 + 1))
            c0 = int(c) - so // 2 + int(rng.integers(-so // 4, so // 4 + 1))
        else:
            r0 = int(rng.integers(-so // 4, max(ho - so // 2, 1)))
            c0 = int(rng.integers(-so // 4, max(wo - so // 2, 1)))
        index = np.zeros((so, so), np.int32)
        ra, ca = max(r0, 0), max(c0, 0)
        rb, cb = min(r0 + so, ho), min(c0 + so, wo)
        gain = rng.uniform(0.85, 1.15)
        if rb > ra and cb > ca:
            index[ra - r0 : rb - r0, ca - c0 : cb - c0] = f.index[ra:rb, ca:cb]
            xs[b][:, 2 * (ra - r0) : 2 * (rb - r0), 2 * (ca - c0) : 2 * (cb - c0)] = f.x[
                :, 2 * ra : 2 * rb, 2 * ca : 2 * cb
            ] * (gain / 255.0)
        plants = f.plants.copy()
        plants[:, 1] -= c0
        plants[:, 2] -= r0
        k = int(rng.integers(4))
        for _ in range(k):  # np.rot90 once: (x, y) -> (y, so - 1 - x)
            plants[:, 1], plants[:, 2] = plants[:, 2].copy(), so - 1 - plants[:, 1]
        xs[b] = np.rot90(xs[b], k, axes=(1, 2))
        index = np.rot90(index, k)
        if rng.random() < 0.5:
            xs[b] = xs[b][:, :, ::-1]
            index = index[:, ::-1]
            plants[:, 1] = so - 1 - plants[:, 1]
        cls, w, heat, (off, off_w) = crop_targets(np.ascontiguousarray(index), plants, spec)
        ys[b], ws[b], hs[b], os_[b], ows[b] = cls, w, heat, off, off_w
    np.clip(xs, 0.0, 1.0, out=xs)
    return xs, ys, ws, hs, os_, ows


def build_net(widths: tuple[int, int, int, int]) -> Any:
    """The network (torch); :func:`export_onnx` writes the same layers."""
    import torch
    from torch import nn

    w1, w2, w3, w4 = widths

    def cbr(i: int, o: int, k: int = 3, s: int = 1, d: int = 1) -> nn.Sequential:
        return nn.Sequential(
            nn.Conv2d(i, o, k, s, padding=d * (k // 2), dilation=d, bias=False),
            nn.BatchNorm2d(o),
            nn.ReLU(inplace=True),
        )

    class Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.enc1 = cbr(4, w1, s=2)  # 1/2
            self.enc2 = cbr(w1, w2, s=2)  # 1/4
            self.enc3 = cbr(w2, w3, s=2)  # 1/8
            self.enc4 = cbr(w3, w4, s=2)  # 1/16
            self.ctx = nn.Sequential(cbr(w4, w4, d=1), cbr(w4, w4, d=2), cbr(w4, w4, d=4))
            self.dec3a = cbr(w4 + w3, w3, k=1)
            self.dec3b = cbr(w3, w2)
            self.dec2a = cbr(w2 + w2, w2, k=1)
            self.dec2b = cbr(w2, w2)
            self.dec1 = cbr(w2 + w1, w1, k=1)
            self.head = nn.Conv2d(w1, len(CLASSES) + len(STEM_CLASSES) + 2, 1)
            with torch.no_grad():
                self.head.bias[len(CLASSES) : len(CLASSES) + len(STEM_CLASSES)] = -2.19

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            """Class logits, stem logits and offsets (units of OFFSET_UNIT_PX) at 1/2."""
            up = lambda t: nn.functional.interpolate(  # noqa: E731
                t, scale_factor=2, mode="bilinear", align_corners=False
            )
            e1 = self.enc1(x)
            e2 = self.enc2(e1)
            e3 = self.enc3(e2)
            c = self.ctx(self.enc4(e3))
            d3 = self.dec3b(self.dec3a(torch.cat([up(c), e3], 1)))
            d2 = self.dec2b(self.dec2a(torch.cat([up(d3), e2], 1)))
            d1 = self.dec1(torch.cat([up(d2), e1], 1))
            return self.head(d1)

    return Net()


def _losses(out: Any, yb: Any, wb: Any, hb: Any, ob: Any, owb: Any, spec: StemSpec) -> tuple:
    import torch
    from torch.nn import functional as F

    k, c = len(CLASSES), len(STEM_CLASSES)
    ce = F.cross_entropy(out[:, :k], yb, reduction="none")
    l_cls = (ce * wb).sum() / wb.sum().clamp_min(1.0)
    # CenterNet focal loss on the stem heat maps
    p = torch.sigmoid(out[:, k : k + c]).clamp(1e-4, 1 - 1e-4)
    pos = (hb >= 1.0).float()
    neg = 1.0 - pos
    l_pos = -(torch.log(p) * (1 - p) ** 2 * pos).sum()
    l_neg = -(torch.log(1 - p) * p**2 * (1 - hb) ** 4 * neg).sum()
    l_stem = (l_pos + l_neg) / pos.sum().clamp_min(1.0)
    d = F.smooth_l1_loss(out[:, k + c :], ob, reduction="none", beta=0.1).sum(1)
    l_off = (d * owb).sum() / owb.sum().clamp_min(1.0)
    return l_cls, l_stem, l_off


def fit(frames: list[StemFrame], spec: StemSpec) -> Any:
    """Train the network; returns it in eval mode."""
    import torch

    torch.manual_seed(spec.seed)
    torch.set_num_threads(spec.threads)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng([spec.seed, 2])
    net = build_net(spec.widths)
    opt = torch.optim.AdamW(net.parameters(), lr=spec.lr, weight_decay=spec.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=spec.lr, total_steps=spec.steps, pct_start=0.1
    )
    net.train()
    t0 = time.perf_counter()
    running = np.zeros(3)
    for step in range(spec.steps):
        batch = _batch(frames, spec, rng)
        xb, yb, wb, hb, ob, owb = (torch.from_numpy(np.ascontiguousarray(a)) for a in batch)
        l_cls, l_stem, l_off = _losses(net(xb), yb, wb, hb, ob, owb, spec)
        loss = l_cls + spec.stem_weight * l_stem + spec.offset_weight * l_off
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        v = np.array([float(l_cls.detach()), float(l_stem.detach()), float(l_off.detach())])
        running = 0.98 * running + 0.02 * v if step else v
        if (step + 1) % 100 == 0 or step + 1 == spec.steps:
            logger.info(
                "step %d/%d: class %.4f stem %.4f offset %.4f, %.0f s",
                step + 1,
                spec.steps,
                *running,
                time.perf_counter() - t0,
            )
    net.eval()
    return net


def _folded(seq: Any) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Weights and bias of a conv + batch-norm (+ ReLU) block with the norm folded in."""
    conv, bn = seq[0], seq[1]
    w = conv.weight.detach().double().numpy()
    g = (bn.weight.detach().double() / (bn.running_var.double() + bn.eps).sqrt()).numpy()
    b = bn.bias.detach().double().numpy() - bn.running_mean.double().numpy() * g
    attrs = {
        "kernel_shape": list(conv.kernel_size),
        "strides": list(conv.stride),
        "dilations": list(conv.dilation),
        "pads": [conv.padding[0], conv.padding[1], conv.padding[0], conv.padding[1]],
    }
    return (w * g[:, None, None, None]).astype(np.float32), b.astype(np.float32), attrs


def export_onnx(net: Any, doc: str) -> onnx.ModelProto:
    """The ONNX graph of the trained network: ``image`` in; ``scores``, ``stems``, ``offsets``."""
    nodes: list[onnx.NodeProto] = []
    inits: list[onnx.TensorProto] = []

    def conv(name: str, x: str, block: Any, relu: bool = True) -> str:
        if relu:
            w, b, attrs = _folded(block)
        else:
            w = block.weight.detach().numpy().astype(np.float32)
            b = block.bias.detach().numpy().astype(np.float32)
            attrs = {"kernel_shape": list(block.kernel_size), "strides": [1, 1]}
        inits.extend(
            [numpy_helper.from_array(w, f"{name}.w"), numpy_helper.from_array(b, f"{name}.b")]
        )
        out = f"{name}.conv"
        nodes.append(helper.make_node("Conv", [x, f"{name}.w", f"{name}.b"], [out], **attrs))
        if relu:
            nodes.append(helper.make_node("Relu", [out], [name]))
            return name
        return out

    def up(name: str, x: str) -> str:
        nodes.append(
            helper.make_node(
                "Resize",
                [x, "", "up.scales"],
                [name],
                mode="linear",
                coordinate_transformation_mode="half_pixel",
            )
        )
        return name

    k, c = len(CLASSES), len(STEM_CLASSES)
    inits.append(numpy_helper.from_array(np.array([1, 1, 2, 2], np.float32), "up.scales"))
    inits.append(numpy_helper.from_array(np.array(OFFSET_UNIT_PX, np.float32), "offset.unit"))
    inits.append(numpy_helper.from_array(np.array([k, c, 2], np.int64), "head.split"))
    e1 = conv("enc1", "image", net.enc1)
    e2 = conv("enc2", e1, net.enc2)
    e3 = conv("enc3", e2, net.enc3)
    x = conv("enc4", e3, net.enc4)
    for i, block in enumerate(net.ctx):
        x = conv(f"ctx{i}", x, block)
    nodes.append(helper.make_node("Concat", [up("up3", x), e3], ["cat3"], axis=1))
    d3 = conv("dec3b", conv("dec3a", "cat3", net.dec3a), net.dec3b)
    nodes.append(helper.make_node("Concat", [up("up2", d3), e2], ["cat2"], axis=1))
    d2 = conv("dec2b", conv("dec2a", "cat2", net.dec2a), net.dec2b)
    nodes.append(helper.make_node("Concat", [up("up1", d2), e1], ["cat1"], axis=1))
    head = conv("head", conv("dec1", "cat1", net.dec1), net.head, relu=False)
    nodes.append(
        helper.make_node(
            "Split", [head, "head.split"], ["cls.logits", "stem.logits", "off.raw"], axis=1
        )
    )
    nodes.append(helper.make_node("Softmax", ["cls.logits"], ["scores"], axis=1))
    nodes.append(helper.make_node("Sigmoid", ["stem.logits"], ["stems"]))
    nodes.append(helper.make_node("Mul", ["off.raw", "offset.unit"], ["offsets"]))
    graph = helper.make_graph(
        nodes,
        "crop_weed_stems",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 4, "H", "W"])],
        [
            helper.make_tensor_value_info("scores", TensorProto.FLOAT, [1, k, "h", "w"]),
            helper.make_tensor_value_info("stems", TensorProto.FLOAT, [1, c, "h", "w"]),
            helper.make_tensor_value_info("offsets", TensorProto.FLOAT, [1, 2, "h", "w"]),
        ],
        inits,
    )
    model = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="vision.training"
    )
    model.ir_version = 8
    model.doc_string = doc
    onnx.checker.check_model(model)
    return model


def _check_export(net: Any, model_bytes: bytes, seed: int) -> float:
    """Largest difference between torch and onnxruntime on a random input (must be tiny)."""
    import onnxruntime as ort
    import torch

    x = np.random.default_rng(seed).random((1, 4, 64, 96), dtype=np.float32)
    k, c = len(CLASSES), len(STEM_CLASSES)
    with torch.no_grad():
        o = net(torch.from_numpy(x))
        ref = [
            torch.softmax(o[:, :k], 1).numpy(),
            torch.sigmoid(o[:, k : k + c]).numpy(),
            (o[:, k + c :] * OFFSET_UNIT_PX).numpy() / OFFSET_UNIT_PX,
        ]
    sess = ort.InferenceSession(model_bytes, providers=["CPUExecutionProvider"])
    got = sess.run(["scores", "stems", "offsets"], {"image": x})
    got[2] = got[2] / OFFSET_UNIT_PX
    return float(max(np.abs(g - r).max() for g, r in zip(got, ref, strict=True)))


#: How the detector reads the outputs (docs/vision-model-contract.md, version 3); chosen with
#: ``--tune`` on the validation seeds, never on held-out ones: the largest smallest (over the
#: stages) of weed recall and crop precision, ties within a point broken by the stem error.
DECODE = {
    "stem_threshold": 0.1,
    "stem_min_distance_mm": 4.0,
    "vote_radius_mm": 8.0,
    "weed_share": 0.3,
    "absorb_mm": 0.0,
}


def metadata_v3(
    spec: StemSpec, input_mm_per_px: float, model_bytes: bytes, info: dict[str, Any]
) -> dict[str, Any]:
    """The metadata JSON of a stem model: the contract it meets, how it was made, its figures."""
    return {
        "contract_version": CONTRACT_VERSION,
        "name": NAME,
        "classes": CLASSES,
        "stem_classes": STEM_CLASSES,
        "input_mm_per_px": round(input_mm_per_px, 6),
        "size_multiple": SIZE_MULTIPLE,
        "output_stride": OUTPUT_STRIDE,
        "decode": dict(DECODE),
        "inputs": {
            "image": {
                "shape": [1, len(CHANNELS_V2), "H", "W"],
                "dtype": "float32",
                "layout": "NCHW",
                "channels": list(CHANNELS_V2),
                "scaling": "grey level / 255 (NIR 0 without a NIR camera)",
                "resampling": "pixel-area averaging of the camera image to input_mm_per_px, "
                "zero padding right and bottom to a multiple of size_multiple",
            }
        },
        "outputs": {
            "scores": {
                "shape": [1, len(CLASSES), "H / output_stride", "W / output_stride"],
                "dtype": "float32",
                "meaning": "class probabilities per pixel (softmax over axis 1)",
            },
            "stems": {
                "shape": [1, len(STEM_CLASSES), "H / output_stride", "W / output_stride"],
                "dtype": "float32",
                "meaning": "per stem class, in [0, 1]: peaks at the stems of the plants",
            },
            "offsets": {
                "shape": [1, 2, "H / output_stride", "W / output_stride"],
                "dtype": "float32",
                "meaning": "(dx, dy) in output pixels from each plant pixel to its plant's stem",
            },
        },
        "model": {
            "kind": "fully-convolutional network (strided + dilated convolutions to 1/16, "
            "3-step decoder with skips; class, stem and offset heads), trained with torch, "
            "batch norm folded",
            "bytes": len(model_bytes),
            "sha256": hashlib.sha256(model_bytes).hexdigest(),
        },
        "training": {"spec": asdict(spec), **info},
    }


def train_stems(
    unit_config: Any, spec: StemSpec, out_path: Path, validate_after: bool = True
) -> dict[str, Any]:
    """Render, train, export ``out_path`` (ONNX) and its ``.json``; returns the metadata."""
    import torch  # train extra

    cam = unit_config.detection_camera
    input_mm_per_px = cam.mm_per_px * spec.downsample
    t0 = time.perf_counter()
    frames = collect(unit_config, spec, spec.train_seeds)
    t_render = time.perf_counter() - t0
    digest = dataset_digest(frames)
    n_plants = {
        c: int(sum(int((f.plants[:, 0] == i + 1).sum()) for f in frames))
        for i, c in enumerate(STEM_CLASSES)
    }
    n_peaks = int(sum(int(f.plants[:, 4].sum()) for f in frames))
    logger.info(
        "dataset %s: %d frames, plants %s, %d stems", digest[:12], len(frames), n_plants, n_peaks
    )
    net = fit(frames, spec)
    t_fit = time.perf_counter() - t0 - t_render
    doc = (
        "Crop/weed model with stems, model contract v3 (docs/vision-model-contract.md). Trained "
        "by python -m vision.training.stems on simulated camera-1 images."
    )
    model_bytes = export_onnx(net, doc).SerializeToString()
    diff = _check_export(net, model_bytes, spec.seed)
    if diff > 1e-3:
        raise RuntimeError(f"ONNX export differs from the torch network by {diff}")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_bytes(model_bytes)
    info: dict[str, Any] = {
        "repository": repository_state(),
        "torch_version": torch.__version__,
        "export_max_abs_diff": diff,
        "data": {
            "source": "sim.World camera 1 (python -m vision.training.stems)",
            "train_frames": len(frames),
            "train_plants": n_plants,
            "train_stems": n_peaks,
            "sha256": digest,
            "held_out_seeds_from": HELD_OUT_FROM,
        },
        "epochs_equivalent": round(
            spec.steps
            * spec.batch
            * (spec.crop_px / OUTPUT_STRIDE) ** 2
            / max(1, sum(f.index.size for f in frames)),
            2,
        ),
        "seconds": {"render": round(t_render, 1), "fit": round(t_fit, 1)},
    }
    meta_path = out_path.with_suffix(".json")
    meta = metadata_v3(spec, input_mm_per_px, model_bytes, info)
    meta_path.write_text(json.dumps(meta, indent=2) + "\n")
    if validate_after and spec.val_seeds:
        try:
            meta = validate_model(unit_config, out_path, spec)
        except Exception:  # the model stays; its figures are then missing from the metadata
            logger.exception("validation failed")
    logger.info("wrote %s (%d bytes) and %s", out_path, len(model_bytes), meta_path)
    return meta


def validate_model(unit_config: Any, model_path: Path, spec: StemSpec) -> dict[str, Any]:
    """Score the model on the validation seeds and write the figures into its metadata."""
    from vision.stems import validation_figures

    meta_path = model_path.with_suffix(".json")
    meta = json.loads(meta_path.read_text())
    meta["training"]["metrics_validation"] = validation_figures(unit_config, model_path, spec)
    meta_path.write_text(json.dumps(meta, indent=2) + "\n")
    return meta


def tune_decode(unit_config: Any, model_path: Path, spec: StemSpec) -> list[dict[str, Any]]:
    """Score a grid of decoding settings on the validation seeds (never on held-out ones).

    The model runs once per frame; each setting decodes its outputs again. Returns one row per
    setting with the per-stage weed recall, crop precision and stem error median, best first
    (the largest of the smallest weed recall and crop precision over the stages).
    """
    import itertools

    from vision.config import VisionConfig
    from vision.evaluation import ObjectScores, majority_id, overlaps, truth_tables
    from vision.mask import vegetation_mask
    from vision.stems import StemModel, decode, label_instances

    cam = unit_config.detection_camera
    model = StemModel(model_path)
    cfg = unit_config.section("vision", VisionConfig)
    cached = []
    for i, seed in enumerate(spec.val_seeds):
        stage = spec.stages[i % len(spec.stages)]
        scale = spec.scales[(i // len(spec.stages)) % len(spec.scales)]
        mmpp = cam.mm_per_px / scale
        var = pass_variation(spec.seed, seed)
        for f in scenario_frames(unit_config, seed, stage, scale, spec.frames_per_seed, **var):
            mask = vegetation_mask(f.image, f.nir, cfg, mmpp)
            x, valid = model_input(f.image, f.nir, mmpp / model.input_mm_per_px, SIZE_MULTIPLE)
            cached.append((stage, mmpp, f.truth, mask, valid, model.predict(x)))
    grid = {
        "weed_share": (0.3, 0.5),
        "stem_threshold": (0.05, 0.1, 0.25),
        "vote_radius_mm": (8.0,),
        "absorb_mm": (0.0,),
        "weed_stems_decide": (True,),
    }
    rows = []
    for values in itertools.product(*grid.values()):
        setting = dict(zip(grid, values, strict=True))
        params = {**model.decode, **{k: v for k, v in setting.items() if k in DECODE}}
        params["weed_share"] = setting["weed_share"]
        per: dict[str, tuple[ObjectScores, list[float]]] = {}
        for stage, mmpp, truth, mask, valid, (sc, st, of) in cached:
            h, w = mask.shape
            inst = decode(
                sc,
                st,
                of,
                mask,
                valid_wh=valid,
                image_wh=(w, h),
                stride=model.output_stride,
                crop_index=model.crop_index,
                weed_index=model.weed_index,
                stem_classes=model.stem_classes,
                out_mm_per_px=model.input_mm_per_px * model.output_stride,
                decode_params=params,
                min_area_px=int(np.ceil(cfg.min_area_mm2 / mmpp**2)),
            )
            pred, _ = label_instances(
                inst, setting["weed_share"], cfg.min_crop_confidence, setting["weed_stems_decide"]
            )
            ovs = overlaps(inst.labels, inst.components, truth.label)
            cls, area, counted = truth_tables(truth.plants, mmpp, spec.min_visible_mm2)
            acc = per.setdefault(stage, (ObjectScores(), []))
            acc[0].add_frame(pred, ovs, cls, area, counted)
            best: dict[int, tuple[int, int]] = {}
            for j, ov in enumerate(ovs):
                pid = majority_id(ov)
                if pid and (pid not in best or ov[pid] > best[pid][1]):
                    best[pid] = (j, ov[pid])
            for p in truth.plants:
                s_ = inst.stems_px[best[p.plant_id][0]] if p.plant_id in best else None
                inside = 0 <= p.stem_px[0] < w and 0 <= p.stem_px[1] < h
                if s_ is not None and inside and p.plant_id in counted:
                    acc[1].append(math.hypot(s_[0] - p.stem_px[0], s_[1] - p.stem_px[1]) * mmpp)
        row: dict[str, Any] = {"setting": setting}
        for stage, (o, e) in sorted(per.items()):
            row[stage] = {
                "weed_recall": round(100 * o.recall("weed"), 1),
                "crop_precision": round(100 * o.precision("crop"), 1),
                "weed_precision": round(100 * o.precision("weed"), 1),
                "crop_recall": round(100 * o.recall("crop"), 1),
                "stem_median_mm": round(float(np.median(e)), 2) if e else None,
            }
        row["worst"] = min(
            float(np.nan_to_num(min(v["weed_recall"], v["crop_precision"])))
            for k, v in row.items()
            if k in STAGES
        )
        rows.append(row)
        logger.info("%s", json.dumps(row))
    rows.sort(key=lambda r: -r["worst"])
    return rows


#: How far a fresh full training run may land from the committed model's validation figures
#: (percentage points of weed recall and crop precision per stage; mm of stem error median).
CHECK_TOLERANCE = {"percent": 3.0, "stem_mm": 0.5}


def check_reproduction(unit_config: Any, committed: Path, work_dir: Path) -> dict[str, Any]:
    """Train again with the committed model's spec and say whether the run reproduces the
    committed model (the same bytes) or lands within :data:`CHECK_TOLERANCE` of its validation
    figures, or neither."""
    meta = json.loads(committed.with_suffix(".json").read_text())
    raw = meta["training"]["spec"]
    spec = StemSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})
    out = work_dir / committed.name
    fresh = train_stems(unit_config, spec, out, validate_after=True)
    if fresh["model"]["sha256"] == meta["model"]["sha256"]:
        return {"verdict": "identical", "sha256": meta["model"]["sha256"]}
    key = "metrics_validation"
    a = meta["training"][key]["objectwise_percent_and_stems"]
    b = fresh["training"][key]["objectwise_percent_and_stems"]
    worst: dict[str, float] = {}
    for stage in a:
        for k in ("recall_weed", "precision_crop"):
            worst[f"{stage} {k}"] = abs((a[stage][k] or 0.0) - (b[stage][k] or 0.0))
        worst[f"{stage} stem_error_median_mm"] = abs(
            (a[stage]["stem_error_median_mm"] or 0.0) - (b[stage]["stem_error_median_mm"] or 0.0)
        )
    ok = all(
        v <= CHECK_TOLERANCE["stem_mm" if k.endswith("_mm") else "percent"]
        for k, v in worst.items()
    )
    return {"verdict": "within tolerance" if ok else "outside tolerance", "differences": worst}


def main(argv: list[str] | None = None) -> int:
    """``python -m vision.training.stems``: train the committed stem model (seed 0)."""
    import argparse

    from vision.training.objectwise import _seeds

    d = StemSpec()
    default_out = Path(__file__).resolve().parents[1] / "models" / f"{NAME}.onnx"
    p = argparse.ArgumentParser(
        prog="python -m vision.training.stems", description=__doc__.splitlines()[0]
    )
    p.add_argument("--out", type=Path, default=default_out, help="ONNX file (and .json)")
    p.add_argument("--config", type=Path, default=None, help="unit configuration (default)")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the fit and the passes")
    p.add_argument("--train-seeds", type=_seeds, default=d.train_seeds, help="e.g. 1-120")
    p.add_argument("--val-seeds", type=_seeds, default=d.val_seeds, help="e.g. 500-511")
    p.add_argument("--frames-per-seed", type=int, default=d.frames_per_seed)
    p.add_argument("--steps", type=int, default=d.steps, help="optimiser steps")
    p.add_argument("--batch", type=int, default=d.batch, help="crops per step")
    p.add_argument("--threads", type=int, default=d.threads, help="torch threads")
    p.add_argument("--no-validate", action="store_true", help="skip the validation passes")
    p.add_argument(
        "--validate-only", action="store_true", help="only score --out on the validation seeds"
    )
    p.add_argument(
        "--tune", action="store_true", help="score decoding settings of --out (validation seeds)"
    )
    p.add_argument(
        "--check",
        type=Path,
        default=None,
        metavar="DIR",
        help="train again with --out's recorded spec into DIR and say whether it reproduces it",
    )
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("sim").setLevel(logging.WARNING)
    from unitconfig import load_unit_config

    spec = StemSpec(
        seed=args.seed,
        train_seeds=args.train_seeds,
        val_seeds=args.val_seeds,
        frames_per_seed=args.frames_per_seed,
        steps=args.steps,
        batch=args.batch,
        threads=args.threads,
    )
    unit = load_unit_config(args.config)
    if args.check is not None:
        result = check_reproduction(unit, args.out, args.check)
        print(json.dumps(result, indent=2))
        return 0 if result["verdict"] != "outside tolerance" else 1
    if args.tune:
        for row in tune_decode(unit, args.out, spec)[:5]:
            print(json.dumps(row))
        return 0
    if args.validate_only:
        meta = validate_model(unit, args.out, spec)
    else:
        meta = train_stems(unit, spec, args.out, not args.no_validate)
    logger.info("validation: %s", json.dumps(meta["training"].get("metrics_validation")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
