"""Configuration of one gateway process: the ``[gateway]`` and ``[clocksync]`` tables of the unit
file (validated with ``UnitConfig.section``) plus the unit's endpoints."""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from typing import Annotated, Any

import zenoh
from pydantic import ConfigDict, Field

from clocksync.config import ClockSyncSection
from plclink.config import PlcProgramKeys, modbus_target, resolve_st_paths
from plclink.link import ModbusTarget

logger = logging.getLogger(__name__)


class GatewaySection(PlcProgramKeys):
    """``[gateway]`` of the unit file (every key optional): ``st_paths`` (the PLC program, read
    by the PLC link's :class:`~plclink.config.PlcProgramKeys`) and the gateway's own keys."""

    model_config = ConfigDict(extra="forbid")

    heartbeat_period_ms: float = Field(default=50.0, gt=0, le=100)
    status_period_ms: float = Field(default=100.0, gt=0)
    batch_max: int = Field(default=12, ge=1, le=12)
    result_timeout_ms: float = Field(default=50.0, gt=0)
    pipeline: bool = Field(
        default=True,
        description="FC23: each batch's write carries the read of the previous batch's result "
        "(at most 11 records a batch); false: FC16 write, then FC3 polls",
    )
    scan_period_ms: float | None = Field(
        default=None,
        gt=0,
        description="the PLC task's interval that runs the mailbox; default: the fastest TASK "
        "of the PLC program's CONFIGURATION (1 ms in plc/st_src). The sender writes at most one "
        "batch per scan and polls for results only when a scan can have applied them",
    )
    pace_writes: bool = Field(
        default=True,
        description="with pipeline: write a batch only once the PLC has consumed the previous "
        "one (one scan period after its write was answered), never over it; false: write as "
        "soon as targets wait, a batch the PLC had not yet consumed is overwritten and its "
        "records go again",
    )
    fire_margin_ms: float = Field(default=2.0, ge=0, description="closer than this = expired")
    backoff_min_ms: float = Field(default=20.0, gt=0)
    backoff_max_ms: float = Field(default=2000.0, gt=0)
    lanes: int = Field(default=9, ge=1, le=255)
    lead_time_us: list[Annotated[int, Field(ge=0, le=2**31 - 1)]] | None = Field(
        default=None,
        min_length=3,
        max_length=3,
        description="LeadTimeUs per list (a DINT; the PLC clamps to [0, MaxLeadTimeUs])",
    )
    forget_after_s: float = Field(default=1.0, gt=0, description="keep a fired target this long")
    journal: str = Field(
        default="",
        description="file of the targets taken and not finished (gateway/journal.py): a gateway "
        "killed and restarted takes them back from it; empty: none (a killed gateway's targets "
        "are lost)",
    )


@dataclass(frozen=True)
class ZenohSettings:
    mode: str = "peer"
    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    multicast_scouting: bool = False

    def to_zenoh(self) -> zenoh.Config:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("listen/endpoints", json.dumps(self.listen))
        conf.insert_json5("connect/endpoints", json.dumps(self.connect))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        return conf


@dataclass(frozen=True)
class GatewayConfig:
    unit: str
    modbus: ModbusTarget
    zenoh: ZenohSettings = field(default_factory=ZenohSettings)
    gateway: GatewaySection = field(default_factory=GatewaySection)
    clocksync: ClockSyncSection = field(default_factory=ClockSyncSection)
    # PLC actuator timing from the unit's tools: CylExtendMs (front, rear), CylRetractMs (front,
    # rear), NozzleMinOffMs; written at connect and after a PLC restart. None: left as they are.
    actuator_timing_ms: dict[str, list[int]] | None = None

    def st_paths(self) -> list[str]:
        return resolve_st_paths(self.gateway.st_paths)

    @classmethod
    def from_unit_config(cls, cfg: Any) -> GatewayConfig:
        """From a ``unitconfig.UnitConfig`` (endpoints, ``[gateway]``, ``[clocksync]``)."""
        zn = cfg.endpoints.zenoh
        return cls(
            unit=cfg.unit.name,
            modbus=modbus_target(cfg),
            zenoh=ZenohSettings(zn.mode, list(zn.listen), list(zn.connect), zn.multicast_scouting),
            gateway=cfg.section("gateway", GatewaySection),
            clocksync=cfg.section("clocksync", ClockSyncSection),
            actuator_timing_ms=actuator_timing_ms(cfg.tools),
        )


def actuator_timing_ms(tools: Any) -> dict[str, list[int]]:
    """The PLC's actuator timing words from the unit's ``[tools.*]``: a cylinder's valve is on
    for the bolt's stroke plus its dwell on the ground (``extend_ms + dwell_ms``; the PLC's own
    default, the bare 40 ms stroke, would retract the bolt the instant it touched), then waits
    ``retract_ms``; a nozzle rests ``min_off_ms`` between shots. Rounded up to whole ms."""
    ranks = (tools.front_stamp, tools.rear_stamp)
    return {
        "CylExtendMs": [math.ceil(r.extend_ms + r.dwell_ms) for r in ranks],
        "CylRetractMs": [math.ceil(r.retract_ms) for r in ranks],
        "NozzleMinOffMs": [math.ceil(tools.spray.min_off_ms)],
    }
