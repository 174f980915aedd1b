"""Register map of the PLC program, generated from its located variables.

    python -m plc.regmap                  # writes docs/register-map.md
    python -m plc.regmap --check          # exit 1 when docs/register-map.md is not up to date
    python -m plc.regmap --output -       # print it

The addresses come from the soft PLC's parser and checker (``plc.runtime.load(...).located``),
never from a hand-kept table; the comments are the trailing ``(* ... *)`` of each declaration and
the code tables are the ST enumerations (values by position, as IEC 61131-3 counts them).
OpenPLC's Modbus map: ``%IX b.x`` discrete input ``b*8+x``, ``%QX b.x`` coil ``b*8+x``, ``%IW n``
input register ``n``, ``%QW n`` holding ``n``, ``%MW n`` holding ``1024+n``, ``%MD n`` holding
``2048+2n``, ``%ML n`` holding ``4096+4n``, multi-word values high word first.
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plc.sources import REPO, softplc_program

logger = logging.getLogger(__name__)

DEFAULT_SOURCES = tuple(softplc_program())
DEFAULT_OUTPUT = REPO / "docs" / "register-map.md"

TABLE_NAMES = {
    "discrete_inputs": "discrete input",
    "coils": "coil",
    "input_registers": "input register",
    "holding_registers": "holding register",
}
TABLE_ORDER = ("discrete input", "coil", "input register", "holding register")
ENUMS = ("E_TargetResult", "E_Fault", "E_ManualResult", "E_Mode")

_DECL = re.compile(
    r"^\s*(?P<name>[A-Za-z_]\w*)\s+AT\s+%(?P<loc>[IQM][XBWDL]?[\d.]+)\s*:\s*(?P<type>[^;]+);"
    r"[ \t]*(?:\(\*(?P<comment>.*?)\*\))?",
    re.MULTILINE,
)
_COMMENT = re.compile(r"\(\*.*?\*\)", re.DOTALL)


@dataclass(frozen=True)
class Register:
    """One located variable in OpenPLC's Modbus tables."""

    name: str
    location: str  # "%MW0"
    type_name: str  # element type, e.g. WORD
    count: int  # elements (1 for a scalar)
    table: str  # one of TABLE_ORDER
    first: int  # first Modbus address (bit or register)
    words: int  # registers per element, 0 for bits
    comment: str

    @property
    def last(self) -> int:
        return self.first + max(self.words, 1) * self.count - 1

    def element(self, index: int) -> int:
        """Modbus address of element ``index`` (its first register for multi-word types)."""
        if not 0 <= index < self.count:
            raise IndexError(f"{self.name}[{index}] outside 0..{self.count - 1}")
        return self.first + index * max(self.words, 1)


def _element_type(type_name: str) -> str:
    return str(type_name).upper().rsplit(" OF ", 1)[-1].strip()


def _location_text(var: Any) -> str:
    area = str(var.area).upper()
    if area.endswith("X"):
        return f"%{area}{var.address}.{var.bit or 0}"
    return f"%{area}{var.address}"


def registers_of(located: Sequence[Any], comments: dict[str, str] | None = None) -> list[Register]:
    """Located variables (``rt.located``) as :class:`Register` rows, with the Modbus addresses of
    the soft PLC's own map (``plc.runtime.modbus_map``), sorted by table and address."""
    from plc.runtime import modbus_map

    comments = comments or {}
    by_name = {str(v.name): v for v in located}
    regs = []
    for point in modbus_map(list(located)):
        var = by_name[point.name]
        bare = point.name.split(".")[-1]
        regs.append(
            Register(
                name=bare,
                location=_location_text(var),
                type_name=_element_type(var.type_name),
                count=int(var.count or 1),
                table=TABLE_NAMES[point.table],
                first=point.address,
                words=point.words,
                comment=comments.get(bare.upper(), ""),
            )
        )
    return sorted(regs, key=lambda r: (TABLE_ORDER.index(r.table), r.first))


