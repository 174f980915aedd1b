"""A stand-in for the gateway on Zenoh, for the HMI's tests and for trying the page without a PLC.

It listens on one loopback endpoint (peer, multicast scouting off), publishes status messages
built with the gateway's own schema (:class:`gateway.messages.StatusMessage`), and answers the
command queryable ``weeder/<unit>/cmd/**`` the way the gateway does (``{"ok": true, "request_id",
"result"}`` for a manual check, the ``result`` an ``E_ManualResult`` value), with the PLC's
interlocks imitated: not in MANUAL, vehicle moving, pulse out of bounds. Every query it receives
is recorded for the tests to inspect.

Run alone to look at the page::

    python -m testkit.fake_gateway --listen tcp/127.0.0.1:7447 --unit unit1
    python -m hmi --unit unit1 --zenoh-connect tcp/127.0.0.1:7447 --st-dir testkit/data/hmi_st_src
"""

from __future__ import annotations

import argparse
import json
import logging
import threading
import time
from typing import Any

import zenoh

from gateway.messages import (
    LIST_COUNTER_NAMES,
    STATUS_FLAGS,
    ClockState,
    FateMessage,
    StatusMessage,
    TargetList,
    encode,
    key_cmd,
    key_fates,
    key_status,
)
from hmi.bridge import zenoh_config
from plc.interface import Mode
from testkit.ports import free_port

logger = logging.getLogger(__name__)

# Values of the test enumeration testkit/data/hmi_st_src/E_ManualResult.st
MR_ACCEPTED, MR_NOT_MANUAL, MR_MOVING, MR_PENDING, MR_PULSE_BOUNDS = 1, 2, 3, 4, 5
MAX_PULSE_MS = 1000
MODE_SAFE, MODE_AUTO, MODE_MANUAL = Mode.SAFE, Mode.AUTO, Mode.MANUAL


