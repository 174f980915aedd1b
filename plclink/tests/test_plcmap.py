"""Register addresses come from the ST declarations through the soft PLC's parser, with
OpenPLC's map; a program lacking an interface variable is refused; reads are coalesced."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gateway.tests.conftest import softplc_map
from plclink.plcmap import REQUIRED, PlcMap, PlcMapError, int_to_words, words_to_int
from testkit.fake_plc import fake_located


def test_addresses_from_the_application() -> None:
    pm = softplc_map()
    assert set(REQUIRED) <= set(pm.regs)
    # the application declares MbxRequest AT %MW0, MbxResult AT %QW0, LeadTimeUs AT %MD0,
    # ClockEchoUs AT %ML0: OpenPLC's map puts them at 1024, 0, 2048, 4096
    assert (pm["MbxRequest"].address, pm["MbxRequest"].count, pm["MbxRequest"].words) == (
        1024,
        122,
        1,
    )
    assert (pm["MbxResult"].address, pm["MbxResult"].count) == (0, 14)
    assert (pm["LeadTimeUs"].address, pm["LeadTimeUs"].words, pm["LeadTimeUs"].count) == (
        2048,
        2,
        3,
    )
    assert (pm["ClockEchoUs"].address, pm["ClockEchoUs"].words) == (4096, 4)
    assert pm["ClockEchoUs"].signed and not pm["MbxRequest"].signed
    assert pm["LeadTimeUs"].element(2) == 2052


def test_missing_variable_refused() -> None:
    located = [v for v in fake_located() if v.name != "SessionEcho"]
    with pytest.raises(PlcMapError, match="SessionEcho"):
        PlcMap.from_located(located, "prog.st")


def test_read_blocks_coalesce_within_fc3_limit() -> None:
    pm = softplc_map()
    blocks = pm.read_blocks(["MbxResult", "SessionEcho", "Mode", "ListCounters", "ShotCount"])
    assert all(count <= 125 for _, count in blocks)
    assert blocks[0] == (0, 20)  # MbxResult .. Mode in one read
    covered = {a + i for a, c in blocks for i in range(c)}
    for name in ("MbxResult", "SessionEcho", "Mode", "ListCounters", "ShotCount"):
        reg = pm[name]
        assert set(range(reg.address, reg.address + reg.length)) <= covered


@given(st.integers(-(2**63), 2**63 - 1))
def test_lint_words_round_trip(v: int) -> None:
    words = int_to_words(v, 4)
    assert all(0 <= w <= 0xFFFF for w in words)
    assert words_to_int(words, True) == v


@given(st.integers(0, 2**32 - 1))
def test_udint_high_word_first(v: int) -> None:
    assert int_to_words(v, 2) == [v >> 16, v & 0xFFFF]
    assert words_to_int(int_to_words(v, 2), False) == v
