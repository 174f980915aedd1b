"""Small functions compiled inline (plc/runtime/compiler.py, ``_inline_form``): a FUNCTION that is
one assignment of its result, or an IF/ELSE assigning it in each branch, over VAR_INPUTs and
integer, bit and BOOL operations that cannot fault, becomes an expression at the call. Same
values as the call (IEC 61131-3: inputs bound by value, evaluated once); the caller's AND/OR still
short-circuit around it; a function that can fault (division, an index) stays a call, so its
fault is reported on its own line."""

from __future__ import annotations

from plc.runtime import load

SRC = """
FUNCTION F_Words : UDINT
VAR_INPUT High : WORD; Low : WORD; END_VAR
F_Words := DWORD_TO_UDINT(SHL(WORD_TO_DWORD(High), 16) OR WORD_TO_DWORD(Low));
END_FUNCTION
FUNCTION F_Occ : LINT
VAR_INPUT IsSpray : BOOL; DurationMs : INT; A : LINT; B : LINT; END_VAR
IF IsSpray THEN
    F_Occ := INT_TO_LINT(DurationMs) * 1000 + A;
ELSE
    F_Occ := A + B;
END_IF;
END_FUNCTION
FUNCTION F_Twice : INT
VAR_INPUT x : INT; END_VAR
F_Twice := x + x;
END_FUNCTION
FUNCTION F_Div : INT
VAR_INPUT a, b : INT; END_VAR
F_Div := a / b;
END_FUNCTION
PROGRAM main
VAR
    w : UDINT; o1, o2 : LINT; t : INT; guarded : BOOL; d : INT; zero : INT; mode : INT;
    arr : ARRAY[0..3] OF INT := [5, 6, 7, 8]; i : INT := 7; k : INT := 2;
END_VAR
w := F_Words(High := 16#1234, Low := 16#ABCD);
o1 := F_Occ(IsSpray := TRUE, DurationMs := 15, A := 20000, B := 1);
o2 := F_Occ(IsSpray := FALSE, DurationMs := 15, A := 40000, B := 30000);
t := F_Twice(x := arr[k] + 16000);
guarded := i <= 3 AND F_Twice(x := arr[i]) > 0;
IF mode = 1 THEN d := F_Div(a := 5, b := zero); END_IF;
END_PROGRAM
"""


def test_inline_functions_give_the_calls_values() -> None:
    rt = load(sources={"s.st": SRC})
    src = rt.compiled.source
    for name in ("F_F_Words", "F_F_Occ", "F_F_Twice"):
        assert src.count(f"{name}(") == 1, name  # its definition only: every call is inline
    assert src.count("F_F_Div(") == 2  # definition and the call
    rt.scan(1)
    assert rt.state == "RUN", rt.fault
    assert rt.get("main.w") == 0x1234ABCD
    assert (rt.get("main.o1"), rt.get("main.o2")) == (35000, 70000)
    assert rt.get("main.t") == ((7 + 16000) * 2 + 32768) % 65536 - 32768  # INT wraps, x once
    assert rt.get("main.guarded") is False  # arr[7] never evaluated: no fault


def test_a_function_that_can_fault_stays_a_call_with_its_own_line() -> None:
    rt = load(sources={"s.st": SRC})
    rt.set("main.mode", 1)
    rt.scan(1)
    assert rt.state == "FAULT"
    assert rt.fault.pou == "F_Div" and "division by zero" in rt.fault.message
    assert "F_Div := a / b;" in SRC.splitlines()[rt.fault.line - 1]
