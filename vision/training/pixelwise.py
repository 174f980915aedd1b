"""Train the pixel-wise crop/weed model (contract v2) on simulated camera-1 images.

A small fully-convolutional network (three strided convolutions to 1/8 of the input, three
dilated ones for context, a two-step decoder with skips from 1/4 and 1/2) learns soil, crop and
weed per pixel from the simulator's truth label images (plant ids; classes from the truth plants).
Training uses torch on the CPU (the ``train`` extra); the weights are exported as an ONNX graph
built with ``onnx.helper`` (batch norm folded into the convolutions) that onnxruntime runs at
detection time. Everything the training draws derives from ``PixelSpec.seed``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from vision.pixelwise import CHANNELS_V2, model_input
from vision.training.dataset import scenario_frames
from vision.training.train import HELD_OUT_FROM, STAGES, pass_variation, repository_state

logger = logging.getLogger(__name__)

CONTRACT_VERSION = 2
CLASSES_V2 = ["soil", "crop", "weed"]
SIZE_MULTIPLE = 8
OUTPUT_STRIDE = 2
OPSET = 17


@dataclass(frozen=True)
class PixelSpec:
    """What the pixel-wise training does; everything it draws derives from ``seed``."""

    seed: int = 0
    train_seeds: tuple[int, ...] = tuple(range(1, 121))
    val_seeds: tuple[int, ...] = tuple(range(500, 512))
    stages: tuple[str, ...] = STAGES
    scales: tuple[float, ...] = (0.5, 1.0)
    frames_per_seed: int = 4
    #: the model's input ground sampling distance, as a multiple of camera 1's full resolution
    downsample: int = 2
    widths: tuple[int, int, int] = (16, 32, 40)
    crop_px: int = 192
    batch: int = 16
    steps: int = 2400
    lr: float = 3e-3
    weight_decay: float = 1e-4
    soil_weight: float = 0.1
    #: visible plant area (pixels at the model's input) whose pixels weigh 1 in the loss; a plant
    #: of area A weighs (ref / A) ** 0.5 per pixel, within [0.3, 4]: small plants count more
    ref_area_px: float = 2000.0
    threads: int = 1
    min_visible_mm2: float = 20.0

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
class TrainFrame:
    """One frame at the model's resolution: input (uint8), class per pixel, loss weight."""

    x: np.ndarray  # [4, H, W] uint8, R G B NIR
    y: np.ndarray  # [H, W] uint8: 0 soil, 1 crop, 2 weed
    w: np.ndarray  # [H, W] float32
    weed_px: np.ndarray  # [n, 2] (row, col) of some weed pixels, for sampling
    plant_px: np.ndarray  # [n, 2] of some plant pixels
    stage: str


