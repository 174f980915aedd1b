"""The closed loop on the simulated field, every part as on the machine (``--clock wall``).

    simulated cameras ──> vision sidecar (this process) ──Zenoh──> gateway (process)
                                                                      │ Modbus TCP, clocksync
    simulated ground <── coil trace <── soft PLC running plc/st_src (process, wall clock)

This module runs it live, with processes, sockets and the PC monotonic clock (the integrator's
view); :mod:`demo.virtual` runs the same code in one process on virtual time (``--clock
virtual``: reproducible byte for byte). Both score the pass with :func:`finish_pass`.

The soft PLC serves the real application with a clock that is offset and drifting against the
PC, so the gateway's clock synchronisation does real work; its located inputs are forced as a
machine would wire them (E-stop chain closed, machine enabled, vehicle moving). The sidecar runs
on the simulator's frames in real time, stamped on the PC monotonic clock. When the pass is over
the PLC's coil trace is played on the simulated ground and every weed and crop is scored.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from gateway.config import actuator_timing_ms
from plc.sources import softplc_program
from unitconfig import UnitConfig

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[1]
ST_SOURCES = softplc_program()
"""The PLC program the soft PLC runs (``plc.sources.softplc_program``)."""

#: Inputs a machine in the field would present: E-stop chain closed, enabled, vehicle moving.
FIELD_FORCES: dict[str, bool] = {"EStopOk": True, "MachineEnable": True, "MachineStopped": False}
#: The same as the soft PLC's ``--force NAME=VALUE`` arguments.
FIELD_INPUTS = tuple(f"{k}={'TRUE' if v else 'FALSE'}" for k, v in FIELD_FORCES.items())


@dataclass(frozen=True)
class DemoOptions:
    """What the demo runs. Defaults give a pass of about 25 s at the paper's test speed.

    ``clock``: ``"wall"`` (processes over Zenoh and Modbus TCP, :func:`run`) or ``"virtual"``
    (one process on simulated time, :func:`demo.virtual.run_virtual`). ``modbus_rtt_us`` and
    ``zenoh_latency_us`` are the virtual run's link delays (us: a Modbus request's round trip,
    a Zenoh sample's delivery); ``startup_timeout_s`` is on the run's clock.
    """

    seed: int = 3
    distance_m: float = 5.0
    speed_mps: float = 0.2
    scale: float = 0.5
    frame_rate_hz: float = 8.0  # per camera; 20 mm of travel per frame at 0.2 m/s (FOV ~230 mm)
    weed_density_per_m2: float = 20.0
    weed_min_spacing_mm: float = 0.0  # > 0: isolated weeds, no two stems closer (sim.Scenario)
    stage: str = "4-leaf"
    terrain: str = "flat"
    weed_shapes: tuple[str, ...] = ("broadleaf", "grass")
    crop_missing_prob: float = 0.05
    plc_clock_offset_us: int = 7_000_000_000
    plc_clock_drift_ppm: float = 40.0
    out_dir: Path = REPO / "out" / "demo"
    tolerance_mm: float = 10.0
    startup_timeout_s: float = 60.0
    detector: str = "model"  # "truth": the simulator's plant masks (a check of everything else)
    # "truth": the chance that a label is swapped (exercises the Bayes filter; 0: exact labels)
    truth_label_flip: float = 0.05
    prerender: bool = True  # render the pass before it starts (False: render live); wall only
    clock: str = "wall"  # "wall" or "virtual"
    modbus_rtt_us: float = 150.0  # virtual only
    zenoh_latency_us: float = 100.0  # virtual only


def shots_after_pass(shots: list[Any], t0_ns: int, end_s: float) -> int:
    """Shots (``sim.actuators.Actuation``) switched on after the pass ended."""
    return sum(1 for a in shots if a.t_on_ns > t0_ns + end_s * 1e9)


#: Fates that say nothing new of a target (a repeated or outdated message about it).
_ECHO_FATES = {"duplicate", "stale", "resent"}


@dataclass
class FateLog:
    """The gateway's fates: every fate message per target id, and the latest one that decided
    something.

    ``duplicate`` and ``stale`` answer a repeated or outdated message about a target whose fate
    is already known, so they do not replace it in ``latest``; ``history`` keeps them all.
    """

    latest: dict[int, str] = field(default_factory=dict)
    history: dict[int, list[dict[str, Any]]] = field(default_factory=dict)
    count: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, target_id: int, fate: str, message: dict[str, Any] | None = None) -> None:
        """One fate of ``target_id``; ``message`` the whole fate message (decoded JSON)."""
        with self.lock:
            self.count += 1
            self.history.setdefault(target_id, []).append(
                dict(message) if message is not None else {"fate": fate}
            )
            if fate not in _ECHO_FATES or target_id not in self.latest:
                self.latest[target_id] = fate

    def on_sample(self, sample: Any) -> None:
        """Subscriber callback of the fates key (Zenoh or ``sim.inproc_bus``)."""
        try:
            msg = json.loads(sample.payload.to_bytes())
            self.add(int(msg["id"]), str(msg["fate"]), msg)
        except (ValueError, KeyError, TypeError):
            log.warning("undecodable fate message ignored")

    def summary(self) -> dict[str, int]:
        with self.lock:
            return dict(Counter(self.latest.values()))

    def by_target(self) -> dict[str, list[dict[str, Any]]]:
        """Every fate message per target id (ids in increasing order, messages as received)."""
        with self.lock:
            return {str(k): list(self.history[k]) for k in sorted(self.history)}


class PassFrames:
    """Every frame of a pass rendered in advance (sim time 0 at stamp 0), replayed with the
    stamps moved to a start time: the simulator's rendering then does not compete with the
    pipeline for the CPU while the pass runs in real time. The label images of the truth are
    dropped (nothing on the control path reads them; they would double the memory)."""

    def __init__(self, frames: list[Any], t0_ns: int = 0) -> None:
        self._frames = frames
        self.t0_ns = t0_ns

    @classmethod
    def render(cls, world: Any) -> PassFrames:
        t = time.monotonic()
        out = []
        for f in world.frames():
            truth = f.truth
            if truth is not None:
                truth = replace(truth, label=np.zeros((1, 1), np.int32))
            out.append(replace(f, truth=truth))
        world.close()
        log.info("pre-rendered %d frames in %.1f s", len(out), time.monotonic() - t)
        return cls(out)

    def starting_at(self, t0_ns: int) -> PassFrames:
        return PassFrames(self._frames, t0_ns)

    def __len__(self) -> int:
        return len(self._frames)

    def frames(self) -> Iterator[Any]:
        for f in self._frames:
            yield replace(f, t_exposure_ns=f.t_exposure_ns + self.t0_ns)

    def close(self) -> None:
        pass


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Process:
    """A child process whose log goes to a file; stopped with a signal, then killed."""

    def __init__(self, name: str, argv: list[str], log_path: Path) -> None:
        self.name = name
        self.log_path = log_path
        self._log = open(log_path, "w", encoding="utf-8")  # noqa: SIM115 (closed in stop)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            argv, cwd=REPO, env=env, stdin=subprocess.DEVNULL, stdout=self._log,
            stderr=subprocess.STDOUT,
        )  # fmt: skip
        log.info("started %s (pid %d), log %s", name, self.proc.pid, log_path)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def tail(self, n: int = 15) -> str:
        try:
            return "\n".join(self.log_path.read_text(encoding="utf-8").splitlines()[-n:])
        except OSError:
            return ""

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 15.0) -> int:
        if self.alive():
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop on %s; killing it", self.name, sig.name)
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()
        return int(self.proc.returncode)


def _zenoh_config(connect: str) -> Any:
    import zenoh

    conf = zenoh.Config()
    for key, value in {
        "mode": "peer",
        "connect/endpoints": [connect],
        "listen/endpoints": [],
        "scouting/multicast/enabled": False,
    }.items():
        conf.insert_json5(key, json.dumps(value))
    return conf


def _query(session: Any, key: str, payload: dict | None = None, timeout_s: float = 3.0) -> dict:
    body = json.dumps(payload or {}).encode()
    for reply in session.get(key, payload=body, timeout=timeout_s):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
        raise RuntimeError(f"{key}: {reply.err.payload.to_string()}")
    raise TimeoutError(f"{key}: no reply within {timeout_s} s (is the gateway running?)")


class StatusWatch:
    """The newest status message of the unit, from the gateway's periodic publication."""

    def __init__(self) -> None:
        self.latest: dict[str, Any] | None = None
        self.cond = threading.Condition()

    def on_sample(self, sample: Any) -> None:
        try:
            msg = json.loads(sample.payload.to_bytes())
        except ValueError:
            log.warning("undecodable status message ignored")
            return
        with self.cond:
            self.latest = msg
            self.cond.notify_all()

    def wait_for(self, predicate: Any, timeout_s: float, what: str) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while self.latest is None or not predicate(self.latest):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"timed out waiting for {what}; last status: {self.latest}")
                self.cond.wait(left)
            return self.latest