def declaration_comments(paths: Iterable[Path]) -> dict[str, str]:
    """Trailing comment of every ``NAME AT %.. : TYPE;`` declaration, by upper-case name."""
    out: dict[str, str] = {}
    for path in _st_files(paths):
        text = path.read_text(encoding="utf-8", errors="replace")
        for m in _DECL.finditer(text):
            out[m.group("name").upper()] = " ".join((m.group("comment") or "").split())
    return out


def enum_members(paths: Iterable[Path], type_name: str) -> list[str]:
    """Members of ``TYPE type_name : (A, B, ...)`` in declaration order (value = position)."""
    pattern = re.compile(rf"\b{re.escape(type_name)}\s*:\s*\((?P<body>[^)]*)\)", re.IGNORECASE)
    for path in _st_files(paths):
        text = _COMMENT.sub(" ", path.read_text(encoding="utf-8", errors="replace"))
        m = pattern.search(text)
        if m:
            return [p.strip() for p in m.group("body").split(",") if p.strip()]
    raise ValueError(f"enumeration {type_name} not found in {[str(p) for p in paths]}")


def _st_files(paths: Iterable[Path]) -> list[Path]:
    files: list[Path] = []
    for p in paths:
        p = Path(p)
        files.extend(sorted(p.rglob("*.st")) if p.is_dir() else [p])
    return files


def load_registers(sources: Sequence[Path] = DEFAULT_SOURCES) -> list[Register]:
    """Load the program on the soft PLC's checker and map every located variable."""
    from plc.runtime import load

    rt = load([str(s) for s in sources], clock="virtual")
    return registers_of(rt.located, declaration_comments(sources))


# What a Modbus write to a located variable does, by area letter (see render's text)
_WRITE_RULE = {"I": "no (input)", "Q": "refused (program's output)", "M": "yes (memory)"}


def _md_table(rows: list[list[str]], header: list[str]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows]
    return lines


