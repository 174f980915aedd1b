"""Simulator speed and memory: frames/s of three cameras, real-time factor, peak RSS on a long pass.

Run with ``python -m bench sim`` (or ``python bench/bench_sim.py``). OpenCV is limited to one
thread (``cv2.setNumThreads(1)``) for the speed figures: the closed loop on the two-core machine
leaves the other core to the vision sidecar. The long pass runs in a child process so that its
peak RSS is its own.
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import time

import cv2

log = logging.getLogger(__name__)

COMMAND = "python -m bench sim"
FPS_PER_CAMERA = 20.0

_LONG_PASS = r"""
import json, sys, cv2
cv2.setNumThreads(1)
from unitconfig import load_unit_config
from sim import Scenario, World
def rss_mb():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4096 / 2**20
scen = Scenario(seed=9, distance_m=float(sys.argv[1]), speed={"speed_mps": 1.0}, scale=float(sys.argv[2]),
                weed_density_per_m2=30.0, stage="4-leaf", terrain="rough")
world = World(load_unit_config(), scen)
samples = []
n = 0
for f in world.frames():
    n += 1
    if n % 100 == 0:
        samples.append(rss_mb())
# VmHWM, not ru_maxrss: the latter is inherited from the (larger) parent across fork and exec.
peak = next(int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM")) / 1024
print(json.dumps({"frames": n, "samples_mb": samples, "peak_mb": peak, "tiles": world.field.tiles_made}))
"""


def _fps(scale: float, seconds: float, threads: int = 1, **kw) -> tuple[float, int]:
    from sim import Scenario, World
    from unitconfig import load_unit_config

    cv2.setNumThreads(threads)
    scen = Scenario(
        **(
            {
                "seed": 5,
                "duration_s": seconds + 1.0,
                "speed": {"speed_mps": 0.3},
                "scale": scale,
                "weed_density_per_m2": 20.0,
                "stage": "4-leaf",
            }
            | kw
        )
    )
    world = World(load_unit_config(), scen)
    it = world.frames()
    warm = int(3 * FPS_PER_CAMERA * 1.0)  # the first second: tiles and plants of the start
    for _ in range(warm):
        next(it)
    t0 = time.perf_counter()
    n = sum(1 for _ in it)
    dt = time.perf_counter() - t0
    return n / dt, n


def _stage_costs(scale: float = 1.0, n: int = 90, **kw) -> dict[str, float]:
    """Where a frame's time goes: ms per frame of each rendering stage (3 cameras in turn).

    The stages of ``CameraRenderer.render`` timed one by one on the same frames: ``world``
    (pose, visible plants, sprites drawn and dropped), ``texture`` (ground tiles generated as the unit advances,
    amortised), ``ground_map`` (rays to the terrain on the grid, upsampled
    to fixed-point maps), ``ground_remap`` (the one ``cv2.remap`` of the ground), ``plants``
    (every layer's remap and composite, truth), ``photometry`` (blur, colour, gain, vignetting,
    noise, channel split). The last two are the rest of ``render``. CPU time of this process
    (one thread), so that other jobs on the shared machine do not count.
    """
    import numpy as np

    from sim import Scenario, World
    from unitconfig import load_unit_config

    cv2.setNumThreads(1)
    scen = Scenario(
        **(
            {
                "seed": 5,
                "duration_s": 6.0,
                "speed": {"speed_mps": 0.3},
                "scale": scale,
                "weed_density_per_m2": 20.0,
                "stage": "4-leaf",
            }
            | kw
        )
    )
    world = World(load_unit_config(), scen)
    sched = list(world.schedule())
    for t, cid, k, ts in sched[:60]:  # warm-up: tiles and plants of the start
        world.render_frame(cid, k, t, ts)
    acc = dict.fromkeys(("world", "texture", "ground_map", "ground_remap", "plants", "total"), 0.0)
    frames = sched[60 : 60 + n]
    for t, cid, _k, _ts in frames:
        ren = world._cams[cid].renderer
        t0 = time.process_time()
        pose = world.machine.pose(t)
        sprites = world._visible_sprites(ren, pose)
        t1 = time.process_time()
        cam = ren.pose_in_field(pose)
        rays = ren.rays_cam @ cam.rotation.T
        kw_, gmap = ren._grid_map(cam, rays)
        t1b = time.process_time()
        tex = world.field.window(kw_)
        t1c = time.process_time()
        m1, m2 = ren._upsample(gmap, ren.model.width_px, ren.model.height_px)
        t2 = time.process_time()
        img = cv2.remap(tex, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        t3 = time.process_time()
        label = np.zeros(img.shape[:2], np.int32)
        ren._draw_plants(img, label, cam, rays, sprites)
        t4 = time.process_time()
        ren.render(pose, 0, sprites)
        t5 = time.process_time()
        world._drop_behind(pose)  # as render_frame does: plants behind, sprite budget
        t6 = time.process_time()
        acc["world"] += (t1 - t0) + (t6 - t5)
        acc["ground_map"] += (t1b - t1) + (t2 - t1c)
        acc["texture"] += t1c - t1b
        acc["ground_remap"] += t3 - t2
        acc["plants"] += t4 - t3
        acc["total"] += t5 - t4
    out = {k: v / len(frames) * 1000.0 for k, v in acc.items()}
    # render() = ground map + remap + plants + photometry; world is outside render().
    # (render() asks for the texture window again: a cache hit, counted in photometry.)
    out["photometry"] = max(
        0.0, out["total"] - out["ground_map"] - out["ground_remap"] - out["plants"]
    )
    out["frame"] = out["total"] + out["world"] + out["texture"]
    return out


def _plain_warp_ms(n: int = 40) -> float:
    """A plain perspective warp of a 4-channel texture to 1296x966: this machine's yardstick."""
    import numpy as np

    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    tex = cv2.GaussianBlur(rng.integers(0, 255, (1500, 2200, 4), dtype=np.uint8), (0, 0), 1.0)
    h = np.array([[1.02, 0.01, 200.0], [0.0, 1.03, 150.0], [1e-6, 0.0, 1.0]])
    cv2.warpPerspective(tex, h, (1296, 966))
    t0 = time.perf_counter()
    for _ in range(n):
        cv2.warpPerspective(tex, h, (1296, 966), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    return (time.perf_counter() - t0) / n * 1000.0


def _record_replay(n: int = 45) -> list[dict]:
    """Recording and replay speed of full-resolution frames (3 cameras, truth included)."""
    import itertools
    import tempfile
    from pathlib import Path

    from cameras.recording import ReplaySource, record
    from sim import Scenario, World
    from unitconfig import load_unit_config

    cv2.setNumThreads(1)
    frames = list(
        itertools.islice(World(load_unit_config(), Scenario(seed=5, duration_s=2.0)).frames(), n)
    )
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for level in (0, 1):
            d = Path(tmp) / f"rec{level}"
            t0 = time.perf_counter()
            record(frames, d, png_compression=level)
            t_rec = time.perf_counter() - t0
            size = sum(p.stat().st_size for p in d.rglob("*.png")) / len(frames) / 1e6
            t0 = time.perf_counter()
            m = sum(1 for _ in ReplaySource(d).frames())
            t_rep = time.perf_counter() - t0
            out.append(
                {
                    "name": f"replay frames/s, full resolution, PNG level {level}",
                    "value": round(m / t_rep, 1),
                    "unit": "frames/s",
                    "command": COMMAND,
                    "note": f"recording {n / t_rec:.1f} frames/s, {size:.1f} MB per frame (image, NIR, label, truth)",
                }
            )
    return out


def _separability() -> list[dict]:
    """How far one simple feature gets in telling crops from weeds (camera 1 truth masks).

    For each feature (area, mean hue, saturation, value, minor/major axis ratio, solidity), the
    best single threshold's min(recall of weeds, recall of crops). Far below 0.95 means a learned
    classifier (shape, texture, several features together) is needed, as in the field.
    """
    import numpy as np

    from sim import Scenario, World
    from unitconfig import load_unit_config

    cfg = load_unit_config()
    out = []
    for stage in ("2-leaf", "4-leaf"):
        scen = Scenario(
            seed=31,
            distance_m=8.0,
            speed={"speed_mps": 1.0},
            scale=0.5,
            stage=stage,
            weed_density_per_m2=30.0,
            frame_rate_hz=5.0,
        )
        feats, is_weed, seen = [], [], set()
        for f in World(cfg, scen).frames():
            if f.nir is None:
                continue
            hsv = cv2.cvtColor(f.image, cv2.COLOR_BGR2HSV)
            for p in f.truth.plants:
                if p.visible < 0.9 or p.plant_id in seen:
                    continue
                seen.add(p.plant_id)
                m = (f.truth.label == p.plant_id).astype(np.uint8)
                cs, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
                hull = cv2.contourArea(cv2.convexHull(np.vstack(cs)))
                mo = cv2.moments(m, True)
                d = np.sqrt(((mo["mu20"] - mo["mu02"]) / 2) ** 2 + mo["mu11"] ** 2)
                l1, l2 = (mo["mu20"] + mo["mu02"]) / 2 + d, (mo["mu20"] + mo["mu02"]) / 2 - d
                hv = hsv[m > 0].astype(float)
                feats.append(
                    [
                        p.area_px,
                        *hv.mean(0),
                        np.sqrt(max(l2, 0) / max(l1, 1e-9)),
                        p.area_px / max(hull, 1),
                    ]
                )
                is_weed.append(p.cls == "weed")
        x = np.array(feats)
        y = np.array(is_weed)
        best = {}
        for j, name in enumerate(("area", "hue", "saturation", "value", "axis ratio", "solidity")):
            b = 0.0
            for thr in np.unique(x[:, j]):
                for sgn in (1.0, -1.0):
                    pred = sgn * x[:, j] > sgn * thr
                    b = max(
                        b,
                        min(
                            (pred & y).sum() / max(1, y.sum()),
                            (~pred & ~y).sum() / max(1, (~y).sum()),
                        ),
                    )
            best[name] = b
        top = max(best, key=best.get)
        out.append(
            {
                "name": f"crop/weed separability by one feature threshold, {stage}",
                "value": round(best[top], 3),
                "unit": "min(recall weed, recall crop)",
                "command": COMMAND,
                "note": f"best feature: {top}; all: "
                + ", ".join(f"{k} {v:.2f}" for k, v in best.items())
                + f"; {len(y)} plants ({int(y.sum())} weeds)",
            }
        )
    return out


def main() -> list[dict]:
    out: list[dict] = []
    realtime = 3 * FPS_PER_CAMERA
    warp_ms = _plain_warp_ms()
    out.append(
        {
            "name": "yardstick: plain warpPerspective 4 channels to 1296x966, 1 thread",
            "value": round(warp_ms, 2),
            "unit": "ms",
            "command": COMMAND,
            "note": "measured in the same run: frame times below can be read as multiples of it on a loaded machine",
        }
    )
    for label, scale, kw in (
        ("full resolution 1296x966, 4-leaf, 20 weeds/m2", 1.0, {}),
        (
            "full resolution, bare soil (ground warp only)",
            1.0,
            {"weed_density_per_m2": 0.0, "crop_missing_prob": 1.0},
        ),
        ("full resolution, mature crops, 20 weeds/m2", 1.0, {"stage": "mature"}),
        ("half resolution 648x483, 4-leaf, 20 weeds/m2", 0.5, {}),
    ):
        w0 = _plain_warp_ms(20)
        fps, n = _fps(scale, 4.0, **kw)
        w_here = 0.5 * (w0 + _plain_warp_ms(20))  # the yardstick around this very run
        out.append(
            {
                "name": f"sim frames/s, 3 cameras, {label}, 1 thread",
                "value": round(fps, 1),
                "unit": "frames/s",
                "command": COMMAND,
                "note": f"{n} frames after a 1 s warm-up; flat terrain, 0.3 m/s",
            }
        )
        out.append(
            {
                "name": f"sim frame time in plain warps, {label}",
                "value": round(1000.0 / fps / w_here, 2),
                "unit": "warps/frame",
                "command": COMMAND,
                "note": f"frame time / plain warp time measured around this run ({w_here:.1f} ms)",
            }
        )
        out.append(
            {
                "name": f"sim real-time factor at 3 x {FPS_PER_CAMERA:g} fps, {label}, 1 thread",
                "value": round(fps / realtime, 2),
                "unit": "x real time",
                "command": COMMAND,
                "note": ">= 2 is the aim for the closed loop on one core",
            }
        )
    st = _stage_costs()
    for label, kw in (
        ("4-leaf", {}),
        ("bare soil", {"weed_density_per_m2": 0.0, "crop_missing_prob": 1.0}),
        ("mature", {"stage": "mature"}),
    ):
        sk = st if not kw else _stage_costs(**kw)
        frame_ms = sk["frame"]
        out.append(
            {
                "name": f"sim frame time by stage, full resolution, {label}, 1 thread",
                "value": round(frame_ms, 2),
                "unit": "CPU ms/frame",
                "command": COMMAND,
                "note": ", ".join(
                    f"{k} {sk[k]:.2f} ms ({100 * sk[k] / frame_ms:.0f} %)"
                    for k in (
                        "world",
                        "texture",
                        "ground_map",
                        "ground_remap",
                        "plants",
                        "photometry",
                    )
                ),
            }
        )
    floor = st["ground_remap"]
    out.append(
        {
            "name": "sim ceiling set by the ground remap alone, full resolution, 1 thread",
            "value": round(1000.0 / floor / realtime, 2),
            "unit": "x real time",
            "command": COMMAND,
            "note": f"one bilinear cv2.remap of the ground, {floor:.2f} ms/frame, everything else free; "
            f"the aim of 2 needs {1000.0 / (2 * realtime):.2f} ms/frame in all",
        }
    )
    fps2, n2 = _fps(1.0, 4.0, threads=2)
    cv2.setNumThreads(1)
    out.append(
        {
            "name": "sim real-time factor, full resolution, 4-leaf, OpenCV 2 threads",
            "value": round(fps2 / realtime, 2),
            "unit": "x real time",
            "command": COMMAND,
            "note": f"{n2} frames; both cores (no sidecar running)",
        }
    )
    out.extend(_record_replay())
    out.extend(_separability())
    for dist, scale in ((30.0, 0.5),):
        res = subprocess.run(
            [sys.executable, "-c", _LONG_PASS, str(dist), str(scale)],
            capture_output=True,
            text=True,
            check=True,
        )
        d = json.loads(res.stdout.strip().splitlines()[-1])
        s = d["samples_mb"]
        tenth = s[max(0, len(s) // 10 - 1)]
        out.append(
            {
                "name": f"sim peak RSS over a {dist:g} m pass (3 cameras, scale {scale:g}, rough, 30 weeds/m2)",
                "value": round(d["peak_mb"], 0),
                "unit": "MiB",
                "command": COMMAND,
                "note": f"{d['frames']} frames, {d['tiles']} ground tiles; RSS after 10 % of the pass "
                f"{tenth:.0f} MiB, at the end {s[-1]:.0f} MiB (bounded: tiles and plants behind are dropped)",
            }
        )
    return out


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO)
    for r in main():
        sys.stdout.write(f"{r['name']}: {r['value']} {r['unit']} ({r['note']})\n")
