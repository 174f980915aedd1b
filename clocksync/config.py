"""``[clocksync]`` of the unit file: the clock sync's own section, read by the gateway and by
``python -m clocksync``."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from clocksync.estimator import EstimatorConfig
from clocksync.sync import ClockSyncConfig


class ClockSyncSection(BaseModel):
    """``[clocksync]`` of the unit file (every key optional)."""

    model_config = ConfigDict(extra="forbid")

    period_ms: float = Field(default=100.0, gt=0)
    fast_period_ms: float = Field(default=5.0, gt=0)
    bound_us: float = Field(default=1000.0, gt=0)
    window_s: float = Field(default=20.0, gt=0)
    max_age_s: float = Field(default=1.0, gt=0)
    step_us: float = Field(default=2000.0, gt=0)
    subtract_scan_time: bool = True

    def to_config(self) -> ClockSyncConfig:
        return ClockSyncConfig(
            period_s=self.period_ms / 1000.0,
            fast_period_s=self.fast_period_ms / 1000.0,
            subtract_scan_time=self.subtract_scan_time,
            estimator=EstimatorConfig(
                window_s=self.window_s,
                bound_us=self.bound_us,
                max_age_s=self.max_age_s,
                step_us=self.step_us,
            ),
        )
