"""Strict configuration types (no bool for a number, no number for a bool, no NaN), and every
entry point prints a configuration error as one message naming file, line and key, exit code 2,
never a traceback. The entry points run as processes; each fails before starting anything."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import BaseModel, ConfigDict, Field

from testkit.ports import free_ports
from unitconfig import DEFAULT_CONFIG_PATH, ConfigError, load_unit_config, parse_unit_config

REPO = DEFAULT_CONFIG_PATH.parents[1]
DEFAULT_TEXT = DEFAULT_CONFIG_PATH.read_text()


def _line_of(text: str, needle: str) -> int:
    return next(i + 1 for i, line in enumerate(text.splitlines()) if needle in line)


def _bad(old: str, new: str) -> str:
    assert DEFAULT_TEXT.count(old) >= 1, old
    return DEFAULT_TEXT.replace(old, new, 1)


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("x_mm = -1150.0", "x_mm = true", "tools.spray.x_mm"),  # was 1.0 mm
        ("width_mm = 400.0", "width_mm = false", "unit.width_mm"),
        ("lanes = 9", "lanes = true", "unit.lanes"),
        ("lanes = 9", "lanes = 9.0", "unit.lanes"),  # a float is not an integer
        ("lanes = 9", 'lanes = "9"', "unit.lanes"),
        ("x_mm = -1150.0", "x_mm = nan", "tools.spray.x_mm"),
        ("x_mm = -1150.0", "x_mm = inf", "tools.spray.x_mm"),
    ],
)
def test_wrong_types_are_refused_with_file_line_and_key(old: str, new: str, key: str) -> None:
    text = _bad(old, new)
    with pytest.raises(ConfigError) as err:
        parse_unit_config(text, Path("unit.toml"))
    (problem,) = err.value.problems
    assert problem.startswith(f"unit.toml:{_line_of(text, new)}: {key}: "), problem


def test_a_number_is_not_a_bool_and_an_integer_is_a_float() -> None:
    text = _bad("multicast_scouting = false", "multicast_scouting = 0")
    with pytest.raises(ConfigError, match=r"unit.toml:\d+: endpoints.zenoh.multicast_scouting"):
        parse_unit_config(text, Path("unit.toml"))
    cfg = parse_unit_config(_bad("x_mm = -1150.0", "x_mm = -1150"), Path("unit.toml"))
    assert cfg.tools.spray.x_mm == -1150.0 and isinstance(cfg.tools.spray.x_mm, float)
    assert cfg.model_dump() == load_unit_config().model_dump()  # same under the strict rules


class _Part(BaseModel):
    model_config = ConfigDict(extra="forbid")

    rate_hz: float = Field(default=10.0, gt=0)
    enabled: bool = True
    window: tuple[float, float] = (0.0, 1.0)


def test_part_sections_are_strict_too() -> None:
    ok = parse_unit_config(DEFAULT_TEXT + "\n[mypart]\nwindow = [1, 2.5]\n", Path("u.toml"))
    assert ok.section("mypart", _Part).window == (1.0, 2.5)  # an array is a tuple
    for bad, key in (("rate_hz = true", "rate_hz"), ("enabled = 1", "enabled")):
        text = DEFAULT_TEXT + f"\n[mypart]\n{bad}\n"
        cfg = parse_unit_config(text, Path("u.toml"))
        with pytest.raises(ConfigError) as err:
            cfg.section("mypart", _Part)
        assert str(err.value).startswith(f"u.toml:{_line_of(text, bad)}: mypart.{key}: ")


def test_gateway_sections_refuse_a_bool() -> None:
    from gateway.config import GatewayConfig

    text = DEFAULT_TEXT + "\n[gateway]\nheartbeat_period_ms = true\n"
    with pytest.raises(ConfigError, match=r"u.toml:\d+: gateway.heartbeat_period_ms"):
        GatewayConfig.from_unit_config(parse_unit_config(text, Path("u.toml")))
    text = DEFAULT_TEXT + "\n[gateway]\nlead_time_us = [1, 2, 1e400]\n"
    with pytest.raises(ConfigError, match="gateway.lead_time_us"):
        GatewayConfig.from_unit_config(parse_unit_config(text, Path("u.toml")))


# ------------------------------------------------------------------ entry points, as processes
BOOL_FOR_NUMBER = ("x_mm = -1150.0", "x_mm = true", "tools.spray.x_mm")

CASES = [
    ("gateway", BOOL_FOR_NUMBER),
    ("gateway", ("", "\n[gateway]\nheartbeat_period_ms = true\n", "gateway.heartbeat_period_ms")),
    ("gateway", ("", '\n[gateway]\nst_paths = ["no/such/dir"]\n', "gateway.st_paths")),
    ("clocksync", BOOL_FOR_NUMBER),
    ("clocksync", ("", "\n[clocksync]\nbound_us = false\n", "clocksync.bound_us")),
    ("hmi", BOOL_FOR_NUMBER),
    ("hmi", ("", "\n[hmi]\nstale_after_s = true\n", "hmi.stale_after_s")),
    ("demo", BOOL_FOR_NUMBER),
    ("vision.sidecar", BOOL_FOR_NUMBER),
    ("vision.sidecar", ("", "\n[tracker.bayes]\nprior_weed = true\n", "tracker.bayes.prior_weed")),
]


@pytest.mark.process
@pytest.mark.parametrize(("module", "change"), CASES, ids=[f"{m}-{c[2]}" for m, c in CASES])
def test_entry_points_print_one_message_with_file_line_and_key(
    tmp_path: Path, module: str, change: tuple[str, str, str]
) -> None:
    old, new, key = change
    if old:
        text = _bad(old, new)
    elif new.startswith("\n[tracker.bayes]"):  # the table exists: change a key in it
        text = _bad("prior_weed = 0.5", "prior_weed = true")
        new = "prior_weed = true"
    else:
        text = DEFAULT_TEXT + new
    # should a process not refuse the file, it must not take a shared port or folder
    zenoh_port, modbus_port, hmi_port = free_ports(3)
    text = text.replace('"tcp/127.0.0.1:7447"', f'"tcp/127.0.0.1:{zenoh_port}"')
    text = text.replace("port = 5020", f"port = {modbus_port}")
    extra = {"hmi": ["--listen", f"127.0.0.1:{hmi_port}"], "demo": ["--out", str(tmp_path)]}
    path = tmp_path / "unit.toml"
    path.write_text(text)
    needle = new.strip().splitlines()[-1]
    line = _line_of(text, needle)
    proc = subprocess.run(
        [sys.executable, "-m", module, "--config", str(path), *extra.get(module, [])],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    assert "Traceback" not in out, out
    assert f"{path}:{line}: {key}: " in out, out
