"""SHR of an unsigned bit string compiles inline (no helper call): IEC 61131-3 Table 24, the
result is IN shifted right by N with zeros filled in; the soft PLC gives 0 for N outside 0..bits-1
(a count at or beyond the width shifts every bit out), as its helper did."""

from __future__ import annotations

from plc.runtime import load

SRC = """PROGRAM main
VAR
    d : DWORD := 16#F0F0A5A5; l : LWORD := 16#8000000000000001; b : BYTE := 16#81;
    n : INT; neg : INT := -1;
    r : ARRAY[0..40] OF DWORD; lr : ARRAY[0..70] OF LWORD;
    br : BYTE; rn, big, lit : DWORD; w : WORD;
END_VAR
FOR n := 0 TO 40 DO r[n] := SHR(d, n); END_FOR;
FOR n := 0 TO 70 DO lr[n] := SHR(l, n); END_FOR;
br := SHR(b, 7); rn := SHR(d, neg); big := SHR(d, 32);
lit := SHR(d, 16); w := DWORD_TO_WORD(SHR(d, 16));
END_PROGRAM
"""


def test_shr_inline_matches_the_definition() -> None:
    rt = load(sources={"s.st": SRC})
    assert "_shr(" not in rt.compiled.source
    rt.scan(1)
    assert rt.state == "RUN", rt.fault
    d, lw = 0xF0F0A5A5, 0x8000000000000001
    assert rt.get("main.r") == [(d >> n) if n < 32 else 0 for n in range(41)]
    assert rt.get("main.lr") == [(lw >> n) if n < 64 else 0 for n in range(71)]
    assert rt.get("main.br") == 1
    assert (rt.get("main.rn"), rt.get("main.big")) == (0, 0)
    assert (rt.get("main.lit"), rt.get("main.w")) == (0xF0F0, 0xF0F0)
