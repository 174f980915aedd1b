"""The gateway's fates reach the field log over Zenoh (two peer sessions on loopback)."""

from __future__ import annotations

import json
import threading

import pytest

from fieldlog import FieldLog, read_journal, subscribe_fates
from gateway.messages import Fate, FateMessage, encode, key_fates
from testkit.ports import free_port

zenoh = pytest.importorskip("zenoh")


def _session(listen: list[str], connect: list[str]):
    conf = zenoh.Config()
    for k, v in {"mode": "peer", "listen/endpoints": listen, "connect/endpoints": connect,
                 "scouting/multicast/enabled": False}.items():  # fmt: skip
        conf.insert_json5(k, json.dumps(v))
    return zenoh.open(conf)


def test_fates_published_by_the_gateway_are_logged(tmp_path):
    port = free_port()
    flog = FieldLog(tmp_path / "log.jsonl", unit="u1")
    got = threading.Event()
    queue = flog.on_fate

    def on_fate(f):
        queue(f)
        if f.id == 12:
            got.set()

    flog.on_fate = on_fate  # type: ignore[method-assign]
    with _session([f"tcp/127.0.0.1:{port}"], []) as a, _session([], [f"tcp/127.0.0.1:{port}"]) as b:
        sub = subscribe_fates(a, "u1", flog)
        pub = b.declare_publisher(key_fates("u1"))
        matched = threading.Event()
        listener = pub.declare_matching_listener(lambda st: matched.set() if st.matching else None)
        if pub.matching_status.matching:
            matched.set()
        assert matched.wait(30)
        pub.put(b"{not json")  # rejected, logged
        for tid, fate in ((11, Fate.ACCEPTED), (12, Fate.FIRED)):
            pub.put(encode(FateMessage(unit="u1", id=tid, seq=1, fate=fate, final=fate ==
                                       Fate.FIRED, t_ns=5_000 + tid, plc_code=1)))  # fmt: skip
        assert got.wait(30)
        listener.undeclare()
        sub.undeclare()
    flog.close()  # the queued fates are written at close
    recs = read_journal(tmp_path / "log.jsonl")
    fates = [(r["target_id"], r["kind"], r["final"]) for r in recs if r["type"] == "fate"]
    assert fates == [(11, "accepted", False), (12, "fired", True)]
    shots = [r for r in recs if r["type"] == "shot"]
    assert [(s["target_id"], s["t_ns"]) for s in shots] == [(12, 5_012)]
