"""What the PLC link needs of the unit file, for every process that talks to the PLC (the gateway,
``python -m clocksync``): the Modbus endpoint (``[endpoints.modbus]``) and the PLC program's
sources (``st_paths`` of ``[gateway]``), which the register addresses are read from."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from plc.sources import softplc_program
from plclink.link import ModbusTarget

REPO_ROOT = Path(__file__).resolve().parents[1]


class PlcProgramKeys(BaseModel):
    """The key of ``[gateway]`` that names the PLC program; the gateway's section
    (``gateway.config.GatewaySection``) extends it with its own keys and refuses unknown ones.
    Read alone (``python -m clocksync``) the other keys of the table are not looked at."""

    model_config = ConfigDict(extra="ignore")

    st_paths: list[str] = Field(
        default_factory=lambda: [str(p) for p in softplc_program()],
        description="PLC program sources the register addresses are read from (repo-relative ok)",
    )

    def resolved_st_paths(self) -> list[str]:
        """``st_paths`` with a relative path taken from the repository root."""
        return resolve_st_paths(self.st_paths)


def resolve_st_paths(paths: list[str]) -> list[str]:
    """Each path as is when absolute, else relative to the repository root."""
    out = []
    for p in paths:
        path = Path(p)
        out.append(str(path if path.is_absolute() else REPO_ROOT / path))
    return out


def modbus_target(cfg: Any) -> ModbusTarget:
    """The PLC's Modbus endpoint of a ``unitconfig.UnitConfig`` (``[endpoints.modbus]``)."""
    mb = cfg.endpoints.modbus
    return ModbusTarget(
        kind=mb.kind,
        host=mb.host,
        port=mb.port,
        device=mb.device,
        baudrate=mb.baudrate,
        device_id=mb.device_id,
        timeout_s=getattr(mb, "timeout_s", 0.2),
    )


def program_st_paths(cfg: Any) -> list[str]:
    """The PLC program's sources of a ``unitconfig.UnitConfig`` (``[gateway] st_paths``,
    resolved); a wrong type is a ``ConfigError`` naming the file, line and key."""
    return cfg.section("gateway", PlcProgramKeys).resolved_st_paths()
