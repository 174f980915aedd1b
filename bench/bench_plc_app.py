"""Scan time of the PLC application on the soft PLC with all three target lists full.

    python -m bench plc_app          # through the runner (Markdown table, out/bench.json)
    python -m bench.bench_plc_app    # this benchmark alone

The application (plc/st_src/app + platform/softplc) runs on the virtual clock in AUTO; 64 targets
wait in each list (3 x 64, fire times 10 s and more ahead so none fires). Measured in the same run, with
the wall clock around ``rt.scan`` (process-image latch and publish included):
- the steady scan with the lists full and nothing due (the common case),
- the scan that applies a full batch of 12 records (6 CANCEL + 6 ADD, so the lists stay full:
  every ADD searches the recent-id ring and the list, every CANCEL recomputes the next due time),
- the scan with the lists empty, for the ratio,
- the scan in which 9 targets of one list are due at once (one pass over that list).

The worst case of both in one scan (a batch of 12 on full lists while 9 fire), as wall and CPU
time with worst, p99 and median: ``python -m bench plc_worst`` (bench_plc_worst.py).
"""

from __future__ import annotations

import logging
import statistics
import sys
import time
from collections import deque

from testkit.appdriver import FRONT, REAR, SPRAY, AppPlc, add, cancel, load_app

logger = logging.getLogger(__name__)

COMMAND = "python -m bench plc_app"
CAPACITY = 64
STEADY_SCANS = 500
BATCHES = 200
REPEATS = 7
AHEAD_US = 10_000_000  # first fill target; the steady runs take 5 s of virtual time


