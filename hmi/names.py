"""Names for the PLC's numeric codes, read from the PLC program's own declarations.

The PLC reports a latched fault as a number (``FaultCode``, values of ``E_Fault``) and answers a
manual check with a number (``ManualResult[1]``, values of ``E_ManualResult``). The meaning of each
number is declared once, in the ST enumerations under ``plc/st_src/``; the HMI reads it from there
rather than keeping a second table. When the program is not found (an HMI installed without the
PLC sources) the page shows the bare number.

Only the plain IEC form of an enumerated type is read::

    TYPE E_Fault : (
        None := 0,          (* comment *)
        WatchdogTimeout := 1
    ) END_TYPE;

Members without an explicit value count on from the previous one, as IEC 61131-3 says. The
comment after a member is kept as its human-readable text (shown to the technician).
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

from plc.interface import Mode

logger = logging.getLogger(__name__)

DEFAULT_ST_DIR = Path(__file__).resolve().parent.parent / "plc" / "st_src"
"""Where the PLC program lives in a checkout of the repository."""

MODE_NAMES: dict[int, str] = {int(mode): mode.name for mode in Mode}
"""Values of the PLC's ``Mode`` word (``E_Mode`` through ``plc.interface``)."""

_TOKEN = re.compile(
    r"(?P<comment>\(\*.*?\*\)|//[^\n]*)|(?P<assign>:=)|(?P<word>[A-Za-z_]\w*)"
    r"|(?P<int>[-+]?\d+)|(?P<punct>[:(),;])|(?P<space>\s+)|(?P<other>.)",
    re.DOTALL,
)


@dataclass(frozen=True)
class EnumMember:
    """One member of an enumerated type: its value, name and trailing comment (may be "")."""

    value: int
    name: str
    text: str = ""


def _tokens(text: str) -> list[tuple[str, str]]:
    out = []
    for m in _TOKEN.finditer(text):
        kind = m.lastgroup or "other"
        if kind != "space":
            out.append((kind, m.group()))
    return out


def _comment_text(raw: str) -> str:
    body = raw[2:-2] if raw.startswith("(*") else raw[2:]
    return " ".join(body.split())


def parse_enum_members(text: str, type_name: str, source: str = "<st>") -> list[EnumMember] | None:
    """The members of ``TYPE type_name : (...)`` in ``text``, with the comment after each.

    Returns None when the type is not declared in ``text``. Raises ValueError naming ``source``
    and the member when a member cannot be read.
    """
    toks = _tokens(text)
    code = [(i, t) for i, t in enumerate(toks) if t[0] != "comment"]
    start = None
    for k in range(len(code) - 2):
        (_, a), (_, b) = code[k][1], code[k + 1][1]
        if a.lower() == type_name.lower() and b == ":" and code[k][1][0] == "word":
            j = k + 2
            if code[j][1][0] == "word" and j + 1 < len(code) and code[j + 1][1][1] == "(":
                j += 1  # base type: TYPE E_X : INT (...)
            if code[j][1][1] == "(":
                start = code[j][0] + 1
                break
    if start is None:
        return None
    members: list[EnumMember] = []
    pending: list[tuple[str, str]] = []  # code tokens of the member being read
    comment = ""
    next_value = 0

    def finish() -> None:
        nonlocal next_value, pending, comment
        if not pending:
            return
        words = [v for _, v in pending]
        if len(words) == 1 and pending[0][0] == "word":
            value = next_value
        elif (
            len(words) == 3
            and pending[0][0] == "word"
            and words[1] == ":="
            and pending[2][0] == "int"
        ):
            value = int(words[2])
        else:
            raise ValueError(
                f"{source}: {type_name}: cannot read enumeration member {' '.join(words)!r}, "
                "expected NAME or NAME := INTEGER"
            )
        members.append(EnumMember(value, words[0], comment))
        next_value = value + 1
        pending, comment = [], ""

    i = start
    while i < len(toks):
        kind, val = toks[i]
        if kind == "comment":
            if members and not pending and not comment and members[-1].text == "":
                # a comment after "NAME," belongs to NAME
                last = members.pop()
                members.append(EnumMember(last.value, last.name, _comment_text(val)))
            elif pending:
                comment = comment or _comment_text(val)
        elif val == ",":
            finish()
        elif val == ")":
            finish()
            return members
        else:
            pending.append((kind, val))
        i += 1
    raise ValueError(f"{source}: {type_name}: enumeration not closed with ')'")


def parse_enum(text: str, type_name: str, source: str = "<st>") -> dict[int, str] | None:
    """The members of ``TYPE type_name : (...)`` in ``text`` as ``{value: name}`` (None: absent)."""
    members = parse_enum_members(text, type_name, source)
    return None if members is None else {m.value: m.name for m in members}


def load_enum_members(type_name: str, st_dir: Path | None = None) -> dict[int, EnumMember]:
    """Find ``type_name`` in the ``.st`` files under ``st_dir``; empty when it is not declared."""
    root = st_dir if st_dir is not None else DEFAULT_ST_DIR
    if not root.is_dir():
        logger.info("PLC sources %s not found: %s codes shown as numbers", root, type_name)
        return {}
    # One POU or type per file, the file named after it (CONTRIBUTING.md): look there first.
    files = sorted(root.rglob(f"{type_name}.st")) + sorted(root.rglob("*.st"))
    for path in files:
        try:
            text = path.read_text(encoding="utf-8", errors="replace")
        except OSError as exc:
            logger.warning("cannot read %s: %s", path, exc.strerror)
            continue
        try:
            members = parse_enum_members(text, type_name, str(path))
        except ValueError as exc:
            logger.warning("%s", exc)
            continue
        if members is not None:
            logger.info("%s: %d names read from %s", type_name, len(members), path)
            return {m.value: m for m in members}
    logger.info("%s not declared under %s: codes shown as numbers", type_name, root)
    return {}


def load_enum(type_name: str, st_dir: Path | None = None) -> dict[int, str]:
    """``{value: name}`` of ``type_name`` under ``st_dir`` (see :func:`load_enum_members`)."""
    return {v: m.name for v, m in load_enum_members(type_name, st_dir).items()}


def code_name(names: dict[int, str], code: int) -> str:
    """``"3 WatchdogTimeout"``, or ``"3"`` when the number has no name."""
    name = names.get(code)
    return f"{code} {name}" if name else str(code)
