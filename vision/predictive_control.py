"""Predictive control (paper section 4.5, Eq. 8): which tool, which lane, and when to fire.

For every weed the tracker knows its ground position in the vehicle frame (x forward, y left, mm)
at a time ``t_ns`` of the PC monotonic clock, and the vehicle's motion: velocity over the ground
``v = (v_x, v_y)`` in the vehicle frame and yaw rate ``omega`` (counter-clockwise, turning left,
positive). Eq. 8 moves the object with that 6-DOF motion until it is under the tool; on the
near-planar ground that is the rigid-body motion of the ground in the vehicle frame,

    dp/dt = -v - omega x p = (-v_x + omega y, -v_y - omega x),

whose solution under a constant ``v`` and ``omega`` (a constant-rate turn) is a rotation about the
instantaneous centre ``c = (-v_y, v_x) / omega``, in closed form (``ground_point_after``). The hit
time is the time ``x(t) = x_tool`` (a few Newton steps from the planar guess; exact for a
constant-rate turn), and the lane comes from ``y(t_hit)``. With ``omega = 0`` this reduces to

    t_hit = t0 + (x_obj(t0) - x_tool) / v_x,   y_hit = y_obj(t0) - v_y (t_hit - t0).

The yaw term matters: the tools sit a metre behind camera 1, and a yaw rate of 25-50 mrad/s moves
a ground point there sideways by 25-50 mm/s in the vehicle frame.

The fire command must leave ``t_delay`` earlier (the measured constant delay from the fire
command to the actuation on the ground: valve latency and bolt travel, or valve opening and spray
travel). Varying speed and heading are handled by re-planning on every tracker update from the
latest pose and motion: when the predicted hit point moves by more than ``update_threshold_mm`` an
UPDATE is published; when an object is dropped its target is CANCELled.

Tool choice (paper section 3): weeds with an area of at least ``spray_min_area_mm2`` are sprayed,
smaller ones stamped by the cylinder rank whose lane is nearer the weed (the rear rank is offset
by half a pitch), or by the other rank when that cylinder is busy at that time, but only when
that rank's lane centre is within its bolt radius + ``reach_margin_mm`` of the weed ("no tool
free" otherwise: no shot beside the weed). The rank is chosen again on every re-plan while there
is lead time for it (a switch is CANCEL + ADD), so that the choice follows the best current
estimate, not the first one: with the ``rank_switch_mm`` hysteresis while the weed is farther
than :data:`HYSTERESIS_BEYOND_MM` from the front rank, outright nearer the tools (the lateral
prediction error grows with the travel left). A published stamp stays on its rank while its
re-plan's lane is within the reach + :data:`HOLD_MARGIN_MM`.

Occupancy is the PLC's rule (``F_OccupancyUs``, ``F_ListConflict``), so that the PLC never
answers BUSY: a cylinder is busy from a fire time for ceil(extend + dwell) + ceil(retract) ms, a
nozzle for the spray time as sent + ceil(min_off) ms, plus :data:`OCCUPANCY_GUARD_MS`; a target
cancelled less than :data:`CANCEL_SETTLE_MS` ago still holds its lane. A spray that would overlap
another of its nozzle is cut to fit (its weed's centre keeps half the default spray on both
sides), else a cylinder takes the weed.

The yaw rate is extrapolated while the vehicle travels ``yaw_horizon_mm`` (then the heading is
held): the steering wobble is a function of the distance driven, not of time.

Crop protection: a shot damages a crop when its footprint (the bolt's disk dragged over the ground
while it is down, or the spray spot's streak) comes within ``[tool_choice] crop_heart_radius_mm``
of the crop's centre (its stem/heart); the scorer (``sim/scoring.py``) applies the same rule. The
controller withholds a shot whose footprint would come within ``crop_heart_radius_mm +
[tracker.control] crop_margin_mm`` (tracking uncertainty) of a tracked crop's centre. A published
target whose re-plan finds no usable tool (a crop came near its own tool, both cylinders busy,
its lane beyond the hold margin, ...) is CANCELled, never left to fire on a stale plan; but a
re-plan that differs from it by less than an UPDATE would keeps it, and a re-plan whose fire
time has come nearer than ``min_lead_ms`` moves it to now + ``min_lead_ms`` when that still lands
within reach of the weed (crop-checked again).

``t_fire_ns`` of a target is the time the PLC should switch the valve, on the PC clock. The PLC's
own ``LeadTimeUs`` must then be 0; a unit that lets the PLC compensate the actuator instead sets
the ``[tracker.control]`` delays to 0 (see ``docs/tracking.md``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from gateway.messages import Action, TargetList, TargetMessage
from vision.tracker.config import ControlSection

logger = logging.getLogger(__name__)

_NS_PER_MS = 1_000_000
_NEWTON_TOL_MM = 1e-7
_NEWTON_STEPS = 30
_FOOTPRINT_STEP_MM = 1.0  # sampling of a footprint's streak on the ground
_BUSY = "both cylinder ranks busy at that time"
_OUT_OF_REACH = "no tool free"
_NOZZLE_BUSY = "the nozzle is busy"
#: Two shots on one actuator must leave this much more than the PLC's occupancy between them: the
#: PLC starts a shot at the first scan after its fire time and counts the actuator busy from then,
#: and fire times cross the clock conversion in whole microseconds.
OCCUPANCY_GUARD_MS = 3.0
#: The rank hysteresis (``[tracker.control] rank_switch_mm``) holds only while the weed is farther
#: than this from the front rank (mm of travel): the lateral prediction error grows with the travel
#: left (RMS ~3 mm at 50-100 mm, ~7 mm at 100-200 mm, ~15 mm at 200-400 mm, 1 m/s), so near the
#: tools the nearer lane of the latest estimate wins outright.
HYSTERESIS_BEYOND_MM = 200.0
#: A cancelled target still occupies its lane for new targets this long (ms): the PLC may not
#: have applied its CANCEL yet (the gateway sends it after its ADD's batch is answered), and an
#: ADD on that lane overtaking it is refused BUSY (a stamp flapping front-rear-front within one
#: step of three camera frames lost its weed so).
CANCEL_SETTLE_MS = 10.0
#: Gateway fates that refuse a message (the PLC kept what it had: nothing for an ADD, the
#: previous version for an UPDATE); :meth:`PredictiveController.on_fate`.
REFUSED_FATES = frozenset({"busy", "late", "full", "invalid", "not_auto", "expired"})
#: A published stamp stays on its rank while the lane of its re-plan is within the reach
#: (bolt radius + ``reach_margin_mm``) plus this: the re-plan's own prediction error is of this
#: order, and cancelling a marginal target at the last re-plan lost weeds that it would have hit.
HOLD_MARGIN_MM = 5.0

#: The kinds of :class:`ControlDecision`.
DECISION_KINDS = (
    "planned",
    "withheld_crop",
    "no_tool",
    "late",
    "standstill",
    "cancelled_no_tool",
    "cancelled_crop",
)


@dataclass(frozen=True)
class WeedState:
    """What the tracker knows of one weed at ``t_ns``.

    Attributes
    ----------
    object_id : int
        The tracker's id of the object (not the target id).
    t_ns : int
        PC monotonic time of this state.
    x_mm, y_mm : float
        Ground position of the centre in the vehicle frame at ``t_ns``.
    area_mm2 : float
        Plant area on the ground.
    length_mm : float
        Extent along x (driving direction). Defaults to 0 (a point).
    p_weed : float
        Posterior probability of weed. Defaults to 1.
    """

    object_id: int
    t_ns: int
    x_mm: float
    y_mm: float
    area_mm2: float
    length_mm: float = 0.0
    p_weed: float = 1.0


@dataclass(frozen=True)
class CropZone:
    """A tracked crop, in the vehicle frame at the same time as the weeds it is checked against.

    Attributes
    ----------
    x_mm, y_mm : float
        The crop's centre (its stem/heart as the tracker knows it), mm. Protection is about this
        point: no shot's footprint may come within ``crop_heart_radius_mm + crop_margin_mm`` of it.
    radius_mm : float
        Half the larger extent of its leaves, mm (for information; not used by the protection).
        Defaults to 0.
    """

    x_mm: float
    y_mm: float
    radius_mm: float = 0.0


@dataclass(frozen=True)
class Velocity:
    """The vehicle's motion over the ground, in the vehicle frame.

    Attributes
    ----------
    vx_mps, vy_mps : float
        Velocity of the vehicle origin over the ground, forward and to the left, m/s (= mm/ms).
    yaw_rate_rad_s : float
        Yaw rate, rad/s, counter-clockwise seen from above (turning left) positive. Defaults to 0.
    """

    vx_mps: float
    vy_mps: float = 0.0
    yaw_rate_rad_s: float = 0.0


@dataclass(frozen=True)
class ControlDecision:
    """The latest decision of the controller about one object.

    Attributes
    ----------
    kind : str
        One of :data:`DECISION_KINDS`: ``"planned"`` (a target is published), ``"withheld_crop"``
        (every tool's footprint would come near a crop's centre), ``"no_tool"`` (both cylinders
        busy, the only free cylinder's lane farther than its bolt radius + ``reach_margin_mm``
        from the weed: "no tool free", or the weed never reaches the tools), ``"late"`` (the
        fire time is nearer than ``min_lead_ms``), ``"standstill"``, ``"cancelled_no_tool"`` and ``"cancelled_crop"``
        (a published target was cancelled because its re-plan found no usable tool, or a crop).
    t_ns : int
        PC monotonic time of the decision.
    target_id : int or None
        The target planned or cancelled. Defaults to None.
    crop_distance_mm : float or None
        Distance from the weed to the nearest crop centre, mm, when a crop was the reason.
        Defaults to None.
    detail : str
        A human-readable reason. Defaults to "".
    """

    kind: str
    t_ns: int
    target_id: int | None = None
    crop_distance_mm: float | None = None
    detail: str = ""

    def __post_init__(self) -> None:
        if self.kind not in DECISION_KINDS:
            raise ValueError(f"kind = {self.kind!r}: expected one of {DECISION_KINDS}")


def _turn(x_mm: float, y_mm: float, v: Velocity, dt_ms: float) -> tuple[float, float]:
    """Closed form of ``dp/dt = -v - omega x p`` over ``dt_ms`` (constant v and omega)."""
    th = v.yaw_rate_rad_s * dt_ms / 1000.0
    c, s = math.cos(th), math.sin(th)
    if abs(th) < 1e-4:  # series of sin(th)/th and (1 - cos(th))/th
        sinc = 1.0 - th * th / 6.0
        cosc = th / 2.0 - th**3 / 24.0
    else:
        sinc, cosc = s / th, (1.0 - c) / th
    vx, vy = v.vx_mps, v.vy_mps
    return (
        c * x_mm + s * y_mm - dt_ms * (sinc * vx + cosc * vy),
        -s * x_mm + c * y_mm + dt_ms * (cosc * vx - sinc * vy),
    )


def _check_horizon(yaw_rate_horizon_ms: float | None) -> None:
    if yaw_rate_horizon_ms is not None and not yaw_rate_horizon_ms >= 0:
        raise ValueError(f"yaw_rate_horizon_ms = {yaw_rate_horizon_ms!r}: expected None or >= 0")


def ground_point_after(
    x_mm: float,
    y_mm: float,
    v: Velocity,
    dt_ms: float,
    yaw_rate_horizon_ms: float | None = None,
) -> tuple[float, float]:
    """Where a ground point at ``(x_mm, y_mm)`` of the vehicle frame is ``dt_ms`` later.

    Rigid-body motion of the ground in the vehicle frame under a constant velocity and yaw rate,
    ``dp/dt = -v - omega x p``, solved in closed form (exact for a constant-rate turn; the planar
    ``p - v dt`` when the yaw rate is 0). ``dt_ms`` may be negative (where the point was).

    Parameters
    ----------
    x_mm, y_mm : float
        The point's position now, mm.
    v : Velocity
        The vehicle's motion (m/s = mm/ms, rad/s).
    dt_ms : float
        Time ahead, ms.
    yaw_rate_horizon_ms : float or None
        None: the yaw rate holds throughout. A number: the turn lasts this long (ms), then the
        vehicle keeps its heading (same v, no yaw rate). Defaults to None.

    Returns
    -------
    tuple of float
        ``(x_mm, y_mm)`` then.
    """
    _check_horizon(yaw_rate_horizon_ms)
    h = yaw_rate_horizon_ms
    if h is not None and dt_ms > h and v.yaw_rate_rad_s != 0.0:
        x1, y1 = _turn(x_mm, y_mm, v, h)
        return _turn(x1, y1, Velocity(v.vx_mps, v.vy_mps), dt_ms - h)
    return _turn(x_mm, y_mm, v, dt_ms)


def time_to_tool_ms(
    x_mm: float,
    y_mm: float,
    v: Velocity,
    x_tool_mm: float,
    yaw_rate_horizon_ms: float | None = None,
) -> float | None:
    """Time until a ground point at ``(x_mm, y_mm)`` is at ``x = x_tool_mm`` (paper Eq. 8).

    Newton steps on the closed-form motion of :func:`ground_point_after` from the planar guess
    ``(x_mm - x_tool_mm) / v_x`` (which it returns exactly when the yaw rate is 0).

    Parameters
    ----------
    x_mm, y_mm : float
        The point now, vehicle frame, mm.
    v : Velocity
        The vehicle's motion; ``v.vx_mps`` must be > 0.
    x_tool_mm : float
        The tool's x, mm.
    yaw_rate_horizon_ms : float or None
        As for :func:`ground_point_after`. Defaults to None (the turn holds throughout).

    Returns
    -------
    float or None
        Milliseconds (negative: the point has passed the tool), or None when the point does not
        reach the tool's x (a turn so sharp that the ground there does not move backwards).
    """
    if not v.vx_mps > 0:
        raise ValueError(f"v.vx_mps = {v.vx_mps!r}: expected > 0 (the vehicle moves forward)")
    _check_horizon(yaw_rate_horizon_ms)
    t = (x_mm - x_tool_mm) / v.vx_mps
    if v.yaw_rate_rad_s == 0.0:
        return t
    t_turn = _newton_to_x(x_mm, y_mm, v, x_tool_mm, t)
    h = yaw_rate_horizon_ms
    if h is None or (t_turn is not None and t_turn <= h):
        return t_turn
    x1, _ = _turn(x_mm, y_mm, v, h)
    if x1 > x_tool_mm:  # not there when the turn ends: straight on from there
        return h + (x1 - x_tool_mm) / v.vx_mps
    return t_turn


def _newton_to_x(x_mm: float, y_mm: float, v: Velocity, x_tool_mm: float, t: float) -> float | None:
    """Root of ``x(t) = x_tool_mm`` on the constant-rate turn from the guess ``t`` (ms), or
    None when the ground there does not move backwards."""
    w = v.yaw_rate_rad_s / 1000.0  # rad/ms
    for _ in range(_NEWTON_STEPS):
        xt, yt = _turn(x_mm, y_mm, v, t)
        f = xt - x_tool_mm
        if abs(f) < _NEWTON_TOL_MM:
            return t
        slope = -v.vx_mps + w * yt  # dx/dt of the ground point
        if slope >= 0.0:
            return None
        t -= f / slope
    xt, _ = _turn(x_mm, y_mm, v, t)
    return t if abs(xt - x_tool_mm) < 1e-3 else None


@dataclass
class _Planned:
    target_id: int
    object_id: int
    list: TargetList
    lane: int
    t_fire_ns: int
    busy_until_ns: int
    duration_ms: int
    x_hit_mm: float
    y_mm: float
    size_mm2: float
    p_weed: float
    t_hit_ns: int = 0
    last_published: TargetMessage | None = None


@dataclass
class _Rank:
    name: TargetList
    x_mm: float
    delay_ns: int
    rank: Any  # unitconfig _Rank: lane_y_mm / nearest_lane
    busy_ns: int  # how long one shot keeps the actuator busy
    radius_mm: float  # footprint radius: bolt or spray spot
    contact_ms: float = 0.0  # how long a bolt stays on the ground (its streak)


@dataclass
class _Option:
    """One way to treat a weed: a plan on one rank, and what stands against it."""

    plan: _Planned
    rank: _Rank
    offset_mm: float  # lane centre to the weed, at the tool
    crop_clearance_mm: float  # nearest crop centre to the footprint's edge (inf: none near)
    safe: bool
    busy: bool = False
    reaches: bool = True  # the lane centre is within bolt radius + reach margin of the weed


@dataclass
class ControlCounters:
    added: int = 0
    updated: int = 0
    cancelled: int = 0
    late: int = 0
    busy: int = 0
    protected: int = 0  # weeds left untreated because every tool would touch a crop's heart
    sprays_stamped: int = 0  # large weeds stamped because the spray would reach a crop
    sprays_shortened: int = 0  # long weeds given the default spray: the long one would reach a crop
    standstill: int = 0
    rank_switches: int = 0  # stamps moved to the other cylinder rank (CANCEL + ADD)
    out_of_reach: int = 0  # weeds whose only free cylinder lane could not reach them
    by_list: dict[str, int] = field(default_factory=dict)


def _segment_distance(
    px: float, py: float, a: tuple[float, float], b: tuple[float, float]
) -> float:
    """Distance from the point ``(px, py)`` to the segment ``a``-``b``, mm."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    den = dx * dx + dy * dy
    t = 0.0 if den <= 0.0 else min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / den))
    return math.hypot(ax + t * dx - px, ay + t * dy - py)


