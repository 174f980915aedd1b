"""The worst scan of the PLC application on the soft PLC: a batch of 12 records applied to full
lists in the same scan as 9 targets fire (issue 14's bound: <= 200 us, 20 % of the 1 ms task).

    python -m bench plc_worst          # through the runner (Markdown table, out/bench.json)
    python -m bench.bench_plc_worst    # this benchmark alone

Set-up (plc/st_src/app + platform/softplc on the virtual clock, AUTO, the GC quietened as
``softplc serve`` does): the three lists hold 64 targets each (3 x 64). Each round puts 9 spray
targets due in one scan (lanes 0..8, the other 55 far ahead) and writes into that scan's mailbox
a batch of 12 records on the full front list:

- ``cancel+add``: 6 CANCEL of the next due targets then 6 ADD (the list stays full; every ADD
  passes over the whole list, every CANCEL searches the next due time again);
- ``add to full``: 12 ADD that each pass over the whole list and end FULL.

The ids grow, as the gateway's do, so the ring of recent ids is not searched (RecentMaxId); a
retry of an old id would add one pass over the ring (128) per record.

Timed around ``rt.scan(1)`` (process-image latch, the programs, publish): the wall time and the
thread's CPU time (``time.thread_time_ns``), which leaves out the time the shared machine gave to
other processes. Worst, p99 and median over ROUNDS rounds of each kind; the steady full-list scan
of the same runtime in the same run as the ratio's denominator.
"""

from __future__ import annotations

import logging
import statistics
import sys
import time

from plc.runtime.engine import quiet_gc
from testkit.appdriver import FRONT, REAR, SPRAY, AppPlc, add, cancel, load_app

logger = logging.getLogger(__name__)

COMMAND = "python -m bench plc_worst"
CAPACITY = 64
DUE = 9
ROUNDS = 60  # per kind; a round takes ~110 ms of virtual time, the fill stays ahead
AHEAD_US = 20_000_000  # the fill: 20 s and more ahead, never due during the run
LATER_US = 25_000_000  # a round's ADDs: after every fill target, within MaxAheadUs (30 s)
ROUND_SCANS = 100
BOUND_US = 200
ACCEPTED, CANCELLED, FULL = 1, 3, 6


class _Ids:
    def __init__(self) -> None:
        self.next = 1

    def take(self) -> int:
        self.next += 1
        return self.next - 1


def _fill(plc: AppPlc, ids: _Ids, list_index: int, count: int, queue: list[int]) -> None:
    now = plc.clock_us()
    batch = []
    for i in range(count):
        tid = ids.take()
        batch.append(add(list_index, tid, now + AHEAD_US + i * 20_000, i % 9, 30))
        queue.append(tid)
        if len(batch) == 12 or i == count - 1:
            assert all(r == ACCEPTED for r in plc.transact(batch))
            batch = []


