"""``python -m hmi`` run as a process, as a technician starts it."""

from __future__ import annotations

import http.cookiejar
import json
import signal
import subprocess
import sys
import time
import tomllib
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from hmi.accounts import Role, verify_password
from testkit.fake_gateway import FakeGateway
from testkit.hmi_rig import TEST_ST_DIR, WAIT_S
from testkit.ports import free_port

REPO = Path(__file__).resolve().parents[2]
PASSWORD = "first-run-password"


def _hmi(*argv: str, stdin: str = "") -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hmi", *argv],
        cwd=REPO,
        input=stdin,
        capture_output=True,
        text=True,
        timeout=WAIT_S,
    )


def _client() -> urllib.request.OpenerDirector:
    return urllib.request.build_opener(
        urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar())
    )


def _login(opener: urllib.request.OpenerDirector, port: int, name: str, password: str) -> int:
    base = f"http://127.0.0.1:{port}"
    req = urllib.request.Request(
        f"{base}/api/login",
        data=json.dumps({"account": name, "password": password}).encode(),
        headers={"Content-Type": "application/json", "Origin": base},
    )
    try:
        with opener.open(req, timeout=5) as resp:
            return resp.status
    except urllib.error.HTTPError as exc:
        return exc.code
    except (urllib.error.URLError, ConnectionError):
        return 0


def _state(opener: urllib.request.OpenerDirector, port: int) -> dict | None:
    try:
        with opener.open(f"http://127.0.0.1:{port}/api/state", timeout=2) as resp:
            return json.loads(resp.read())
    except (urllib.error.URLError, ConnectionError):
        return None


@pytest.mark.process
def test_first_run_creates_the_admin_and_the_accounts_commands(tmp_path: Path) -> None:
    accounts = tmp_path / "accounts.toml"
    proc = _hmi(
        "adduser",
        "--accounts",
        str(accounts),
        "--role",
        "admin",
        "ada",
        "--password-stdin",
        stdin=PASSWORD + "\n",
    )
    assert proc.returncode == 0, proc.stderr
    assert accounts.stat().st_mode & 0o077 == 0  # readable by the HMI's user only
    entry = tomllib.loads(accounts.read_text())["accounts"]["ada"]
    assert entry["role"] == "admin"
    assert PASSWORD not in accounts.read_text()
    assert entry["password"].startswith("scrypt$32768$8$1$")
    assert verify_password(PASSWORD, entry["password"])
    assert not verify_password(PASSWORD + "x", entry["password"])

    proc = _hmi(
        "adduser",
        "--accounts",
        str(accounts),
        "--role",
        "viewer",
        "vera",
        "--password-stdin",
        stdin="short\n",
    )
    assert proc.returncode == 2 and "password: expected 10..1024 characters" in proc.stderr
    proc = _hmi(
        "adduser", "--accounts", str(accounts), "ada", "--password-stdin", stdin=PASSWORD + "\n"
    )
    assert proc.returncode == 2 and "account 'ada' exists" in proc.stderr
    proc = _hmi(
        "adduser",
        "--accounts",
        str(accounts),
        "--role",
        "technician",
        "ana",
        "--password-stdin",
        stdin="another-password\n",
    )
    assert proc.returncode == 0, proc.stderr
    proc = _hmi("users", "--accounts", str(accounts))
    assert proc.stdout.splitlines() == ["ada\tadmin", "ana\ttechnician"]
    # the last admin stays
    proc = _hmi("deluser", "--accounts", str(accounts), "ada")
    assert proc.returncode == 2 and "last admin" in proc.stderr
    proc = _hmi(
        "passwd",
        "--accounts",
        str(accounts),
        "--role",
        "viewer",
        "ada",
        "--password-stdin",
        stdin=PASSWORD + "\n",
    )
    assert proc.returncode == 2 and "last admin" in proc.stderr
    proc = _hmi("deluser", "--accounts", str(accounts), "ana")
    assert proc.returncode == 0
    assert list(tomllib.loads(accounts.read_text())["accounts"]) == ["ada"]
    assert Role.parse("Technician") is Role.TECHNICIAN


