"""``python -m clocksync [--config UNIT.toml] [--modbus 127.0.0.1:PORT]``: estimate the PLC clock
and print it. The PLC endpoint, the program sources (``[gateway] st_paths``) and the bound
(``[clocksync] bound_us``) default to the unit file's (the embedded config/unit.toml without
``--config``); a configuration error is one message naming file, line and key, exit code 2."""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json
import logging
import sys
import time
from dataclasses import dataclass

from clocksync.config import ClockSyncSection
from clocksync.estimator import EstimatorConfig
from clocksync.sync import ClockSync, ClockSyncConfig
from plclink.config import modbus_target, program_st_paths
from plclink.link import LinkError, ModbusTarget, PlcLink
from plclink.plcmap import PlcMap
from unitconfig import ConfigError, load_unit_config

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class CliConfig:
    target: ModbusTarget
    st_paths: list[str]
    duration_s: float
    period_s: float
    bound_us: float
    as_json: bool


async def _run(cfg: CliConfig) -> int:
    pmap = PlcMap.from_st(cfg.st_paths)
    link = PlcLink(cfg.target)
    if not await link.connect():
        logger.error("cannot connect to %s", cfg.target.describe())
        return 2
    sync = ClockSync(
        link,
        pmap,
        ClockSyncConfig(period_s=cfg.period_s, estimator=EstimatorConfig(bound_us=cfg.bound_us)),
    )
    t_end = time.monotonic() + cfg.duration_s
    try:
        while time.monotonic() < t_end:
            await sync.step_once()
            await asyncio.sleep(cfg.period_s)
    except LinkError as exc:
        logger.error("%s", exc)
        return 2
    finally:
        await link.close()
    est = sync.estimate()
    out = {
        "valid": est.valid,
        "offset_us": round(
            est.offset_us + est.drift_ppm * 1e-6 * (est.t_ns / 1000 - est.ref_us), 1
        ),
        "drift_ppm": round(est.drift_ppm, 3),
        "uncertainty_us": round(est.uncertainty_us, 1),
        "exchanges": sync.exchanges,
        "used": est.used,
        "steps": est.steps,
        "reason": est.reason,
    }
    if cfg.as_json:
        sys.stdout.write(json.dumps(out) + "\n")
    else:
        sys.stdout.write(
            f"offset {out['offset_us']} us  drift {out['drift_ppm']} ppm  "
            f"uncertainty {out['uncertainty_us']} us  "
            f"{'GOOD' if est.valid else 'NOT GOOD ENOUGH TO FIRE: ' + est.reason}  "
            f"({sync.exchanges} exchanges, {est.used} kept)\n"
        )
    return 0 if est.valid else 1


def main(cfg: CliConfig) -> int:
    return asyncio.run(_run(cfg))


def parse_args(argv: list[str] | None = None) -> CliConfig:
    p = argparse.ArgumentParser(
        prog="python -m clocksync",
        description="Estimate the PLC clock (offset = PLC - PC monotonic, drift, uncertainty).",
    )
    p.add_argument(
        "--config", help="unit configuration file (default: the embedded config/unit.toml)"
    )
    p.add_argument(
        "--modbus", help="HOST:PORT (TCP) or rtu:DEVICE[@BAUD] (default: the unit file's)"
    )
    p.add_argument("--device-id", type=int, default=None, help="default: the unit file's")
    p.add_argument(
        "--st",
        action="append",
        help="PLC program sources (default: the unit file's [gateway] st_paths)",
    )
    p.add_argument("--duration", type=float, default=3.0, help="seconds of exchanges (default 3)")
    p.add_argument("--period-ms", type=float, default=10.0, help="ms between exchanges")
    p.add_argument(
        "--bound-us",
        type=float,
        default=None,
        help="'good enough' bound, us (default: [clocksync] bound_us, 1000)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("-v", "--verbose", action="store_true")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if a.verbose else logging.WARNING)
    unit = load_unit_config(a.config)
    unit_target = modbus_target(unit)
    st_paths = program_st_paths(unit)
    bound_us = unit.section("clocksync", ClockSyncSection).bound_us
    device_id = a.device_id if a.device_id is not None else unit_target.device_id
    if a.modbus:
        target = ModbusTarget.parse(a.modbus, device_id=device_id)
    else:
        target = dataclasses.replace(unit_target, device_id=device_id)
    return CliConfig(
        target=target,
        st_paths=a.st or st_paths,
        duration_s=a.duration,
        period_s=a.period_ms / 1000.0,
        bound_us=a.bound_us if a.bound_us is not None else bound_us,
        as_json=a.json,
    )


def cli(argv: list[str] | None = None) -> int:
    try:
        cfg = parse_args(argv)
    except (ConfigError, ValueError) as exc:
        logger.error("configuration error: %s", exc)
        return 2
    return main(cfg)


if __name__ == "__main__":
    sys.exit(cli())
