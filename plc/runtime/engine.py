"""The scan engine: tasks, clocks, watchdog, faults, process image, variable access."""

from __future__ import annotations

import copy
import ctypes
import gc
import logging
import math
import re
import sys
import threading
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import reduce
from math import gcd
from pathlib import Path
from typing import Any

from . import ast as A
from . import types as T
from .checker import Checker, InstanceInfo, PouInfo, Project, VarInfo
from .compiler import GEN_FILENAME, Compiled, Compiler
from .diagnostics import CheckError, Diagnostic
from .image import LocatedVar, ProcessImage
from .parser import collect_files, parse_text
from .stdlib import HELPERS, PlcFault, f32, fmt_date, fmt_dt, fmt_tod

log = logging.getLogger(__name__)


@dataclass
class NativeFunction:
    """A Python callable exposed to ST as a FUNCTION.

    params: [(name, type_name)] in call order; return_type: an elementary type name or None;
    impl: called with the argument values (BOOL -> bool, integers -> int, REAL -> float,
    TIME -> int microseconds, STRING -> str); its result is converted to return_type.
    """

    name: str
    params: list[tuple[str, str]]
    return_type: str | None
    impl: Callable[..., Any]


@dataclass(frozen=True)
class Fault:
    """Why the resource stopped: the POU (its declared name), the ST file and line, a message."""

    pou: str
    file: str
    line: int
    message: str
    kind: str = ""  # PROGRAM, FUNCTION_BLOCK, FUNCTION, TASK or RESOURCE

    def __str__(self) -> str:
        where = f"{self.kind} {self.pou}".strip()
        return f"FAULT in {where} ({self.file}:{self.line}): {self.message}"


@dataclass
class CycleStats:
    """Wall-clock cycle statistics in microseconds (scan time and start jitter)."""

    scans: int = 0
    min_us: float = math.inf
    max_us: float = 0.0
    total_us: float = 0.0
    jitter_max_us: float = 0.0
    jitter_total_us: float = 0.0
    overruns: int = 0

    @property
    def avg_us(self) -> float:
        return self.total_us / self.scans if self.scans else 0.0

    @property
    def jitter_avg_us(self) -> float:
        return self.jitter_total_us / self.scans if self.scans else 0.0

    def record(self, scan_us: float, jitter_us: float) -> None:
        self.scans += 1
        self.total_us += scan_us
        if scan_us < self.min_us:
            self.min_us = scan_us
        if scan_us > self.max_us:
            self.max_us = scan_us
        j = jitter_us if jitter_us >= 0 else -jitter_us
        self.jitter_total_us += j
        if j > self.jitter_max_us:
            self.jitter_max_us = j

    def as_dict(self) -> dict[str, float]:
        return {
            "scans": self.scans,
            "min_us": 0.0 if self.scans == 0 else self.min_us,
            "avg_us": self.avg_us,
            "max_us": self.max_us,
            "jitter_avg_us": self.jitter_avg_us,
            "jitter_max_us": self.jitter_max_us,
            "overruns": self.overruns,
        }

    def __getitem__(self, key: str) -> float:
        return self.as_dict()[key]


def quiet_gc() -> None:
    """For a process that must answer within milliseconds (the soft PLC's wall-clock loop, the
    gateway): the cyclic GC would walk every object made so far (the parsed and compiled
    program, Zenoh, pydantic: a full pass took 40-65 ms) in the middle of a scan or a batch.
    Freeze what exists (it lives as long as the process) and make full passes rare (after
    10,000 second-generation passes instead of 10); objects are still freed by reference
    counting at once, only reference cycles wait longer."""
    gc.collect()
    gc.freeze()
    t0, t1, _ = gc.get_threshold()
    gc.set_threshold(t0, t1, 10_000)


@dataclass
class Task:
    name: str
    interval_us: int
    priority: int
    watchdog_us: int
    instances: list[str] = field(default_factory=list)
    scans: int = 0
    last_scan_us: float = 0.0
    bodies: list[Callable[[], None]] = field(default_factory=list, repr=False)


class _Watchdog(BaseException):
    """Raised asynchronously in the scanning thread when a scan overruns (not an Exception,
    so ST-level code paths cannot swallow it)."""


class _SharedWatchdog:
    """One daemon thread for every Runtime of the process: it polls the armed scan deadlines
    and raises _Watchdog in a thread whose scan overran. Runtimes are held weakly."""

    def __init__(self) -> None:
        self._rts: weakref.WeakSet[Runtime] = weakref.WeakSet()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def register(self, rt: Runtime) -> None:
        with self._lock:
            self._rts.add(rt)
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(
                    target=self._run, name="softplc-watchdog", daemon=True
                )
                self._thread.start()

    def unregister(self, rt: Runtime) -> None:
        with self._lock:
            self._rts.discard(rt)

    def _run(self) -> None:
        while True:
            with self._lock:
                rts = list(self._rts)
            period = 0.05
            for rt in rts:
                period = min(period, rt._wd_poll_s())
                rt._wd_check()
            del rts
            time.sleep(period)


_WATCHDOG = _SharedWatchdog()


class _Ref:
    """A resolved qualified name: how to read and write it, and its type."""

    __slots__ = ("name", "type", "get", "set", "var")

    def __init__(
        self, name: str, ty: T.Type, get: Callable[[], Any], set_: Callable[[Any], None], var: Any
    ) -> None:
        self.name = name
        self.type = ty
        self.get = get
        self.set = set_
        self.var = var


_PR_SET_TIMERSLACK = 29
_PR_GET_TIMERSLACK = 30


