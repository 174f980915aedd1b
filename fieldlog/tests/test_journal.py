"""The journal loses no acknowledged record to a SIGKILL; a torn last line is skipped on reading
and cut off on restart, with a warning."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from fieldlog.journal import Journal, read_journal

REPO = Path(__file__).resolve().parents[2]

# A pass that never ends: target messages through the field log's sidecar hook, each
# acknowledgement ("ACK n": n records durable) printed after the journal synced.
WRITER = textwrap.dedent(
    """
    import sys
    from types import SimpleNamespace
    from fieldlog import FieldLog

    flog = FieldLog(sys.argv[1], unit="kill-test", batch_records=7, batch_s=10.0)
    acked = flog.journal.synced
    i = 0
    while True:
        m = SimpleNamespace(id=i + 1, action="add", list="spray", lane=i % 9, t_fire_ns=10 * i,
                            duration_ms=20, x_mm=-800.0, y_mm=float(i), seq=i)
        flog.on_messages([m], i)
        i += 1
        if flog.journal.synced != acked:
            acked = flog.journal.synced
            print("ACK", acked, flush=True)
    """
)


@pytest.mark.process
def test_a_kill_mid_pass_loses_no_acknowledged_record(tmp_path):
    path = tmp_path / "pass.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path)],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )  # fmt: skip
    acked = 0
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            acked = int(line.split()[1])
            if acked >= 2000:
                break
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read() if proc.stderr else ""
    assert acked >= 2000
    recs = read_journal(path)  # a torn last line, if the kill cut one, is skipped
    assert len(recs) >= acked
    assert recs[0]["type"] == "header" and recs[0]["unit"] == "kill-test"
    targets = recs[1:acked]
    assert [r["target_id"] for r in targets] == list(range(1, acked))  # every one, in order
    assert all(r["type"] == "target" and r["y_mm"] == r["target_id"] - 1 for r in targets)


def test_torn_last_line_skipped_on_reading_and_cut_on_restart(tmp_path, caplog):
    path = tmp_path / "j.jsonl"
    with Journal(path) as j:
        for i in range(3):
            j.write({"type": "x", "i": i})
    with path.open("ab") as fh:
        fh.write(b'{"type":"x","i":3,"tr')  # the kill came mid-write
    caplog.set_level(logging.WARNING, logger="fieldlog")
    assert [r["i"] for r in read_journal(path)] == [0, 1, 2]
    assert "torn last line skipped" in caplog.text
    caplog.clear()
    with Journal(path) as j:  # the restart
        assert j.written == 3
        j.write({"type": "x", "i": 4})
    assert "torn last line (21 bytes" in caplog.text
    assert [r["i"] for r in read_journal(path)] == [0, 1, 2, 4]


def test_a_bad_line_inside_the_file_is_an_error_naming_it(tmp_path):
    path = tmp_path / "j.jsonl"
    path.write_text('{"type":"x"}\nnot json\n{"type":"x"}\n')
    with pytest.raises(ValueError, match=r"j.jsonl:2: not a JSON record"):
        read_journal(path)


def test_records_are_synced_in_batches(tmp_path):
    path = tmp_path / "j.jsonl"
    j = Journal(path, batch_records=5, batch_s=3600.0)
    for i in range(4):
        j.write({"i": i})
    assert j.synced == 0 and path.read_bytes() == b""  # still in the buffer
    j.write({"i": 4})
    assert j.synced == 5 and len(read_journal(path)) == 5
    j.write({"i": 5})
    assert j.sync() == 6 and len(read_journal(path)) == 6
    j.close()
    with pytest.raises(ValueError, match="closed"):
        j.write({"i": 6})
    j0 = Journal(tmp_path / "k.jsonl", batch_records=100, batch_s=0.0)
    j0.write({"i": 0})
    assert j0.synced == 1  # batch_s = 0: every record synced at once
    j0.close()
    with pytest.raises(ValueError, match="batch_records"):
        Journal(tmp_path / "z.jsonl", batch_records=0)


def test_the_flusher_syncs_a_batch_when_the_writer_falls_quiet(tmp_path):
    j = Journal(tmp_path / "q.jsonl", batch_records=1000, batch_s=0.02, flusher=True)
    j.write({"i": 0})  # nothing else comes: the vehicle stopped
    assert j.wait_synced(1, timeout_s=60)
    assert read_journal(tmp_path / "q.jsonl") == [{"i": 0}]
    j.close()
    assert j._flusher is not None and not j._flusher.is_alive()