def frame_targets(
    frame: Any, factor: float, spec: PixelSpec
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Model input (uint8), class map and per-pixel loss weight of one simulated frame."""
    x, (w, h) = model_input(frame.image, frame.nir, factor, 1)
    ids = frame.truth.label
    if ids.shape[::-1] != (w, h):
        ids = cv2.resize(ids, (w, h), interpolation=cv2.INTER_NEAREST)
    uniq, inv = np.unique(ids, return_inverse=True)
    inv = inv.reshape(ids.shape)
    cls_of = {p.plant_id: p.cls for p in frame.truth.plants}
    lut = np.array(
        [0 if u == 0 else CLASSES_V2.index(cls_of.get(int(u), "crop")) for u in uniq], np.uint8
    )
    y = lut[inv]
    area = np.bincount(inv.ravel(), minlength=len(uniq)).astype(np.float64)
    wl = np.clip(np.sqrt(spec.ref_area_px / np.maximum(area, 1.0)), 0.3, 4.0)
    wl[uniq == 0] = spec.soil_weight
    weight = wl[inv].astype(np.float32)
    xu8 = np.round(x[0] * 255.0).astype(np.uint8)
    return xu8, y, weight


def collect(unit_config: Any, spec: PixelSpec, seeds: tuple[int, ...]) -> list[TrainFrame]:
    """Render the passes of ``seeds`` at the model's resolution."""
    rng = np.random.default_rng([spec.seed, 1])
    out: list[TrainFrame] = []
    t0 = time.perf_counter()
    for i, seed in enumerate(seeds):
        stage = spec.stages[i % len(spec.stages)]
        scale = spec.scales[(i // len(spec.stages)) % len(spec.scales)]
        factor = scale * spec.downsample  # image mm/px over the model's input mm/px, inverted
        factor = 1.0 / factor
        var = pass_variation(spec.seed, seed)
        for f in scenario_frames(unit_config, seed, stage, scale, spec.frames_per_seed, **var):
            x, y, w = frame_targets(f, factor, spec)

            def some(sel: np.ndarray, n: int = 4000) -> np.ndarray:
                pts = np.argwhere(sel)
                if len(pts) > n:
                    pts = pts[rng.choice(len(pts), n, replace=False)]
                return pts.astype(np.int32)

            out.append(TrainFrame(x, y, w, some(y == 2), some(y > 0), stage))
        if (i + 1) % 10 == 0 or i + 1 == len(seeds):
            logger.info(
                "rendered pass %d/%d (%d frames, %.0f s)",
                i + 1,
                len(seeds),
                len(out),
                time.perf_counter() - t0,
            )
    return out


def build_net(widths: tuple[int, int, int]) -> Any:
    """The network (torch); its layer list is what :func:`export_onnx` writes."""
    import torch
    from torch import nn

    w1, w2, w3 = widths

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
            self.ctx = nn.Sequential(cbr(w3, w3, d=1), cbr(w3, w3, d=2), cbr(w3, w3, d=4))
            self.dec2a = cbr(w3 + w2, w2, k=1)
            self.dec2b = cbr(w2, w2)
            self.dec1 = cbr(w2 + w1, w1, k=1)
            self.head = nn.Conv2d(w1, len(CLASSES_V2), 1)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            """Logits at 1/2 of the input."""
            up = lambda t: nn.functional.interpolate(  # noqa: E731
                t, scale_factor=2, mode="bilinear", align_corners=False
            )
            e1 = self.enc1(x)
            e2 = self.enc2(e1)
            c = self.ctx(self.enc3(e2))
            d2 = self.dec2b(self.dec2a(torch.cat([up(c), e2], 1)))
            d1 = self.dec1(torch.cat([up(d2), e1], 1))
            return self.head(d1)

    return Net()


def _batch(
    frames: list[TrainFrame], spec: PixelSpec, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random crops, biased to weeds and plants, rotated/mirrored, with a brightness gain."""
    s = spec.crop_px
    xs = np.zeros((spec.batch, 4, s, s), np.float32)
    ys = np.zeros((spec.batch, s, s), np.int64)
    ws = np.zeros((spec.batch, s, s), np.float32)
    for b in range(spec.batch):
        f = frames[int(rng.integers(len(frames)))]
        _, h, w = f.x.shape
        u = rng.random()
        pool = f.weed_px if u < 0.5 and len(f.weed_px) else f.plant_px if u < 0.8 else None
        if pool is not None and len(pool):
            r, c = pool[int(rng.integers(len(pool)))]
            r0, c0 = int(r) - s // 2 + int(rng.integers(-s // 4, s // 4 + 1)), int(c) - s // 2
        else:
            r0, c0 = int(rng.integers(-s // 4, h - s // 2)), int(rng.integers(-s // 4, w - s // 2))
        ra, ca = max(r0, 0), max(c0, 0)
        rb, cb = min(r0 + s, h), min(c0 + s, w)
        if rb <= ra or cb <= ca:
            continue
        sl = (slice(ra - r0, rb - r0), slice(ca - c0, cb - c0))
        gain = rng.uniform(0.85, 1.15)
        xs[b][:, sl[0], sl[1]] = f.x[:, ra:rb, ca:cb] * (gain / 255.0)
        ys[b][sl] = f.y[ra:rb, ca:cb]
        ws[b][sl] = f.w[ra:rb, ca:cb]
        k = int(rng.integers(4))
        xs[b] = np.rot90(xs[b], k, axes=(1, 2))
        ys[b] = np.rot90(ys[b], k)
        ws[b] = np.rot90(ws[b], k)
        if rng.random() < 0.5:
            xs[b], ys[b], ws[b] = xs[b][:, :, ::-1], ys[b][:, ::-1], ws[b][:, ::-1]
    np.clip(xs, 0.0, 1.0, out=xs)
    return xs, ys, ws


def fit(frames: list[TrainFrame], spec: PixelSpec) -> Any:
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
    running = 0.0
    for step in range(spec.steps):
        xb, yb, wb = (torch.from_numpy(np.ascontiguousarray(a)) for a in _batch(frames, spec, rng))
        logits = net(xb)
        logits = torch.nn.functional.interpolate(
            logits, scale_factor=OUTPUT_STRIDE, mode="bilinear", align_corners=False
        )
        loss_px = torch.nn.functional.cross_entropy(logits, yb, reduction="none")
        loss = (loss_px * wb).sum() / wb.sum().clamp_min(1.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        value = float(loss.detach())
        running = 0.98 * running + 0.02 * value if step else value
        if (step + 1) % 100 == 0 or step + 1 == spec.steps:
            logger.info(
                "step %d/%d: loss %.4f, %.0f s",
                step + 1,
                spec.steps,
                running,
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
    """The ONNX graph of the trained network (contract v2: ``image`` in, ``scores`` out)."""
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

    inits.append(numpy_helper.from_array(np.array([1, 1, 2, 2], np.float32), "up.scales"))
    e1 = conv("enc1", "image", net.enc1)
    e2 = conv("enc2", e1, net.enc2)
    c = conv("enc3", e2, net.enc3)
    for i, block in enumerate(net.ctx):
        c = conv(f"ctx{i}", c, block)
    nodes.append(helper.make_node("Concat", [up("up2", c), e2], ["cat2"], axis=1))
    d2 = conv("dec2b", conv("dec2a", "cat2", net.dec2a), net.dec2b)
    nodes.append(helper.make_node("Concat", [up("up1", d2), e1], ["cat1"], axis=1))
    logits = conv("head", conv("dec1", "cat1", net.dec1), net.head, relu=False)
    nodes.append(helper.make_node("Softmax", [logits], ["scores"], axis=1))
    graph = helper.make_graph(
        nodes,
        "crop_weed_pixelwise",
        [
            helper.make_tensor_value_info(
                "image", TensorProto.FLOAT, [1, len(CHANNELS_V2), "H", "W"]
            )
        ],
        [
            helper.make_tensor_value_info(
                "scores", TensorProto.FLOAT, [1, len(CLASSES_V2), "h", "w"]
            )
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
    with torch.no_grad():
        ref = torch.softmax(net(torch.from_numpy(x)), 1).numpy()
    sess = ort.InferenceSession(model_bytes, providers=["CPUExecutionProvider"])
    (got,) = sess.run(["scores"], {"image": x})
    return float(np.abs(got - ref).max())


def metadata_v2(
    spec: PixelSpec, input_mm_per_px: float, model_bytes: bytes, info: dict[str, Any]
) -> dict[str, Any]:
    """The metadata JSON of a pixel-wise model: the contract it meets, training, scores."""
    return {
        "contract_version": CONTRACT_VERSION,
        "name": "crop_weed_v2",
        "classes": CLASSES_V2,
        "input_mm_per_px": round(input_mm_per_px, 6),
        "size_multiple": SIZE_MULTIPLE,
        "output_stride": OUTPUT_STRIDE,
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
                "shape": [1, len(CLASSES_V2), "H / output_stride", "W / output_stride"],
                "dtype": "float32",
                "meaning": "class probabilities per pixel (softmax over axis 1)",
            }
        },
        "model": {
            "kind": "fully-convolutional network (strided + dilated convolutions, 2-step "
            "decoder with skips), trained with torch, batch norm folded",
            "bytes": len(model_bytes),
            "sha256": hashlib.sha256(model_bytes).hexdigest(),
        },
        "training": {"spec": asdict(spec), **info},
    }


def train_pixelwise(
    unit_config: Any, spec: PixelSpec, out_path: Path, validate_after: bool = True
) -> dict[str, Any]:
    """Train, export ``out_path`` (ONNX) and ``out_path.with_suffix('.json')``; returns metadata."""
    import torch  # train extra

    cam = unit_config.detection_camera
    input_mm_per_px = cam.mm_per_px * spec.downsample
    t0 = time.perf_counter()
    frames = collect(unit_config, spec, spec.train_seeds)
    t_render = time.perf_counter() - t0
    counts = np.bincount(np.concatenate([f.y.ravel() for f in frames]), minlength=3)
    logger.info("pixels soil/crop/weed: %s", counts.tolist())
    net = fit(frames, spec)
    t_fit = time.perf_counter() - t0 - t_render
    doc = (
        "Crop/weed pixel-wise model, model contract v2 (docs/vision-model-contract.md). Trained "
        "by python -m vision.training on simulated camera-1 images."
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
            "source": "sim.World camera 1 (python -m vision.training)",
            "train_frames": len(frames),
            "train_pixels": dict(zip(CLASSES_V2, (int(c) for c in counts), strict=True)),
            "held_out_seeds_from": HELD_OUT_FROM,
        },
        "seconds": {"render": round(t_render, 1), "fit": round(t_fit, 1)},
    }
    meta_path = out_path.with_suffix(".json")
    meta_path.write_text(
        json.dumps(metadata_v2(spec, input_mm_per_px, model_bytes, info), indent=2)
    )
    if validate_after and spec.val_seeds:
        from vision.classifier import load_model
        from vision.detector import Detector
        from vision.training.train import TrainSpec
        from vision.training.validate import validate

        det = Detector(
            classifier=load_model(out_path, meta_path),
            mm_per_px=cam.mm_per_px,
            width_px=cam.width_px,
        )
        vspec = TrainSpec(val_seeds=spec.val_seeds, stages=spec.stages, scales=spec.scales)
        info["metrics_validation"] = {"objectwise_percent": validate(unit_config, det, vspec)}
    meta = metadata_v2(spec, input_mm_per_px, model_bytes, info)
    meta_path.write_text(json.dumps(meta, indent=2) + "\n")
    logger.info("wrote %s (%d bytes) and %s", out_path, len(model_bytes), meta_path)
    return meta


def main(argv: list[str] | None = None) -> int:
    """``python -m vision.training``: train the committed pixel-wise model (seed 0)."""
    import argparse

    from vision.config import PIXELWISE_MODEL_PATH
    from vision.training.objectwise import _seeds

    d = PixelSpec()
    p = argparse.ArgumentParser(
        prog="python -m vision.training", description=__doc__.splitlines()[0]
    )
    p.add_argument("--out", type=Path, default=PIXELWISE_MODEL_PATH, help="ONNX file (and .json)")
    p.add_argument(
        "--config", type=Path, default=None, help="unit configuration (default: embedded)"
    )
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the fit and the passes")
    p.add_argument("--train-seeds", type=_seeds, default=d.train_seeds, help="e.g. 1-120")
    p.add_argument("--val-seeds", type=_seeds, default=d.val_seeds, help="e.g. 500-511")
    p.add_argument("--stages", default=",".join(d.stages), help=f"comma list of {list(STAGES)}")
    p.add_argument("--scales", default=",".join(str(s) for s in d.scales), help="e.g. 0.5,1")
    p.add_argument("--frames-per-seed", type=int, default=d.frames_per_seed)
    p.add_argument("--steps", type=int, default=d.steps, help="optimiser steps")
    p.add_argument("--batch", type=int, default=d.batch, help="crops per step")
    p.add_argument("--threads", type=int, default=d.threads, help="torch threads")
    p.add_argument("--no-validate", action="store_true", help="skip the validation passes")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("sim").setLevel(logging.WARNING)
    from unitconfig import load_unit_config

    spec = PixelSpec(
        seed=args.seed,
        train_seeds=args.train_seeds,
        val_seeds=args.val_seeds,
        stages=tuple(s for s in args.stages.split(",") if s),
        scales=tuple(float(s) for s in args.scales.split(",") if s),
        frames_per_seed=args.frames_per_seed,
        steps=args.steps,
        batch=args.batch,
        threads=args.threads,
    )
    meta = train_pixelwise(load_unit_config(args.config), spec, args.out, not args.no_validate)
    logger.info("validation: %s", json.dumps(meta["training"].get("metrics_validation")))
    return 0