def scenario_fields(opts: DemoOptions) -> dict[str, Any]:
    """The pass of ``opts`` as ``sim.Scenario`` fields (without ``t0_ns``)."""
    return {
        "seed": opts.seed,
        "distance_m": opts.distance_m,
        "scale": opts.scale,
        "speed": {"kind": "constant", "speed_mps": opts.speed_mps},
        "frame_rate_hz": opts.frame_rate_hz,
        "weed_density_per_m2": opts.weed_density_per_m2,
        "weed_min_spacing_mm": opts.weed_min_spacing_mm,
        "stage": opts.stage,
        "terrain": opts.terrain,
        "weed_shapes": list(opts.weed_shapes),
        "crop_missing_prob": opts.crop_missing_prob,
    }


def tail_s(cfg: UnitConfig, opts: DemoOptions) -> float:
    """How long after the last frame the last weeds seen still travel from camera 1 to the
    tools, s (the machine drives on)."""
    return (abs(cfg.tools.spray.x_mm) + 300.0) / 1000.0 / max(opts.speed_mps, 0.05)


def log_pass(opts: DemoOptions) -> None:
    log.info(
        "pass: %.1f m at %.2f m/s, seed %d, %s, %s terrain, images at scale %.2f, %s clock",
        opts.distance_m, opts.speed_mps, opts.seed, opts.stage, opts.terrain, opts.scale,
        opts.clock,
    )  # fmt: skip


