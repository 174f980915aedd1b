"""Typed model of the unit configuration file (``config/unit.toml``).

Every part of the system reads one file that describes the weeding unit. This module holds the
core sections (unit, cameras, odometry, tools, tool choice, delays, endpoints). A part with tunables
of its own validates its own table through :meth:`UnitConfig.section` with its own pydantic model,
so the file stays one file while each part owns its schema.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

M = TypeVar("M", bound=BaseModel)


def validate_strict(model: type[M], raw: Any) -> M:
    """Validate a parsed TOML table with ``model`` in pydantic's strict mode, as JSON: a
    boolean is not a number (``x_mm = true`` is refused, not 1.0 mm), a number not a boolean, a
    string not a number, a float not an integer (``lanes = 9.0``); an integer is still a float
    (``x_mm = 5``), an array a tuple, a string an enum member. Raises pydantic's
    ValidationError (the callers turn it into a ConfigError with file, line and key)."""
    return model.model_validate_json(json.dumps(raw, default=str), strict=True)


class _Strict(BaseModel):
    """Base of every section: unknown keys are errors (a typo must not pass silently); no NaN
    or infinity (TOML has ``nan`` and ``inf``)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class UnitSection(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_-]+$", description="Zenoh key prefix weeder/<name>/")
    width_mm: float = Field(gt=0)
    lanes: int = Field(ge=1, le=32)


class CameraConfig(_Strict):
    id: int = Field(ge=1)
    role: Literal["detection", "tracking"]
    channels: Literal["rgbn", "rgb"]
    x_mm: float
    y_mm: float
    height_mm: float = Field(gt=0)
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    width_px: int = Field(gt=0)
    height_px: int = Field(gt=0)
    fx_px: float = Field(gt=0)
    fy_px: float = Field(gt=0)
    cx_px: float
    cy_px: float
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    frame_rate_hz: float = Field(gt=0, le=500)
    exposure_us: float = Field(gt=0)
    sonar_offset_mm: float = 0.0

    @property
    def mm_per_px(self) -> float:
        """Ground sampling distance at the nominal height, mm per pixel."""
        return self.height_mm / self.fx_px


class OdometryConfig(_Strict):
    wheel_noise_frac: float = Field(ge=0, le=0.5)
    slip_frac: float = Field(ge=-0.5, le=0.5)
    sonar_noise_mm: float = Field(ge=0)


class _Rank(_Strict):
    x_mm: float
    y0_mm: float
    pitch_mm: float = Field(gt=0)

    def lane_y_mm(self, lane: int) -> float:
        """Lateral position (vehicle y, mm) of a lane of this rank; lane 0 is the leftmost."""
        return self.y0_mm - lane * self.pitch_mm

    def nearest_lane(self, y_mm: float, lanes: int) -> int:
        """The lane of this rank whose centre is nearest to ``y_mm``, clamped to ``[0, lanes)``."""
        lane = round((self.y0_mm - y_mm) / self.pitch_mm)
        return min(max(lane, 0), lanes - 1)


class StampRankConfig(_Rank):
    valve_latency_ms: float = Field(ge=0)
    extend_ms: float = Field(gt=0)
    retract_ms: float = Field(gt=0)
    # the bolt stays on the ground this long after its stroke: the cylinder valve is held on
    # for extend_ms + dwell_ms (the gateway writes it to the PLC's CylExtendMs)
    dwell_ms: float = Field(default=10.0, ge=0)
    bolt_diameter_mm: float = Field(gt=0)
    stroke_mm: float = Field(gt=0)
    working_height_mm: float = Field(ge=0)
    max_speed_mps: float = Field(gt=0)


class SprayRankConfig(_Rank):
    open_latency_ms: float = Field(ge=0)
    close_latency_ms: float = Field(ge=0)
    spot_diameter_mm: float = Field(gt=0)
    spray_travel_ms: float = Field(ge=0)
    min_off_ms: float = Field(ge=0)
    default_duration_ms: float = Field(gt=0)
    max_on_ms: float = Field(gt=0)

    @model_validator(mode="after")
    def _duration_within_max(self) -> SprayRankConfig:
        if self.default_duration_ms > self.max_on_ms:
            raise ValueError(
                f"default_duration_ms ({self.default_duration_ms}) exceeds max_on_ms ({self.max_on_ms})"
            )
        return self


class ToolsConfig(_Strict):
    front_stamp: StampRankConfig
    rear_stamp: StampRankConfig
    spray: SprayRankConfig


class ToolChoiceConfig(_Strict):
    spray_min_area_mm2: float = Field(ge=0)
    # a shot damages a crop when its footprint (bolt disk, spray streak) comes within this of the
    # crop's centre (stem/heart); the controller and the scorer apply the same rule
    crop_heart_radius_mm: float = Field(default=10.0, ge=0, strict=True)


