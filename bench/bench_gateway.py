"""Gateway benchmark: sustained targets per second from Zenoh publication to PLC acknowledgement,
with p50/p99 latency, on loopback TCP.

Three processes, as deployed: the soft PLC running the real application (1 ms scan,
``testkit.softplc``, inputs forced so AUTO is allowed), ``python -m gateway``, and this
process publishing ``TargetMessage``s on Zenoh and timing the ``FateMessage`` that reports the
PLC's answer. Each target is an ADD, round robin over the 3 lists and 9 lanes, fire times 0.3-1.1 s
ahead. The PLC answers every record (its result code is the acknowledgement); it can accept only
what its 27 actuators can serve (~500 shots/s: a cylinder is busy ~80 ms, a nozzle ~30 ms) and
64 pending per list, so at these rates most answers are BUSY or FULL: the figure is the
pipeline's (every record is answered in the scan that applies it, whatever its code), the
accepted rate is in the note. Latency = fate received - ADD published (one monotonic clock);
the gateway's own share (message received -> fate) is the fate's ``latency_us``. The publisher
is declared as the vision sidecar declares it (BLOCK, not express).

Run alone with ``.venv/bin/python -m bench.bench_gateway``; ``make bench`` calls ``main()``.
"""

from __future__ import annotations

import json
import logging
import statistics
import subprocess
import sys
import threading
import time
from typing import Any

import zenoh

from gateway import messages as m
from gateway.config import ZenohSettings
from testkit.ports import free_port
from testkit.softplc import SoftPlcProcess

logger = logging.getLogger(__name__)

COMMAND = ".venv/bin/python -m bench.bench_gateway"
UNIT = "benchunit"
RATES = (1000, 2000, 3000)  # offered targets per second
DURATION_S = 4.0