def _percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def _round(plc: AppPlc, ids: _Ids, front: list[int], kind: str) -> tuple[float, float]:
    """One due scan with a batch; returns (wall us, CPU us) of that scan."""
    now = plc.clock_us()
    due_us = now + 5_000
    due = [add(SPRAY, ids.take(), due_us, k, 20) for k in range(DUE)]
    assert all(r == ACCEPTED for r in plc.transact(due))
    assert plc.pending() == [CAPACITY] * 3, plc.pending()
    while plc.clock_us() < due_us - 1_000:
        plc.rt.scan(1)
    if kind == "cancel+add":
        records = [cancel(FRONT, front.pop(0)) for _ in range(6)]
        for k in range(6):
            tid = ids.take()
            records.append(add(FRONT, tid, now + LATER_US + k * 5_000, k, 30))
            front.append(tid)
        expect = [CANCELLED] * 6 + [ACCEPTED] * 6
    else:
        records = [
            add(FRONT, ids.take(), now + AHEAD_US // 2 + k * 7_000, k % 9, 30) for k in range(12)
        ]
        expect = [FULL] * 12
    plc.send(records)
    t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
    plc.rt.scan(1)
    c1, t1 = time.thread_time_ns(), time.perf_counter_ns()
    assert plc.rt.state == "RUN", plc.rt.fault
    assert plc.read("MbxResult")[2:14] == expect, plc.read("MbxResult")
    assert sum(plc.nozzles()) == DUE, plc.nozzles()
    assert plc.pending() == [CAPACITY, CAPACITY, CAPACITY - DUE]
    plc.scan(ROUND_SCANS)  # shots end, minimum off times pass; one lane's targets 100 ms apart
    return (t1 - t0) / 1000, (c1 - c0) / 1000


def _steady(plc: AppPlc, scans: int) -> tuple[list[float], list[float]]:
    wall, cpu = [], []
    for i in range(scans):
        if i % 50 == 0:
            plc.beat()
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        plc.rt.scan(1)
        c1, t1 = time.thread_time_ns(), time.perf_counter_ns()
        wall.append((t1 - t0) / 1000)
        cpu.append((c1 - c0) / 1000)
    return wall, cpu


def measure(rounds: int = ROUNDS) -> dict[str, dict[str, float]]:
    plc = load_app()
    plc.start_auto()
    ids = _Ids()
    queues: dict[int, list[int]] = {FRONT: [], REAR: [], SPRAY: []}
    for li in (FRONT, REAR):
        _fill(plc, ids, li, CAPACITY, queues[li])
    _fill(plc, ids, SPRAY, CAPACITY - DUE, queues[SPRAY])
    quiet_gc()
    out: dict[str, dict[str, float]] = {}
    for kind in ("cancel+add", "add to full"):
        wall, cpu = [], []
        for _ in range(rounds):
            w, c = _round(plc, ids, queues[FRONT], kind)
            wall.append(w)
            cpu.append(c)
        out[kind] = {
            "wall_worst": max(wall),
            "wall_p99": _percentile(wall, 0.99),
            "wall_median": statistics.median(wall),
            "cpu_worst": max(cpu),
            "cpu_p99": _percentile(cpu, 0.99),
            "cpu_median": statistics.median(cpu),
        }
    _fill(plc, ids, SPRAY, DUE, queues[SPRAY])
    assert plc.pending() == [CAPACITY] * 3
    wall, cpu = _steady(plc, 1000)
    out["steady"] = {
        "wall_median": statistics.median(wall),
        "cpu_median": statistics.median(cpu),
        "cpu_p99": _percentile(cpu, 0.99),
    }
    return out


def main() -> list[dict]:
    m = measure()
    interval_us = 1000
    worst_cpu = max(m[k]["cpu_worst"] for k in ("cancel+add", "add to full"))
    worst_wall = max(m[k]["wall_worst"] for k in ("cancel+add", "add to full"))
    figures = []
    for kind in ("cancel+add", "add to full"):
        r = m[kind]
        note = (
            f"{ROUNDS} rounds; wall worst/p99/median {r['wall_worst']:.0f}/{r['wall_p99']:.0f}/"
            f"{r['wall_median']:.0f} us, CPU p99/median {r['cpu_p99']:.0f}/{r['cpu_median']:.0f} us"
        )
        figures.append(
            {
                "name": f"worst scan CPU, batch of 12 ({kind}) + 9 due, lists full",
                "value": round(r["cpu_worst"], 1),
                "unit": "us",
                "command": COMMAND,
                "note": note,
            }
        )
    figures += [
        {
            "name": "worst scan CPU / task interval",
            "value": round(worst_cpu / interval_us, 3),
            "unit": "",
            "command": COMMAND,
            "note": f"bound 0.2 ({BOUND_US} us of the 1 ms task); wall worst {worst_wall:.0f} us "
            "on this shared machine (preemption by other processes included)",
        },
        {
            "name": "worst scan CPU / steady full-list scan CPU",
            "value": round(worst_cpu / m["steady"]["cpu_median"], 2),
            "unit": "",
            "command": COMMAND,
            "note": f"steady median {m['steady']['cpu_median']:.0f} us CPU "
            f"({m['steady']['wall_median']:.0f} us wall), same run",
        },
    ]
    logger.info("%s", m)
    return figures


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(name)s %(levelname)s %(message)s")
    for fig in main():
        sys.stdout.write(f"{fig['name']}: {fig['value']} {fig['unit']} ({fig['note']})\n")
