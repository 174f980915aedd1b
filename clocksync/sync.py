"""Timed exchanges with the PLC and the clock-sync loop.

The exchange (the hard part: the PLC latches its clock once per scan and serves Modbus only
between scans, so one read is uncertain by a whole scan):

1. write a new token to ``ClockEchoRequest``;
2. read ``ClockEchoReply`` back to back until it equals the token. The PLC copied the token and
   latched ``ClockEchoUs`` at the start of one scan. That scan started after the last read that
   still saw the old token was served (so after that read was *sent*: ``pc_lo``) and ended before
   the first matching read was served (so before that read's answer was *received*: ``pc_hi``).
   Optionally the scan's own execution time (``ScanTimeUs``, from the latch to the publication of
   the outputs) is taken off ``pc_hi``: the latch is at the scan's start;
3. read ``ClockEchoUs``: the PLC clock at an instant inside ``[pc_lo, pc_hi]``.

Narrow brackets are kept (:mod:`clocksync.estimator`), wide ones (a read that waited for a scan,
a loaded link) are filtered out.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import random
from collections.abc import Callable
from dataclasses import dataclass, field

from clocksync.estimator import ClockEstimate, Estimator, EstimatorConfig, Exchange
from plclink import pc_clock
from plclink.link import LinkError, PlcLink
from plclink.plcmap import PlcMap, words_to_int

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ClockSyncConfig:
    """Parameters of the clock-sync loop.

    period_s: time between exchanges once the estimate is valid. Defaults to 0.1 s.
    fast_period_s: time between exchanges until it is valid. Defaults to 0.005 s.
    max_polls: reads of the reply before an exchange is abandoned. Defaults to 200.
    max_exchange_s: an exchange taking longer is abandoned. Defaults to 0.1 s.
    subtract_scan_time: take ScanTimeUs off the upper bound (see module doc). Defaults to True
        (measured on the soft PLC: median error about -60 us without, under 15 us with).
    estimator: the estimator's parameters (bound, window, ...).
    """

    period_s: float = 0.1
    fast_period_s: float = 0.005
    max_polls: int = 200
    max_exchange_s: float = 0.1
    subtract_scan_time: bool = True
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)


class ExchangeFailed(RuntimeError):
    pass


class ClockSync:
    """Runs exchanges over a :class:`PlcLink` and keeps the :class:`Estimator` up to date.

    The PC side of every exchange is the running event loop's clock
    (:func:`plclink.pc_clock.now_ns`). ``rng`` draws the first token (default: an unseeded
    ``random.Random``), so that a restarted gateway does not start from the token it left.
    """

    def __init__(
        self,
        link: PlcLink,
        pmap: PlcMap,
        config: ClockSyncConfig | None = None,
        on_step: Callable[[], None] | None = None,
        rng: random.Random | None = None,
    ) -> None:
        self.link = link
        self.map = pmap
        self.config = config or ClockSyncConfig()
        self.estimator = Estimator(self.config.estimator)
        self.on_step = on_step
        self._token = (rng if rng is not None else random.Random()).randint(1, 60000)
        self.exchanges = 0
        self.failures = 0
        self.last_plc_us: int | None = None
        self._good = False  # the verdict, with hysteresis

    def _next_token(self, current: int) -> int:
        self._token = self._token % 65535 + 1
        if self._token == current:
            self._token = self._token % 65535 + 1
        return self._token

    async def exchange(self) -> Exchange:
        """One bracketed exchange; raises LinkError or ExchangeFailed."""
        m = self.map
        reply = m["ClockEchoReply"]
        echo = m["ClockEchoUs"]
        cur, _, _ = await self.link.read_timed(reply.address, 1)
        token = self._next_token(cur[0])
        async with self.link.exclusive() as raw:  # no other request between write and polls
            t_write = pc_clock.now_ns()
            await raw.write(m["ClockEchoRequest"].address, [token])
            lo = t_write
            deadline = t_write + int(self.config.max_exchange_s * 1e9)
            for _ in range(self.config.max_polls):
                regs, t0, t1 = await raw.read_timed(reply.address, 1)
                if regs[0] == token:
                    hi = t1
                    break
                lo = t0
                if t1 > deadline:
                    raise ExchangeFailed(
                        f"no echo of token {token} within {self.config.max_exchange_s} s"
                    )
            else:
                raise ExchangeFailed(
                    f"no echo of token {token} after {self.config.max_polls} reads"
                )
        words = await self.link.read(echo.address, echo.words)
        plc_us = words_to_int(words, True)
        if self.config.subtract_scan_time:
            st = m["ScanTimeUs"]
            scan_us = words_to_int(await self.link.read(st.address, st.words), True)
            if 0 < scan_us < (hi - lo) // 1000:
                hi -= scan_us * 1000
        self.exchanges += 1
        self.last_plc_us = plc_us
        return Exchange(lo, hi, plc_us)

    def add(self, ex: Exchange) -> None:
        if self.estimator.add(ex) and self.on_step is not None:
            self.on_step()

    async def step_once(self) -> ClockEstimate:
        try:
            self.add(await self.exchange())
        except ExchangeFailed as exc:
            self.failures += 1
            logger.warning("clock exchange failed: %s", exc)
        return self.estimate()

    def estimate(self, now_ns: int | None = None) -> ClockEstimate:
        """The estimate and the verdict. Once bad, the uncertainty must fall below
        ``recover_fraction * bound_us`` before the verdict is good again."""
        est = self.estimator.estimate(pc_clock.now_ns() if now_ns is None else now_ns)
        cfg = self.estimator.config
        if (
            est.valid
            and not self._good
            and est.uncertainty_us > cfg.recover_fraction * cfg.bound_us
        ):
            est = dataclasses.replace(
                est,
                valid=False,
                reason=f"uncertainty {est.uncertainty_us:.0f} us not yet below "
                f"{cfg.recover_fraction * cfg.bound_us:.0f} us (recovering)",
            )
        self._good = est.valid
        return est

    def reset(self) -> None:
        """Forget everything (the gateway calls it when it detected a PLC restart)."""
        self.estimator.reset()
        self._good = False

    async def run(self) -> None:
        """Exchange forever (until cancelled); link errors are counted and waited out."""
        while True:
            try:
                est = await self.step_once()
                period = self.config.period_s if est.valid else self.config.fast_period_s
            except LinkError as exc:
                self.failures += 1
                logger.debug("clock exchange: %s", exc)
                period = max(self.config.period_s, 0.05)
            await asyncio.sleep(period)
