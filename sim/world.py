"""The simulated world: a field, the unit driving over it, and its cameras' frames with truth.

>>> from unitconfig import load_unit_config
>>> from sim import World, Scenario
>>> world = World(load_unit_config(), Scenario(seed=3, duration_s=0.2, scale=0.25))
>>> frames = list(world.frames())
>>> sorted({f.camera_id for f in frames}), frames[0].image.shape
([1, 2, 3], (242, 324, 3))
"""

from __future__ import annotations

import heapq
import logging
import math
import time
from collections import OrderedDict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, replace

import numpy as np

from cameras.frame import Frame, FrameTruth
from sim.field import PLANT_MARGIN_MM, TILE_MM, Field
from sim.machine import Machine, VehiclePose
from sim.noise import rng_for, stream_seed
from sim.plants import PlantSpec, PlantSprite, draw_plant
from sim.render import CameraRenderer
from sim.scenario import CameraLighting, Scenario, SimConfig
from unitconfig.camera import CameraModel

log = logging.getLogger(__name__)

__all__ = ["World"]

#: Memory for plant sprites. It must hold every plant the three cameras see together (mature
#: crops are 5-15 MiB each at full resolution, about 30 are in view): below that the sprites
#: of one camera are dropped for another and drawn again every frame.
_SPRITE_BUDGET_BYTES = 320 * 1024 * 1024


@dataclass(slots=True)
class _Cam:
    cfg: object
    renderer: CameraRenderer
    period_s: float
    phase_s: float