class _Fates:
    def __init__(self, session: zenoh.Session, pub: zenoh.Publisher) -> None:
        self.lock = threading.Lock()
        self.t_pub: dict[int, int] = {}
        self.lat_us: dict[int, float] = {}
        self.gw_lat_us: dict[int, float] = {}  # the gateway's own: message received -> fate
        self.codes: dict[str, int] = {}
        self.pub = pub
        self.sub = session.declare_subscriber(m.key_fates(UNIT), self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        t = time.monotonic_ns()
        f = m.decode(m.FateMessage, sample.payload.to_bytes())
        with self.lock:
            self.codes[f.fate.value] = self.codes.get(f.fate.value, 0) + 1
            t0 = self.t_pub.get(f.id)
            if t0 is None or f.id in self.lat_us or f.plc_code == 0:
                return  # only the PLC's answers are acknowledgements
            self.lat_us[f.id] = (t - t0) / 1000.0
            self.gw_lat_us[f.id] = float(f.latency_us)


def _wait_status(session: zenoh.Session, cond: Any, timeout_s: float) -> m.StatusMessage:
    got: list[m.StatusMessage] = []
    sub = session.declare_subscriber(
        m.key_status(UNIT), lambda s: got.append(m.decode(m.StatusMessage, s.payload.to_bytes()))
    )
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if got and cond(got[-1]):
                return got[-1]
            time.sleep(0.02)
        raise RuntimeError(f"status condition not met in {timeout_s} s: {got[-1] if got else None}")
    finally:
        sub.undeclare()


def _cmd(session: zenoh.Session, name: str, payload: dict | None = None) -> dict:
    body = json.dumps(payload).encode() if payload is not None else None
    for r in session.get(m.key_cmd(UNIT, name), payload=body, timeout=5.0):
        return json.loads(r.ok.payload.to_bytes()) if r.ok else {"ok": False}
    return {"ok": False, "error": "no reply"}


def _enter_auto(session: zenoh.Session) -> m.StatusMessage:
    """What the technician does: wait for a good clock, acknowledge, ask for AUTO."""
    for _ in range(5):
        _wait_status(session, lambda s: s.clock is not None and s.clock.valid, 20)
        _cmd(session, "ack_fault")
        if _cmd(session, "mode", {"mode": "auto"}).get("mode") == 1:
            return _wait_status(session, lambda s: s.mode == 1, 10)
        time.sleep(0.2)
    raise RuntimeError("the PLC does not enter AUTO")


def _run_rate(session: zenoh.Session, rate: int, duration_s: float, id0: int) -> dict[str, Any]:
    # as the vision sidecar publishes (vision/sidecar.py): BLOCK, not express
    pub = session.declare_publisher(
        m.key_targets(UNIT), congestion_control=zenoh.CongestionControl.BLOCK
    )
    fates = _Fates(session, pub)
    n = int(rate * duration_s)
    t_start = time.monotonic_ns()
    for i in range(n):
        due = t_start + int(i * 1e9 / rate)
        # sleep to the publication time, no busy wait: a spin would take a third of a core
        # from the processes under test; a late wake only shifts this target's t_pub, which is
        # stamped below, and the absolute schedule keeps the offered rate
        now = time.monotonic_ns()
        if due > now:
            time.sleep((due - now) / 1e9)
            now = time.monotonic_ns()
        tid = id0 + i
        msg = m.TargetMessage(
            id=tid, unit=UNIT, list=list(m.TargetList)[i % 3], lane=i // 3 % 9,
            t_fire_ns=now + 300_000_000 + (i // 27 % 20) * 40_000_000, duration_ms=10,
            action=m.Action.ADD, seq=i, x_mm=0.0, y_mm=0.0, size_mm2=50.0, p_weed=0.9,
        )  # fmt: skip
        with fates.lock:
            fates.t_pub[tid] = time.monotonic_ns()
        pub.put(m.encode(msg))
    t_pub_end = time.monotonic_ns()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        with fates.lock:
            if len(fates.lat_us) >= n:
                break
        time.sleep(0.01)
    time.sleep(0.3)  # let the last CANCELs' fates arrive for the tally
    with fates.lock:
        lat = sorted(fates.lat_us.values())
        gw_lat = sorted(fates.gw_lat_us.values())
        codes = dict(fates.codes)
    fates.sub.undeclare()
    pub.undeclare()
    acked = len(lat)
    t_last = max(fates.t_pub.values()) if fates.t_pub else t_start
    elapsed_s = max((t_last - t_start) / 1e9, 1e-9) + (lat[-1] / 1e6 if lat else 0.0)
    q = statistics.quantiles(lat, n=100) if len(lat) >= 100 else [float("nan")] * 99
    gq = statistics.quantiles(gw_lat, n=100) if len(gw_lat) >= 100 else [float("nan")] * 99
    return {
        "offered": rate,
        "published": n,
        "published_per_s": n / max((t_pub_end - t_start) / 1e9, 1e-9),
        "acked": acked,
        "acked_per_s": acked / elapsed_s,
        "p50_us": statistics.median(lat) if lat else float("nan"),
        "p99_us": q[98],
        "max_us": lat[-1] if lat else float("nan"),
        "gw_p50_us": statistics.median(gw_lat) if gw_lat else float("nan"),
        "gw_p99_us": gq[98],
        "codes": codes,
        "accepted_per_s": codes.get("accepted", 0) / elapsed_s,
    }


def run(rates: tuple[int, ...] = RATES, duration_s: float = DURATION_S) -> list[dict[str, Any]]:
    zport = free_port()
    with SoftPlcProcess(clock_offset_us=1_000_000_000, clock_drift_ppm=50, auto_inputs=True) as plc:
        gw = subprocess.Popen(
            [sys.executable, "-m", "gateway", "--unit", UNIT, "--modbus", f"127.0.0.1:{plc.port}",
             "--zenoh-listen", f"tcp/127.0.0.1:{zport}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            conf = ZenohSettings("peer", [], [f"tcp/127.0.0.1:{zport}"]).to_zenoh()
            with zenoh.open(conf) as session:
                out = []
                id0 = 1
                for rate in rates:
                    st = _enter_auto(session)
                    res = _run_rate(session, rate, duration_s, id0)
                    after = _wait_status(session, lambda s: True, 5)
                    res["plc_left_auto"] = after.mode != 1
                    res["fault_code"] = after.fault_code
                    for k in ("link_errors", "batches", "batch_retries", "batches_overwritten"):
                        res[k] = after.gateway_counters.get(k, 0) - st.gateway_counters.get(k, 0)
                    id0 += res["published"] + 1
                    logger.info("rate %d: %s", rate, res)
                    out.append(res)
                    time.sleep(0.5)
                return out
        finally:
            gw.terminate()
            try:
                gw.wait(timeout=5)
            except subprocess.TimeoutExpired:
                gw.kill()
            if gw.stderr is not None:
                tail = [
                    x
                    for x in gw.stderr.read().splitlines()
                    if "WARNING" in x or "ClockSyncValid" in x
                ][-12:]
                logger.info("gateway log tail: %s", tail)


def main() -> list[dict]:
    figures: list[dict] = []
    for res in run():
        trip = (
            f"; the PLC LEFT AUTO during the run (fault code {res['fault_code']})"
            if res["plc_left_auto"]
            else ""
        )
        note = (
            f"offered {res['offered']}/s for {DURATION_S:.0f} s, {res['acked']}/{res['published']} "
            f"ADDs answered by the PLC ({res['accepted_per_s']:.0f}/s accepted); fates "
            f"{res['codes']}; soft PLC 1 ms scan, real application, three processes; "
            f"{res['link_errors']} link errors, {res['batches']} batches "
            f"({res['batches_overwritten']} overwritten before a scan, {res['batch_retries']} "
            f"retried){trip}"
        )
        r = res["offered"]
        figures += [
            {"name": f"targets/s acknowledged @{r}/s offered", "value": round(res["acked_per_s"], 1),
             "unit": "targets/s", "command": COMMAND, "note": note},
            {"name": f"latency p50 @{r}/s", "value": round(res["p50_us"] / 1000, 3), "unit": "ms",
             "command": COMMAND, "note": "Zenoh publication -> PLC result fate received"},
            {"name": f"latency p99 @{r}/s", "value": round(res["p99_us"] / 1000, 3), "unit": "ms",
             "command": COMMAND, "note": f"max {res['max_us'] / 1000:.2f} ms"},
            {"name": f"gateway latency p50 @{r}/s", "value": round(res["gw_p50_us"] / 1000, 3),
             "unit": "ms", "command": COMMAND,
             "note": "inside the gateway: message received -> fate (FateMessage.latency_us); "
             f"p99 {res['gw_p99_us'] / 1000:.2f} ms"},
        ]  # fmt: skip
    return figures


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO)
    for fig in main():
        sys.stdout.write(f"{fig['name']}: {fig['value']} {fig['unit']}  ({fig['note']})\n")
