"""The ``[tracker]`` table of the unit configuration: tracking, Bayes filter, predictive control.

Validated with ``cfg.section("tracker", TrackerConfig)``. Every key has a default, so a unit file
without the table works; ``docs/tracking.md`` explains each key and what it costs to change it.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class BayesSection(_Strict):
    """``[tracker.bayes]``: the probability model of paper Table 3 and the prior."""

    p_weed_label_given_weed: float = Field(default=0.8, gt=0, lt=1)
    p_weed_label_given_crop: float = Field(default=0.1, gt=0, lt=1)
    prior_weed: float = Field(default=0.5, gt=0, lt=1)
    weed_threshold: float = Field(default=0.5, gt=0, lt=1)
    finalise_timeout_s: float = Field(
        default=1.0, gt=0, description="decide anyway this long after the object left camera 1"
    )


class ControlSection(_Strict):
    """``[tracker.control]``: predictive control (paper Eq. 8)."""

    delay_front_ms: float | None = Field(
        default=None, ge=0, description="fire command to bolt on the ground; None: valve+extend"
    )
    delay_rear_ms: float | None = Field(default=None, ge=0)
    delay_spray_ms: float | None = Field(
        default=None, ge=0, description="fire command to spray on the ground; None: open+travel"
    )
    update_threshold_mm: float = Field(
        default=2.0, gt=0, description="re-publish (UPDATE) when the hit point moves this much"
    )
    freeze_before_fire_ms: float = Field(
        default=20.0, ge=0, description="no UPDATE this close to the fire time"
    )
    min_lead_ms: float = Field(
        default=20.0, ge=0, description="a target whose fire time is nearer than this is late"
    )
    min_speed_mps: float = Field(
        default=0.01, gt=0, description="below this speed nothing is scheduled (standstill)"
    )
    spray_margin_mm: float = Field(
        default=0.0, ge=0, description="extra length sprayed before and after a weed"
    )
    max_spray_ms: float = Field(
        default=250.0,
        gt=0,
        description="longest spray asked for (with tools.spray.max_on_ms): the PLC's SprayMaxMs; "
        "a longer one is INVALID there and the weed is not treated at all",
    )
    rank_switch_mm: float = Field(
        default=3.0,
        ge=0,
        description="hysteresis of the rank choice, made again on every re-plan: move a "
        "published stamp to the other cylinder rank (CANCEL + ADD) when that rank's lane is more "
        "than this nearer the weed",
    )
    yaw_horizon_mm: float | None = Field(
        default=100.0,
        ge=0,
        description="the turn is extrapolated at the tracker's yaw rate while the vehicle travels "
        "this far (mm; at v_x that is yaw_horizon_mm / v_x ms), then the heading is held: "
        "steering reverses within a second or two, and the best horizon measured was ~100 mm of "
        "travel at both 0.2 and 1.0 m/s (docs/tracking.md); None: Eq. 8 holds the yaw rate over "
        "the whole prediction (exact for a constant-rate turn)",
    )
    reach_margin_mm: float = Field(
        default=10.0,
        ge=0,
        description="a cylinder is fired at a weed only when its lane centre is within the bolt "
        "radius + this of the predicted weed position; the only free lane farther off gives the "
        "decision no_tool instead of a shot beside the weed (the scorer's tolerance is 10 mm)",
    )
    crop_margin_mm: float = Field(
        default=4.0,
        ge=0,
        strict=True,
        description="uncertainty of a crop's centre at the tool: a shot whose footprint would "
        "come within [tool_choice] crop_heart_radius_mm + this (+ crop_margin_per_m_mm of the "
        "travel left) of a tracked crop's centre is withheld",
    )
    crop_margin_per_m_mm: float = Field(
        default=50.0,
        ge=0,
        strict=True,
        description="growth of the crop margin with the travel left to the tool (mm of margin "
        "per metre): the prediction's lateral error grows with it, and a target planned far "
        "from the tools is checked again, with less margin, on every re-plan",
    )


class TrackerConfig(_Strict):
    """``[tracker]``: intra-/inter-camera tracking and the object updater."""

    work_scale: float = Field(
        default=0.25, gt=0, le=1, description="image scale of intra-camera motion estimation"
    )
    min_phase_response: float = Field(
        default=0.05, ge=0, le=1, description="below this phase-correlation peak: odometry only"
    )
    visual_sigma_px: float = Field(
        default=0.1, gt=0, description="1-sigma of one visual shift, pixels at work scale"
    )
    odometry_sigma_frac: float = Field(
        default=0.03, gt=0, description="1-sigma relative error of one odometry step"
    )
    sonar_filter_gain: float = Field(
        default=0.02, gt=0, le=1, description="exponential filter gain of the sonar height"
    )
    frame_buffer_s: float = Field(
        default=3.0, gt=0, description="time span kept in the time-stamp-indexed frame buffer"
    )
    merge_distance_mm: float = Field(
        default=8.0, gt=0, description="a new object this close to a known one is the same"
    )
    merge_size_frac: float = Field(
        default=0.25, ge=0, le=2, description="merge radius as a fraction of the plant's extent"
    )
    border_margin_px: int = Field(
        default=2, ge=0, description="a box this close to the image edge is a partial view"
    )
    template_margin_mm: float = Field(
        default=6.0, ge=0, description="ground around the object's box in its template"
    )
    template_min_px: int = Field(default=24, ge=8, le=256)
    template_max_px: int = Field(default=96, ge=8, le=512)
    search_radius_mm: float = Field(
        default=12.0, gt=0, description="inter-camera search window around the prediction"
    )
    min_ncc: float = Field(
        default=0.6, gt=-1, le=1, description="a hand-over match below this is rejected"
    )
    lost_after_mm: float = Field(
        default=150.0, gt=0, description="drop an object this far behind the last tool"
    )
    bayes: BayesSection = BayesSection()
    control: ControlSection = ControlSection()