def run(cfg: UnitConfig, opts: DemoOptions) -> dict[str, Any]:
    """Run the closed loop once on wall time (processes, Zenoh, Modbus TCP); returns the summary
    written to ``out_dir/summary.json`` (:func:`finish_pass`)."""
    import zenoh

    from gateway.messages import key_cmd, key_fates, key_status
    from sim import Scenario, World
    from sim.actuators import OutputTransition
    from sim.sidecar import make_detector
    from vision.sidecar import main as sidecar_main
    from vision.trace import PassTrace

    opts = replace(opts, clock="wall")
    out = Path(opts.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    trace_path = out / "coils.jsonl"
    unit = cfg.unit.name
    modbus_port, zenoh_port = free_port(), free_port()
    zenoh_ep = f"tcp/127.0.0.1:{zenoh_port}"
    raw_scenario = scenario_fields(opts)
    frames = None
    if opts.prerender:
        # Rendering takes most of real time on a loaded 2-core machine; done live, it starved the
        # pipeline (frames seconds behind real time, their targets expired before they arrived).
        frames = PassFrames.render(
            World(cfg, Scenario.model_validate({**raw_scenario, "t0_ns": 0}))
        )
    py = sys.executable
    # the gateway writes the cylinders' valve-on time (stroke + dwell) from the unit file
    log.info("actuator timing: %s", actuator_timing_ms(cfg.tools))
    plc = Process(
        "soft PLC",
        [py, "-m", "plc.runtime", "serve", *map(str, ST_SOURCES), "--modbus",
         f"127.0.0.1:{modbus_port}", "--clock-offset-us", str(opts.plc_clock_offset_us),
         "--clock-drift-ppm", str(opts.plc_clock_drift_ppm), "--trace-coils", str(trace_path),
         "--stats-every", "5", *[a for f in FIELD_INPUTS for a in ("--force", f)]],
        out / "plc.log",
    )  # fmt: skip
    gateway = Process(
        "gateway",
        [py, "-m", "gateway", "--modbus", f"127.0.0.1:{modbus_port}", "--zenoh-listen",
         zenoh_ep, "--unit", unit] + (["--config", str(cfg.source)] if cfg.source else []),
        out / "gateway.log",
    )  # fmt: skip
    fates = FateLog()
    status = StatusWatch()
    try:
        with zenoh.open(_zenoh_config(zenoh_ep)) as session:
            session.declare_subscriber(key_status(unit), status.on_sample)
            session.declare_subscriber(key_fates(unit), fates.on_sample)
            log.info("waiting for the gateway to connect to the PLC and sync the clocks")
            _wait_until_ready(status, [plc, gateway], opts.startup_timeout_s)
            if status.latest and status.latest.get("fault_code"):
                _query(session, key_cmd(unit, "ack_fault"))
            reply = _query(session, key_cmd(unit, "mode"), {"mode": "auto"})
            log.info("AUTO requested: %s", reply)
            st = status.wait_for(lambda s: s.get("mode") == 1, 10.0, "the PLC in AUTO")
            log.info("PLC in AUTO; clock %s", st.get("clock"))

            detector = make_detector(opts.detector, cfg, opts.truth_label_flip)
            log_pass(opts)
            # The pass starts now: exposure stamps from the PC monotonic clock.
            scenario = Scenario.model_validate(
                {**raw_scenario, "t0_ns": time.monotonic_ns() + 1_000_000_000}
            )
            world = World(cfg, scenario)  # the field and the motion: what the trace is scored on
            source: Any = world if frames is None else frames.starting_at(scenario.t0_ns)
            trace = PassTrace()  # the loss budget's view of the pipeline (it changes nothing)
            source = trace.watch(source)  # camera 1's truth recorded on the way
            counters = sidecar_main(
                cfg, source, opts.scale, detector, _zenoh_config(zenoh_ep),
                detection="threaded", clock="monotonic", wait_subscriber_s=5.0, realtime=True,
                observer=trace,
            )  # fmt: skip
            tail = tail_s(cfg, opts)
            log.info("pass done; waiting %.1f s for the last targets to reach the tools", tail)
            time.sleep(tail)  # the machine drives on: physical time, not synchronisation
            final_status = status.latest or {}
    finally:
        gw_rc = gateway.stop(signal.SIGINT)
        plc_rc = plc.stop(signal.SIGTERM)
        log.info("gateway exit %d, soft PLC exit %d", gw_rc, plc_rc)

    transitions = [
        OutputTransition(int(r["t_mono_ns"]), str(r["name"]), bool(r["value"]))
        for r in (json.loads(line) for line in trace_path.read_text().splitlines() if line)
    ]
    return finish_pass(cfg, opts, world, transitions, counters, fates, final_status, trace)


def stamp_bound_of(cfg: UnitConfig, world: Any, report: Any) -> dict[str, Any]:
    """``vision.control_bound``'s bound for the weeds in reach that the stamps treat: perfect
    knowledge of every stem, both ranks, the PLC's cylinder cycle (no crops, no prediction)."""
    from vision.control_bound import stamp_bound, weed_passes

    stems = [p.centre_xy_mm for p in report.plants if p.cls == "weed" and p.tool == "stamping"]
    if not stems:
        return {"total": 0, "reachable": 0, "stampable": 0, "exact": True}
    b = stamp_bound(weed_passes(world, stems), cfg)
    return {"total": b.total, "reachable": b.reachable, "stampable": b.stampable, "exact": b.exact}


def finish_pass(
    cfg: UnitConfig,
    opts: DemoOptions,
    world: Any,
    transitions: list[Any],
    counters: dict[str, Any],
    fates: FateLog,
    final_status: dict[str, Any],
    trace: Any = None,
) -> dict[str, Any]:
    """Score a finished pass and write its report; returns the summary (``summary.json``).

    Parameters
    ----------
    cfg : UnitConfig
        The unit.
    opts : DemoOptions
        The run (``out_dir``, ``tolerance_mm``).
    world : sim.World
        The pass (field, motion, ``scenario.t0_ns`` on the clock of the trace).
    transitions : list of sim.actuators.OutputTransition
        The PLC's coil trace, stamped on the PC clock (ns).
    counters : dict
        The sidecar's, tracker's and control's counters.
    fates : FateLog
        Every fate message the gateway published.
    final_status : dict
        The gateway's last status message (decoded JSON; empty if none).
    trace : vision.trace.PassTrace, optional
        What the sidecar did with every plant: the report's loss budget follows each weed not
        treated to where it was lost (without it those weeds are ``untraced``).

    Writes ``report.json``, ``report.md``, the plots (``sim.scoring.write_report``),
    ``fates.json`` (every fate message per target id), ``trace.json`` (the trace, if any) and
    ``summary.json``. Nothing in them
    depends on the wall clock or on where ``out_dir`` is: file names are relative to it.
    """
    from sim.scoring import score, write_report
    from unitconfig.camera import CameraModel

    out = Path(opts.out_dir)
    scenario = world.scenario
    # treated = a streak covers the weed's stem (sim.scoring.CENTRE_RULES; docs/simulator.md)
    report = score(
        world,
        transitions,
        tolerance_mm=opts.tolerance_mm,
        centre="stem",
        trace=trace,
        fates=fates.by_target(),
    )
    cam = CameraModel.from_config(cfg.detection_camera).scaled(scenario.scale)
    paths = write_report(report, out)
    fates_path = out / "fates.json"
    fates_path.write_text(json.dumps(fates.by_target(), indent=1), encoding="utf-8")
    paths = {**paths, "fates": fates_path}
    if trace is not None:
        paths["trace"] = trace.save(out / "trace.json")
    summary = {
        "clock": opts.clock,
        "scenario": json.loads(scenario.model_dump_json()),
        # the detection camera's images at the pass's scale: [width, height], px
        "resolution_px": [cam.width_px, cam.height_px],
        "sidecar": counters,
        "fates": fates.summary(),
        "fate_messages": fates.count,
        "plc_counters": final_status.get("list_counters", {}),
        "clock_sync": final_status.get("clock"),
        "coil_transitions": len(transitions),
        # shots at weeds that reach the tools after the pass ended: those weeds are not scored,
        # so these shots hit "another weed" (or nothing) in the report
        "shots_after_pass": shots_after_pass(report.shots, scenario.t0_ns, world.end_s),
        "report": report.to_dict().get("table5", {}),
        # one outcome per weed in reach of a tool, per tool (non-zero outcomes only)
        "loss_budget": {o: c for o, c in report.loss.counts().items() if c["total"]},
        "shot_outcomes": report.shot_counts(),
        "crop_damage": report.crop_damage(),
        "hit_errors_mm": report.hit_errors(),
        # the most any controller could stamp of the stamped weeds in reach, knowing every stem
        "stamp_bound": stamp_bound_of(cfg, world, report),
        "files": {k: Path(v).relative_to(out).as_posix() for k, v in paths.items()},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    print(report.markdown())
    print(f"\ngateway fates (latest per target): {summary['fates']}")
    print(f"shots after the end of the pass (weeds not scored): {summary['shots_after_pass']}")
    print(f"PLC counters: {summary['plc_counters']}")
    print(f"clock sync at the end: {summary['clock_sync']}")
    print(f"\nreport, plots and logs in {out}")
    return summary


def _wait_until_ready(status: StatusWatch, procs: list[Process], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        for p in procs:
            if not p.alive():
                raise RuntimeError(f"{p.name} exited early:\n{p.tail()}")
        with contextlib.suppress(TimeoutError):
            status.wait_for(
                lambda s: s.get("connected") and (s.get("clock") or {}).get("valid"),
                1.0,
                "the gateway connected with a valid clock",
            )
            return
        if time.monotonic() > deadline:
            raise TimeoutError(
                f"the gateway did not connect with a valid clock in {timeout_s:.0f} s; last status "
                f"{status.latest}\n--- gateway log ---\n{procs[1].tail()}"
            )