class ConstantDelay(_Strict):
    kind: Literal["constant"]
    value_s: float = Field(ge=0)


class UniformDelay(_Strict):
    kind: Literal["uniform"]
    low_s: float = Field(ge=0)
    high_s: float = Field(ge=0)

    @model_validator(mode="after")
    def _ordered(self) -> UniformDelay:
        if self.high_s < self.low_s:
            raise ValueError(f"high_s ({self.high_s}) is below low_s ({self.low_s})")
        return self


class LognormalDelay(_Strict):
    kind: Literal["lognormal"]
    median_s: float = Field(gt=0)
    sigma: float = Field(ge=0, le=3)


DelayModel = ConstantDelay | UniformDelay | LognormalDelay


class DelaysConfig(_Strict):
    classification: DelayModel = Field(discriminator="kind")
    stall_probability: float = Field(ge=0, le=1)
    stall_s: float = Field(ge=0)
    processing_s: float = Field(ge=0)


class ZenohEndpoint(_Strict):
    mode: Literal["peer", "client", "router"]
    listen: list[str] = []
    connect: list[str] = []
    multicast_scouting: bool = False

    @field_validator("listen", "connect")
    @classmethod
    def _locators(cls, value: list[str]) -> list[str]:
        for loc in value:
            if "/" not in loc:
                raise ValueError(f"{loc!r} is not a Zenoh locator such as 'tcp/127.0.0.1:7447'")
        return value

    def zenoh_config_json5(self) -> dict[str, Any]:
        """The settings as the keys of a zenoh.Config (insert them with ``insert_json5``)."""
        return {
            "mode": self.mode,
            "listen/endpoints": self.listen,
            "connect/endpoints": self.connect,
            "scouting/multicast/enabled": self.multicast_scouting,
        }


class ModbusEndpoint(_Strict):
    kind: Literal["tcp", "rtu"]
    host: str = "127.0.0.1"
    port: int = Field(default=5020, ge=1, le=65535)
    device: str = "/dev/ttyUSB0"
    baudrate: int = Field(default=115200, gt=0)
    device_id: int = Field(default=1, ge=0, le=247)
    timeout_s: float = Field(default=0.2, gt=0)


class EndpointsConfig(_Strict):
    zenoh: ZenohEndpoint
    modbus: ModbusEndpoint


class UnitConfig(BaseModel):
    """The whole unit. Extra top-level tables belong to the parts and are read with ``section``."""

    model_config = ConfigDict(extra="allow", frozen=True)

    schema_version: Literal[1]
    unit: UnitSection
    cameras: list[CameraConfig]
    odometry: OdometryConfig
    tools: ToolsConfig
    tool_choice: ToolChoiceConfig
    delays: DelaysConfig
    endpoints: EndpointsConfig

    _source: Path | None = PrivateAttr(default=None)
    _text: str = PrivateAttr(default="")

    @field_validator("cameras")
    @classmethod
    def _camera_ids(cls, cams: list[CameraConfig]) -> list[CameraConfig]:
        if not cams:
            raise ValueError("at least one camera is needed")
        ids = [c.id for c in cams]
        if len(set(ids)) != len(ids):
            raise ValueError(f"camera ids must be unique, got {ids}")
        if sum(1 for c in cams if c.role == "detection") != 1:
            raise ValueError("exactly one camera must have role = 'detection'")
        return cams

    @property
    def source(self) -> Path | None:
        """The file this configuration was loaded from (None when built in code)."""
        return self._source

    def camera(self, camera_id: int) -> CameraConfig:
        for cam in self.cameras:
            if cam.id == camera_id:
                return cam
        raise KeyError(f"no camera with id {camera_id}; known: {[c.id for c in self.cameras]}")

    @property
    def detection_camera(self) -> CameraConfig:
        return next(c for c in self.cameras if c.role == "detection")

    def section(self, name: str, model: type[M]) -> M:
        """Validate the top-level table ``name`` with a part's own model.

        A missing table gives the model's defaults (an error when it has required keys). Types
        are strict (:func:`validate_strict`: no boolean for a number). Errors are
        :class:`~unitconfig.errors.ConfigError` naming the file, the line, the key and what was
        expected.
        """
        from unitconfig.errors import validation_error  # local: errors imports nothing of ours

        raw = (self.model_extra or {}).get(name, {})
        try:
            return validate_strict(model, raw)
        except Exception as exc:  # pydantic.ValidationError, re-raised with file and key
            raise validation_error(exc, self._source, self._text, prefix=(name,)) from None