@pytest.mark.process
def test_the_server_does_not_start_without_accounts(tmp_path: Path) -> None:
    proc = _hmi("--listen", f"127.0.0.1:{free_port()}")
    assert proc.returncode == 2
    assert "no accounts file" in proc.stderr and "python -m hmi adduser" in proc.stderr
    assert "Traceback" not in proc.stderr
    bad = tmp_path / "accounts.toml"
    bad.write_text('[accounts.ada]\nrole = "root"\npassword = "x"\n')
    proc = _hmi("--listen", f"127.0.0.1:{free_port()}", "--accounts", str(bad))
    assert proc.returncode == 2
    assert f"{bad}: accounts.ada:" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.process
def test_the_process_serves_the_gateway_state_and_stops_on_sigterm(tmp_path: Path) -> None:
    port = free_port()
    accounts = tmp_path / "accounts.toml"
    proc = _hmi(
        "adduser",
        "--accounts",
        str(accounts),
        "--role",
        "viewer",
        "vera",
        "--password-stdin",
        stdin=PASSWORD + "\n",
    )
    assert proc.returncode == 0, proc.stderr
    audit = tmp_path / "audit.jsonl"
    with FakeGateway("unit1") as gw:
        gw.start_publishing(0.05)
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "hmi",
                "--unit",
                "unit1",
                "--listen",
                f"127.0.0.1:{port}",
                "--zenoh-connect",
                gw.endpoint,
                "--st-dir",
                str(TEST_ST_DIR),
                "--request-log",
                str(tmp_path / "req.jsonl"),
                "--accounts",
                str(accounts),
                "--audit-log",
                str(audit),
            ],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            deadline = time.monotonic() + WAIT_S
            opener = _client()
            while time.monotonic() < deadline and proc.poll() is None:
                if _login(opener, port, "vera", PASSWORD + "x") == 401:
                    break
                time.sleep(0.05)  # polling a process we cannot be notified by
            assert _state(opener, port) is None  # no session: 401
            assert _login(opener, port, "vera", PASSWORD) == 200
            state = None
            while time.monotonic() < deadline and proc.poll() is None:
                state = _state(opener, port)
                if state and state["gateway"]["state"] == "live":
                    break
                time.sleep(0.05)  # polling a process we cannot be notified by
            assert state is not None and state["gateway"]["state"] == "live", state
            assert state["status"]["mode"]["name"] == "MANUAL"
        finally:
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 0, err
    assert f"HMI of unit unit1 on http://127.0.0.1:{port}/" in err
    assert "HMI of unit unit1 stopped" in err
    entries = [json.loads(x) for x in audit.read_text().splitlines()]
    logins = [e for e in entries if e["action"] == "POST /api/login"]
    assert [(e["result"], e["account"], e["status"]) for e in logins] == [
        ("failed", None, 401),
        ("ok", "vera", 200),
    ]
    assert {"t_utc", "account", "client", "action", "result"} <= set(entries[0])
    assert any(e["action"] == "GET /api/state" and e["status"] == 401 for e in entries)


@pytest.mark.process
def test_a_bad_unit_file_is_named_and_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "unit.toml"
    bad.write_text("schema_version = 1\n[unit]\nname = 'x'\n")
    proc = subprocess.run(
        [sys.executable, "-m", "hmi", "--config", str(bad)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=WAIT_S,
    )
    assert proc.returncode == 2
    assert str(bad) in proc.stderr
    proc = subprocess.run(
        [sys.executable, "-m", "hmi", "--listen", "localhost"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=WAIT_S,
    )
    assert proc.returncode == 2
    assert "--listen 'localhost': expected HOST:PORT" in proc.stderr