class FakeGateway:
    """Zenoh peer that plays the gateway of one unit (thread-safe; callbacks on Zenoh threads)."""

    def __init__(self, unit: str = "unit1", port: int | None = None) -> None:
        self.unit = unit
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.lock = threading.Lock()
        self.queries: list[tuple[str, dict[str, Any] | None]] = []
        self.status_queries = 0
        self.mode = MODE_MANUAL
        self.machine_stopped = True
        self.fault_code = 0
        self.connected = True
        self.pending = [2, 1, 3]
        self.counters = {
            lst.value: {name: 10 * (i + 1) + k for k, name in enumerate(LIST_COUNTER_NAMES)}
            for i, lst in enumerate(TargetList)
        }
        self.request_id = 0
        self.shot_count = [100 + i for i in range(27)]
        self.outputs = [i in (4, 13, 20) for i in range(27)]
        self._session: zenoh.Session | None = None
        self._queryable: zenoh.Queryable | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- lifetime ----------------------------------------------------------------------------

    def open(self) -> FakeGateway:
        self._session = zenoh.open(zenoh_config(connect=[], listen=[self.endpoint]))
        self._queryable = self._session.declare_queryable(key_cmd(self.unit), self._on_query)
        logger.info("fake gateway of %s listening on %s", self.unit, self.endpoint)
        return self

    def start_publishing(self, period_s: float = 0.05) -> None:
        """Publish :meth:`status` every ``period_s`` on a thread, like the gateway's status loop."""
        self._stop.clear()

        def run() -> None:
            while not self._stop.wait(period_s):
                self.publish_status()

        self._thread = threading.Thread(target=run, name="fake-gateway-status", daemon=True)
        self._thread.start()

    def stop_publishing(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def close(self) -> None:
        self.stop_publishing()
        if self._queryable is not None:
            self._queryable.undeclare()
            self._queryable = None
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> FakeGateway:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- publishing ---------------------------------------------------------------------------

    def status(self) -> StatusMessage:
        with self.lock:
            flags = {
                "auto": self.mode == MODE_AUTO,
                "manual": self.mode == MODE_MANUAL,
                "safe": self.mode == MODE_SAFE,
                "fault_latched": self.fault_code != 0,
                "estop_active": False,
                "machine_enabled": True,
                "machine_stopped": self.machine_stopped,
                "heartbeat_ok": True,
                "clock_sync_valid": True,
            }
            word = sum(1 << bit for bit, name in enumerate(STATUS_FLAGS) if flags[name])
            return StatusMessage(
                unit=self.unit,
                t_ns=time.monotonic_ns(),
                connected=self.connected,
                plc_restarts=1,
                session=4242,
                status_word=word,
                flags=flags,
                mode=self.mode,
                fault_code=self.fault_code,
                scan_time_us=412,
                pending_count=list(self.pending),
                list_counters={k: dict(v) for k, v in self.counters.items()},
                clock=ClockState(
                    valid=True,
                    offset_us=-1234567.8,
                    drift_ppm=49.7,
                    uncertainty_us=18.5,
                    samples=64,
                    steps=0,
                ),
                gateway_counters={"targets_received": 57, "batches_sent": 12, "rejected": 1},
                shot_count=list(self.shot_count),
                outputs=list(self.outputs),
            )

    def publish_status(self, msg: StatusMessage | None = None) -> None:
        self.publish_raw(key_status(self.unit), encode(msg or self.status()))

    def publish_fate(self, msg: FateMessage) -> None:
        self.publish_raw(key_fates(self.unit), encode(msg))

    def publish_raw(self, key: str, payload: bytes) -> None:
        session = self._session
        if session is not None:
            session.put(key, payload)

    # --- commands -----------------------------------------------------------------------------

    def answer(self, name: str, body: dict[str, Any] | None) -> dict[str, Any]:
        """The gateway's reply, with the PLC's interlocks imitated."""
        with self.lock:
            if name == "manual":
                assert body is not None
                self.request_id = self.request_id % 65535 + 1
                if self.mode != MODE_MANUAL:
                    result = MR_NOT_MANUAL
                elif not self.machine_stopped:
                    result = MR_MOVING
                elif body["pulse_ms"] > MAX_PULSE_MS:
                    result = MR_PULSE_BOUNDS
                else:
                    result = MR_ACCEPTED
                return {"ok": True, "request_id": self.request_id, "result": result}
            if name == "ack_fault":
                self.fault_code = 0
                return {"ok": True}
            if name == "mode":
                assert body is not None
                if self.fault_code == 0:
                    self.mode = MODE_AUTO if body["mode"] == "auto" else MODE_MANUAL
                return {"ok": True, "mode": self.mode}
            if name == "lead_times":
                assert body is not None
                return {"ok": True, "lead_time_us": body["lead_time_us"]}
            if name == "status":
                return {"ok": True, "status": "STATUS"}  # filled in below, outside the lock
            return {"ok": False, "error": f"unknown command {name!r}"}

    def _on_query(self, query: zenoh.Query) -> None:
        key = str(query.key_expr)
        name = key.rsplit("/", 1)[-1]
        body = json.loads(query.payload.to_bytes()) if query.payload is not None else None
        with self.lock:
            if name == "status":
                self.status_queries += 1  # the HMI's probe, kept apart from the commands
            else:
                self.queries.append((name, body))
        reply = self.answer(name, body)
        if reply.get("status") == "STATUS":
            reply["status"] = json.loads(self.status().model_dump_json())
        query.reply(key, json.dumps(reply).encode())


def main() -> None:
    parser = argparse.ArgumentParser(description="Fake gateway on Zenoh for trying the HMI.")
    parser.add_argument("--listen", default="tcp/127.0.0.1:7447", help="loopback Zenoh locator")
    parser.add_argument("--unit", default="unit1")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO)
    port = int(args.listen.rsplit(":", 1)[1])
    gw = FakeGateway(args.unit, port)
    with gw:
        gw.start_publishing(0.2)
        stop = threading.Event()
        try:
            stop.wait()
        except KeyboardInterrupt:
            logger.info("fake gateway stopped")


if __name__ == "__main__":
    main()
