"""Reading the ST sources of an export: parsed once, ordered by dependency, checked for a target.

Every exporter works on a :class:`SourceSet`: the files of the application plus those of one
platform adapter, each parsed by the soft PLC's parser (syntax only: an adapter may call vendor
functions the soft PLC does not know), and ordered so that each file comes after every type or
POU it names, the configuration last. Strict compilers (MatIEC without ``-p``) need that order;
the file order on disk does not matter.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from plc.runtime import ast as A
from plc.runtime.diagnostics import Diagnostic
from plc.runtime.parser import parse_text

_COMMENT = re.compile(r"\(\*.*?\*\)|//[^\n]*", re.DOTALL)
_WORD = re.compile(r"\b[A-Za-z_]\w*\b")


class ExportError(ValueError):
    """What a target cannot take: one ``file:line: message`` per problem, every one."""

    def __init__(self, problems: Iterable[str]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


@dataclass(eq=False)
class Source:
    """One .st file: its text, its parse, the names it declares and the names it uses."""

    path: Path
    text: str
    unit: A.SourceFile
    declares: list[str]
    uses: set[str] = field(default_factory=set)

    @property
    def is_configuration(self) -> bool:
        return bool(self.unit.configurations)

    def line_text(self, line: int) -> str:
        lines = self.text.splitlines()
        return lines[line - 1] if 0 < line <= len(lines) else ""


def strip_comments(text: str) -> str:
    """Comments replaced by spaces of the same length (line numbers and columns kept)."""
    return _COMMENT.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), text)


def expand(paths: Iterable[Path]) -> list[Path]:
    """Files as given; a directory means every ``.st`` file below it, sorted."""
    out: list[Path] = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            out.extend(sorted(q for q in p.rglob("*.st") if q.is_file()))
        elif p.is_file():
            out.append(p)
        else:
            raise ExportError([f"{p}: no such file or directory"])
    return out


def read(paths: Iterable[Path]) -> list[Source]:
    """Parse every file; syntax errors raise :class:`ExportError` with every diagnostic."""
    sources: list[Source] = []
    problems: list[str] = []
    for path in expand(paths):
        text = path.read_text(encoding="utf-8")
        diags: list[Diagnostic] = []
        unit = parse_text(text, str(path), diags)
        problems += [str(d) for d in diags if d.severity == "error"]
        declares = (
            [t.name for t in unit.types]
            + [p.name for p in unit.pous]
            + [c.name for c in unit.configurations]
        )
        if not declares and not diags:
            problems.append(
                f"{path}:1: expected a TYPE, FUNCTION, FUNCTION_BLOCK, PROGRAM or CONFIGURATION"
            )
        sources.append(Source(path, text, unit, declares))
    if problems:
        raise ExportError(problems)
    _check_unique(sources)
    by_name = {n.upper(): s for s in sources for n in s.declares}
    for s in sources:
        words = {w.upper() for w in _WORD.findall(strip_comments(s.text))}
        s.uses = {w for w in words if w in by_name and by_name[w] is not s}
    return sources


def _check_unique(sources: list[Source]) -> None:
    seen: dict[str, Path] = {}
    problems = []
    for s in sources:
        for n in s.declares:
            if n.upper() in seen:
                problems.append(f"{s.path}:1: {n} is already declared in {seen[n.upper()]}")
            seen.setdefault(n.upper(), s.path)
    if problems:
        raise ExportError(problems)


def dependency_order(sources: list[Source]) -> list[Source]:
    """Each file after every file whose names it uses; configurations last; otherwise by path.

    A cycle (two files that name each other) raises :class:`ExportError` naming the chain.
    """
    by_name = {n.upper(): s for s in sources for n in s.declares}
    out: list[Source] = []
    state: dict[int, int] = {}

    def visit(s: Source, chain: tuple[Source, ...]) -> None:
        if state.get(id(s)) == 2:
            return
        if state.get(id(s)) == 1:
            names = " -> ".join(c.path.name for c in (*chain, s))
            raise ExportError([f"{s.path}:1: circular references: {names}"])
        state[id(s)] = 1
        for dep in sorted({by_name[u] for u in s.uses}, key=lambda d: str(d.path)):
            visit(dep, (*chain, s))
        state[id(s)] = 2
        out.append(s)

    for s in sorted(sources, key=lambda q: (q.is_configuration, str(q.path))):
        visit(s, ())
    return out


def undeclared_before_use(sources: list[Source]) -> list[str]:
    """For a sequence already ordered: every use of a name declared only later (empty = valid)."""
    declared: set[str] = set()
    later = {n.upper(): s for s in sources for n in s.declares}
    problems = []
    for s in sources:
        for u in sorted(s.uses):
            if u not in declared and later[u] is not s:
                problems.append(f"{s.path}: uses {u}, declared later in {later[u].path}")
        declared |= {n.upper() for n in s.declares}
    return problems


def configuration(sources: list[Source]) -> tuple[Source, A.Configuration]:
    """The one CONFIGURATION of the set."""
    found = [(s, c) for s in sources for c in s.unit.configurations]
    if len(found) != 1:
        where = ", ".join(str(s.path) for s, _ in found) or "none found"
        raise ExportError([f"expected exactly one CONFIGURATION in the sources ({where})"])
    return found[0]


def pous(sources: list[Source]) -> dict[str, tuple[Source, A.POU]]:
    return {p.name.upper(): (s, p) for s in sources for p in s.unit.pous}


def types(sources: list[Source]) -> dict[str, tuple[Source, A.TypeDecl]]:
    return {t.name.upper(): (s, t) for s in sources for t in s.unit.types}


def body_text(src: Source, pou: A.POU) -> str:
    """The statements of a POU as written: after its last END_VAR, up to its END_ keyword."""
    lines = src.text.splitlines()
    end = pou.end_pos.line if pou.end_pos else len(lines)
    region = strip_comments("\n".join(lines[pou.pos.line - 1 : end - 1]))
    starts = [m.end() for m in re.finditer(r"\bEND_VAR\b", region)]
    offset = starts[-1] if starts else region.find("\n") + 1
    start_line = pou.pos.line + region[:offset].count("\n")
    first = lines[start_line - 1][len(region[:offset].rsplit("\n", 1)[-1]) :]
    body = "\n".join([first, *lines[start_line : end - 1]])
    return body.strip("\n") + "\n"