def render(regs: Sequence[Register], sources: Sequence[Path] = DEFAULT_SOURCES) -> str:
    """The Markdown text of docs/register-map.md."""
    rel = [
        str(Path(s).resolve().relative_to(REPO))
        if Path(s).resolve().is_relative_to(REPO)
        else str(s)
        for s in sources
    ]
    out = [
        "# Register map of the PLC program",
        "",
        "Generated by `python -m plc.regmap` from the located variables of "
        + ", ".join(f"`{r}`" for r in rel)
        + " (the soft PLC's checker gives the addresses). Do not edit: change the ST declarations "
        "and run the generator; `plc/tests/test_regmap.py` fails when this file is out of date. "
        "Meaning of each variable: `docs/plc-interface.md`; behaviour: `docs/plc-application.md`.",
        "",
        "OpenPLC's map: `%IX b.x` discrete input b*8+x, `%QX b.x` coil b*8+x, `%IW n` input "
        "register n, `%QW n` holding n, `%MW n` holding 1024+n, `%MD n` holding 2048+2n, "
        "`%ML n` holding 4096+4n. DINT/UDINT/DWORD take 2 registers and LINT 4, high word first.",
        "",
        "**Who writes what** (column *Modbus write*): outputs belong to the program. A located "
        "output (`%QX`, `%QW`) is written by the program alone: the soft PLC answers a Modbus "
        "write that touches one of its addresses (FC 5, 6, 15, 16, 22, or the write of FC 23) "
        "with exception 2 (illegal data address) and writes nothing, so neither the program's "
        "logic (the on-time guard reads the valves back) nor a reader between two scans sees a "
        "client's value. The PC's side is memory (`%MW`, `%MD`): the gateway writes it, the "
        "program reads it. Status kept in memory (`%MD`, `%ML`: counters, clocks) is memory too: "
        "a write is accepted and the program's next scan overwrites it; no decision of the "
        "program reads it back. Inputs (`%IX`) cannot be written over Modbus. OpenPLC v3 accepts "
        "the write: its Modbus server writes the located variable itself "
        "(`webserver/core/modbus.cpp`, `*bool_output[..] = value`), the program reads that "
        "value until it assigns the output again, and a reader sees it until the next scan "
        '(docs/softplc.md, "Outputs belong to the program").',
        "",
    ]
    for table in TABLE_ORDER:
        rows = []
        for r in regs:
            if r.table != table:
                continue
            span = str(r.first) if r.last == r.first else f"{r.first}..{r.last}"
            typ = r.type_name if r.count == 1 else f"ARRAY[0..{r.count - 1}] OF {r.type_name}"
            write = _WRITE_RULE[r.location[1]]
            rows.append([f"`{r.name}`", r.location, typ, span, write, r.comment])
        if rows:
            out += [f"## {table.capitalize()}s", ""]
            header = ["name", "ST", "type", "Modbus address", "Modbus write", "comment"]
            out += _md_table(rows, header)
            out.append("")
    out += _mailbox_section(regs)
    for enum in ENUMS:
        members = enum_members(sources, enum)
        out += [f"## `{enum}` codes", ""]
        out += _md_table([[str(i), m] for i, m in enumerate(members)], ["code", "member"])
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _mailbox_section(regs: Sequence[Register]) -> list[str]:
    by_name = {r.name: r for r in regs}
    req = by_name.get("MbxRequest")
    res = by_name.get("MbxResult")
    if req is None or res is None:
        return []
    header, record_words, records = 2, 10, (req.count - 2) // 10
    fields = [
        ("0", "operation: 1 ADD, 2 UPDATE, 3 CANCEL"),
        ("1", "list: 0 front stamp rank, 1 rear stamp rank, 2 sprayers"),
        ("2-3", "target id, UDINT, high word first (0 is invalid)"),
        ("4-7", "fire time, LINT microseconds on the PLC clock, high word first"),
        ("8", "lane 0..8"),
        ("9", "duration ms (sprayers 1..SprayMaxMs; ignored for cylinders)"),
    ]
    lines = [
        "## Mailbox protocol",
        "",
        f"One batch is one FC16 write of {req.count} registers at holding {req.first} "
        f"(`MbxRequest`): [0] sequence number 1..65535 (wraps to 1; 0 = empty) at {req.element(0)}, "
        f"[1] record count 0..{records} at {req.element(1)}, then {records} records of "
        f"{record_words} registers, record r at {req.element(header)} + {record_words}*r:",
        "",
    ]
    lines += _md_table(
        [
            [w, f"{req.element(header + int(w.split('-')[0]))}+{record_words}r", t]
            for w, t in fields
        ],
        ["word", "holding address", "content"],
    )
    lines += [
        "",
        "The PLC applies a batch at the start of the first scan in which `MbxRequest[0]` differs "
        "from the sequence it applied last (so a retried write of the same batch is applied once), "
        f"then publishes in `MbxResult` (holding {res.first}..{res.last}) [2+r] the result code "
        f"of record r (`E_TargetResult`, 0 beyond the count) at {res.element(2)}+r, [1] the count "
        f"at {res.element(1)} and [0] the sequence at {res.element(0)}. Wait for `MbxResult[0]` "
        "to equal the sequence written before writing the next batch: a batch overwritten before a "
        "scan saw it is lost (never half-applied). Ids are remembered after they fire, are missed, "
        "cancelled or cleared, so a retry in a new batch answers DUPLICATE, never a second shot.",
        "",
    ]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m plc.regmap", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--output", default=str(DEFAULT_OUTPUT), help="file to write, '-' for stdout"
    )
    parser.add_argument(
        "--check", action="store_true", help="exit 1 when the file differs from the generated text"
    )
    parser.add_argument(
        "sources",
        nargs="*",
        help="ST files/directories (default: the application and the soft PLC adapter)",
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s %(levelname)s %(message)s")
    sources = [Path(s) for s in args.sources] or list(DEFAULT_SOURCES)
    text = render(load_registers(sources), sources)
    if args.output == "-":
        sys.stdout.write(text)
        return 0
    out = Path(args.output)
    if args.check:
        current = out.read_text(encoding="utf-8") if out.exists() else ""
        if current != text:
            logger.error("%s is out of date: run python -m plc.regmap", out)
            return 1
        logger.info("%s is up to date", out)
        return 0
    out.write_text(text, encoding="utf-8")
    logger.info("wrote %s (%d located variables)", out, text.count("\n| `"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
