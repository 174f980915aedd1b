"""What a strict IEC 61131-3 compiler (MatIEC, the compiler of OpenPLC and Beremiz) refuses.

The soft PLC accepts a wider language; an export to OpenPLC must not carry any of these, so they
are found before a file is written, each as ``file:line: what ... ; expected ...``:

- arrays of function-block instances (MatIEC rejects them; use arrays of structs);
- sized strings in declarations (``STRING[20]``);
- variables named like a standard function (``add``, ``sel`` ...);
- a function called as a statement (``F_Done();``): MatIEC needs the non-standard ``-i -b``;
- a located variable in a POU's VAR block beside ordinary variables;
- VAR_GLOBAL outside a CONFIGURATION or RESOURCE.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

from plc.runtime import ast as A

from .sources import Source

STANDARD_FBS = {"TON", "TOF", "TP", "R_TRIG", "F_TRIG", "CTU", "CTD", "CTUD", "SR", "RS"}
# IEC 61131-3 standard function names (clause 6.6.2.5) that MatIEC refuses as variable names
STANDARD_FUNCTIONS = {
    "ABS", "SQRT", "LN", "LOG", "EXP", "SIN", "COS", "TAN", "ASIN", "ACOS", "ATAN", "ADD", "MUL",
    "SUB", "DIV", "MOD", "EXPT", "MOVE", "SHL", "SHR", "ROR", "ROL", "AND", "OR", "XOR", "NOT",
    "SEL", "MAX", "MIN", "LIMIT", "MUX", "GT", "GE", "EQ", "LE", "LT", "NE", "LEN", "LEFT", "RIGHT",
    "MID", "CONCAT", "INSERT", "DELETE", "REPLACE", "FIND", "TRUNC",
}  # fmt: skip


def statements(body: list[A.Stmt]) -> Iterator[A.Stmt]:
    for st in body:
        yield st
        if isinstance(st, A.If):
            for _, b in st.branches:
                yield from statements(b)
            yield from statements(st.else_body or [])
        elif isinstance(st, A.Case):
            for _, b in st.elements:
                yield from statements(b)
            yield from statements(st.else_body or [])
        elif isinstance(st, A.For | A.While | A.Repeat):
            yield from statements(st.body)


def _specs(spec: A.TypeSpec) -> Iterator[A.TypeSpec]:
    yield spec
    if isinstance(spec, A.ArrayTypeSpec):
        yield from _specs(spec.element)
    elif isinstance(spec, A.StructTypeSpec):
        for f in spec.fields:
            yield from _specs(f.spec)


def _blocks(s: Source) -> Iterator[tuple[A.VarBlock, A.POU | None]]:
    for pou in s.unit.pous:
        for b in pou.var_blocks:
            yield b, pou
    for c in s.unit.configurations:
        for b in c.var_blocks:
            yield b, None
        for r in c.resources:
            for b in r.var_blocks:
                yield b, None
    for g in s.unit.globals:
        yield g.block, None


def strict_problems(sources: list[Source], extra_functions: Iterable[str] = ()) -> list[str]:
    """Every construct of ``sources`` that MatIEC (default flags) refuses; empty when none.

    ``extra_functions``: names of functions declared elsewhere (a runtime's natives, a test
    library) whose calls are checked too.
    """
    fbs = {p.name.upper() for s in sources for p in s.unit.pous if p.kind == "FUNCTION_BLOCK"}
    fbs |= STANDARD_FBS
    functions = {p.name.upper() for s in sources for p in s.unit.pous if p.kind == "FUNCTION"}
    functions |= {f.upper() for f in extra_functions}
    out: list[str] = []

    def spec_problems(where: str, spec: A.TypeSpec) -> None:
        for sp in _specs(spec):
            if isinstance(sp, A.StringTypeSpec) and sp.length is not None:
                out.append(
                    f"{where}: sized STRING; expected plain STRING (MatIEC rejects STRING[n])"
                )
            if (
                isinstance(sp, A.ArrayTypeSpec)
                and isinstance(sp.element, A.NamedTypeSpec)
                and sp.element.name.upper() in fbs
            ):
                out.append(
                    f"{where}: array of function-block instances ({sp.element.name}); expected "
                    "an array of structs passed through VAR_IN_OUT, or instances declared one by one"
                )

    for s in sources:
        for g in s.unit.globals:
            out.append(
                f"{s.path}:{g.pos.line}: VAR_GLOBAL at the top level of a file; expected it "
                "inside a CONFIGURATION or RESOURCE"
            )
        for t in s.unit.types:
            spec_problems(f"{s.path}:{t.pos.line}: {t.name}", t.spec)
        for block, pou in _blocks(s):
            located = [d for d in block.decls if d.location]
            if pou is not None and located and len(located) != len(block.decls):
                out.append(
                    f"{s.path}:{block.pos.line}: {pou.name}: located and ordinary variables in one "
                    f"{block.kind} block; expected the located ones in a block of their own"
                )
            for d in block.decls:
                for name, pos in d.names:
                    if name.upper() in STANDARD_FUNCTIONS:
                        out.append(
                            f"{s.path}:{pos.line}: variable {name} is named like a standard "
                            "function; expected another name"
                        )
                spec_problems(f"{s.path}:{d.pos.line}: {d.names[0][0]}", d.spec)
        for pou in s.unit.pous:
            for st in statements(pou.body):
                if (
                    isinstance(st, A.CallStmt)
                    and isinstance(st.target, A.Name)
                    and st.target.name.upper() in functions
                ):
                    out.append(
                        f"{s.path}:{st.pos.line}: {pou.name}: function {st.target.name} called as "
                        "a statement (MatIEC needs -i -b); expected its result assigned"
                    )
    return out
