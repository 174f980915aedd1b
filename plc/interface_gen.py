"""Generate ``plc/interface.py``, the PLC interface's codes, bits and layout constants for the
Python side, from the ST program (the single source), read by the soft PLC's parser.

    python -m plc.interface_gen            # writes plc/interface.py
    python -m plc.interface_gen --check    # exit 1 when plc/interface.py is not up to date

What is read (``plc/st_src/app``):

- the code enumerations (``E_TargetResult``, ``E_Fault``, ``E_ManualResult``, ``E_Mode``,
  ``E_TargetOutcome``): the register value of each member is what its code function
  (``F_TargetResultCode`` ...) writes for it, which must equal its position (IEC 61131-3's
  count, which docs/register-map.md shows); a member the function does not map, or maps to
  another value, is an error here;
- the names of the counters per list, in the order ``PRG_Main`` writes them to ``ListCounters``;
- the integer constants of ``GVL_Param`` (``VAR_GLOBAL CONSTANT`` of the configuration): those
  with a group prefix become one ``IntEnum`` / ``IntFlag`` each (``MbxOpAdd`` ->
  ``MbxOp.ADD``, ``StatusBitAuto`` -> ``StatusBit.AUTO``), the others module constants
  (``MbxMaxRecords`` -> ``MBX_MAX_RECORDS``).

``plc/tests/test_interface.py`` fails when the file and the ST differ.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from plc.sources import APP_DIR, REPO

OUTPUT = REPO / "plc" / "interface.py"

CODE_ENUMS = (
    # (Python class, ST enumeration, member prefix, code function)
    ("TargetResult", "E_TargetResult", "TR_", "F_TargetResultCode"),
    ("Fault", "E_Fault", "FLT_", "F_FaultCode"),
    ("ManualResult", "E_ManualResult", "MR_", "F_ManualResultCode"),
    ("Mode", "E_Mode", "MODE_", "F_ModeCode"),
    ("TargetOutcome", "E_TargetOutcome", "OC_", "F_TargetOutcomeCode"),
)
CONSTANT_GROUPS = (
    # (Python class, GVL_Param prefix, base class)
    ("MbxOp", "MbxOp", "IntEnum"),
    ("ManualKind", "ManualKind", "IntEnum"),
    ("ListIndex", "ListIndex", "IntEnum"),
    ("CommandBit", "CommandBit", "IntFlag"),
    ("StatusBit", "StatusBit", "IntFlag"),
)


class InterfaceError(ValueError):
    """The ST program does not declare the interface the way this generator reads it."""


@dataclass(frozen=True)
class Member:
    name: str
    value: int
    comment: str = ""


def snake(name: str) -> str:
    """``MbxMaxRecords`` -> ``MBX_MAX_RECORDS``, ``ClockSyncValid`` -> ``CLOCK_SYNC_VALID``."""
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", "_", name).upper()


def _parse(paths: Sequence[Path]) -> list:
    from plc.runtime.diagnostics import CheckError
    from plc.runtime.parser import collect_files, parse_text

    diags: list = []
    files = []
    for f in collect_files(list(paths)):
        files.append(parse_text(f.read_text(encoding="utf-8"), str(f), diags))
    if any(d.severity == "error" for d in diags):
        raise CheckError(diags)
    return files


def _trailing_comment(path: str, line: int) -> str:
    text = Path(path).read_text(encoding="utf-8").splitlines()[line - 1]
    m = re.search(r"\(\*(.*?)\*\)", text)
    return " ".join(m.group(1).split()) if m else ""


def _code_function(pou, enum_name: str) -> dict[str, int]:
    """``{member: register value}`` of a ``CASE Value OF member: F := n; ... ELSE F := n``."""
    from plc.runtime import ast as A

    case = next((s for s in pou.body if isinstance(s, A.Case)), None)
    if case is None:
        raise InterfaceError(f"{pou.name}: no CASE over {enum_name}")

    def value_of(body) -> int:
        if len(body) != 1 or not isinstance(body[0], A.Assign):
            raise InterfaceError(f"{pou.name}: each branch must be one assignment")
        v = body[0].value
        if not (isinstance(v, A.Literal) and v.kind == "int"):
            raise InterfaceError(f"{pou.name}: each branch must assign an integer literal")
        return int(v.value)

    out: dict[str, int] = {}
    for labels, body in case.elements:
        for label in labels:
            if not isinstance(label.lo, A.Name) or label.hi is not None:
                raise InterfaceError(f"{pou.name}: labels must be members of {enum_name}")
            out[label.lo.name] = value_of(body)
    if case.else_body is not None:
        out["<else>"] = value_of(case.else_body)
    return out


def read_interface(paths: Sequence[Path] = (APP_DIR,)) -> dict[str, object]:
    """What the ST says: ``enums`` (class -> (ST name, [Member])), ``groups`` (class -> (base,
    [Member])), ``constants`` ([Member]) of GVL_Param."""
    from plc.runtime import ast as A

    files = _parse(paths)
    types = {t.name: t for f in files for t in f.types}
    pous = {p.name: p for f in files for p in f.pous}
    enums: dict[str, tuple[str, list[Member]]] = {}
    for cls, st_name, prefix, func in CODE_ENUMS:
        decl = types.get(st_name)
        if decl is None or not isinstance(decl.spec, A.EnumTypeSpec):
            raise InterfaceError(f"{st_name}: enumeration not declared under {list(paths)}")
        if func not in pous:
            raise InterfaceError(f"{func}: code function of {st_name} not declared")
        codes = _code_function(pous[func], st_name)
        members = []
        for position, (name, init, pos) in enumerate(decl.spec.values):
            if init is not None:
                raise InterfaceError(f"{st_name}.{name}: values by position only (MatIEC)")
            if not name.startswith(prefix):
                raise InterfaceError(f"{st_name}.{name}: expected the prefix {prefix}")
            code = codes.get(name, codes.get("<else>"))
            if code != position:
                raise InterfaceError(
                    f"{func}: {name} is written as {code}, its position in {st_name} is "
                    f"{position} (docs/register-map.md shows positions)"
                )
            members.append(Member(name[len(prefix) :], code, _trailing_comment(pos.file, pos.line)))
        enums[cls] = (st_name, members)
    params: list[Member] = []
    for f in files:
        for conf in f.configurations:
            for block in conf.var_blocks:
                if block.kind != "VAR_GLOBAL" or not block.constant:
                    continue
                for decl in block.decls:
                    init = decl.init
                    if not (isinstance(init, A.Literal) and init.kind == "int"):
                        continue
                    for name, pos in decl.names:
                        params.append(
                            Member(name, int(init.value), _trailing_comment(pos.file, pos.line))
                        )
    if not params:
        raise InterfaceError(f"no VAR_GLOBAL CONSTANT (GVL_Param) under {list(paths)}")
    groups: dict[str, tuple[str, list[Member]]] = {}
    grouped: set[str] = set()
    for cls, prefix, base in CONSTANT_GROUPS:
        members = [
            Member(snake(p.name[len(prefix) :]), p.value, p.comment)
            for p in params
            if p.name.startswith(prefix) and p.name[len(prefix) : len(prefix) + 1].isupper()
        ]
        if not members:
            raise InterfaceError(f"GVL_Param has no {prefix}* constants")
        if base == "IntFlag":
            for mem in members:
                if mem.value <= 0 or mem.value & (mem.value - 1):
                    raise InterfaceError(f"{prefix}{mem.name}: {mem.value} is not one bit")
        if len({mem.value for mem in members}) != len(members):
            raise InterfaceError(f"GVL_Param {prefix}*: two constants share a value")
        groups[cls] = (base, members)
        grouped |= {p.name for p in params if p.name.startswith(prefix)}
    constants = [Member(snake(p.name), p.value, p.comment) for p in params if p.name not in grouped]
    counters = _list_counters(pous.get("PRG_Main"))
    per_list = next((c.value for c in constants if c.name == "COUNTERS_PER_LIST"), None)
    if len(counters) != per_list:
        raise InterfaceError(
            f"PRG_Main writes {len(counters)} ListCounters per list, CountersPerList is {per_list}"
        )
    return {"enums": enums, "groups": groups, "constants": constants, "counters": counters}


def _list_counters(main) -> list[str]:
    """The names of the counters per list, in register order: ``PRG_Main``'s assignments
    ``ListCounters[Base + k] := Lists[b].Name`` (``Base`` alone for k = 0), snake case."""
    from plc.runtime import ast as A

    if main is None:
        raise InterfaceError("PRG_Main not declared: the ListCounters layout is read from it")

    def walk(stmts):
        for st in stmts:
            yield st
            for attr in ("body", "else_body"):
                inner = getattr(st, attr, None)
                if isinstance(inner, list):
                    yield from walk(inner)
            if isinstance(st, A.If):
                for _, branch in st.branches:
                    yield from walk(branch)

    found: dict[int, str] = {}
    for st in walk(main.body):
        if not (
            isinstance(st, A.Assign)
            and isinstance(st.target, A.Index)
            and isinstance(st.target.base, A.Name)
            and st.target.base.name == "ListCounters"
        ):
            continue
        (index,) = st.target.indices
        if isinstance(index, A.Name):
            k = 0
        elif (
            isinstance(index, A.BinOp)
            and index.op == "+"
            and isinstance(index.right, A.Literal)
            and index.right.kind == "int"
        ):
            k = int(index.right.value)
        else:
            raise InterfaceError(f"PRG_Main: ListCounters index not Base [+ k] at {st.pos}")
        if not isinstance(st.value, A.Member):
            raise InterfaceError(f"PRG_Main: ListCounters[{k}] is not a list's counter at {st.pos}")
        if k in found:
            raise InterfaceError(f"PRG_Main: ListCounters[Base + {k}] written twice")
        found[k] = snake(st.value.name).lower()
    if sorted(found) != list(range(len(found))):
        raise InterfaceError(f"PRG_Main: ListCounters offsets {sorted(found)} are not 0..n-1")
    return [found[k] for k in range(len(found))]


def _doc(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"""', "'''")