class PredictiveController:
    """Plans, re-plans and cancels targets; returns the messages to publish.

    Parameters
    ----------
    unit_config : unitconfig.UnitConfig
        Tools (positions, lanes, latencies), tool choice (spray threshold, crop heart radius) and
        the unit name.
    control : ControlSection
        The ``[tracker.control]`` tunables. Defaults to ``ControlSection()``.
    first_target_id : int
        Id of the first target; ids then increase by one and are never reused. Defaults to 1.
    """

    def __init__(
        self,
        unit_config: Any,
        control: ControlSection | None = None,
        first_target_id: int = 1,
    ) -> None:
        if first_target_id < 1:
            raise ValueError(f"first_target_id = {first_target_id!r}: expected >= 1")
        self.control = control if control is not None else ControlSection()
        if not isinstance(self.control, ControlSection):
            raise ValueError(f"control = {control!r}: expected a ControlSection")
        tools = unit_config.tools
        self.unit = unit_config.unit.name
        self.lanes = unit_config.unit.lanes
        self.spray_min_area_mm2 = unit_config.tool_choice.spray_min_area_mm2
        c = self.control
        #: a footprint this close to a crop's centre withholds the shot at the tool (mm); farther
        #: from the tool the keep-out grows by ``crop_margin_per_m_mm`` (:meth:`_keepout_mm`)
        self.crop_keepout_mm = unit_config.tool_choice.crop_heart_radius_mm + c.crop_margin_mm
        self._margin_per_mm = c.crop_margin_per_m_mm / 1000.0
        fs, rs, sp = tools.front_stamp, tools.rear_stamp, tools.spray

        def stamp_rank(name: TargetList, rank: Any, override: float | None) -> _Rank:
            delay = override if override is not None else rank.valve_latency_ms + rank.extend_ms
            # the PLC's occupancy of a cylinder from its fire time: valve on for CylExtendMs =
            # ceil(extend + dwell), then CylRetractMs = ceil(retract) (gateway.config)
            busy = math.ceil(rank.extend_ms + rank.dwell_ms) + math.ceil(rank.retract_ms)
            return _Rank(
                name,
                rank.x_mm,
                round(delay * _NS_PER_MS),
                rank,
                round(busy * _NS_PER_MS),
                rank.bolt_diameter_mm / 2.0,
                rank.dwell_ms,
            )

        self.front = stamp_rank(TargetList.FRONT_STAMP, fs, c.delay_front_ms)
        self.rear = stamp_rank(TargetList.REAR_STAMP, rs, c.delay_rear_ms)
        spray_delay = (
            c.delay_spray_ms
            if c.delay_spray_ms is not None
            else sp.open_latency_ms + sp.spray_travel_ms
        )
        self.spray = _Rank(
            TargetList.SPRAY, sp.x_mm, round(spray_delay * _NS_PER_MS), sp, 0,
            sp.spot_diameter_mm / 2.0,
        )  # fmt: skip
        self._spray_cfg = sp
        self._guard_ns = round(OCCUPANCY_GUARD_MS * _NS_PER_MS)
        self._settle_ns = round(CANCEL_SETTLE_MS * _NS_PER_MS)
        # cancelled plans, with the span of time in which they still count
        self._settling: list[tuple[_Planned, int, int]] = []
        # per target id: the versions sent (message seq -> plan) and the one the PLC holds
        self._versions: dict[int, dict[int, _Planned]] = {}
        self._held: dict[int, _Planned] = {}
        self._now_ns = 0  # now of the plan() being made
        self._vx_mps = 0.0  # and its forward speed
        self._next_id = first_target_id
        self._seq = 0
        self._planned: dict[int, _Planned] = {}  # object id -> plan
        self._done: set[int] = set()  # objects whose target has fired: never planned again
        self._counted: set[tuple[str, int]] = set()
        self._decisions: dict[int, ControlDecision] = {}
        self.counters = ControlCounters()

    # ------------------------------------------------------------------ geometry of Eq. 8
    @staticmethod
    def time_to_reach_ns(x_mm: float, x_tool_mm: float, vx_mps: float) -> float:
        """Time until a ground point at ``x_mm`` (vehicle frame) reaches ``x_tool_mm`` with no
        yaw (the planar case of Eq. 8), ns."""
        # m/s == mm/ms; ns = mm / (mm/ms) * 1e6
        return (x_mm - x_tool_mm) / vx_mps * _NS_PER_MS

    def _horizon_ms(self, v: Velocity) -> float | None:
        """How long the turn is extrapolated: ``[tracker.control] yaw_horizon_mm`` of travel at
        ``v.vx_mps``, ms (None: throughout)."""
        h_mm = self.control.yaw_horizon_mm
        if h_mm is None:
            return None
        return h_mm / v.vx_mps if v.vx_mps > 0 else 0.0

    def _hit(self, w: WeedState, v: Velocity, x_tool_mm: float) -> tuple[int, float] | None:
        """(time the object is under ``x_tool_mm``, its lateral position then), or None when it
        never gets there."""
        h = self._horizon_ms(v)
        dt_ms = time_to_tool_ms(w.x_mm, w.y_mm, v, x_tool_mm, h)
        if dt_ms is None:
            return None
        _, y_then = ground_point_after(w.x_mm, w.y_mm, v, dt_ms, h)
        return w.t_ns + round(dt_ms * _NS_PER_MS), y_then

    def _busy(self, rank: _Rank, lane: int, start_ns: int, end_ns: int, obj: int) -> bool:
        """True when a shot occupying ``[start_ns, end_ns)`` of ``rank``'s ``lane`` would overlap
        another object's pending target there (the PLC's BUSY rule, F_ListConflict, plus
        :data:`OCCUPANCY_GUARD_MS`)."""
        return self._conflict(rank, lane, start_ns, end_ns, obj) is not None

    def _conflict(
        self, rank: _Rank, lane: int, start_ns: int, end_ns: int, obj: int
    ) -> _Planned | None:
        """The other object's pending target on ``rank``'s ``lane`` that a shot occupying
        ``[start_ns, end_ns)`` would overlap (None: the lane is free)."""
        g = self._guard_ns
        for p in self._planned.values():
            if p.object_id == obj or p.list != rank.name or p.lane != lane:
                continue
            if start_ns < p.busy_until_ns + g and p.t_fire_ns < end_ns + g:
                return p
        # a target cancelled a moment ago may still be pending in the PLC (the gateway holds a
        # CANCEL until its ADD's batch is answered, and a later ADD can overtake it): its lane
        # is busy for it, the object's own included, until the CANCEL has settled
        for p, from_ns, until_ns in self._settling:
            now = self._now_ns
            if not from_ns <= now < until_ns or p.list != rank.name or p.lane != lane:
                continue
            if start_ns < p.busy_until_ns + g and p.t_fire_ns < end_ns + g:
                return p
        return None

    def _reaches(self, o: _Option) -> bool:
        return o.offset_mm <= o.rank.radius_mm + self.control.reach_margin_mm

    def _plan_stamp(self, rank: _Rank, w: WeedState, v: Velocity) -> _Planned | None:
        hit = self._hit(w, v, rank.x_mm)
        if hit is None:
            return None
        t_hit, y = hit
        lane = rank.rank.nearest_lane(y, self.lanes)
        t_fire = t_hit - rank.delay_ns
        return _Planned(0, w.object_id, rank.name, lane, t_fire, t_fire + rank.busy_ns, 0,
                        rank.x_mm, y, w.area_mm2, w.p_weed, t_hit)  # fmt: skip

    def _plan_spray(self, w: WeedState, v: Velocity, short: bool = False) -> _Planned | None:
        """The spray of ``w``: over the weed's length, centred on it; ``short``: the default
        spray only, centred on the weed's centre (beside a crop the long streak would reach)."""
        sp = self._spray_cfg
        hit = self._hit(w, v, self.spray.x_mm)
        if hit is None:
            return None
        t_hit, y = hit
        lane = sp.nearest_lane(y, self.lanes)
        # Spray over the weed's length (minus what the spot covers), centred on the weed.
        extra_mm = max(0.0, w.length_mm + 2 * self.control.spray_margin_mm - sp.spot_diameter_mm)
        longest_ms = min(sp.max_on_ms, self.control.max_spray_ms)
        duration_ms = min(longest_ms, sp.default_duration_ms + extra_mm / v.vx_mps)
        if short:
            duration_ms = min(duration_ms, sp.default_duration_ms)
        t_fire = t_hit - self.spray.delay_ns - round(duration_ms * _NS_PER_MS / 2)
        return self._spray_window(
            _Planned(
                0,
                w.object_id,
                TargetList.SPRAY,
                lane,
                t_fire,
                0,
                math.ceil(duration_ms),
                self.spray.x_mm,
                y,
                w.area_mm2,
                w.p_weed,
                t_hit,
            )  # fmt: skip
        )

    def _spray_window(self, p: _Planned) -> _Planned:
        """``p`` with the PLC's occupancy of its nozzle: from the fire time, the spray time as
        sent (whole ms) and then NozzleMinOffMs = ceil(min_off_ms)."""
        occ_ms = p.duration_ms + math.ceil(self._spray_cfg.min_off_ms)
        p.busy_until_ns = p.t_fire_ns + occ_ms * _NS_PER_MS
        return p

    def _fit_spray(self, p: _Planned) -> tuple[_Planned | None, _Planned | None]:
        """A spray that overlaps another pending spray of its nozzle is cut to end before that
        one starts, or to start after it has finished (and rested ``min_off_ms``), as long as the
        weed's centre still passes under the spot with half the default spray to spare on both
        sides. Returns ``(plan, None)`` when it fits (``p`` itself when the nozzle is free), or
        ``(None, the target in the way)``."""
        obj = p.object_id
        other = self._conflict(self.spray, p.lane, p.t_fire_ns, p.busy_until_ns, obj)
        if other is None:
            return p, None
        sp = self._spray_cfg
        g = self._guard_ns
        rest_ns = math.ceil(sp.min_off_ms) * _NS_PER_MS
        half_ns = round(sp.default_duration_ms * _NS_PER_MS / 2)
        # the valve time at which the spray reaches the weed's centre
        centre_ns = p.t_hit_ns - self.spray.delay_ns
        end_ns = p.t_fire_ns + p.duration_ms * _NS_PER_MS
        cuts = []
        # start after the other one (its spray, its rest, the guard)
        start = other.busy_until_ns + g
        if start <= centre_ns - half_ns:
            cuts.append((start, max(end_ns, centre_ns + half_ns)))
        # end before the other one starts (own rest and guard before its fire time)
        stop = other.t_fire_ns - rest_ns - 2 * g
        if stop >= centre_ns + half_ns:
            cuts.append((min(p.t_fire_ns, centre_ns - half_ns), stop))
        for a, b in cuts:
            dur_ms = math.floor((b - a) / _NS_PER_MS)
            if dur_ms < 1:
                continue
            q = self._spray_window(
                _Planned(
                    0,
                    obj,
                    p.list,
                    p.lane,
                    a,
                    0,
                    dur_ms,
                    p.x_hit_mm,
                    p.y_mm,
                    p.size_mm2,
                    p.p_weed,
                    p.t_hit_ns,
                )  # fmt: skip
            )
            if self._conflict(self.spray, q.lane, q.t_fire_ns, q.busy_until_ns, obj) is None:
                return q, None
        return None, other

    def _contact_ms(self, p: _Planned, rank: _Rank) -> tuple[float, float]:
        """When the footprint is on the ground, ms relative to the hit time: a bolt from its
        contact for ``dwell_ms``; a spray from half its duration before the hit to half after
        (plus the closing latency beyond the opening latency)."""
        if rank.name == TargetList.SPRAY:
            sp = self._spray_cfg
            half = p.duration_ms / 2.0
            return -half, half + max(0.0, sp.close_latency_ms - sp.open_latency_ms)
        return 0.0, rank.contact_ms

    def _keepout_mm(self, p: _Planned, w: WeedState, v: Velocity) -> float:
        """How near a crop's centre ``p``'s footprint may come (mm): the crop's heart radius, the
        margin at the tool, and ``crop_margin_per_m_mm`` per metre of the travel left from the
        weed's state to the hit (the lateral prediction error grows with it: RMS ~2 mm within
        50 mm of the tool, ~8 mm at 150-200 mm, ~15 mm at 300 mm; docs/tracking.md). The last
        re-plan, ``freeze_before_fire_ms`` + the tool's delay before the hit, decides."""
        travel_mm = max(0.0, (p.t_hit_ns - w.t_ns) / _NS_PER_MS) * math.hypot(v.vx_mps, v.vy_mps)
        return self.crop_keepout_mm + self._margin_per_mm * travel_mm

    def _crop_clearance(
        self,
        p: _Planned,
        rank: _Rank,
        w: WeedState,
        v: Velocity,
        crops: Sequence[CropZone],
        keepout_mm: float,
    ) -> float:
        """Distance from the nearest crop centre to the edge of ``p``'s footprint on the ground
        (mm; inf with no crop near). The footprint is the tool's disk swept over the ground while
        it is down: in the vehicle frame at the hit time, the ground points that pass under the
        tool's centre ``(x_tool, lane y)`` during the contact, with the same motion as the weed."""
        if not crops:
            return math.inf
        tool = (rank.x_mm, rank.rank.lane_y_mm(p.lane))
        t0, t1 = self._contact_ms(p, rank)
        speed = math.hypot(v.vx_mps, v.vy_mps)
        w_ms = abs(v.yaw_rate_rad_s) / 1000.0
        sweep = max(abs(t0), abs(t1)) * (speed + w_ms * (math.hypot(*tool) + 200.0))
        # every footprint point is within this of the weed (rigid ground: frame-invariant)
        reach = abs(tool[1] - p.y_mm) + sweep + rank.radius_mm
        near = [
            c for c in crops
            if math.hypot(c.x_mm - w.x_mm, c.y_mm - w.y_mm) < reach + keepout_mm + 1.0
        ]  # fmt: skip
        if not near:
            return math.inf
        n = max(2, math.ceil(speed * (t1 - t0) / _FOOTPRINT_STEP_MM) + 1)
        path = [
            ground_point_after(tool[0], tool[1], v, -(t0 + (t1 - t0) * k / (n - 1)))
            for k in range(n)
        ]
        dt_ms = (p.t_hit_ns - w.t_ns) / _NS_PER_MS
        best = math.inf
        for c in near:
            cx, cy = ground_point_after(c.x_mm, c.y_mm, v, dt_ms, self._horizon_ms(v))
            d = min(_segment_distance(cx, cy, a, b) for a, b in zip(path, path[1:], strict=False))
            best = min(best, d - rank.radius_mm)
        return best

    def _option(
        self,
        rank: _Rank,
        p: _Planned | None,
        w: WeedState,
        v: Velocity,
        crops: Sequence[CropZone],
    ) -> _Option | None:
        if p is None:
            return None
        keepout = self._keepout_mm(p, w, v)
        clearance = self._crop_clearance(p, rank, w, v, crops, keepout)
        offset = abs(rank.rank.lane_y_mm(p.lane) - p.y_mm)
        return _Option(p, rank, offset, clearance, clearance > keepout)

    def _stamp_options(self, w: WeedState, v: Velocity, crops: Sequence[CropZone]) -> list[_Option]:
        """Both cylinder ranks' options, the one whose lane is nearer the weed first (the front
        rank on a tie); each marked crop-safe or not and busy or not."""
        opts = []
        for rank in (self.front, self.rear):
            o = self._option(rank, self._plan_stamp(rank, w, v), w, v, crops)
            if o is not None:
                p = o.plan
                o.busy = self._busy(rank, p.lane, p.t_fire_ns, p.busy_until_ns, w.object_id)
                o.reaches = self._reaches(o)
                opts.append(o)
        return sorted(opts, key=lambda o: o.offset_mm)

    @staticmethod
    def _crop_distance(w: WeedState, crops: Sequence[CropZone]) -> float | None:
        if not crops:
            return None
        return min(math.hypot(w.x_mm - c.x_mm, w.y_mm - c.y_mm) for c in crops)

    def _choose(
        self,
        w: WeedState,
        v: Velocity,
        previous: _Planned | None,
        crops: Sequence[CropZone],
        now_ns: int,
    ) -> tuple[_Option | None, str, str]:
        """The option to publish, or None with the reason: ``(option, kind, detail)`` where kind
        is ``"planned"``, ``"withheld_crop"`` or ``"no_tool"``."""
        lead_ns = self.control.min_lead_ms * _NS_PER_MS

        def in_time(o: _Option) -> bool:  # a new target (ADD) must leave the lead time
            return (
                previous is None
                or o.rank.name == previous.list
                or (o.plan.t_fire_ns - now_ns >= lead_ns)
            )

        spray_first = (
            previous.list == TargetList.SPRAY
            if previous is not None
            else w.area_mm2 >= self.spray_min_area_mm2
        )
        spray_near_crop = False
        nozzle_busy = ""
        if spray_first:
            o = self._option(self.spray, self._plan_spray(w, v), w, v, crops)
            if o is None:
                return None, "no_tool", "the weed does not reach the nozzles"
            if not o.safe and o.plan.duration_ms > self._spray_cfg.default_duration_ms:
                # the streak over a long weed would reach a crop: the default spray on its centre
                short = self._option(self.spray, self._plan_spray(w, v, short=True), w, v, crops)
                if short is not None and short.safe:
                    o = short
                    self._count("sprays_shortened", w.object_id)
            if o.safe:
                # the PLC refuses (BUSY) a spray overlapping another of its nozzle: cut it to fit
                fitted, other = self._fit_spray(o.plan)
                if fitted is not None:
                    o.plan = fitted
                    return o, "planned", ""
                assert other is not None
                nozzle_busy = (
                    f"{_NOZZLE_BUSY} (target {other.target_id}) and no cylinder can take the weed"
                )
            else:
                spray_near_crop = True
        opts = self._stamp_options(w, v, crops)
        if not opts:
            return None, "no_tool", nozzle_busy or "the weed does not reach the cylinders"
        free = [o for o in opts if o.safe and not o.busy and in_time(o)]
        hold = self._hold_mm(previous)

        def in_reach(o: _Option) -> bool:  # within reach, or a published stamp within its hold
            return o.reaches or (
                previous is not None and o.rank.name == previous.list and o.offset_mm <= hold
            )

        usable = [o for o in free if in_reach(o)]
        if not usable:
            # the decisive reason: a crop, when every bolt that would reach the weed comes near
            # a crop's centre (a free lane out of reach is no alternative to a blocked one)
            reaching = [o for o in opts if in_reach(o)]
            if not any(o.safe for o in (reaching or opts)):
                what = "the spray and the bolts" if spray_near_crop else "the bolts"
                if reaching and any(o.safe for o in opts):
                    what += " in reach"
                return None, "withheld_crop", f"{what} would come near a crop's centre"
            if nozzle_busy:
                return None, "no_tool", nozzle_busy
            if free:  # a free cylinder, but its lane is beside the weed: no shot on nothing
                o = free[0]
                reach = o.rank.radius_mm + self.control.reach_margin_mm
                return (
                    None,
                    "no_tool",
                    (
                        f"{_OUT_OF_REACH}: the free {o.rank.name.value} lane is "
                        f"{o.offset_mm:.1f} mm from the weed (reach {reach:.1f} mm)"
                    ),
                )
            if all(o.busy for o in opts if o.safe):
                return None, "no_tool", _BUSY
            return None, "no_tool", "the usable cylinder rank is too late for a new target"
        if spray_near_crop or nozzle_busy:
            # the 10 mm bolt is precise beside a crop; a busy nozzle leaves the weed to a cylinder
            self._count("sprays_stamped", w.object_id)
        best = usable[0]
        if previous is not None and best.rank.name != previous.list:
            # the rank is chosen again on every re-plan; a small hysteresis against flapping,
            # while the weed is still far from the tools (the estimate will change anyway)
            same = next((o for o in usable if o.rank.name == previous.list), None)
            first_hit_ns = min(o.plan.t_hit_ns for o in opts)
            travel_mm = (first_hit_ns - w.t_ns) / _NS_PER_MS * v.vx_mps
            if (
                same is not None
                and travel_mm > HYSTERESIS_BEYOND_MM
                and same.offset_mm - best.offset_mm <= self.control.rank_switch_mm
            ):
                best = same
        return best, "planned", ""

    def _rank_of(self, name: TargetList) -> _Rank:
        return {TargetList.FRONT_STAMP: self.front, TargetList.REAR_STAMP: self.rear,
                TargetList.SPRAY: self.spray}[name]  # fmt: skip

    def _own_option(
        self, prev: _Planned, w: WeedState, v: Velocity, crops: Sequence[CropZone]
    ) -> _Option | None:
        """The re-plan of ``prev``'s object on ``prev``'s own tool, checked against the crops."""
        rank = self._rank_of(prev.list)
        new = (
            self._plan_spray(w, v)
            if prev.list == TargetList.SPRAY
            else self._plan_stamp(rank, w, v)
        )
        return self._option(rank, new, w, v, crops)

    def _still_valid(self, prev: _Planned, new: _Planned) -> bool:
        """True when ``new``, a crop-safe re-plan of ``prev``'s object on ``prev``'s own tool,
        gives its lane and a hit point less than ``update_threshold_mm`` from ``prev``'s."""
        rank = self._rank_of(prev.list)
        if new.lane != prev.lane:
            return False
        if prev.list != TargetList.SPRAY and abs(rank.rank.lane_y_mm(new.lane) - new.y_mm) > (
            self._hold_mm(prev)
        ):
            return False
        moved_mm = abs(new.t_fire_ns - prev.t_fire_ns) / _NS_PER_MS * self._vx_mps
        return moved_mm < self.control.update_threshold_mm

    def _hold_mm(self, previous: _Planned | None) -> float:
        """How far the lane of a published stamp's re-plan may be from the weed before the stamp
        is cancelled as out of reach (mm): the reach plus :data:`HOLD_MARGIN_MM`."""
        if previous is None or previous.list == TargetList.SPRAY:
            return -math.inf
        rank = self.front if previous.list == TargetList.FRONT_STAMP else self.rear
        return rank.radius_mm + self.control.reach_margin_mm + HOLD_MARGIN_MM

    def _count(self, counter: str, object_id: int) -> bool:
        """Count an event once per object; True the first time."""
        key = (counter, object_id)
        if key in self._counted:
            return False
        self._counted.add(key)
        setattr(self.counters, counter, getattr(self.counters, counter) + 1)
        return True

    def _decide(self, object_id: int, kind: str, t_ns: int, **kw: Any) -> None:
        self._decisions[object_id] = ControlDecision(kind, t_ns, **kw)

    # ------------------------------------------------------------------ messages
    def _message(self, p: _Planned, action: Action) -> TargetMessage:
        self._seq += 1
        return TargetMessage(
            id=p.target_id,
            unit=self.unit,
            list=p.list,
            lane=p.lane,
            t_fire_ns=max(0, p.t_fire_ns),
            duration_ms=p.duration_ms,
            action=action,
            x_mm=float(p.x_hit_mm),
            y_mm=float(p.y_mm),
            size_mm2=float(max(0.0, p.size_mm2)),
            p_weed=float(min(1.0, max(0.0, p.p_weed))),
            seq=self._seq,
        )

    def _add(self, p: _Planned) -> TargetMessage:
        p.target_id = self._next_id
        self._next_id += 1
        self._planned[p.object_id] = p
        self.counters.added += 1
        self.counters.by_list[p.list.value] = self.counters.by_list.get(p.list.value, 0) + 1
        msg = self._message(p, Action.ADD)
        p.last_published = msg
        self._versions.setdefault(p.target_id, {})[msg.seq] = dataclasses.replace(p)
        return msg

    def _cancel(self, object_id: int) -> list[TargetMessage]:
        p = self._planned.pop(object_id)
        self.counters.cancelled += 1
        self._versions.pop(p.target_id, None)
        self._held.pop(p.target_id, None)
        self._settling.append((p, self._now_ns, self._now_ns + self._settle_ns))
        return [self._message(p, Action.CANCEL)]

    def plan(
        self,
        weed: WeedState,
        velocity: Velocity,
        now_ns: int,
        crops: Sequence[CropZone] = (),
    ) -> list[TargetMessage]:
        """Plan (ADD) or re-plan (UPDATE) the target of one weed; returns what to publish.

        Parameters
        ----------
        weed : WeedState
            The weed, in the vehicle frame at ``weed.t_ns``.
        velocity : Velocity
            The vehicle's motion (velocity and yaw rate).
        now_ns : int
            PC monotonic time now.
        crops : sequence of CropZone
            Tracked crops at the same time as the weed (paper 3.1: the spray spot is small enough
            to spare crops growing close to weeds). A large weed whose spray would come near a
            crop's centre is stamped; a weed whose every shot would is not treated (decision
            ``withheld_crop``); a published target that comes to is cancelled.

        Returns
        -------
        list of TargetMessage
            ADD, UPDATE or CANCEL (a rank switch is a CANCEL and an ADD); empty when nothing
            changes. :meth:`decision_of` says what was decided.
        """
        c = self.control
        oid = weed.object_id
        if oid in self._done:
            return []
        if now_ns != self._now_ns:
            self._now_ns = now_ns
            self._settling = [e for e in self._settling if e[2] > now_ns]
        self._vx_mps = velocity.vx_mps
        if velocity.vx_mps < c.min_speed_mps:
            # standstill: the object will not reach the tool at the planned time; withdraw a
            # pending target (a new one, with a new id, is planned when the vehicle moves again)
            self._count("standstill", oid)
            pending = self._planned.get(oid)
            if pending is None or pending.t_fire_ns <= now_ns:
                if pending is None:
                    self._decide(oid, "standstill", now_ns, detail="vehicle stopped")
                return []  # nothing planned, or it has fired (expire() will mark it done)
            out = self._cancel(oid)
            self._decide(oid, "standstill", now_ns, target_id=pending.target_id,
                         detail="vehicle stopped: target cancelled")  # fmt: skip
            return out
        prev = self._planned.get(oid)
        if prev is not None and prev.t_fire_ns - now_ns < c.freeze_before_fire_ms * _NS_PER_MS:
            return []  # the PLC has it; too close to fire to change it safely
        best, kind, detail = self._choose(weed, velocity, prev, crops, now_ns)
        if best is None:
            near_crop = kind == "withheld_crop"
            crop_mm = self._crop_distance(weed, crops) if near_crop else None
            if near_crop and self._count("protected", oid):
                logger.info("object %d: not treated: %s", oid, detail)
            if detail == _BUSY and self._count("busy", oid):
                logger.info("object %d: not treated: %s", oid, detail)
            if detail.startswith(_OUT_OF_REACH) and self._count("out_of_reach", oid):
                logger.info("object %d: not treated: %s", oid, detail)
            if prev is None:
                self._decide(oid, kind, now_ns, crop_distance_mm=crop_mm, detail=detail)
                return []
            if prev is not None and not near_crop:
                own = self._own_option(prev, weed, velocity, crops)
                if own is not None and not own.safe:
                    # the published target's own tool would come near a crop: that is the reason
                    near_crop, kind = True, "withheld_crop"
                    crop_mm = self._crop_distance(weed, crops)
                    detail = f"the {prev.list.value} would come near a crop's centre"
                elif own is not None and self._still_valid(prev, own.plan):
                    # its own re-plan differs by less than an UPDATE would: the PLC holds a
                    # target that still fits, and the lane was free for it
                    return []
            # never leave a published target to fire on a stale plan
            self._decide(
                oid, "cancelled_crop" if near_crop else "cancelled_no_tool", now_ns,
                target_id=prev.target_id, crop_distance_mm=crop_mm, detail=detail,
            )  # fmt: skip
            return self._cancel(oid)
        new = best.plan
        lead_ns = new.t_fire_ns - now_ns
        if prev is None:
            if lead_ns < c.min_lead_ms * _NS_PER_MS:
                if self._count("late", oid):
                    logger.info(
                        "object %d: fire time %.1f ms from now is too late (min lead %.1f ms)",
                        oid,
                        lead_ns / _NS_PER_MS,
                        c.min_lead_ms,
                    )
                self._decide(oid, "late", now_ns, detail=f"fire time {lead_ns / 1e6:.1f} ms away")
                return []
            msg = self._add(new)
            self._decide(oid, "planned", now_ns, target_id=new.target_id, detail=new.list.value)
            return [msg]
        if new.list != prev.list:
            # the other cylinder rank (or a stamp instead of a spray a crop came near): a new
            # target there (its lead time was checked in _choose), the old one cancelled
            if TargetList.SPRAY not in (new.list, prev.list):
                self.counters.rank_switches += 1
            out = self._cancel(oid)
            out.append(self._add(new))
            self._decide(oid, "planned", now_ns, target_id=new.target_id,
                         detail=f"moved from {prev.list.value} to {new.list.value}")  # fmt: skip
            return out
        moved_mm = abs(new.t_fire_ns - prev.t_fire_ns) / _NS_PER_MS * velocity.vx_mps
        if new.lane == prev.lane and moved_mm < c.update_threshold_mm:
            # the published target still fits: nothing to send, also when the re-plan's fire
            # time has come a little nearer than the lead time (it used to cancel the spray)
            self._decide(oid, "planned", now_ns, target_id=prev.target_id, detail=new.list.value)
            return []
        earliest_ns = now_ns + round(c.min_lead_ms * _NS_PER_MS)
        if new.t_fire_ns < earliest_ns:
            # the re-plan says it should fire sooner than the PLC can take an UPDATE: fire as
            # soon as it can when that lands within reach of the weed (the stale plan, later
            # still, would not); else the shot would land beside the weed: cancelled
            late_mm = (earliest_ns - new.t_fire_ns) / _NS_PER_MS * velocity.vx_mps
            rank = self._rank_of(new.list)
            if new.list == TargetList.SPRAY or late_mm > rank.radius_mm + c.reach_margin_mm:
                self._decide(oid, "cancelled_no_tool", now_ns, target_id=prev.target_id,
                             detail=f"re-planned fire time has passed ({late_mm:.1f} mm late)")  # fmt: skip
                return self._cancel(oid)
            shift = earliest_ns - new.t_fire_ns
            new.t_fire_ns += shift
            new.busy_until_ns += shift
            new.t_hit_ns += shift
            moved = self._option(rank, new, weed, velocity, crops)
            if moved is None or not moved.safe:
                self._decide(oid, "cancelled_crop", now_ns, target_id=prev.target_id,
                             crop_distance_mm=self._crop_distance(weed, crops),
                             detail="re-planned fire time has passed; later, the bolt would "
                             "come near a crop's centre")  # fmt: skip
                return self._cancel(oid)
            if self._busy(rank, new.lane, new.t_fire_ns, new.busy_until_ns, oid):
                self._decide(oid, "cancelled_no_tool", now_ns, target_id=prev.target_id,
                             detail="re-planned fire time has passed; the lane is busy then")  # fmt: skip
                return self._cancel(oid)
        moved_mm = abs(new.t_fire_ns - prev.t_fire_ns) / _NS_PER_MS * velocity.vx_mps
        self._decide(oid, "planned", now_ns, target_id=prev.target_id, detail=new.list.value)
        if new.lane == prev.lane and moved_mm < c.update_threshold_mm:
            return []
        new.target_id = prev.target_id
        self._planned[oid] = new
        self.counters.updated += 1
        msg = self._message(new, Action.UPDATE)
        new.last_published = msg
        self._versions.setdefault(new.target_id, {})[msg.seq] = dataclasses.replace(new)
        return [msg]

    def drop(self, object_id: int, now_ns: int) -> list[TargetMessage]:
        """The tracker dropped an object (lost, or re-classified as crop): CANCEL its target if it
        has one that has not fired yet."""
        p = self._planned.pop(object_id, None)
        if p is not None:
            self._versions.pop(p.target_id, None)
            self._held.pop(p.target_id, None)
        if p is None or p.t_fire_ns <= now_ns:
            return []
        self.counters.cancelled += 1
        self._settling.append((p, now_ns, now_ns + self._settle_ns))
        self._decide(object_id, "cancelled_no_tool", now_ns, target_id=p.target_id,
                     detail="dropped by the tracker")  # fmt: skip
        return [self._message(p, Action.CANCEL)]

    def expire(self, now_ns: int) -> list[int]:
        """Forget targets whose actuator is free again; returns their object ids."""
        done = [o for o, p in self._planned.items() if p.busy_until_ns < now_ns]
        for o in done:
            p = self._planned.pop(o)
            self._versions.pop(p.target_id, None)
            self._held.pop(p.target_id, None)
            self._done.add(o)
        return done

    def on_fate(self, target_id: int, seq: int, fate: str, now_ns: int) -> None:
        """What the gateway said of the message ``seq`` of a target (``gateway.messages.Fate``).

        ``accepted`` / ``updated``: the PLC holds that version. A refusal (:data:`REFUSED_FATES`,
        e.g. BUSY) leaves the PLC with what it had: for a refused UPDATE the version it holds is
        the controller's plan again (occupancy and later UPDATEs start from it); for a refused
        ADD the PLC has nothing, the plan is dropped (the weed is planned again at its next
        re-plan, a new target with a new id) and the refused lane and time count as busy until
        that shot would have ended, so that the re-plan takes another lane or rank. Other fates
        change nothing here (``expire`` and ``drop`` end a target).
        """
        versions = self._versions.get(target_id)
        if versions is None or seq not in versions:
            return  # a target this controller no longer plans (fired, cancelled) or never sent
        if fate in ("accepted", "updated"):
            self._held[target_id] = versions[seq]
            for s in [s for s in versions if s < seq]:
                del versions[s]
            return
        if fate not in REFUSED_FATES:
            return
        oid = next((o for o, p in self._planned.items() if p.target_id == target_id), None)
        if oid is None:
            return
        refused = versions.pop(seq)
        held = self._held.get(target_id)
        if held is not None:
            self._planned[oid] = dataclasses.replace(held)
            logger.info("target %d: %s refused (%s); the PLC keeps seq %s", target_id,
                        refused.list.value, fate, held.last_published and held.last_published.seq)  # fmt: skip
            return
        del self._planned[oid]
        self._versions.pop(target_id, None)
        self._settling.append((refused, now_ns, refused.busy_until_ns))
        self._decide(oid, "no_tool", now_ns, target_id=target_id,
                     detail=f"the PLC refused target {target_id} ({fate}): planned again")  # fmt: skip
        logger.info("target %d refused by the PLC (%s): object %d is planned again",
                    target_id, fate, oid)  # fmt: skip

    def is_done(self, object_id: int) -> bool:
        """True once the object's target has fired and its actuator is free again."""
        return object_id in self._done

    def forget(self, object_id: int) -> None:
        """Release the memory of a finished object (the tracker no longer knows it)."""
        self._done.discard(object_id)
        self._decisions.pop(object_id, None)
        self._counted = {k for k in self._counted if k[1] != object_id}

    def decision_of(self, object_id: int) -> ControlDecision | None:
        """The latest decision about an object (None if it was never planned, or forgotten)."""
        return self._decisions.get(object_id)

    def target_of(self, object_id: int) -> TargetMessage | None:
        """The last message published for an object's pending target (None if none)."""
        p = self._planned.get(object_id)
        return p.last_published if p is not None else None

    def pending(self) -> Iterator[TargetMessage]:
        for p in self._planned.values():
            if p.last_published is not None:
                yield p.last_published
