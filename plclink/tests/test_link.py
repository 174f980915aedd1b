"""The gateway's lean Modbus TCP master (plclink.link): framing against the fake PLC, and that a
failure (exception answer, wrong transaction id, timeout) raises LinkError and closes the
connection, so a late answer is never taken for the next request's."""

from __future__ import annotations

import asyncio
import struct

import pytest

from plclink.link import LinkError, ModbusTarget, PlcLink
from testkit.fake_plc import FakePlc


def test_requests_against_the_fake_plc() -> None:
    async def body() -> None:
        plc = FakePlc()
        port = await plc.start()
        link = PlcLink(ModbusTarget(port=port, timeout_s=0.5))
        assert await link.connect()
        await link.write(1024 + 200, [1, 2, 0x1FFFF])
        assert await link.read(1024 + 200, 3) == [1, 2, 0xFFFF]
        # FC23: the write first, then the read
        assert await link.write_read(1024 + 300, [7, 8], 1024 + 199, 4) == [0, 1, 2, 0xFFFF]
        assert await link.read(1024 + 300, 2) == [7, 8]
        regs, t0, t1 = await link.read_timed(1024 + 300, 1)
        assert regs == [7] and t0 <= t1
        with pytest.raises(LinkError):  # exception answer (count > 125)
            await link.read(0, 126)
        assert not link.connected  # closed on failure
        await link.close()
        await plc.stop()

    asyncio.run(body())


@pytest.mark.parametrize("fault", ["wrong_tid", "silent", "bad_length"])
def test_bad_answer_closes_the_connection(fault: str) -> None:
    async def body() -> None:
        served = 0

        async def handle(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            nonlocal served
            try:
                while True:
                    head = await reader.readexactly(7)
                    tid, _, length, uid = struct.unpack(">HHHB", head)
                    pdu = await reader.readexactly(length - 1)
                    served += 1
                    if served == 1 and fault == "silent":
                        continue  # no answer: the master times out
                    if served == 1 and fault == "bad_length":  # a header that is not Modbus
                        writer.write(struct.pack(">HHHB", tid, 0, 0x0400, uid) + b"\x03")
                        await writer.drain()
                        continue
                    if served == 1:
                        tid ^= 0x5555
                    _, count = struct.unpack(">HH", pdu[1:5])
                    resp = bytes([3, 2 * count]) + bytes(2 * count)
                    writer.write(struct.pack(">HHHB", tid, 0, len(resp) + 1, uid) + resp)
                    await writer.drain()
            except (asyncio.IncompleteReadError, ConnectionError):
                writer.close()

        server = await asyncio.start_server(handle, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        link = PlcLink(ModbusTarget(port=port, timeout_s=0.2))
        assert await link.connect()
        expected = {"wrong_tid": "answer to transaction", "silent": "no answer"}
        with pytest.raises(LinkError, match=expected.get(fault, "bad MBAP length 1024")):
            await link.read(0, 2)
        assert not link.connected
        with pytest.raises(LinkError, match="not connected"):
            await link.read(0, 2)
        assert await link.connect()
        assert await link.read(0, 2) == [0, 0]
        await link.close()
        server.close()
        await server.wait_closed()

    asyncio.run(body())