def set_timer_slack(slack_ns: int) -> int | None:
    """Set the calling thread's timer slack (Linux prctl); the previous value, or None where
    that is not possible (other systems, no libc)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        prev = int(libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0))
        if prev < 0 or libc.prctl(_PR_SET_TIMERSLACK, int(slack_ns), 0, 0, 0) != 0:
            return None
    except (OSError, AttributeError) as e:
        log.debug("timer slack not set: %s", e)
        return None
    return prev


_get_ident = threading.get_ident
_monotonic_ns = time.monotonic_ns
_perf_counter_ns = time.perf_counter_ns

_SEG = re.compile(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*|\s*\[([^\]]*)\]\s*")


class Runtime:
    """A loaded project: call ``scan``/``run_until`` (virtual clock) or ``run_wall``."""

    def __init__(
        self,
        project: Project,
        compiled: Compiled,
        *,
        clock: str = "virtual",
        clock_offset_us: int = 0,
        clock_drift_ppm: float = 0.0,
        natives: dict[str, NativeFunction] | None = None,
        watchdog_us: int = 1_000_000,
    ) -> None:
        if clock not in ("virtual", "wall"):
            raise ValueError(f"clock={clock!r}: expected 'virtual' or 'wall'")
        self.project = project
        self.compiled = compiled
        self.clock = clock
        self.diagnostics: list[Diagnostic] = list(project.diagnostics)
        self._offset_us = int(clock_offset_us)
        self._drift_ppm = float(clock_drift_ppm)
        self._natives = dict(natives or {})
        self.io_lock = threading.RLock()
        self.image = ProcessImage()
        self.state = "RUN"
        self.fault: Fault | None = None
        self.cycle_stats = CycleStats()
        self.wall_spin_us = 0  # run_wall: busy-wait this long before each deadline
        # run_wall: the scanning thread's timer slack (Linux), None leaves the kernel's
        self.wall_timer_slack_ns: int | None = 1000
        # Called after every scan that published its outputs, with io_lock held (so the image is
        # consistent): observers such as the coil trace. A hook must not raise.
        self.after_scan: list[Callable[[], None]] = []
        self.tasks: list[Task] = []
        for ti in project.tasks:
            t = Task(ti.name, ti.interval_us, ti.priority, watchdog_us)
            t.instances = [i.name for i in project.instances if i.task == ti.name]
            self.tasks.append(t)
        self.tasks.sort(key=lambda t: t.priority)
        intervals = [t.interval_us for t in self.tasks] or [10_000]
        self.base_interval_us = reduce(gcd, intervals)
        self._single_task = len(self.tasks) == 1
        self._tick = 0
        self._time_us = 0
        self._wall_t0_ns: int | None = None
        self._forced: dict[str, tuple[_Ref, Any]] = {}
        self._refs: dict[str, _Ref] = {}
        self._wd_deadline_ns: int | None = None
        self._wd_task: Task | None = None
        self._wd_thread_id: int | None = None
        self._wd_fired = False
        self._wd_started = False
        self._wd_busy = False

        self._instances_info: dict[str, InstanceInfo] = {
            i.name.upper(): i for i in project.instances
        }
        self._ns: dict[str, Any] = {}
        self._build_namespace()
        self.located = self._located()
        self._has_located = bool(self.located)

    # -------------------------------------------------------------- setup
    def _build_namespace(self) -> None:
        ns: dict[str, Any] = dict(HELPERS)
        ns["__name__"] = "softplc_generated"
        for key, sym in self.project.natives.items():
            pyname = "n_" + "".join(c if c.isalnum() or c == "_" else "_" for c in sym.native.name)
            if key == "SOFTPLC_CLOCK_US":
                ns[pyname] = self._clock_native
            else:
                ns[pyname] = self._wrap_native(sym)
        exec(self.compiled.code, ns)  # noqa: S102 - our generated module
        self._ns = ns
        self._instantiate()

    def _wrap_native(self, sym: Any) -> Callable[..., Any]:
        nf: NativeFunction = sym.native
        rt = sym.return_type
        conv = _py_converter(rt, f"native {nf.name}")
        impl = nf.impl

        def call(*args: Any) -> Any:
            try:
                r = impl(*args)
            except PlcFault:
                raise
            except Exception as e:  # a native's own error becomes a PLC fault
                raise PlcFault(f"native {nf.name} raised {type(e).__name__}: {e}") from e
            return conv(r) if conv is not None else None

        return call

    def _instantiate(self) -> None:
        ns = self._ns
        ns["G"] = ns["Globals"]()
        self._insts: dict[str, Any] = {}
        for inst in self.project.instances:
            cls = ns[self.compiled.pou_classes[inst.pou.key]]
            self._insts[inst.name.upper()] = cls()
        self._bodies: dict[str, list[Callable[[], None]]] = {}
        for t in self.tasks:
            self._bodies[t.name] = [self._insts[n.upper()].body for n in t.instances]
            t.bodies = self._bodies[t.name]
        self._refs.clear()
        img = self.image  # its lists keep their identity (writes are in place)
        self._latch_fn, self._publish_fn, self._io_invalidate = ns["_make_io"](
            img.discrete_inputs,
            img.coils,
            img.input_registers,
            img.holding_registers,
            ns["G"],
            self._insts,
        )

    def _located(self) -> list[LocatedVar]:
        out = []
        items: list[tuple[str, VarInfo]] = [
            (g.name, g) for g in self.project.globals.values() if g.location
        ]
        for inst in self.project.instances:
            for v in inst.pou.vars.values():
                if v.location is not None:
                    items.append((f"{inst.name}.{v.name}", v))
        for name, v in items:
            loc = v.location
            t = v.type
            n = t.count if isinstance(t, T.ArrayType) else 1
            et = t.element if isinstance(t, T.ArrayType) else t
            # subranges are reported as their base type (what the bits mean on the wire)
            tn = et.base.name if isinstance(et, T.SubrangeType) else et.name
            out.append(LocatedVar(name, loc.area, loc.address, loc.bit, tn, n))
        return out

    # -------------------------------------------------------------- clock
    @property
    def time_us(self) -> int:
        if self.clock == "wall" and self._wall_t0_ns is not None:
            return (time.monotonic_ns() - self._wall_t0_ns) // 1000
        return self._time_us

    def plc_clock_us(self) -> int:
        """The PLC clock (what SOFTPLC_CLOCK_US() returns): offset + (1 + drift) * time."""
        t = self.time_us
        if self._drift_ppm == 0.0:
            return self._offset_us + t
        return self._offset_us + t + round(t * self._drift_ppm * 1e-6)

    def _clock_native(self) -> int:
        # SOFTPLC_CLOCK_US(): during a virtual-clock scan, the scan's time
        if self.clock == "wall" and self._wall_t0_ns is not None:
            return self.plc_clock_us()
        t = self._time_us
        if self._drift_ppm == 0.0:
            return self._offset_us + t
        return self._offset_us + t + round(t * self._drift_ppm * 1e-6)

    def set_clock(self, offset_us: int = 0, drift_ppm: float = 0.0) -> None:
        self._offset_us = int(offset_us)
        self._drift_ppm = float(drift_ppm)

    # -------------------------------------------------------------- scanning
    def scan(self, n: int = 1) -> int:
        """Run n base ticks on the virtual clock (each: every due task once, then time += tick).

        Returns the number of ticks executed (fewer than n if the resource faulted or stopped).
        """
        if self.clock == "wall" and self._wall_t0_ns is not None:
            raise RuntimeError(
                "scan() is for the virtual clock; this runtime is running on wall time"
            )
        if self._single_task and not self._forced and not self.after_scan:
            return self._fast_ticks(n)
        done = 0
        for _ in range(n):
            if self.state != "RUN":
                break
            self._tick_once(self._time_us, None)
            self._time_us += self.base_interval_us
            self._tick += 1
            done += 1
        return done

    def _fast_ticks(self, n: int) -> int:
        """scan(n) for the common case (one task, nothing forced): _tick_once with the
        per-tick work kept in locals. Same semantics; see _tick_once."""
        task = self.tasks[0]
        bodies = task.bodies
        lock = self.io_lock
        ns = self._ns
        latch = self._latch_fn if self._has_located else None
        publish = self._publish_fn if self._has_located else None
        base = self.base_interval_us
        limit_us = task.watchdog_us
        limit_ns = limit_us * 1000
        clock = _perf_counter_ns  # the watchdog thread compares with the same clock
        if not self._wd_started:
            self._wd_started = True
            _WATCHDOG.register(self)
        self._wd_task = task
        self._wd_thread_id = _get_ident()
        self._wd_fired = False  # stays False after every scan (see the finally below)
        t_us = self._time_us
        done = 0
        while done < n and self.state == "RUN" and not self._forced:
            with lock:
                try:
                    t0 = clock()
                    self._wd_deadline_ns = t0 + limit_ns
                    try:
                        if latch is not None:
                            latch()
                            t0 = clock()  # the task's scan time: its programs only
                        ns["_now"] = t_us
                        for body in bodies:
                            body()
                        scan_ns = clock() - t0
                        task.last_scan_us = scan_ns / 1000.0
                        task.scans += 1
                        if scan_ns > limit_ns:
                            raise _Watchdog()
                        if publish is not None:
                            publish()
                    finally:
                        self._wd_deadline_ns = None
                        if self._wd_busy or self._wd_fired:
                            self._disarm_watchdog()
                except _Watchdog:
                    self._watchdog_fault(sys.exc_info()[2])
                except RecursionError as e:
                    self._enter_fault(
                        self._fault_from(e, "call nesting too deep (recursion)"), None
                    )
                except Exception as e:  # every run-time error becomes a FAULT
                    self._enter_fault(self._fault_from(e, _message_of(e)), None)
            t_us += base
            self._time_us = t_us  # SOFTPLC_CLOCK_US() of the next scan reads it
            done += 1
        self._tick += done
        if done < n and self.state == "RUN":
            done += self.scan(n - done)  # something was forced meanwhile: general path
        return done

    def run_until(self, t_us: int) -> int:
        """Scan on the virtual clock until time_us >= t_us; returns the number of ticks."""
        n = 0
        while self._time_us < t_us and self.state == "RUN":
            n += self.scan(1)
        return n

    def run_wall(self, stop_event: threading.Event, max_scans: int | None = None) -> None:
        """Scan on wall time with absolute deadlines until stop_event is set (or max_scans).

        The calling thread sleeps to each deadline; on Linux its timer slack is set to
        ``wall_timer_slack_ns`` meanwhile (the kernel's default of 50 us makes every sleep
        wake ~60 us late; restored on return)."""
        self.clock = "wall"
        quiet_gc()
        base_ns = self.base_interval_us * 1000
        spin_ns = self.wall_spin_us * 1000
        mono = time.monotonic_ns
        sleep = time.sleep
        stats = self.cycle_stats
        t0 = mono()
        self._wall_t0_ns = t0 - self._time_us * 1000
        prev_slack = (
            set_timer_slack(self.wall_timer_slack_ns)
            if self.wall_timer_slack_ns is not None
            else None
        )
        k = 0
        scans = 0
        deadline = t0
        try:
            while not stop_event.is_set() and (max_scans is None or scans < max_scans):
                now = mono()
                if deadline > now:
                    # sleep to the deadline; with wall_spin_us > 0 the last part is waited out
                    # actively (less jitter, more CPU)
                    rest = deadline - now - spin_ns
                    if rest > 2_000_000:
                        stop_event.wait(rest / 1e9)
                    elif rest > 0:
                        sleep(rest / 1e9)
                    if stop_event.is_set():
                        break
                    now = mono()
                    while now < deadline:
                        now = mono()
                if self.state == "RUN":
                    self._tick = k
                    self._tick_once((now - self._wall_t0_ns) // 1000, None)
                    end = mono()
                    stats.record((end - now) / 1000.0, (now - deadline) / 1000.0)
                    scans += 1
                    now = end
                k += 1
                # absolute schedule: skip ticks that are already past (counted as overruns)
                deadline = t0 + k * base_ns
                if deadline < now:
                    missed = (now - deadline) // base_ns + 1
                    stats.overruns += missed
                    k += missed
                    deadline = t0 + k * base_ns
        finally:
            if prev_slack is not None:
                set_timer_slack(prev_slack)
            self._time_us = self.time_us
            self._wall_t0_ns = None
            self.clock = "wall"

    def _due(self, tick: int) -> list[Task]:
        if self._single_task:
            return self.tasks
        t_us = tick * self.base_interval_us
        return [t for t in self.tasks if t_us % t.interval_us == 0]

    def _tick_once(self, now_us: int, _unused: Any) -> None:
        due = self.tasks if self._single_task else self._due(self._tick)
        with self.io_lock:
            try:
                t0 = _perf_counter_ns()
                if due:
                    # arm the watchdog (inline: this runs every tick)
                    total = 0
                    for t in due:
                        total += t.watchdog_us
                    self._wd_thread_id = _get_ident()
                    self._wd_task = due[0]
                    self._wd_fired = False
                    self._wd_deadline_ns = t0 + total * 1000
                    if not self._wd_started:
                        self._wd_started = True
                        _WATCHDOG.register(self)
                try:
                    if self._has_located or self._forced:
                        if self._has_located:
                            self._latch_fn()
                        if self._forced:
                            self._apply_forces()
                        t0 = _perf_counter_ns()
                    self._ns["_now"] = now_us
                    for t in due:
                        # a task's scan time: its programs only, from the end of the previous
                        # task's (one clock read per task)
                        self._wd_task = t
                        for body in t.bodies:
                            body()
                        t1 = _perf_counter_ns()
                        t.last_scan_us = (t1 - t0) / 1000.0
                        t0 = t1
                        t.scans += 1
                        if t.last_scan_us > t.watchdog_us:
                            raise _Watchdog()
                    if self._forced:
                        self._apply_forces()
                    if self._has_located:
                        self._publish_fn()
                finally:
                    # disarm (see _disarm_watchdog; the common case inline)
                    self._wd_deadline_ns = None
                    if self._wd_busy or self._wd_fired:
                        self._disarm_watchdog()
            except _Watchdog:
                self._watchdog_fault(sys.exc_info()[2])
            except RecursionError as e:
                self._enter_fault(self._fault_from(e, "call nesting too deep (recursion)"), None)
            except Exception as e:  # every run-time error becomes a FAULT, never a traceback
                self._enter_fault(self._fault_from(e, _message_of(e)), None)
            if self.after_scan and self.state == "RUN":
                for hook in self.after_scan:
                    hook()

    def _watchdog_fault(self, tb: Any) -> None:
        t = self._wd_task
        name = t.name if t else "?"
        lim = t.watchdog_us if t else 0
        self._enter_fault(
            Fault(name, "", 0, f"watchdog: scan exceeded {lim} us", "TASK"),
            tb,
            prefer_location=True,
            watchdog=True,
        )

    def _enter_fault(
        self, f: Fault, tb: Any, prefer_location: bool = False, watchdog: bool = False
    ) -> None:
        if watchdog and tb is not None:
            loc = self._locate(tb)
            if loc is not None:
                kind, name, file, line = loc
                f = Fault(name, file, line, f.message, kind)
        self.fault = f
        self.state = "FAULT"
        log.error("%s", f)

    def _locate(self, tb: Any) -> tuple[str, str, str, int] | None:
        found = None
        while tb is not None:
            if tb.tb_frame.f_code.co_filename == GEN_FILENAME:
                ln = tb.tb_lineno
                if 0 < ln <= len(self.compiled.line_map):
                    found = self.compiled.line_map[ln - 1]
            tb = tb.tb_next
        return found

    def _fault_from(self, e: BaseException, message: str) -> Fault:
        loc = self._locate(e.__traceback__)
        if loc is None:
            return Fault("", "", 0, message, "RESOURCE")
        kind, name, file, line = loc
        return Fault(name, file, line, message, kind)

    # -------------------------------------------------------------- watchdog
    def _disarm_watchdog(self) -> None:
        # Lock-free handshake with _wd_check (both run under the GIL, attribute stores are
        # atomic): clear the deadline first, then wait while the watchdog is between its test
        # and its shot, then cancel a shot that was fired but not yet delivered.
        self._wd_deadline_ns = None
        while self._wd_busy:
            time.sleep(0)
        if self._wd_fired:
            self._wd_fired = False
            ctypes.pythonapi.PyThreadState_SetAsyncExc(
                ctypes.c_ulong(self._wd_thread_id or 0), None
            )

    def _wd_poll_s(self) -> float:
        lim = min((t.watchdog_us for t in self.tasks), default=1_000_000)
        return min(0.05, max(0.001, lim / 4e6))

    def _wd_check(self) -> None:
        """Called by the shared watchdog thread: interrupt a scan that overran its limit."""
        self._wd_busy = True
        try:
            d = self._wd_deadline_ns
            if d is not None and _perf_counter_ns() > d and not self._wd_fired:
                self._wd_fired = True
                ctypes.pythonapi.PyThreadState_SetAsyncExc(
                    ctypes.c_ulong(self._wd_thread_id or 0), ctypes.py_object(_Watchdog)
                )
        finally:
            self._wd_busy = False

    def close(self) -> None:
        """Stop watching this runtime (optional: the watchdog only holds a weak reference)."""
        _WATCHDOG.unregister(self)
        self._wd_started = False

    # -------------------------------------------------------------- state
    def stop(self) -> None:
        if self.state == "RUN":
            self.state = "STOP"

    def start(self) -> None:
        if self.state == "STOP":
            self.state = "RUN"

    def acknowledge_fault(self) -> None:
        """Leave FAULT as a warm restart of the resource would: RETAIN kept, the rest
        re-initialised, state RUN."""
        if self.state != "FAULT":
            return
        self.fault = None
        self.warm_restart()

    def warm_restart(self) -> None:
        """Re-initialise every variable except RETAIN ones; the resource goes to RUN."""
        with self.io_lock:
            saved = self._snapshot_retain()
            self._instantiate()
            for path, value in saved:
                self._restore(path, value)
            self.fault = None
            self.state = "RUN"
            self._reapply_forces_now()

    def cold_restart(self) -> None:
        """Re-initialise every variable (RETAIN too); the resource goes to RUN."""
        with self.io_lock:
            self._instantiate()
            self.fault = None
            self.state = "RUN"
            self._reapply_forces_now()

    def _retain_paths(self) -> list[tuple[Any, ...]]:
        paths: list[tuple[Any, ...]] = []
        for g in self.project.globals.values():
            if g.retain and not g.constant:
                paths.append(("G", g.attr))
            elif isinstance(g.type, (T.FBType, T.ArrayType)):
                self._retain_walk(("G", g.attr), g.type, paths)
        for inst in self.project.instances:
            base = ("I", inst.name.upper())
            for v in inst.pou.vars.values():
                if v.kind in ("VAR_TEMP", "VAR_EXTERNAL", "RETURN"):
                    continue
                if v.retain:
                    paths.append((*base, v.attr))
                else:
                    self._retain_walk((*base, v.attr), v.type, paths)
        return paths

    def _retain_walk(self, path: tuple[Any, ...], t: T.Type, out: list[tuple[Any, ...]]) -> None:
        if isinstance(t, T.FBType):
            for v in t.pou.vars.values():
                if v.kind in ("VAR_TEMP", "VAR_EXTERNAL", "RETURN", "VAR_IN_OUT"):
                    continue
                if v.retain:
                    out.append((*path, v.attr))
                else:
                    self._retain_walk((*path, v.attr), v.type, out)
        elif isinstance(t, T.ArrayType) and isinstance(t.element, T.FBType) and len(t.dims) == 1:
            for i in range(t.count):
                self._retain_walk((*path, i), t.element, out)

    def _resolve_path(self, path: tuple[Any, ...]) -> tuple[Any, Any]:
        if path[0] == "G":
            obj = self._ns["G"]
            rest = path[1:]
        else:
            obj = self._insts[path[1]]
            rest = path[2:]
        for p in rest[:-1]:
            obj = obj[p] if isinstance(p, int) else getattr(obj, p)
        return obj, rest[-1]

    def _snapshot_retain(self) -> list[tuple[tuple[Any, ...], Any]]:
        out = []
        for p in self._retain_paths():
            obj, last = self._resolve_path(p)
            v = obj[last] if isinstance(last, int) else getattr(obj, last)
            out.append((p, copy.deepcopy(v)))
        return out

    def _restore(self, path: tuple[Any, ...], value: Any) -> None:
        obj, last = self._resolve_path(path)
        if isinstance(last, int):
            obj[last] = value
        else:
            setattr(obj, last, value)

    # -------------------------------------------------------------- variable access
    def _ref(self, name: str) -> _Ref:
        key = name.strip().upper()
        r = self._refs.get(key)
        if r is not None:
            return r
        r = self._resolve(name)
        self._refs[key] = r
        return r

    def _resolve(self, name: str) -> _Ref:
        segs: list[tuple[str, Any]] = []
        pos = 0
        s = name.strip()
        first = True
        while pos < len(s):
            if not first and s[pos] == ".":
                pos += 1
            m = _SEG.match(s, pos)
            if not m or m.end() == pos:
                raise KeyError(f"{name!r}: malformed name at position {pos}")
            if m.group(1) is not None:
                segs.append(("field", m.group(1)))
            else:
                try:
                    idx = [int(x) for x in m.group(2).split(",")]
                except ValueError:
                    raise KeyError(f"{name!r}: array index must be integers") from None
                segs.append(("index", idx))
            pos = m.end()
            first = False
        if not segs or segs[0][0] != "field":
            raise KeyError(f"{name!r}: expected instance.var or a global name")
        head = segs[0][1].upper()
        rest = segs[1:]
        getters: list[Callable[[Any], Any]] = []
        if head in self._instances_info and rest and rest[0][0] == "field":
            inst = self._instances_info[head]
            vname = rest[0][1]
            v = inst.pou.vars.get(vname.upper())
            if v is None or v.kind in ("VAR_TEMP", "RETURN"):
                raise KeyError(f"{name!r}: program {inst.name} has no variable {vname}")
            if v.global_ref is not None:
                v = v.global_ref

                def root(v: VarInfo = v) -> Any:
                    return self._ns["G"]
            else:

                def root(k: str = head) -> Any:
                    return self._insts[k]

            t = v.type
            attr = v.attr
            rest = rest[1:]
            var = v
        else:
            g = self.project.globals.get(head)
            if g is None:
                raise KeyError(f"{name!r}: no program instance or global named {segs[0][1]}")

            def root() -> Any:
                return self._ns["G"]

            t = g.type
            attr = g.attr
            var = g
        # steps: ('attr', name) or ('idx', i)
        steps: list[tuple[str, Any]] = [("attr", attr)]
        for kind, val in rest:
            if kind == "field":
                if isinstance(t, T.StructType):
                    f = t.fields.get(val.upper())
                    if f is None:
                        raise KeyError(f"{name!r}: {t.name} has no field {val}")
                    steps.append(("attr", "v_" + f.name))
                    t = f.type
                elif isinstance(t, T.FBType):
                    v = t.pou.vars.get(val.upper())
                    if v is None or v.kind in ("VAR_TEMP", "RETURN"):
                        raise KeyError(f"{name!r}: {t.name} has no member {val}")
                    steps.append(("attr", v.attr))
                    t = v.type
                else:
                    raise KeyError(f"{name!r}: {t} has no member {val}")
            else:
                if not isinstance(t, T.ArrayType):
                    raise KeyError(f"{name!r}: {t} is not an array")
                if len(val) != len(t.dims):
                    raise KeyError(f"{name!r}: {t} needs {len(t.dims)} index(es)")
                for i, (lo, hi) in zip(val, t.dims, strict=True):
                    if not lo <= i <= hi:
                        raise KeyError(f"{name!r}: index {i} outside {lo}..{hi}")
                    steps.append(("idx", i - lo))
                t = t.element
        _ = getters

        def walk(obj: Any, upto: int) -> Any:
            for k, v in steps[:upto]:
                obj = obj[v] if k == "idx" else getattr(obj, v)
            return obj

        last_kind, last = steps[-1]
        n = len(steps) - 1
        ty = t
        conv = _value_converter(ty, name)

        def get() -> Any:
            o = walk(root(), n)
            return o[last] if last_kind == "idx" else getattr(o, last)

        def set_(value: Any) -> None:
            pv = conv(value)
            o = walk(root(), n)
            if isinstance(ty, T.ArrayType):
                # in place: FB instances may hold this array through VAR_IN_OUT
                cur = o[last] if last_kind == "idx" else getattr(o, last)
                cur[:] = pv
                return
            if last_kind == "idx":
                o[last] = pv
            else:
                setattr(o, last, pv)

        return _Ref(name, ty, get, set_, var)

    def get(self, name: str) -> Any:
        """Value of a variable by qualified name, as dump() would show it."""
        r = self._ref(name)
        with self.io_lock:
            return to_json(r.get(), r.type)

    def set(self, name: str, value: Any) -> None:
        """Write a variable between two scans (ValueError if the value does not fit its type)."""
        r = self._ref(name)
        if getattr(r.var, "constant", False):
            raise ValueError(f"{name}: is CONSTANT")
        with self.io_lock:
            r.set(value)
            self._io_invalidate()  # the next latch converts every located variable again
            f = self._forced.get(name.strip().upper())
            if f is not None:
                f[0].set(f[1])

    def force(self, name: str, value: Any) -> None:
        """Hold a variable at value: re-applied at scan start (after the inputs are latched)
        and at scan end (before the outputs are published)."""
        r = self._ref(name)
        with self.io_lock:
            r.set(value)
            self._io_invalidate()
            self._forced[name.strip().upper()] = (r, value)

    def unforce(self, name: str | None = None) -> None:
        """Release one forced variable (or all with None)."""
        with self.io_lock:
            if name is None:
                self._forced.clear()
            else:
                self._forced.pop(name.strip().upper(), None)

    @property
    def forced(self) -> dict[str, Any]:
        return {r.name: v for r, v in self._forced.values()}

    def _apply_forces(self) -> None:
        for r, v in self._forced.values():
            r.set(v)

    def _reapply_forces_now(self) -> None:
        self._refs.clear()
        items = [(r.name, v) for r, v in self._forced.values()]
        self._forced.clear()
        for n, v in items:
            self.force(n, v)

    def dump(self) -> dict[str, Any]:
        """Qualified name -> JSON value for every program-instance and global variable."""
        out: dict[str, Any] = {}
        with self.io_lock:
            G = self._ns["G"]
            for g in self.project.globals.values():
                out[g.name] = to_json(getattr(G, g.attr), g.type)
            for inst in self.project.instances:
                obj = self._insts[inst.name.upper()]
                for v in inst.pou.vars.values():
                    if v.kind in ("VAR_TEMP", "VAR_EXTERNAL", "RETURN"):
                        continue
                    out[f"{inst.name}.{v.name}"] = to_json(getattr(obj, v.attr), v.type)
        return out

    @property
    def generated_source(self) -> str:
        return self.compiled.source


# ------------------------------------------------------------------ values


def _message_of(e: BaseException) -> str:
    if isinstance(e, PlcFault):
        return str(e)
    if isinstance(e, ZeroDivisionError):
        return "division by zero"
    if isinstance(e, IndexError):
        return "array index out of range"
    if isinstance(e, OverflowError):
        return f"numeric overflow ({e})"
    return f"internal error {type(e).__name__}: {e}"


def to_json(v: Any, t: T.Type) -> Any:
    """Run-time value -> JSON value (BOOL true/false, numbers, TIME integer us, ...)."""
    if isinstance(t, T.ArrayType):
        return _arr_json(v, t.element, len(t.dims))
    if isinstance(t, T.StructType):
        return {f.name: to_json(getattr(v, "v_" + f.name), f.type) for f in t.fields.values()}
    if isinstance(t, T.FBType):
        out = {}
        for var in t.pou.vars.values():
            if var.kind in ("VAR_TEMP", "VAR_EXTERNAL", "RETURN"):
                continue
            val = getattr(v, var.attr)
            if var.kind == "VAR_IN_OUT" and (
                val is None or isinstance(var.type, (T.ArrayType, T.StructType, T.FBType))
            ):
                continue
            out[var.name] = to_json(val, var.type)
        return out
    if isinstance(t, T.EnumType):
        return t.display.get(v, v)
    b = T.base_of(t)
    if b.kind == "real":
        if v != v or v in (math.inf, -math.inf):
            return None
        return float(v)
    if b.kind == "date":
        return fmt_date(v)
    if b.kind == "tod":
        return fmt_tod(v)
    if b.kind == "dt":
        return fmt_dt(v)
    return v


def _arr_json(v: Any, et: T.Type, nd: int) -> Any:
    if nd == 1:
        if isinstance(et, T.ElemType) and et.kind in ("int", "bit", "bool", "time", "ltime"):
            return list(v)
        return [to_json(x, et) for x in v]
    return [_arr_json(x, et, nd - 1) for x in v]


def _parse_date_literal(x: str, kind: str, name: str) -> int:
    from .parser import parse_date_us, parse_dt_us, parse_tod_us

    body = x.split("#", 1)[1] if "#" in x else x
    try:
        if kind == "date":
            return parse_date_us(body)
        if kind == "tod":
            return parse_tod_us(body)
        return parse_dt_us(body)
    except ValueError as e:
        raise ValueError(f"{name}: {x!r} is not a valid {kind.upper()} literal ({e})") from None


def _py_converter(t: T.Type | None, what: str) -> Callable[[Any], Any] | None:
    if t is None or t is T.VOID:
        return None
    return _value_converter(t, what)


def _value_converter(t: T.Type, name: str) -> Callable[[Any], Any]:
    """Python value -> run-time value of type t; ValueError naming the variable if it does not fit."""
    b = T.base_of(t)
    if isinstance(t, T.EnumType):

        def conv_enum(x: Any) -> int:
            if isinstance(x, str):
                v = t.values.get(x.upper())
                if v is None:
                    raise ValueError(f"{name}: {t.name} has no value {x}")
                return v
            if isinstance(x, int) and not isinstance(x, bool) and x in t.display:
                return x
            raise ValueError(f"{name}: expected a value of {t.name}, got {x!r}")

        return conv_enum
    if b is T.BOOL:

        def conv_bool(x: Any) -> bool:
            if isinstance(x, bool):
                return x
            if isinstance(x, int) and x in (0, 1):
                return bool(x)
            raise ValueError(f"{name}: expected BOOL, got {x!r}")

        return conv_bool
    if isinstance(b, T.ElemType) and b.kind in ("int", "bit"):
        lo, hi = (t.lo, t.hi) if isinstance(t, T.SubrangeType) else (b.lo, b.hi)

        def conv_int(x: Any) -> int:
            if isinstance(x, bool) or not isinstance(x, int):
                if isinstance(x, float) and x.is_integer():
                    x = int(x)
                else:
                    raise ValueError(f"{name}: expected an integer ({t}), got {x!r}")
            if not lo <= x <= hi:
                raise ValueError(f"{name}: {x} out of range {lo}..{hi} of {t}")
            return x

        return conv_int
    if b.kind == "real":
        single = b is T.REAL

        def conv_real(x: Any) -> float:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise ValueError(f"{name}: expected a number ({t}), got {x!r}")
            return f32(float(x)) if single else float(x)

        return conv_real
    if b.kind in ("time", "ltime", "date", "tod", "dt"):

        def conv_time(x: Any) -> int:
            if isinstance(x, str) and b.kind in ("date", "tod", "dt"):
                return _parse_date_literal(x, b.kind, name)
            if isinstance(x, bool) or not isinstance(x, int):
                raise ValueError(
                    f"{name}: expected integer {'nanoseconds' if b.kind == 'ltime' else 'microseconds'} ({t}), got {x!r}"
                )
            return x

        return conv_time
    if isinstance(t, T.StringType):

        def conv_str(x: Any) -> str:
            if not isinstance(x, str):
                raise ValueError(f"{name}: expected a string, got {x!r}")
            if len(x) > t.length:
                raise ValueError(f"{name}: string of {len(x)} characters, {t} holds {t.length}")
            return x

        return conv_str
    if isinstance(t, T.ArrayType):
        ec = _value_converter(t.element, name + "[]")

        def conv_arr(x: Any) -> list:
            if not isinstance(x, (list, tuple)) or len(x) != t.count and len(t.dims) == 1:
                raise ValueError(f"{name}: expected a list of {t.count} values")
            if len(t.dims) == 1:
                return [ec(e) for e in x]
            raise ValueError(f"{name}: set multi-dimensional arrays element by element")

        return conv_arr

    def conv_other(x: Any) -> Any:
        raise ValueError(f"{name}: set {t} members one by one")

    return conv_other


# ------------------------------------------------------------------ entry points


def _gather(
    paths: Any, sources: dict[str, str] | None, diags: list[Diagnostic]
) -> list[A.SourceFile]:
    files = collect_files(paths) if paths is not None else []
    parsed: list[A.SourceFile] = []
    for f in files:
        try:
            text = Path(f).read_text(encoding="utf-8-sig")
        except FileNotFoundError:
            diags.append(Diagnostic(str(f), 0, 0, "error", "file not found"))
            continue
        except (OSError, UnicodeDecodeError) as e:
            diags.append(Diagnostic(str(f), 0, 0, "error", f"cannot read: {e}"))
            continue
        parsed.append(parse_text(text, str(f), diags))
    for name, text in (sources or {}).items():
        parsed.append(parse_text(text, name, diags))
    return parsed


def _check(
    paths: Any,
    sources: dict[str, str] | None,
    natives: dict[str, NativeFunction] | None,
    cycle_us: int,
    program: str | None,
) -> tuple[list[Diagnostic], Project | None]:
    diags: list[Diagnostic] = []
    files = _gather(paths, sources, diags)
    if not files and not any(d.severity == "error" for d in diags):
        diags.append(Diagnostic(str(paths), 0, 0, "error", "no .st source files given"))
    if not files:
        return diags, None
    failed: set[str] = set()
    for f in files:
        failed |= f.failed_names
    allnat = dict(_builtin_natives_spec())
    for k, nf in (natives or {}).items():
        allnat[k.upper()] = nf
    try:
        chk = Checker(files, allnat)
        project = chk.run(default_interval_us=cycle_us, program=program)
    except RecursionError:
        f = files[0].path if files else "<input>"
        diags.append(Diagnostic(f, 1, 1, "error", "source nested too deeply"))
        return diags, None
    sem = project.diagnostics
    syntax_lines = {(d.file, d.line) for d in diags if d.severity == "error"}
    if syntax_lines:
        # a semantic error on a line with a syntax error is mostly the repair's doing
        sem = [d for d in sem if (d.file, d.line) not in syntax_lines]
    if failed:
        # drop the errors that only repeat a syntax error (a name its broken element declared)
        sem = [d for d in sem if not _caused_by_failed(d, failed)]
    diags.extend(sem)
    order = {str(f.path): i for i, f in enumerate(files)}
    diags.sort(key=lambda d: (order.get(d.file, -1), d.line, d.col))
    project.diagnostics = diags
    if failed or any(d.severity == "error" for d in diags):
        return diags, None if failed else project
    return diags, project


_NAMED = re.compile(
    r"(?:undeclared name|undeclared function|unknown type|VAR_EXTERNAL|is not a PROGRAM|"
    r"unknown task|no VAR_GLOBAL)\s*([A-Za-z_][A-Za-z0-9_]*)?"
)


def _caused_by_failed(d: Diagnostic, failed: set[str]) -> bool:
    m = _NAMED.search(d.message)
    if not m:
        return False
    words = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", d.message))
    return any(w.upper() in failed for w in words)


def _builtin_natives_spec() -> dict[str, NativeFunction]:
    # the implementation is bound per runtime in load(); this one only declares the signature
    return {"SOFTPLC_CLOCK_US": NativeFunction("SOFTPLC_CLOCK_US", [], "LINT", lambda: 0)}


def check(
    paths: Any = None,
    *,
    sources: dict[str, str] | None = None,
    natives: dict[str, NativeFunction] | None = None,
    cycle_us: int = 10_000,
    program: str | None = None,
) -> list[Diagnostic]:
    """Every diagnostic (errors and warnings) for the given files/directories (and sources)."""
    diags, _ = _check(paths, sources, natives, cycle_us, program)
    return diags


def load(
    paths: Any = None,
    *,
    clock: str = "virtual",
    clock_offset_us: int = 0,
    clock_drift_ppm: float = 0.0,
    natives: dict[str, NativeFunction] | None = None,
    sources: dict[str, str] | None = None,
    cycle_us: int = 10_000,
    watchdog_us: int = 1_000_000,
    program: str | None = None,
) -> Runtime:
    """Check, compile and instantiate; raises CheckError listing every error.

    cycle_us: interval of the default task (a single PROGRAM without CONFIGURATION, or a
    program configured without a task). program: run this PROGRAM alone in the default task,
    whatever the CONFIGURATION says. sources: extra {filename: text} sources.
    """
    if cycle_us <= 0:
        raise ValueError(f"cycle_us={cycle_us}: expected a positive interval in microseconds")
    if watchdog_us <= 0:
        raise ValueError(f"watchdog_us={watchdog_us}: expected a positive limit in microseconds")
    diags, project = _check(paths, sources, natives, cycle_us, program)
    if project is None or any(d.severity == "error" for d in diags):
        raise CheckError(diags)
    for d in diags:
        log.warning("%s", d)
    try:
        compiled = Compiler(project).compile()
    except (RecursionError, SyntaxError, MemoryError) as e:
        # Python's own limits (e.g. 200 nested parentheses) on a pathological expression
        f = project.files[0].path if project.files else "<input>"
        log.error("compiling the generated module failed: %s", e)
        raise CheckError(
            [*diags, Diagnostic(f, 1, 1, "error", f"program too complex to compile: {e}")]
        ) from None
    holder: dict[str, Runtime] = {}

    def clock_native() -> int:
        return holder["rt"].plc_clock_us()

    allnat = dict(natives or {})
    allnat["SOFTPLC_CLOCK_US"] = NativeFunction("SOFTPLC_CLOCK_US", [], "LINT", clock_native)
    # rebind the implementations in the project's native table
    for k, sym in project.natives.items():
        nf = allnat.get(k) or next((v for kk, v in allnat.items() if kk.upper() == k), None)
        if nf is not None:
            sym.native = nf
    rt = Runtime(
        project,
        compiled,
        clock=clock,
        clock_offset_us=clock_offset_us,
        clock_drift_ppm=clock_drift_ppm,
        natives=allnat,
        watchdog_us=watchdog_us,
    )
    holder["rt"] = rt
    return rt


__all__ = [
    "CycleStats",
    "Fault",
    "NativeFunction",
    "Runtime",
    "Task",
    "check",
    "load",
    "to_json",
]
_ = (PouInfo, CheckError)
