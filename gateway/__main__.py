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
from gateway.link import ModbusTarget
from plc.runtime.engine import quiet_gc, set_timer_slack

logger = logging.getLogger(__name__)


async def _run(config: GatewayConfig) -> None:
    with zenoh.open(config.zenoh.to_zenoh()) as session:
        logger.info(
            "zenoh %s listen=%s connect=%s",
            config.zenoh.mode,
            config.zenoh.listen,
            config.zenoh.connect,
        )
        gw = Gateway(config, session)
        quiet_gc()  # no full GC pass of tens of ms in the middle of a batch
        set_timer_slack(1_000)  # the loop's waits end within ~1 us, not the kernel's 50 us
        await gw.run()


def _loop() -> asyncio.AbstractEventLoop:
    """An event loop whose timers are exact below a millisecond: the sender paces its writes
    and polls to the PLC's scan (1 ms); epoll rounds every timeout up to whole milliseconds,
    select() does not. The gateway has a handful of file descriptors (Zenoh runs its own
    threads), far below select()'s limit."""
    return asyncio.SelectorEventLoop(selectors.SelectSelector())


def main(config: GatewayConfig) -> int:
    try:
        with asyncio.Runner(loop_factory=_loop) as runner:
            runner.run(_run(config))
    except KeyboardInterrupt:
        logger.info("stopped")
    return 0


def parse_args(argv: list[str] | None = None) -> GatewayConfig:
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
    from unitconfig import load_unit_config

    cfg = GatewayConfig.from_unit_config(load_unit_config(a.config))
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
    return cfg


if __name__ == "__main__":
    sys.exit(main(parse_args()))
