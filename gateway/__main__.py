"""``python -m gateway``: the gateway of one unit (one process per unit; several units share one
Zenoh network, each under its own ``weeder/<unit>/`` prefix)."""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import logging
import selectors
import sys

import zenoh

from gateway.config import GatewayConfig, ZenohSettings
from gateway.core import Gateway
from plc.runtime.diagnostics import CheckError
from plc.runtime.engine import quiet_gc, set_timer_slack
from plclink.link import ModbusTarget
from plclink.plcmap import PlcMap, PlcMapError
from unitconfig import ConfigError, load_unit_config
from unitconfig.errors import find_line

logger = logging.getLogger(__name__)


async def _run(config: GatewayConfig, pmap: PlcMap | None = None) -> None:
    with zenoh.open(config.zenoh.to_zenoh()) as session:
        logger.info(
            "zenoh %s listen=%s connect=%s",
            config.zenoh.mode,
            config.zenoh.listen,
            config.zenoh.connect,
        )
        gw = Gateway(config, session, pmap=pmap)
        quiet_gc()  # no full GC pass of tens of ms in the middle of a batch
        set_timer_slack(1_000)  # the loop's waits end within ~1 us, not the kernel's 50 us
        await gw.run()


def _loop() -> asyncio.AbstractEventLoop:
    """An event loop whose timers are exact below a millisecond: the sender paces its writes
    and polls to the PLC's scan (1 ms); epoll rounds every timeout up to whole milliseconds,
    select() does not. The gateway has a handful of file descriptors (Zenoh runs its own
    threads), far below select()'s limit."""
    return asyncio.SelectorEventLoop(selectors.SelectSelector())


def main(config: GatewayConfig, pmap: PlcMap | None = None) -> int:
    """Run the gateway until interrupted. An exception that ends it (a bug in one of its loops,
    never one message or command) propagates: the process exits non-zero and its supervisor
    restarts it (docs/gateway.md)."""
    try:
        with asyncio.Runner(loop_factory=_loop) as runner:
            runner.run(_run(config, pmap))
    except KeyboardInterrupt:
        logger.info("stopped")
    return 0


def plc_map(config: GatewayConfig, where: str = "--st") -> PlcMap:
    """The register map of the PLC program the configuration names; a program that does not
    load is a :class:`ConfigError` naming ``where`` (the unit file's line of ``st_paths``)."""
    try:
        return PlcMap.from_st(config.st_paths())
    except (CheckError, PlcMapError, OSError) as exc:
        raise ConfigError(
            [f"{where}: gateway.st_paths: the PLC program does not load: {exc}"]
        ) from None


def cli(argv: list[str] | None = None) -> int:
    """``python -m gateway``: a configuration error is one message (file, line, key), exit 2."""
    try:
        config, where = _parse(argv)
        pmap = plc_map(config, where)
    except (ConfigError, ValueError) as exc:
        logger.error("configuration error: %s", exc)
        return 2
    return main(config, pmap)


def parse_args(argv: list[str] | None = None) -> GatewayConfig:
    """The configuration of ``python -m gateway ARGV``; raises ConfigError or ValueError."""
    return _parse(argv)[0]


def _parse(argv: list[str] | None) -> tuple[GatewayConfig, str]:
    """The configuration and where its ``st_paths`` came from (``file:line`` or ``--st``)."""
    p = argparse.ArgumentParser(
        prog="python -m gateway",
        description="Zenoh targets -> PLC mailbox (Modbus TCP/RTU); fates and status on Zenoh.",
    )
    p.add_argument(
        "--config", help="unit configuration file (default: the embedded config/unit.toml)"
    )
    p.add_argument("--unit", help="override the unit name (key prefix weeder/<unit>/)")
    p.add_argument("--modbus", help="override the PLC endpoint: HOST:PORT or rtu:DEVICE[@BAUD]")
    p.add_argument("--device-id", type=int, help="override the Modbus device id")
    p.add_argument("--zenoh-listen", action="append", help="override: Zenoh locator to listen on")
    p.add_argument("--zenoh-connect", action="append", help="override: Zenoh locator to connect to")
    p.add_argument("--st", action="append", help="override: PLC program sources (addresses)")
    p.add_argument("-v", "--verbose", action="store_true")
    a = p.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if a.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    unit = load_unit_config(a.config)
    cfg = GatewayConfig.from_unit_config(unit)
    line = find_line(unit._text, ("gateway", "st_paths")) if unit._text else None
    where = f"{unit.source}:{line}" if line else str(unit.source)
    if a.unit:
        cfg = dataclasses.replace(cfg, unit=a.unit)
    if a.modbus:
        dev_id = a.device_id if a.device_id is not None else cfg.modbus.device_id
        target = ModbusTarget.parse(a.modbus, device_id=dev_id, timeout_s=cfg.modbus.timeout_s)
        cfg = dataclasses.replace(cfg, modbus=target)
    elif a.device_id is not None:
        cfg = dataclasses.replace(
            cfg, modbus=dataclasses.replace(cfg.modbus, device_id=a.device_id)
        )
    if a.zenoh_listen is not None or a.zenoh_connect is not None:
        z = cfg.zenoh
        cfg = dataclasses.replace(
            cfg,
            zenoh=ZenohSettings(
                z.mode,
                a.zenoh_listen if a.zenoh_listen is not None else z.listen,
                a.zenoh_connect if a.zenoh_connect is not None else z.connect,
                z.multicast_scouting,
            ),
        )
    if a.st:
        cfg = dataclasses.replace(
            cfg, gateway=cfg.gateway.model_copy(update={"st_paths": list(a.st)})
        )
        where = "--st"
    return cfg, where


if __name__ == "__main__":
    sys.exit(cli())