def render(paths: Sequence[Path] = (APP_DIR,)) -> str:
    """The text of ``plc/interface.py``."""
    spec = read_interface(paths)
    out = [
        '"""The PLC interface for the Python side: result, fault, manual and mode codes, mailbox',
        "operations, manual kinds, list indices, command and status bits, and the layout constants",
        "of GVL_Param, as the ST program (plc/st_src/app) declares them.",
        "",
        "Generated by ``python -m plc.interface_gen`` from the ST with the soft PLC's parser: do not",
        "edit; change the ST and regenerate (plc/tests/test_interface.py fails when they differ).",
        '"""',
        "",
        "from enum import IntEnum, IntFlag",
        "",
    ]
    enums = spec["enums"]
    assert isinstance(enums, dict)
    for cls, (st_name, members) in enums.items():
        out += [
            "",
            f"class {cls}(IntEnum):",
            f'    """``{st_name}``: register value of each member."""',
            "",
        ]
        for mem in members:
            out.append(f"    {mem.name} = {mem.value}")
            if mem.comment:
                out.append(f'    """{_doc(mem.comment)}"""')
        out.append("")
    groups = spec["groups"]
    assert isinstance(groups, dict)
    for cls, (base, members) in groups.items():
        prefix = next(p for c, p, _ in CONSTANT_GROUPS if c == cls)
        # the first constant's comment speaks of the group (``(* StatusWord bits *)``)
        head = f": {members[0].comment}" if members[0].comment else ""
        out += ["", f"class {cls}({base}):", f'    """GVL_Param ``{prefix}*``{_doc(head)}."""', ""]
        for k, mem in enumerate(members):
            value = f"0x{mem.value:04X}" if base == "IntFlag" else str(mem.value)
            out.append(f"    {mem.name} = {value}")
            if mem.comment and k > 0:
                out.append(f'    """{_doc(mem.comment)}"""')
        out.append("")
    out += ["", "# The other integer constants of GVL_Param.", ""]
    constants = spec["constants"]
    assert isinstance(constants, list)
    for mem in constants:
        out.append(f"{mem.name} = {mem.value}")
        if mem.comment:
            out.append(f'"""{_doc(mem.comment)}"""')
    counters = spec["counters"]
    assert isinstance(counters, list)
    out += [
        "",
        "LIST_COUNTERS = (",
        *(f'    "{c}",' for c in counters),
        ")",
        '"""The ``COUNTERS_PER_LIST`` counters of each list in ``ListCounters``, in register order',
        '(as ``PRG_Main`` writes them)."""',
    ]
    return "\n".join(out).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m plc.interface_gen", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--check", action="store_true", help="exit 1 when the file is not up to date")
    ap.add_argument("--output", type=Path, default=OUTPUT)
    a = ap.parse_args(argv)
    text = render()
    if a.check:
        current = a.output.read_text(encoding="utf-8") if a.output.exists() else ""
        if current != text:
            sys.stderr.write(f"{a.output} is not up to date: run python -m plc.interface_gen\n")
            return 1
        return 0
    a.output.write_text(text, encoding="utf-8")
    sys.stdout.write(f"wrote {a.output}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
