"""Link doubles for tests and benchmarks of degraded links: a pair of linked pseudo-terminals
(RTU over ``socat``) and a TCP proxy that adds delay, jitter or drops connections.

:class:`DelayProxy` sits between a Modbus master and a PLC on loopback. Not used in production.
"""

from __future__ import annotations

import asyncio
import logging
import random
import time

logger = logging.getLogger(__name__)


class SocatPair:
    """Two linked pseudo-terminals (``socat``): ``a`` for the master, ``b`` for the PLC."""

    def __init__(self, directory: str) -> None:
        import os
        import subprocess

        self.a = os.path.join(directory, "ttyA")
        self.b = os.path.join(directory, "ttyB")
        self.proc = subprocess.Popen(
            ["socat", f"pty,raw,echo=0,link={self.a}", f"pty,raw,echo=0,link={self.b}"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 5
        while not (os.path.exists(self.a) and os.path.exists(self.b)):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError("socat did not create the pseudo-terminal pair")
            time.sleep(0.01)

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=5)


class DelayProxy:
    """TCP proxy on 127.0.0.1: each chunk is forwarded after ``delay_s`` + U(0, ``jitter_s``),
    order kept. ``drop_all()`` closes every connection; ``refuse`` rejects new ones."""

    def __init__(self, upstream_port: int, delay_s: float = 0.0, jitter_s: float = 0.0) -> None:
        self.upstream_port = upstream_port
        self.delay_s = delay_s
        self.jitter_s = jitter_s
        self.refuse = False
        self.port = 0
        self._server: asyncio.Server | None = None
        self._writers: set[asyncio.StreamWriter] = set()
        self._handlers: set[asyncio.Task[None]] = set()
        self._rng = random.Random(1)

    async def start(self) -> int:
        self._server = await asyncio.start_server(self._handle, "127.0.0.1", 0)
        self.port = self._server.sockets[0].getsockname()[1]
        return self.port

    async def stop(self) -> None:
        self.drop_all()
        for t in list(self._handlers):
            t.cancel()
        await asyncio.gather(*self._handlers, return_exceptions=True)
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()

    def drop_all(self) -> None:
        for w in list(self._writers):
            w.close()
        self._writers.clear()

    async def _pipe(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        queue: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue()

        async def sender() -> None:
            while True:
                due, data = await queue.get()
                wait = due - time.monotonic()
                if wait > 0:
                    await asyncio.sleep(wait)
                writer.write(data)
                await writer.drain()

        task = asyncio.create_task(sender())
        last_due = 0.0
        try:
            while data := await reader.read(65536):
                due = time.monotonic() + self.delay_s + self._rng.uniform(0, self.jitter_s)
                last_due = max(last_due, due)
                queue.put_nowait((last_due, data))
        except (ConnectionError, OSError):
            pass
        finally:
            task.cancel()
            writer.close()

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self.refuse:
            writer.close()
            return
        try:
            up_r, up_w = await asyncio.open_connection("127.0.0.1", self.upstream_port)
        except OSError:
            writer.close()
            return
        self._writers.update((writer, up_w))
        task = asyncio.current_task()
        if task is not None:
            self._handlers.add(task)
        try:
            await asyncio.gather(self._pipe(reader, up_w), self._pipe(up_r, writer))
        except asyncio.CancelledError:
            pass
        finally:
            self._handlers.discard(task)  # type: ignore[arg-type]
            self._writers.discard(writer)
            self._writers.discard(up_w)
