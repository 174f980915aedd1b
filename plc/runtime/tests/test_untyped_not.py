"""NOT on an untyped integer literal: typed by its context, or refused with a diagnostic.

The ST-source fuzz of the reliability bench found five mutated corpus programs (std_numeric,
fault_watchdog, fb_timers, std_select, vars_init) on which ``load`` raised
``AttributeError: '_Pseudo' object has no attribute 'bits'``: the checker gave ``NOT 10`` the
pseudo-type of an untyped literal, which has no width, and the compiler masked with its width.
The programs below are those five reduced to the line that crashed.
"""

from __future__ import annotations

import pytest

from plc.runtime import CheckError, load

HEAD = "PROGRAM main\nVAR n : INT; d : DINT; r : REAL; k : INT := 2; END_VAR\n"


def _program(line: str) -> str:
    return HEAD + line + "\nEND_PROGRAM\n"


# (the statement, the column of NOT in it, the context named in the message or "")
MINIMAL = [
    ("r := EXPT(2.0, NOT 10);", 16, ""),  # std_numeric: an argument of a standard function
    ("d := NOT 0;", 6, " in a DINT context"),  # fault_watchdog: assigned to a DINT
    ("n := n + NOT 1;", 10, " in a INT context"),  # fb_timers: operand of an INT sum
    ("n := MIN(3, NOT 9, -4);", 13, ""),  # std_select: an extensible function's input
    ("n := k * NOT 3;", 10, " in a INT context"),  # vars_init: operand of an INT product
]


@pytest.mark.parametrize(("stmt", "col", "ctx"), MINIMAL)
def test_not_of_untyped_literal_without_bit_context_is_refused(
    stmt: str, col: int, ctx: str
) -> None:
    with pytest.raises(CheckError) as info:
        load(sources={"m.st": _program(stmt)})
    errors = [d for d in info.value.diagnostics if d.severity == "error"]
    assert len(errors) == 1, errors
    d = errors[0]
    assert (d.file, d.line, d.col) == ("m.st", 3, col)
    assert d.message == (
        f"NOT on an untyped integer literal{ctx}: expected a BOOL or bit string operand; "
        "write a typed literal (e.g. WORD#16#00FF)"
    )


def test_not_of_untyped_literal_takes_the_bit_string_type_asked_for() -> None:
    src = """\
PROGRAM main
VAR w : WORD; b : BYTE; m : WORD := 16#1234; x : WORD; l : LWORD; END_VAR
w := NOT 16#00FF;
b := NOT 0;
x := m AND NOT 16#000F;
l := NOT (16#F0 OR 16#0F);
END_PROGRAM
"""
    rt = load(sources={"w.st": src})
    rt.scan(1)
    assert rt.get("main.w") == 0xFF00
    assert rt.get("main.b") == 0xFF
    assert rt.get("main.x") == 0x1230
    assert rt.get("main.l") == 0xFFFF_FFFF_FFFF_FF00


@pytest.mark.parametrize(
    ("stmt", "message"),
    [
        ("b := NOT 256;", "NOT of 256: value out of range for BYTE"),
        ("b := NOT -1;", "NOT of -1: value out of range for BYTE"),
    ],
)
def test_not_of_untyped_literal_outside_the_bit_string_is_refused(stmt: str, message: str) -> None:
    src = f"PROGRAM main\nVAR b : BYTE; END_VAR\n{stmt}\nEND_PROGRAM\n"
    with pytest.raises(CheckError) as info:
        load(sources={"b.st": src})
    errors = [d for d in info.value.diagnostics if d.severity == "error"]
    assert [(d.file, d.line, d.message) for d in errors] == [("b.st", 3, message)]


def test_typed_and_bool_not_unchanged() -> None:
    src = """\
PROGRAM main
VAR w : WORD; t : BOOL; i : INT; END_VAR
w := NOT WORD#16#0F0F;
t := NOT FALSE;
END_PROGRAM
"""
    rt = load(sources={"t.st": src})
    rt.scan(1)
    assert rt.get("main.w") == 0xF0F0
    assert rt.get("main.t") is True
