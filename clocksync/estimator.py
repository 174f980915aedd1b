"""Offset and drift of the PLC clock against the PC's monotonic clock, from bracketed exchanges.

One :class:`Exchange` says: the PLC latched its clock, reading ``plc_us``, at some PC instant
between ``pc_lo_ns`` and ``pc_hi_ns`` (a hard bracket: see clocksync/exchange.py). The
:class:`Estimator` keeps a window of exchanges, keeps the narrowest bracket of each small group
(minimum-delay filter), fits ``plc_us - pc_us = offset_us + drift * (pc_us - ref_us)`` with a
robust least-squares fit (scipy, soft-L1 loss) and rejects the outliers, and gives an uncertainty
for every prediction. A sample far outside the prediction starts a step candidate; a second one
consistent with it (or a PLC clock running backwards) is a step: the window restarts.

Model: ``plc_us(pc) = pc_us + offset_us + drift * (pc_us - ref_us)``, drift in ppm * 1e-6.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Exchange:
    pc_lo_ns: int
    pc_hi_ns: int
    plc_us: int

    @property
    def mid_us(self) -> float:
        return (self.pc_lo_ns + self.pc_hi_ns) / 2000.0

    @property
    def half_us(self) -> float:
        return (self.pc_hi_ns - self.pc_lo_ns) / 2000.0


@dataclass(frozen=True)
class ClockEstimate:
    """An estimate at PC time ``t_ns``; ``valid`` is the verdict 'good enough to fire'."""

    valid: bool
    offset_us: float
    drift_ppm: float
    uncertainty_us: float
    samples: int
    used: int
    steps: int
    t_ns: int
    reason: str = ""
    ref_us: float = 0.0
    cov: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # of (offset_us, drift)
    sys_us: float = 0.0

    def uncertainty_at(self, pc_ns: int) -> float:
        """Uncertainty (us) of :meth:`to_plc_us` at PC time ``pc_ns`` (grows with the distance
        from the data through the drift's uncertainty)."""
        x = pc_ns / 1000.0 - self.ref_us
        c00, c01, _c10, c11 = self.cov
        var = c00 + 2 * x * c01 + x * x * c11
        return 3.0 * math.sqrt(max(var, 0.0)) + self.sys_us

    def to_plc_us(self, pc_ns: int) -> int:
        """The PLC clock at PC monotonic time ``pc_ns``."""
        pc_us = pc_ns / 1000.0
        return int(round(pc_us + self.offset_us + self.drift_ppm * 1e-6 * (pc_us - self.ref_us)))

    def to_pc_ns(self, plc_us: int) -> int:
        d = self.drift_ppm * 1e-6
        pc_us = (plc_us - self.offset_us + d * self.ref_us) / (1.0 + d)
        return int(round(pc_us * 1000.0))


def robust_line(
    x: np.ndarray, y: np.ndarray, w: np.ndarray, prior_w: float, iterations: int = 50
) -> np.ndarray:
    """Offset and drift ``p`` minimising the soft-L1 cost of the weighted residuals
    ``(p0 + p1 x - y) w`` and of the drift prior ``p1 prior_w`` (``rho(f) = 2 (sqrt(1 + f^2) -
    1)``, the loss scipy's ``least_squares(loss="soft_l1", f_scale=1)`` minimises), by
    iteratively reweighted least squares: each pass solves the 2 x 2 normal equations with the
    weights ``1 / sqrt(1 + f^2)``. The cost is convex, so this reaches scipy's minimum; it takes
    ~0.2 ms where scipy's trust-region solver took 4-5 ms of the gateway's event loop at every
    exchange."""
    a = np.vstack([np.stack([np.ones_like(x), x], axis=1) * w[:, None], [[0.0, prior_w]]])
    b = np.append(y * w, 0.0)
    p = np.linalg.lstsq(a, b, rcond=None)[0]
    for _ in range(iterations):
        f = a @ p - b
        u = 1.0 / np.sqrt(1.0 + f * f)
        au = a * u[:, None]
        p_new = np.linalg.solve(au.T @ a, au.T @ b)
        step = np.abs(p_new - p)
        p = p_new
        if step[0] < 1e-6 * max(1.0, abs(p[0])) and step[1] < 1e-12:
            break
    return p


@dataclass(frozen=True)
class EstimatorConfig:
    """Parameters of the estimator.

    window_s: exchanges older than this are forgotten. Defaults to 20 s.
    group: the minimum-delay filter keeps the narrowest bracket of every ``group`` consecutive
        exchanges. Defaults to 2 (measured on the soft PLC: the narrowest brackets are not the
        least biased ones - wider groups moved the median error from -6 us to -12 us - so the
        filter only drops the worse of each pair; the weights and outlier test do the rest).
    min_used: fewer kept exchanges than this is 'not good enough'. Defaults to 6.
    bound_us: an uncertainty above this is 'not good enough to fire'. Defaults to 1000 us:
        1.5 mm at 1.5 m/s, small against a 10 mm bolt or a 30 mm spray spot, and one scan of
        the PLC (which fires in the first scan at or after the trigger anyway).
    recover_fraction: once 'not good enough', the uncertainty must fall below this fraction of
        the bound before it is good again (hysteresis: no flapping of ClockSyncValid, which
        trips the PLC to SAFE). Defaults to 0.8.
    max_age_s: no exchange for this long is 'not good enough'. Defaults to 1 s.
    horizon_s: the verdict is the uncertainty this far ahead (targets are sent ahead of their
        fire time, converted with the drift). Defaults to 1 s.
    drift_prior_ppm: the drift's prior standard deviation (a quartz is within +-100 ppm); it
        keeps a fit over a short span from extrapolating wildly. Defaults to 100 ppm.
    step_us: a sample this far outside its predicted interval is a step candidate. Defaults to
        2000 us (must exceed a scan cycle plus the link's jitter).
    """

    window_s: float = 20.0
    group: int = 2
    min_used: int = 6
    bound_us: float = 1000.0
    recover_fraction: float = 0.8
    max_age_s: float = 1.0
    step_us: float = 2000.0
    max_samples: int = 2000
    horizon_s: float = 1.0
    drift_prior_ppm: float = 100.0

    def __post_init__(self) -> None:
        for name in ("window_s", "bound_us", "max_age_s", "step_us"):
            if getattr(self, name) <= 0:
                raise ValueError(f"EstimatorConfig.{name}={getattr(self, name)} must be > 0")
        if self.group < 1 or self.min_used < 2:
            raise ValueError(
                f"EstimatorConfig group={self.group} >= 1, min_used={self.min_used} >= 2"
            )


@dataclass
class _Fit:
    ref_us: float
    offset_us: float
    drift: float
    cov: np.ndarray  # 2x2 covariance of (offset_us, drift)
    half_med_us: float
    used: int
    last_mid_us: float


class Estimator:
    def __init__(self, config: EstimatorConfig | None = None) -> None:
        self.config = config or EstimatorConfig()
        self._samples: deque[Exchange] = deque(maxlen=self.config.max_samples)
        self._fit: _Fit | None = None
        self._candidate: list[Exchange] = []
        self.steps = 0
        self.rejected = 0

    def reset(self) -> None:
        self._samples.clear()
        self._fit = None
        self._candidate = []

    @property
    def samples(self) -> int:
        return len(self._samples)

    # -- input -----------------------------------------------------------------------------
    def add(self, ex: Exchange) -> bool:
        """Add one exchange; returns True when it revealed a step (the window restarted)."""
        if ex.pc_hi_ns < ex.pc_lo_ns:
            raise ValueError(f"exchange bracket reversed: {ex}")
        if (
            self._samples
            and ex.plc_us < self._samples[-1].plc_us
            and ex.pc_lo_ns > self._samples[-1].pc_hi_ns
        ):
            logger.warning(
                "PLC clock ran backwards (%d -> %d us): step", self._samples[-1].plc_us, ex.plc_us
            )
            self._step([ex])
            return True
        if self._fit is not None and self._outside(ex):
            if self._candidate and self._consistent(self._candidate[-1], ex):
                self._step([*self._candidate, ex])
                return True
            self._candidate = [ex]
            self.rejected += 1
            return False
        self._candidate = []
        self._samples.append(ex)
        horizon = ex.pc_hi_ns - int(self.config.window_s * 1e9)
        while self._samples and self._samples[0].pc_lo_ns < horizon:
            self._samples.popleft()
        self._refit()
        return False

    def _step(self, keep: list[Exchange]) -> None:
        self.steps += 1
        self._samples.clear()
        self._samples.extend(keep)
        self._candidate = []
        self._fit = None
        self._refit()
        logger.warning("clock step %d detected; estimate restarted", self.steps)

    def _predict(self, pc_us: float) -> float:
        f = self._fit
        assert f is not None
        return pc_us + f.offset_us + f.drift * (pc_us - f.ref_us)

    def _outside(self, ex: Exchange) -> bool:
        lo = self._predict(ex.pc_lo_ns / 1000.0)
        hi = self._predict(ex.pc_hi_ns / 1000.0)
        margin = self.config.step_us
        return not (lo - margin <= ex.plc_us <= hi + margin)

    def _consistent(self, a: Exchange, b: Exchange) -> bool:
        off_a = a.plc_us - a.mid_us
        off_b = b.plc_us - b.mid_us
        return abs(off_a - off_b) <= self.config.step_us / 2 + a.half_us + b.half_us

    # -- fit -------------------------------------------------------------------------------
    def _filtered(self) -> list[Exchange]:
        g = self.config.group
        s = list(self._samples)
        kept = [
            min(s[i : i + g], key=lambda e: e.pc_hi_ns - e.pc_lo_ns) for i in range(0, len(s), g)
        ]
        if len(kept) < self.config.min_used and len(s) >= self.config.min_used:
            kept = sorted(s, key=lambda e: e.pc_hi_ns - e.pc_lo_ns)[: self.config.min_used]
            kept.sort(key=lambda e: e.pc_lo_ns)
        return kept

    def _refit(self) -> None:
        kept = self._filtered()
        if len(kept) < 2:
            self._fit = None
            return
        mid = np.array([e.mid_us for e in kept])
        half = np.array([max(e.half_us, 1.0) for e in kept])
        y = np.array([e.plc_us for e in kept], dtype=np.float64) - mid
        ref = float(mid[-1])
        x = mid - ref
        span = float(x.max() - x.min())
        if span < 1.0:
            self._fit = _Fit(
                ref,
                float(np.median(y)),
                0.0,
                np.diag([float(np.median(half)) ** 2, 1e-8]),
                float(np.median(half)),
                len(kept),
                float(mid[-1]),
            )
            return
        scale = float(np.median(half))
        w = 1.0 / half

        prior_w = 1.0 / (self.config.drift_prior_ppm * 1e-6)

        sol = robust_line(x, y, w, prior_w)
        r = sol[0] + sol[1] * x - y
        inlier = np.abs(r) <= np.maximum(3.0 * half, 3.0 * scale)
        if inlier.sum() >= 2 and float(np.ptp(x[inlier])) >= 1.0:
            x, y, w, half = x[inlier], y[inlier], w[inlier], half[inlier]
        # weighted linear least squares on the inliers (plus the drift prior), for the covariance
        a_mat = np.vstack([np.stack([np.ones_like(x), x], axis=1) * w[:, None], [[0.0, prior_w]]])
        b = np.append(y * w, 0.0)
        p, *_ = np.linalg.lstsq(a_mat, b, rcond=None)
        n = len(x)
        res = (p[0] + p[1] * x - y) * w
        dof = max(n - 1, 1)
        s2 = max(
            float(res @ res) / dof, 1.0 / 3.0
        )  # a bracket midpoint is good to h/sqrt(3) at best
        try:
            cov = np.linalg.inv(a_mat.T @ a_mat) * s2
        except np.linalg.LinAlgError:
            cov = np.diag([scale**2, 1e-8])
        self._fit = _Fit(
            ref, float(p[0]), float(p[1]), cov, float(np.median(half)), n, float(mid[-1])
        )

    # -- output ----------------------------------------------------------------------------
    def estimate(self, now_ns: int) -> ClockEstimate:
        cfg = self.config
        f = self._fit
        if f is None:
            return ClockEstimate(
                False,
                0.0,
                0.0,
                math.inf,
                len(self._samples),
                0,
                self.steps,
                now_ns,
                "no estimate yet",
            )
        x = now_ns / 1000.0 - f.ref_us + cfg.horizon_s * 1e6
        g = np.array([1.0, x])
        sigma = math.sqrt(max(float(g @ f.cov @ g), 0.0))
        # 3 sigma of the fit, plus a systematic part: where in its bracket the latch falls is not
        # known (the bracket is hard, its midpoint may be biased by up to the half width).
        sys_us = 0.25 * f.half_med_us
        unc = 3.0 * sigma + sys_us
        # age of the newest exchange in the window (kept by the filter or not)
        newest_us = self._samples[-1].mid_us if self._samples else f.last_mid_us
        age_s = (now_ns / 1000.0 - newest_us) / 1e6
        reason = ""
        if f.used < cfg.min_used:
            reason = f"only {f.used} exchanges kept (need {cfg.min_used})"
        elif unc > cfg.bound_us:
            reason = f"uncertainty {unc:.0f} us above bound {cfg.bound_us:.0f} us"
        elif age_s > cfg.max_age_s:
            reason = f"last exchange {age_s:.2f} s ago (max {cfg.max_age_s} s)"
        elif self._candidate:
            reason = "possible clock step being confirmed"
        return ClockEstimate(
            valid=not reason,
            offset_us=f.offset_us,
            drift_ppm=f.drift * 1e6,
            uncertainty_us=unc,
            samples=len(self._samples),
            used=f.used,
            steps=self.steps,
            t_ns=now_ns,
            reason=reason,
            ref_us=f.ref_us,
            cov=(float(f.cov[0, 0]), float(f.cov[0, 1]), float(f.cov[1, 0]), float(f.cov[1, 1])),
            sys_us=sys_us,
        )
