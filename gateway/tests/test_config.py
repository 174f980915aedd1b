"""The gateway's configuration from the unit file: endpoints, the optional [gateway] and
[clocksync] tables, and errors that name the file, the line and the key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from gateway.__main__ import parse_args
from gateway.config import GatewayConfig
from unitconfig import DEFAULT_CONFIG_PATH, ConfigError, load_unit_config


def unit_file(tmp_path: Path, extra: str) -> Path:
    p = tmp_path / "unit.toml"
    p.write_text(Path(DEFAULT_CONFIG_PATH).read_text() + "\n" + extra)
    return p


def test_defaults_from_the_embedded_unit() -> None:
    cfg = GatewayConfig.from_unit_config(load_unit_config())
    assert cfg.unit == load_unit_config().unit.name
    assert cfg.modbus.kind == "tcp" and cfg.gateway.batch_max == 12
    assert cfg.clocksync.bound_us == 1000 and cfg.zenoh.multicast_scouting is False
    assert all(Path(p).exists() for p in cfg.st_paths())


def test_actuator_timing_from_the_tools() -> None:
    """The cylinders' valve stays on for the stroke plus the dwell on the ground (the PLC's own
    40 ms default is the bare stroke); retract and nozzle rest as the unit file says."""
    unit = load_unit_config()
    t = GatewayConfig.from_unit_config(unit).actuator_timing_ms
    fs, rs = unit.tools.front_stamp, unit.tools.rear_stamp
    assert t == {
        "CylExtendMs": [
            math.ceil(fs.extend_ms + fs.dwell_ms),
            math.ceil(rs.extend_ms + rs.dwell_ms),
        ],
        "CylRetractMs": [math.ceil(fs.retract_ms), math.ceil(rs.retract_ms)],
        "NozzleMinOffMs": [math.ceil(unit.tools.spray.min_off_ms)],
    }
    assert t["CylExtendMs"] == [50, 50]  # 40 ms stroke + 10 ms dwell in config/unit.toml


def test_sections_read(tmp_path: Path) -> None:
    path = unit_file(
        tmp_path,
        "[gateway]\nbatch_max = 6\nlead_time_us = [100, 200, 300]\n\n[clocksync]\nbound_us = 400\n",
    )
    cfg = GatewayConfig.from_unit_config(load_unit_config(path))
    assert cfg.gateway.batch_max == 6 and cfg.gateway.lead_time_us == [100, 200, 300]
    assert cfg.clocksync.to_config().estimator.bound_us == 400


@pytest.mark.parametrize(
    ("extra", "key"),
    [
        ("[gateway]\nbatch_max = 13\n", "gateway.batch_max"),
        ("[gateway]\nheartbeat_period_ms = 500\n", "gateway.heartbeat_period_ms"),
        ("[gateway]\nbatchmax = 3\n", "gateway.batchmax"),
        ("[clocksync]\nbound_us = -1\n", "clocksync.bound_us"),
    ],
)
def test_bad_keys_named(tmp_path: Path, extra: str, key: str) -> None:
    path = unit_file(tmp_path, extra)
    with pytest.raises(ConfigError) as err:
        GatewayConfig.from_unit_config(load_unit_config(path))
    assert key in str(err.value) and str(path) in str(err.value)


def test_command_line_overrides() -> None:
    cfg = parse_args(
        ["--unit", "left", "--modbus", "rtu:/dev/ttyS9@57600", "--device-id", "7",
         "--zenoh-connect", "tcp/127.0.0.1:7999"]
    )  # fmt: skip
    assert cfg.unit == "left"
    assert (cfg.modbus.kind, cfg.modbus.device, cfg.modbus.baudrate, cfg.modbus.device_id) == (
        "rtu", "/dev/ttyS9", 57600, 7
    )  # fmt: skip
    assert cfg.zenoh.connect == ["tcp/127.0.0.1:7999"]
    with pytest.raises(ValueError, match="HOST:PORT"):
        parse_args(["--modbus", "nonsense"])
