"""The closed loop on virtual time: every part's own code, one simulated clock, one process.

    simulated cameras ──> vision sidecar ──in-process bus──> gateway
       (World.frames)      (vision.sidecar.Sidecar)          (gateway.core.Gateway)
                                                               │ PlcLink, in-process Modbus
    simulated ground <── coil trace <── soft PLC: plc/st_src on plc.runtime, Modbus PduHandler

The same code as on the machine: the sidecar (tracker, Bayes, predictive control, message
encoding), the gateway (validation, clock conversion, batching, retries, fates, status), clock
sync (exchanges, estimator), the PLC application in ST with the soft PLC's own Modbus handling.
Stood in for: the sockets (Zenoh by :class:`sim.inproc_bus.InprocBus`, ``zenoh_latency_us`` per
sample; Modbus TCP by the in-process transport of :mod:`plclink.link`, ``modbus_rtt_us`` a round
trip), the wall clock (:class:`sim.virtual_loop.VirtualTimeLoop`), the PLC's scan thread (a task
scanning every 1 ms of virtual time, :class:`sim.virtual_plc.VirtualSoftPlc`) and the threaded
detection service (the frame-clock mode: a result is released once the classification delay drawn
from ``[delays]`` has passed; every frame reaches the sidecar ``[delays] processing_s`` after its
exposure).

Determinism. Nothing reads the wall clock or sleeps: time moves only when every part waits, to
the next timer. Rendering, detection and a PLC scan take no virtual time however long they take
on the host. The gateway's random draws come from ``random.Random(seed)``, the sidecar's first
target id is 1, the classification delays and the truth detector's label flips have fixed seeds.
So the same options give the same report, byte for byte, on any machine at any load: the wall
time of a run goes to the log, never to the report.

What the wall-clock run (:func:`demo.closed_loop.run`) has and this one has not: the scheduling of
processes and threads, the kernel's timers, the network stack, the time a scan or a detection
takes. Those are the integrator's concern; tests and experiments use virtual time.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import json
import logging
import random
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any, TypeVar

from demo.closed_loop import (
    FIELD_FORCES,
    ST_SOURCES,
    DemoOptions,
    FateLog,
    finish_pass,
    log_pass,
    scenario_fields,
    tail_s,
)
from plclink.pc_clock import now_ns
from unitconfig import UnitConfig

log = logging.getLogger(__name__)

__all__ = ["VIRTUAL_START_NS", "run_virtual"]

T = TypeVar("T")

VIRTUAL_START_NS = 1_000 * 1_000_000_000
"""The PC clock at the start of a virtual run, ns: a machine up for a while (a clock at 0 would
put the gateway's "never" stamps, which are 0, right next to now)."""

PASS_LEAD_NS = 1_000_000_000
"""Time from the PLC in AUTO to the pass's first exposure (t = 0 of the scenario), ns."""

AUTO_TIMEOUT_S = 10.0
"""Virtual time the PLC may take to report AUTO once requested, s."""

PROGRESS_EVERY_S = 5.0
"""Wall time between two progress lines in the log, s."""


class StatusLog:
    """The gateway's status messages on the loop: the newest, and waits for a condition."""

    def __init__(self) -> None:
        self.latest: dict[str, Any] | None = None
        self.count = 0
        self._changed = asyncio.Event()

    def on_sample(self, sample: Any) -> None:
        try:
            msg = json.loads(sample.payload.to_bytes())
        except ValueError:
            log.warning("undecodable status message ignored")
            return
        self.latest = msg
        self.count += 1
        self._changed.set()

    async def wait_for(
        self, predicate: Callable[[dict[str, Any]], Any], timeout_s: float, what: str
    ) -> dict[str, Any]:
        """The first status (the newest included) for which ``predicate`` holds, within
        ``timeout_s`` of the loop's clock (TimeoutError naming ``what`` otherwise)."""
        try:
            async with asyncio.timeout(timeout_s):
                while self.latest is None or not predicate(self.latest):
                    self._changed.clear()
                    await self._changed.wait()
        except TimeoutError:
            raise TimeoutError(
                f"timed out ({timeout_s:g} s of virtual time) waiting for {what}; "
                f"last status: {self.latest}"
            ) from None
        return self.latest


async def _guarded(aw: Awaitable[T], background: list[asyncio.Task[Any]]) -> T:
    """Await ``aw``; if a background task (the PLC, the gateway) ends first, raise its error."""
    main = asyncio.ensure_future(aw)
    done, _ = await asyncio.wait([main, *background], return_when=asyncio.FIRST_COMPLETED)
    if main in done:
        return main.result()
    main.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await main
    for t in done:
        exc = t.exception() if not t.cancelled() else None
        raise RuntimeError(f"{t.get_name()} ended during the run: {exc!r}") from exc
    raise AssertionError("unreachable")


async def _feed_frames(world: Any, car: Any, processing_ns: int, total: int) -> int:
    """Give the sidecar every frame of the pass ``processing_ns`` after its exposure (loop
    clock); returns the number of frames. Progress goes to the log every few seconds of wall
    time (the only wall clock read here; it changes nothing)."""
    n = 0
    t_wall = time.monotonic()
    next_log = t_wall + PROGRESS_EVERY_S
    for frame in world.frames():
        wait = frame.t_exposure_ns + processing_ns - now_ns()
        if wait > 0:
            await asyncio.sleep(wait / 1e9)
        car.process(frame)
        n += 1
        if time.monotonic() >= next_log:
            next_log += PROGRESS_EVERY_S
            log.info(
                "frame %d/%d, %.2f s of the pass (%.0f s wall)",
                n, total, (now_ns() - world.scenario.t0_ns) / 1e9, time.monotonic() - t_wall,
            )  # fmt: skip
    return n


async def _closed_loop(
    cfg: UnitConfig, opts: DemoOptions, observer: Any, world_cfg: UnitConfig | None = None
) -> dict[str, Any]:
    from gateway.config import GatewayConfig
    from gateway.core import Gateway
    from gateway.messages import encode, key_fates, key_status, key_targets
    from sim import Scenario, World
    from sim.actuators import OutputTransition
    from sim.inproc_bus import InprocBus
    from sim.sidecar import make_detector
    from sim.virtual_plc import VirtualSoftPlc
    from vision.sidecar import Sidecar
    from vision.trace import Observers, PassTrace

    out = Path(opts.out_dir)
    unit = cfg.unit.name
    true_cfg = world_cfg or cfg  # the simulated unit as it is; cfg is what the stack believes
    plc = VirtualSoftPlc(
        ST_SOURCES,
        clock_offset_us=opts.plc_clock_offset_us,
        clock_drift_ppm=opts.plc_clock_drift_ppm,
        forces=FIELD_FORCES,
    )
    bus = InprocBus(latency_s=opts.zenoh_latency_us * 1e-6)
    gw_cfg = dataclasses.replace(
        GatewayConfig.from_unit_config(cfg), modbus=plc.target(opts.modbus_rtt_us * 1e-6)
    )
    gw = Gateway(gw_cfg, bus, rng=random.Random(opts.seed))
    status = StatusLog()
    fates = FateLog()
    bus.declare_subscriber(key_status(unit), status.on_sample)
    bus.declare_subscriber(key_fates(unit), fates.on_sample)
    background = [
        asyncio.create_task(plc.run(), name="soft PLC"),
        asyncio.create_task(gw.run(), name="gateway"),
    ]
    try:
        log.info("waiting for the gateway to connect to the PLC and sync the clocks")
        st = await _guarded(
            status.wait_for(
                lambda s: s.get("connected") and (s.get("clock") or {}).get("valid"),
                opts.startup_timeout_s,
                "the gateway connected with a valid clock",
            ),
            background,
        )
        if st.get("fault_code"):
            log.info("acknowledging PLC fault %s", st.get("fault_code"))
            await _guarded(gw.command("ack_fault", b""), background)
        reply = await _guarded(gw.command("mode", b'{"mode": "auto"}'), background)
        log.info("AUTO requested: %s", reply)
        st = await _guarded(
            status.wait_for(lambda s: s.get("mode") == 1, AUTO_TIMEOUT_S, "the PLC in AUTO"),
            background,
        )
        log.info("PLC in AUTO at %.3f s; clock %s", now_ns() / 1e9, st.get("clock"))

        detector = make_detector(opts.detector, true_cfg, opts.truth_label_flip)
        log_pass(opts)
        scenario = Scenario.model_validate(
            {**scenario_fields(opts), "t0_ns": now_ns() + PASS_LEAD_NS}
        )
        world = World(true_cfg, scenario)
        total = sum(1 for _ in world.schedule())
        pub = bus.declare_publisher(key_targets(unit))
        trace = PassTrace()  # the loss budget's view of the pipeline (it changes nothing)
        car = Sidecar(
            cfg,
            detector,
            lambda m: pub.put(encode(m)),
            camera_scale=opts.scale,
            detection="frame-clock",
            clock=now_ns,
            first_target_id=1,
            observer=Observers(trace, observer),
        )
        trace.bind(car)

        def fate_to_car(sample: Any) -> None:
            # the controller learns what the PLC refused (on the loop: between two frames)
            try:
                fate = json.loads(sample.payload.to_bytes())
            except ValueError:
                return
            if car_running:
                car.on_fate(fate)

        car_running = True
        bus.declare_subscriber(key_fates(unit), fate_to_car)
        with car:
            processing_ns = round(cfg.delays.processing_s * 1e9)
            frames = trace.watch(world)  # camera 1's truth recorded on the way
            n = await _guarded(_feed_frames(frames, car, processing_ns, total), background)
            counters = car.all_counters()
        car_running = False
        tail = tail_s(cfg, opts)
        log.info(
            "pass done (%d frames); %.1f s more for the last targets to reach the tools", n, tail
        )
        await _guarded(asyncio.sleep(tail), background)
        final_status = status.latest or {}
        log.info(
            "soft PLC: %d scans; gateway: %s; link requests %d",
            plc.scans, gw.counters.as_dict(), gw.link.requests,
        )  # fmt: skip
    finally:
        gw.stop()
        for t in background:
            if t.get_name() != "gateway":
                t.cancel()
        await asyncio.wait(background)
        bus.close()
    for t in background:
        if not t.cancelled() and t.exception() is not None:
            raise RuntimeError(f"{t.get_name()} failed") from t.exception()
    with open(out / "coils.jsonl", "w", encoding="utf-8") as f:
        f.writelines(json.dumps(r) + "\n" for r in plc.transitions)
    transitions = [
        OutputTransition(int(r["t_mono_ns"]), str(r["name"]), bool(r["value"]))
        for r in plc.transitions
    ]
    return finish_pass(true_cfg, opts, world, transitions, counters, fates, final_status, trace)


def run_virtual(
    cfg: UnitConfig, opts: DemoOptions, observer: Any = None, world_cfg: UnitConfig | None = None
) -> dict[str, Any]:
    """Run the closed loop once on virtual time; returns the summary (``out_dir/summary.json``).

    Parameters
    ----------
    cfg : UnitConfig
        The unit.
    opts : DemoOptions
        The pass and the run (``clock`` is set to ``"virtual"``; ``prerender`` is not used:
        frames are rendered as the pass needs them, which takes no virtual time).
    observer : object, optional
        Given to the sidecar (``vision.sidecar.Sidecar``'s ``observer``: ``on_detections``,
        ``on_tracker_events``, ``on_messages``), e.g. a per-weed loss budget.
    world_cfg : UnitConfig, optional
        The simulated unit as it really is (cameras, tools, latencies), when the stack runs with
        another unit file ``cfg`` (a perturbed or a calibrated one): the world is rendered, the
        truth detector projects, and the shots land and are scored with ``world_cfg``; the
        sidecar, the gateway and the PLC's parameters come from ``cfg``. Default: ``cfg``.

    Returns
    -------
    dict
        What :func:`demo.closed_loop.finish_pass` returns; the files it names are in
        ``opts.out_dir``, with ``coils.jsonl`` (the PLC's coil trace on the virtual PC clock).
    """
    from sim.virtual_loop import run

    opts = dataclasses.replace(opts, clock="virtual")
    Path(opts.out_dir).mkdir(parents=True, exist_ok=True)
    t_wall = time.monotonic()
    summary = run(_closed_loop(cfg, opts, observer, world_cfg), start_ns=VIRTUAL_START_NS)
    log.info("virtual-time run done in %.1f s of wall time", time.monotonic() - t_wall)
    return summary
