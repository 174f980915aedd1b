"""FOR loops whose bounds are known only at run time (``FOR i := 0 TO Capacity - 1``, the
application's list scans): the compiler checks once before the loop that the range and the
loop-invariant index variables lie inside the arrays they index, and then runs a copy of the body
without those index checks (plc/runtime/compiler.py, ``_index_guard``). Same results on both
copies; an index out of range still faults at the statement and with the values of IEC 61131-3
(an array index outside the subrange is an error, 6.5.2.3)."""

from __future__ import annotations

import pytest

from plc.runtime import load

SRC = """
TYPE ST_Slot : STRUCT Id : UDINT; State : INT; END_STRUCT; END_TYPE
TYPE T_Slots : ARRAY[0..7] OF ST_Slot; END_TYPE
TYPE ST_List : STRUCT Slot : T_Slots; Count : INT; END_STRUCT; END_TYPE
TYPE T_Lists : ARRAY[0..2] OF ST_List; END_TYPE
FUNCTION F_Find : INT
VAR_IN_OUT Lists : T_Lists; END_VAR
VAR_INPUT ListIndex : INT; Id : UDINT; Last : INT; END_VAR
VAR i : INT; END_VAR
F_Find := -1;
FOR i := 0 TO Last DO
    IF Lists[ListIndex].Slot[i].State = 1 AND Lists[ListIndex].Slot[i].Id = Id THEN
        F_Find := i;
        EXIT;
    END_IF;
END_FOR;
END_FUNCTION
PROGRAM main
VAR
    Lists : T_Lists;
    Found : INT;
    After : INT;
    Sum : DINT;
    ListIndex : INT := 1;
    Last : INT := 7;
    First : INT := 0;
    j : INT;
END_VAR
Lists[1].Slot[5].State := 1;
Lists[1].Slot[5].Id := 42;
Lists[2].Slot[7].State := 1;
Lists[2].Slot[7].Id := 42;
Found := F_Find(Lists := Lists, ListIndex := ListIndex, Id := 42, Last := Last);
Sum := 0;
FOR j := First TO Last DO
    Sum := Sum + UDINT_TO_DINT(Lists[ListIndex].Slot[j].Id) + INT_TO_DINT(j);
END_FOR;
After := j;
END_PROGRAM
"""


def _run(**init: int):  # noqa: ANN202
    rt = load(sources={"s.st": SRC})
    for name, value in init.items():
        rt.set(f"main.{name}", value)
    rt.scan(1)
    return rt


@pytest.mark.parametrize(
    ("init", "found", "total"),
    [
        ({}, 5, 42 + sum(range(8))),  # range and index inside the bounds: the unchecked copy
        ({"ListIndex": 2}, 7, 42 + sum(range(8))),
        ({"Last": 4}, -1, sum(range(5))),  # a shorter range: not found
        ({"First": 3, "Last": 2}, -1, 0),  # empty range
    ],
)
def test_runtime_bounds_give_the_same_results(init: dict, found: int, total: int) -> None:
    rt = _run(**init)
    assert rt.state == "RUN", rt.fault
    assert rt.get("main.Found") == found
    assert rt.get("main.Sum") == total
    assert rt.get("main.After") == init.get("Last", 7) + 1  # one step past the end


@pytest.mark.parametrize(
    ("init", "message", "line_text", "found"),
    [
        # F_Find exits at slot 5 before its index reaches 8; the program's loop faults at 8
        ({"Last": 8}, "index 8 out of range 0..7", "Lists[ListIndex].Slot[j].Id", 5),
        # nothing in list 0: F_Find itself reaches slot 8
        ({"Last": 8, "ListIndex": 0}, "index 8 out of range 0..7", "Slot[i].State = 1", 0),
        ({"ListIndex": 3}, "index 3 out of range 0..2", "Slot[i].State = 1", 0),
        ({"First": -1}, "index -1 out of range 0..7", "Lists[ListIndex].Slot[j].Id", 5),
    ],
)
def test_an_index_out_of_range_still_faults(
    init: dict, message: str, line_text: str, found: int
) -> None:
    rt = _run(**init)
    assert rt.state == "FAULT"
    assert message in rt.fault.message
    assert line_text in SRC.splitlines()[rt.fault.line - 1]
    assert rt.get("main.Found") == found
