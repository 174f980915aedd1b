"""The estimator on synthetic exchanges whose truth is known: offset and drift recovered,
outliers rejected, steps detected, wide brackets and old data judged 'not good enough'."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clocksync.estimator import Estimator, EstimatorConfig, Exchange

OFFSET_US = 1_234_567_890.0
DRIFT = 50e-6
T0_NS = 10**12


def true_plc_us(pc_ns: float, offset_us: float = OFFSET_US) -> float:
    return pc_ns / 1000 + offset_us + DRIFT * (pc_ns - T0_NS) / 1000


def exchanges(
    n: int,
    rng: np.random.Generator,
    period_ns: int = 20_000_000,
    width_us: tuple[float, float] = (100, 1200),
    start_ns: int = T0_NS,
    offset_us: float = OFFSET_US,
) -> list[Exchange]:
    """Brackets of random width; the latch falls anywhere inside (uniform)."""
    out = []
    for i in range(n):
        latch_ns = start_ns + i * period_ns
        width_ns = rng.uniform(*width_us) * 1000
        lo = latch_ns - rng.uniform(0, 1) * width_ns
        out.append(Exchange(int(lo), int(lo + width_ns), int(true_plc_us(latch_ns, offset_us))))
    return out


def test_recovers_offset_and_drift_within_claimed_uncertainty() -> None:
    rng = np.random.default_rng(3)
    est = Estimator()
    for ex in exchanges(400, rng):
        assert not est.add(ex)
    now = T0_NS + 400 * 20_000_000
    e = est.estimate(now)
    assert e.valid, e.reason
    err = e.to_plc_us(now) - true_plc_us(now)
    assert abs(err) <= e.uncertainty_at(now)
    assert abs(err) < 60  # narrow brackets of 100 us exist: min-delay filter + fit use them
    assert abs(e.drift_ppm - 50) < 5
    # to_pc_ns inverts to_plc_us
    assert abs(e.to_pc_ns(e.to_plc_us(now)) - now) < 2000


def test_outliers_rejected() -> None:
    rng = np.random.default_rng(4)
    exs = exchanges(300, rng, width_us=(100, 300))
    for i, ex in enumerate(exs):
        if i % 10 == 5:  # a lying bracket: the PLC value 800 us off (under the step threshold)
            exs[i] = Exchange(ex.pc_lo_ns, ex.pc_hi_ns, ex.plc_us + 800)
    est = Estimator(EstimatorConfig(group=1))
    for ex in exs:
        est.add(ex)
    now = exs[-1].pc_hi_ns
    e = est.estimate(now)
    assert abs(e.to_plc_us(now) - true_plc_us(now)) < 60
    assert e.used < len(exs)  # the liars were dropped


def test_restart_and_jump_are_steps() -> None:
    rng = np.random.default_rng(5)
    est = Estimator()
    for ex in exchanges(100, rng):
        est.add(ex)
    # PLC restart: its clock starts again near its configured offset (runs backwards)
    start = T0_NS + 100 * 20_000_000
    restarted = exchanges(10, rng, start_ns=start, offset_us=-start / 1000 + 5_000_000)
    assert est.add(restarted[0]) is True
    assert est.steps == 1
    for ex in restarted[1:]:
        assert not est.add(ex)
    now = restarted[-1].pc_hi_ns
    e = est.estimate(now)
    assert abs(e.to_plc_us(now) - true_plc_us(now, -start / 1000 + 5_000_000)) < 1000
    # a forward jump of 50 ms: one sample is only a candidate, the second confirms
    jump = exchanges(5, rng, start_ns=now + 20_000_000, offset_us=-start / 1000 + 5_050_000)
    assert est.add(jump[0]) is False
    assert not est.estimate(jump[0].pc_hi_ns).valid  # being confirmed: not good enough
    assert est.add(jump[1]) is True
    assert est.steps == 2


def test_single_outlier_is_not_a_step() -> None:
    rng = np.random.default_rng(6)
    est = Estimator()
    exs = exchanges(60, rng)
    for ex in exs[:50]:
        est.add(ex)
    spike = exs[50]
    est.add(Exchange(spike.pc_lo_ns, spike.pc_hi_ns, spike.plc_us + 80_000))
    for ex in exs[51:]:
        assert not est.add(ex)
    assert est.steps == 0 and est.rejected == 1


def test_verdict_bad_for_wide_brackets_few_samples_and_old_data() -> None:
    rng = np.random.default_rng(7)
    wide = Estimator(EstimatorConfig(bound_us=500))
    for ex in exchanges(200, rng, width_us=(4000, 9000)):  # a degraded link: ms of jitter
        wide.add(ex)
    e = wide.estimate(T0_NS + 200 * 20_000_000)
    assert not e.valid and "uncertainty" in e.reason
    few = Estimator()
    for ex in exchanges(3, rng):
        few.add(ex)
    assert not few.estimate(T0_NS + 3 * 20_000_000).valid
    good = Estimator(EstimatorConfig(max_age_s=1.0))
    for ex in exchanges(100, rng):
        good.add(ex)
    last = T0_NS + 100 * 20_000_000
    assert good.estimate(last).valid
    old = good.estimate(last + 3 * 10**9)
    assert not old.valid and "ago" in old.reason
    empty = Estimator().estimate(last)
    assert not empty.valid and math.isinf(empty.uncertainty_us)


def test_short_span_extrapolation_is_bounded_by_the_drift_prior() -> None:
    """Ten exchanges over 50 ms cannot tell the drift: the prior keeps a 2 s extrapolation sane
    and the claimed uncertainty covers it."""
    rng = np.random.default_rng(8)
    est = Estimator()
    for ex in exchanges(10, rng, period_ns=5_000_000, width_us=(200, 600)):
        est.add(ex)
    now = T0_NS + 10 * 5_000_000
    e = est.estimate(now)
    ahead = now + 2 * 10**9
    err = e.to_plc_us(ahead) - true_plc_us(ahead)
    assert abs(err) <= e.uncertainty_at(ahead)
    assert e.uncertainty_at(ahead) < 1000


def test_config_checked() -> None:
    with pytest.raises(ValueError, match="bound_us"):
        EstimatorConfig(bound_us=0)
    with pytest.raises(ValueError, match="reversed"):
        Estimator().add(Exchange(10, 5, 0))


def test_robust_line_reaches_the_soft_l1_minimum_of_scipy() -> None:
    """The estimator's IRLS fit is scipy's soft-L1 least squares (the reference), outliers and
    the drift prior included, on random brackets."""
    import numpy as np
    from scipy.optimize import least_squares

    from clocksync.estimator import robust_line

    rng = np.random.default_rng(7)
    for _ in range(60):
        n = int(rng.integers(3, 200))
        x = np.sort(rng.uniform(-20e6, 0, n))
        half = rng.uniform(20, 400, n)
        y = 5.0 + 50e-6 * x + rng.normal(0, 1, n) * half / 2
        out = rng.random(n) < 0.1
        y[out] += rng.normal(0, 3000, out.sum())
        w, prior_w = 1 / half, 1 / 100e-6

        def resid(p, x=x, y=y, w=w, prior_w=prior_w):
            return np.append((p[0] + p[1] * x - y) * w, p[1] * prior_w)

        ref = least_squares(
            resid, np.array([np.median(y), 0.0]), loss="soft_l1", f_scale=1.0,
            x_scale=[np.median(half), 1e-5],
        ).x  # fmt: skip
        got = robust_line(x, y, w, prior_w)
        assert abs(got[0] - ref[0]) < 0.01  # us
        assert abs(got[1] - ref[1]) * 20e6 < 0.01  # drift, as us over the 20 s window
