"""Regenerate the documentation screenshot: ``python -m hmi.tests.screenshot docs/images/hmi.png``."""

from __future__ import annotations

import argparse
import asyncio
import logging
from pathlib import Path

from hmi.tests.browser import DevToolsPage
from hmi.tests.scenes import technician_session
from testkit.hmi_rig import password_of, rig, wait_state

logger = logging.getLogger(__name__)


async def take(path: Path) -> None:
    async with rig() as r, DevToolsPage() as page:
        async with r.http.ws_connect(f"{r.base}/ws") as ws:
            await wait_state(ws, lambda s: s["gateway"]["state"] == "live")
            await technician_session(r)
            await wait_state(ws, lambda s: len(s["requests"]) == 2)
        await page.goto(f"{r.base}/")
        await page.login("ana", password_of("ana"))
        await page.wait_for(
            "document.getElementById('gateway').dataset.state === 'live'"
            " && document.querySelectorAll('#requests tbody tr').length === 2"
            " && document.querySelectorAll('#audit tbody tr').length > 0"
        )
        await page.screenshot(path.resolve(), 1400, 1700)
    logger.info("screenshot written to %s", path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("path", type=Path)
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO)
    asyncio.run(take(args.path))


if __name__ == "__main__":
    main()