class World:
    """A field and the unit on it; ``frames()`` streams every camera's frames in time order.

    Parameters
    ----------
    cfg
        The unit configuration (``unitconfig.load_unit_config()``); its ``[sim]`` table, if any,
        is validated as :class:`~sim.scenario.SimConfig`.
    scenario
        The pass (seed, field, terrain, speed, duration, image scale).
    sim
        Overrides the ``[sim]`` table.
    extra_plants
        Plants placed by hand in addition to the generated field (test targets).
    """

    def __init__(
        self,
        cfg,
        scenario: Scenario,
        sim: SimConfig | None = None,
        extra_plants: Sequence[PlantSpec] = (),
    ) -> None:
        self.cfg = cfg
        self.scenario = scenario
        self.sim = sim if sim is not None else cfg.section("sim", SimConfig)
        self.end_s = Machine.end_time(scenario)
        models = {c.id: CameraModel.from_config(c).scaled(scenario.scale) for c in cfg.cameras}
        # Texture strip: every camera's footprint plus margins for wobble, pitch and roll.
        ys = np.concatenate([m.ground_footprint(0.0)[:, 1] for m in models.values()])
        margin = self.sim.field_margin_mm + self.sim.wobble_mm * 1.35
        gsd = min(m.mm_per_px for m in models.values())
        # Tiles longer than any footprint along x (plus pitch and relief), so a frame always
        # samples one window of two tiles.
        fp_len = max(float(np.ptp(m.ground_footprint(0.0)[:, 0])) for m in models.values())
        tile_mm = max(TILE_MM, math.ceil(fp_len * 1.1 + 60.0))
        self.field = Field(
            scenario,
            float(ys.min()) - margin,
            float(ys.max()) + margin,
            0.9 * gsd,
            extra_plants,
            tile_mm=tile_mm,
        )
        self.machine = Machine(scenario, self.sim, self.field, cfg.odometry, self.end_s)
        self._cams: dict[int, _Cam] = {}
        for c in cfg.cameras:
            light = self.sim.lighting.get(c.id, CameraLighting())
            rate = scenario.frame_rate_hz or c.frame_rate_hz
            ren = CameraRenderer(
                models[c.id],
                c.channels == "rgbn",
                c.exposure_us,
                light,
                self.field,
                stream_seed(scenario.seed, "camera", c.id) & 0xFFFF_FFFF,
            )
            self._cams[c.id] = _Cam(
                c, ren, 1.0 / rate, self.sim.camera_phase_ms.get(c.id, 0.0) / 1000.0
            )
        self._sprites: OrderedDict[int, PlantSprite] = OrderedDict()  # least recently used first
        self._centres: dict[int, tuple[float, float]] = {}
        self._sprite_bytes = 0
        self.frames_rendered = 0
        log.info(
            "world: seed %d, %.2f s (%.2f m), %d cameras at scale %.2f, strip y %.0f..%.0f mm",
            scenario.seed,
            self.end_s,
            self.machine.motion.distance_m(self.end_s),
            len(self._cams),
            scenario.scale,
            self.field.y_min_mm,
            self.field.y_max_mm,
        )

    # ------------------------------------------------------------------ CameraSource
    @property
    def camera_ids(self) -> tuple[int, ...]:
        return tuple(self._cams)

    def close(self) -> None:
        self._sprites.clear()
        self._sprite_bytes = 0

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def schedule(self) -> Iterator[tuple[float, int, int, float]]:
        """(t_true_s, camera_id, frame_id, t_stamp_s) of every exposure, in time order."""
        heap: list[tuple[float, int, int, float]] = []
        for cid in self._cams:
            heapq.heappush(heap, self._exposure(cid, 0))
        while heap:
            t, cid, k, ts = heapq.heappop(heap)
            if t > self.end_s:
                continue
            yield t, cid, k, ts
            heapq.heappush(heap, self._exposure(cid, k + 1))

    def _exposure(self, cid: int, k: int) -> tuple[float, int, int, float]:
        cam = self._cams[cid]
        rng = rng_for(self.scenario.seed, "exposure", cid, k)
        jit = float(
            np.clip(
                rng.normal(0.0, self.sim.trigger_jitter_us * 1e-6),
                -cam.period_s / 4,
                cam.period_s / 4,
            )
        )
        t = k * cam.period_s + cam.phase_s + jit
        stamp = t + float(rng.normal(0.0, self.sim.stamp_jitter_us * 1e-6))
        return t, cid, k, stamp

    def frames(
        self, camera_ids: Iterable[int] | None = None, pace: bool = False
    ) -> Iterator[Frame]:
        """Every frame of the pass, in exposure order (streamed: nothing is kept).

        Parameters
        ----------
        camera_ids
            Render only these cameras (the others are skipped, not rendered). Defaults to all.
        pace
            Hardware-free live run: hold each frame until the PC monotonic clock reaches its
            time stamp (give the scenario ``t0_ns = time.monotonic_ns()``). A frame that is
            late (rendering slower than real time) is yielded at once.
        """
        only = None if camera_ids is None else set(camera_ids)
        if only is not None and not only <= set(self._cams):
            raise KeyError(f"camera_ids {sorted(only)}: the unit has cameras {list(self._cams)}")
        for t, cid, k, ts in self.schedule():
            if only is not None and cid not in only:
                continue
            frame = self.render_frame(cid, k, t, ts)
            if pace:
                wait_ns = frame.t_exposure_ns - time.monotonic_ns()
                if wait_ns > 0:
                    time.sleep(wait_ns / 1e9)
            yield frame

    # ------------------------------------------------------------------ rendering
    def render_frame(
        self, camera_id: int, frame_id: int, t_s: float, t_stamp_s: float | None = None
    ) -> Frame:
        cam = self._cams[camera_id]
        pose = self.machine.pose(t_s)
        sprites = self._visible_sprites(cam.renderer, pose)
        t0 = self.scenario.t0_ns
        t_true_ns = t0 + int(round(t_s * 1e9))
        rf = cam.renderer.render(pose, t_true_ns, sprites)
        sonar, _ = self.machine.sonar_mm(cam.cfg, pose, frame_id)
        sensors = {
            "sonar_mm": sonar,
            "odometry_mm": self.machine.odometry_mm(t_s),
            "exposure_us": float(cam.cfg.exposure_us),
        }
        self.frames_rendered += 1
        self._drop_behind(pose)
        stamp = t_s if t_stamp_s is None else t_stamp_s
        return Frame(
            camera_id=camera_id,
            frame_id=frame_id,
            t_exposure_ns=t0 + int(round(stamp * 1e9)),
            image=rf.image,
            nir=rf.nir,
            sensors=sensors,
            truth=FrameTruth(pose=rf.pose, plants=rf.plants, label=rf.label),
        )

    def _visible_sprites(self, ren: CameraRenderer, pose: VehiclePose) -> list[PlantSprite]:
        fp = ren.footprint(ren.pose_in_field(pose))  # = cam.ground_footprint(0.0, steps=4)
        x0, x1 = float(fp[:, 0].min()), float(fp[:, 0].max())
        y0, y1 = float(fp[:, 1].min()), float(fp[:, 1].max())
        out = []
        for spec in self.field.plants_between(x0 - PLANT_MARGIN_MM, x1 + PLANT_MARGIN_MM):
            r_est = 2.6 * math.sqrt(spec.area_mm2 / math.pi) + 10.0 + spec.height_mm * 0.25
            if (
                spec.x_mm + r_est < x0
                or spec.x_mm - r_est > x1
                or spec.y_mm + r_est < y0
                or spec.y_mm - r_est > y1
            ):
                continue
            out.append(self.sprite(spec))
        return out

    def sprite(self, spec: PlantSpec) -> PlantSprite:
        sp = self._sprites.get(spec.plant_id)
        if sp is not None:
            self._sprites.move_to_end(spec.plant_id)
        else:
            sp = draw_plant(spec, self.field.mm_per_px)
            sp = replace(sp, base_z_mm=float(self.field.height_mm(spec.x_mm, spec.y_mm)))
            self._sprites[spec.plant_id] = sp
            self._sprite_bytes += sp.nbytes
        return sp

    def plant_centre_mm(self, spec: PlantSpec) -> tuple[float, float]:
        """Field position of the centroid of a plant's top-view area (cached: cheap to reuse)."""
        c = self._centres.get(spec.plant_id)
        if c is None:
            sp = self._sprites.get(spec.plant_id) or draw_plant(spec, self.field.mm_per_px)
            c = sp.centroid_field_mm()
            self._centres[spec.plant_id] = c
        return c

    def _drop_behind(self, pose: VehiclePose) -> None:
        """Forget plants behind the last camera (and, over budget, the least recently seen)."""
        rear = min(c.cfg.x_mm for c in self._cams.values()) + pose.x_mm - 400.0
        for pid in [p for p, s in self._sprites.items() if s.spec.x_mm + s.radius_mm < rear]:
            self._sprite_bytes -= self._sprites.pop(pid).nbytes
        while self._sprite_bytes > _SPRITE_BUDGET_BYTES and self._sprites:
            self._sprite_bytes -= self._sprites.popitem(last=False)[1].nbytes

    # ------------------------------------------------------------------ truth helpers
    def pose(self, t_s: float) -> VehiclePose:
        """The vehicle's pose in the field at sim time ``t_s``."""
        return self.machine.pose(t_s)

    def camera_in_field(self, camera_id: int, t_s: float) -> CameraModel:
        """Camera ``camera_id`` (scaled) in the field frame at sim time ``t_s``: its ``project``
        gives the pixels the renderer drew field points at."""
        return self._cams[camera_id].renderer.pose_in_field(self.machine.pose(t_s))

    def exposure(self, camera_id: int, frame_id: int) -> tuple[float, int, int, float]:
        """``(t_true_s, camera_id, frame_id, t_stamp_s)`` of one exposure (see ``schedule``)."""
        if camera_id not in self._cams:
            raise KeyError(f"no camera {camera_id}; cameras: {list(self._cams)}")
        return self._exposure(camera_id, frame_id)

    def period_s(self, camera_id: int) -> float:
        return self._cams[camera_id].period_s

    def plants_passed(self) -> list[PlantSpec]:
        """Every plant whose stem the unit's tools pass over in this pass (for scoring)."""
        x_end = self.machine.motion.distance_m(self.end_s) * 1000.0
        return self.field.plants_between(-2000.0, x_end + 500.0)
