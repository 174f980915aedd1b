"""F_ListScanAdd (the one pass an ADD makes over a list) gives what F_ListFindId, F_ListConflict
and the first free slot (the former F_ListFindFree) give one after the other, on random lists:
full, half full, with the id present or not, lanes crowded or free."""

from __future__ import annotations

import random

import pytest

from plc.runtime import load
from plc.sources import APP_DIR

QUERIES = 24


def _program(rng: random.Random, fill: float) -> tuple[str, list[tuple[int, int, int, int]]]:
    lines = []
    pending = 0
    for i in range(64):
        if rng.random() < fill:
            pending += 1
            lines.append(
                f"Lists[1].Slot[{i}].State := TS_PENDING; Lists[1].Slot[{i}].Id := {rng.randint(1, 90)}; "
                f"Lists[1].Slot[{i}].Lane := {rng.randint(0, 8)}; "
                f"Lists[1].Slot[{i}].FireUs := {rng.randint(0, 400) * 1000}; "
                f"Lists[1].Slot[{i}].DurationMs := {rng.randint(1, 60)};"
            )
    lines.append(f"Lists[1].PendingCount := {pending};")
    queries = [
        (rng.randint(1, 90), rng.randint(0, 8), rng.randint(0, 400) * 1000, rng.randint(1, 60))
        for _ in range(QUERIES)
    ]
    body = ["IF NOT Done THEN", *lines]
    for q, (qid, lane, fire, dur) in enumerate(queries):
        args = (
            f"Lists := Lists, ListIndex := 1, Capacity := 64, Lane := {lane}, FireUs := {fire}, "
            f"OccupancyUs := F_OccupancyUs(IsSpray := Spray, DurationMs := {dur}, "
            f"CylExtendUs := 40000, CylRetractUs := 30000, NozzleMinOffUs := 20000), "
            f"IsSpray := Spray, CylExtendUs := 40000, CylRetractUs := 30000, NozzleMinOffUs := 20000"
        )
        body += [
            f"Slot[{q}] := F_ListScanAdd({args}, Id := {qid}, Conflict => Conflict[{q}], FreeSlot => Free[{q}]);",
            f"RefSlot[{q}] := F_ListFindId(Lists := Lists, ListIndex := 1, Id := {qid}, Capacity := 64);",
            f"RefConflict[{q}] := F_ListConflict({args}, ExcludeSlot := -1);",
        ]
    body += ["Done := TRUE;", "END_IF;"]
    src = (
        "PROGRAM main\nVAR\n    Lists : T_Lists;\n    Done : BOOL;\n    Spray : BOOL;\n"
        f"    Slot, RefSlot, Free : ARRAY[0..{QUERIES - 1}] OF INT;\n"
        f"    Conflict, RefConflict : ARRAY[0..{QUERIES - 1}] OF BOOL;\nEND_VAR\n"
        + "\n".join(body)
        + "\nEND_PROGRAM\n"
    )
    return src, queries


@pytest.mark.parametrize(
    ("seed", "fill", "spray"), [(1, 1.0, False), (2, 0.5, False), (3, 0.9, True), (4, 0.2, True)]
)
def test_one_pass_equals_the_three_searches(seed: int, fill: float, spray: bool) -> None:
    rng = random.Random(seed)
    src, queries = _program(rng, fill)
    rt = load(
        [str(APP_DIR / "DUTs"), str(APP_DIR / "POUs" / "Functions")], sources={"main.st": src}
    )
    rt.set("main.Spray", spray)
    rt.scan(1)
    assert rt.state == "RUN", rt.fault
    states = [s["State"] for s in rt.get("main.Lists")[1]["Slot"]]
    first_free = next((i for i, s in enumerate(states) if s == "TS_FREE"), -1)
    slot, ref = rt.get("main.Slot"), rt.get("main.RefSlot")
    conflict, ref_conflict = rt.get("main.Conflict"), rt.get("main.RefConflict")
    free = rt.get("main.Free")
    assert slot == ref
    for q in range(len(queries)):
        if slot[q] < 0:  # the pass stops at an id found: Conflict and FreeSlot are not used then
            assert conflict[q] == ref_conflict[q], q
            assert free[q] == first_free, q
    assert any(s >= 0 for s in slot) and any(s < 0 for s in slot)  # both paths were taken
    assert any(ref_conflict[q] for q in range(QUERIES) if slot[q] < 0) or fill < 0.5