def _steady_run_us(plc: AppPlc, scans: int) -> float:
    """Mean wall time per scan over ``scans`` scans (the gateway's heartbeat written every 50
    scans, as it would every 50 ms, inside the timed loop)."""
    t0 = time.perf_counter_ns()
    for _ in range(scans // 50):
        plc.beat()
        plc.rt.scan(50)
    us = (time.perf_counter_ns() - t0) / 1000 / scans
    assert plc.rt.state == "RUN", f"soft PLC {plc.rt.state}: {plc.rt.fault}"
    assert plc.mode() == 1, "left AUTO during the measurement"
    return us


def _fill(plc: AppPlc, next_id: int) -> int:
    now = plc.clock_us()
    for list_index in (FRONT, REAR, SPRAY):
        batch = []
        for i in range(CAPACITY):
            fire = now + AHEAD_US + i * 50_000
            batch.append(add(list_index, next_id, fire, i % 9, 30))
            next_id += 1
            if len(batch) == 12 or i == CAPACITY - 1:
                plc.transact(batch)
                batch = []
    assert plc.pending() == [CAPACITY] * 3, plc.pending()
    return next_id


def main() -> list[dict]:
    plc = load_app()
    plc.start_auto()
    interval_us = plc.rt.get("TaskIntervalUs")
    next_id = _fill(plc, 1)
    empty = load_app()
    empty.start_auto()
    # interleaved runs on the two runtimes, the minimum of each: the machine is shared
    full_runs, empty_runs = [], []
    for _ in range(REPEATS):
        full_runs.append(_steady_run_us(plc, STEADY_SCANS))
        empty_runs.append(_steady_run_us(empty, STEADY_SCANS))
    assert plc.pending() == [CAPACITY] * 3
    full_us, empty_us = min(full_runs), min(empty_runs)
    # the program bodies alone (the runtime's own timing of the task, without image latch/publish)
    bodies = []
    for i in range(STEADY_SCANS):
        if i % 50 == 0:
            plc.beat()
        plc.rt.scan(1)
        bodies.append(plc.rt.tasks[0].last_scan_us)
    body_us = statistics.median(bodies)

    # batches that keep the lists full: cancel the 6 oldest of one list, add 6 new ones
    batch_times = []
    queued = {
        li: deque(range(1 + li * CAPACITY, 1 + (li + 1) * CAPACITY)) for li in (FRONT, REAR, SPRAY)
    }
    for b in range(BATCHES):
        list_index = (FRONT, REAR, SPRAY)[b % 3]
        now = plc.clock_us()
        records = [cancel(list_index, queued[list_index].popleft()) for _ in range(6)]
        for k in range(6):
            records.append(
                add(
                    list_index,
                    next_id,
                    now + AHEAD_US + 5_000_000 + b * 30_000 + k * 5_000,
                    k,
                    30,
                )
            )
            queued[list_index].append(next_id)
            next_id += 1
        plc.send(records)
        t0 = time.perf_counter_ns()
        plc.rt.scan(1)
        batch_times.append((time.perf_counter_ns() - t0) / 1000)
        res = plc.read("MbxResult")[2:14]
        assert all(r in (1, 3) for r in res), res  # ACCEPTED / CANCELLED
    assert plc.pending() == [CAPACITY] * 3
    batch_us = statistics.median(batch_times)
    batch_max_us = max(batch_times)

    # 9 due at once: 9 spray targets at the same time on 9 lanes, the due scan timed, 20 rounds
    plc2 = load_app()
    plc2.start_auto()
    due_times = []
    for r in range(20):
        now = plc2.clock_us()
        plc2.transact([add(SPRAY, 10_000 + 9 * r + k, now + 5_000, k, 20) for k in range(9)])
        while plc2.clock_us() < now + 4_000:
            plc2.rt.scan(1)
        t0 = time.perf_counter_ns()
        plc2.rt.scan(1)
        due_times.append((time.perf_counter_ns() - t0) / 1000)
        assert sum(plc2.nozzles()) == 9
        plc2.scan(50)
    due_us = statistics.median(due_times)

    logger.info(
        "empty %.1f us, full %.1f us, batch %.1f us (max %.1f), 9 due %.1f us",
        empty_us,
        full_us,
        batch_us,
        batch_max_us,
        due_us,
    )
    note = f"soft PLC, virtual clock, AUTO, task interval {interval_us} us, min of {REPEATS} runs"
    return [
        {
            "name": "scan, 3 lists full (3 x 64), nothing due",
            "value": round(full_us, 1),
            "unit": "us",
            "command": COMMAND,
            "note": note,
        },
        {
            "name": "program body, 3 lists full, nothing due",
            "value": round(body_us, 1),
            "unit": "us",
            "command": COMMAND,
            "note": f"median of {STEADY_SCANS} single scans: the task's programs without the process-image latch and publish",
        },
        {
            "name": "scan, lists empty",
            "value": round(empty_us, 1),
            "unit": "us",
            "command": COMMAND,
            "note": note,
        },
        {
            "name": "ratio full / empty",
            "value": round(full_us / empty_us, 3),
            "unit": "",
            "command": COMMAND,
            "note": f"same run, minimum of {REPEATS} interleaved runs of {STEADY_SCANS} scans each",
        },
        {
            "name": "scan applying a batch of 12 records, lists full",
            "value": round(batch_us, 1),
            "unit": "us",
            "command": COMMAND,
            "note": f"median of {BATCHES} (max {batch_max_us:.0f} us); 6 CANCEL + 6 ADD of new (growing) ids",
        },
        {
            "name": "scan firing 9 targets at once",
            "value": round(due_us, 1),
            "unit": "us",
            "command": COMMAND,
            "note": "median of 20; one pass over the spray list, 9 shots started",
        },
        {
            "name": "full-list scan / task interval",
            "value": round(full_us / interval_us, 4),
            "unit": "",
            "command": COMMAND,
            "note": "fraction of the 1 ms cycle used by a steady scan",
        },
    ]


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(name)s %(levelname)s %(message)s")
    for fig in main():
        sys.stdout.write(f"{fig['name']}: {fig['value']} {fig['unit']} ({fig['note']})\n")
