"""docs/register-map.md is what the generator makes of the located variables, and every name of
the interface contract (docs/plc-interface.md) is a located variable of the program."""

from __future__ import annotations

import re

from plc.regmap import DEFAULT_OUTPUT, REPO, load_registers, registers_of, render
from testkit.appdriver import AppPlc


def test_register_map_is_up_to_date() -> None:
    generated = render(load_registers())
    committed = DEFAULT_OUTPUT.read_text(encoding="utf-8")
    assert committed == generated, "docs/register-map.md is out of date: run python -m plc.regmap"


def test_interface_names_are_located_variables(plc: AppPlc) -> None:
    text = (REPO / "docs" / "plc-interface.md").read_text(encoding="utf-8")
    names = set(re.findall(r"^\| `([A-Za-z]\w*)` \| `", text, re.MULTILINE))
    located = {r.name for r in registers_of(plc.rt.located)}
    assert len(names) > 30
    assert names <= located, f"in docs/plc-interface.md but not located: {sorted(names - located)}"
    assert located <= names, f"located but not in docs/plc-interface.md: {sorted(located - names)}"


def test_addresses_do_not_overlap(plc: AppPlc) -> None:
    used: dict[tuple[str, int], str] = {}
    for r in registers_of(plc.rt.located):
        for a in range(r.first, r.last + 1):
            assert (r.table, a) not in used, (
                f"{r.name} overlaps {used[(r.table, a)]} at {r.table} {a}"
            )
            used[(r.table, a)] = r.name
    mbx = next(r for r in registers_of(plc.rt.located) if r.name == "MbxRequest")
    assert mbx.last - mbx.first + 1 == 122  # one FC16 write (limit 123)
