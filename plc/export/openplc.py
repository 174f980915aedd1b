"""The application with the OpenPLC adapter as the one ``.st`` file OpenPLC v3 builds.

OpenPLC's build (``webserver/scripts/compile_program.sh``) runs ``iec2c -f -l -p -r -R -a`` on
the uploaded file, moves ``Config0.c``, ``Res0.c`` and ``LOCATED_VARIABLES.h`` into its core,
generates ``glueVars.cpp`` from that header (one pointer per located variable into its I/O and
memory buffers) and compiles everything. The export therefore:

- names the configuration ``Config0`` and its resource ``Res0`` (the names the script moves);
- orders the declarations so that each comes after what it uses, whatever the file order
  (MatIEC without ``-p`` refuses forward references);
- turns every located array (``CylinderValve AT %QX0.0 : T_CylinderBits``) into one located
  scalar global per element at the same addresses (``CylinderValve_0 AT %QX0.0 : BOOL`` ...):
  the glue binds scalars only, so the Modbus map is unchanged;
- runs the resource's programs (the adapter's ``PRG_Platform``, then ``PRG_Main``) as one
  generated program ``PRG_OpenPlc`` that owns every non-located global (the constants of
  GVL_Param as its constants, the arrays and the platform's clock source as its variables) and
  copies the located inputs into the arrays first and the arrays into the located outputs last.
  MatIEC (beremiz/matiec) writes the name of every non-located global into
  ``LOCATED_VARIABLES.h``, run together into invalid C that OpenPLC's glue cannot compile;
  with only located globals the header is valid with either MatIEC;
- refuses, with file and line, what MatIEC or OpenPLC's glue cannot take (``portability``,
  addresses outside OpenPLC's buffers, ``%MX`` which OpenPLC does not bind).

The direction of a %M array comes from the section of the configuration it is declared in
(``GVL_Gateway``: written by the gateway; ``GVL_Status``: written by the PLC).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from plc.runtime import ast as A

from . import sources as S
from .portability import statements, strict_problems

CONFIG_NAME = "Config0"
RESOURCE_NAME = "Res0"
PROGRAM_NAME = "PRG_OpenPlc"
BUFFER_SIZE = 1024  # entries of each OpenPLC buffer (glue_generator's BUFFER_SIZE)
SPECIAL_LAST = 2047  # %ML1024.. are OpenPLC's special function registers

_LOCATION = re.compile(r"^%([IQM])([XBWDL]?)(\d+)(?:\.(\d+))?$")
_SIZE_TYPES = {
    "X": {"BOOL"},
    "B": {"BYTE", "SINT", "USINT"},
    "W": {"WORD", "INT", "UINT"},
    "D": {"DWORD", "DINT", "UDINT", "REAL"},
    "L": {"LWORD", "LINT", "ULINT", "LREAL"},
}


@dataclass(frozen=True)
class LocatedArray:
    """A located array of the configuration, expanded into one located scalar per element."""

    name: str
    type_name: str
    element: str
    first: int  # lower bound of the index
    count: int
    io: str  # I Q M
    size: str  # X B W D L
    address: int
    bit: int
    inbound: bool  # copied into the array before the programs (else out of it after)

    def element_location(self, i: int) -> str:
        if self.size == "X":
            total = self.address * 8 + self.bit + i
            return f"%{self.io}X{total // 8}.{total % 8}"
        return f"%{self.io}{self.size}{self.address + i}"

    def scalar(self, i: int) -> str:
        return f"{self.name}_{i}"


def _location_problems(where: str, location: str, type_name: str) -> list[str]:
    m = _LOCATION.match(location.upper())
    if not m:
        return [f"{where}: location {location}; expected %I, %Q or %M with X, B, W, D or L"]
    io, size, addr, bit = m.group(1), m.group(2) or "X", int(m.group(3)), m.group(4)
    out = []
    if io == "M" and size in ("X", "B"):
        out.append(f"{where}: {location}: OpenPLC binds no %M{size}; expected %MW, %MD or %ML")
    limit = SPECIAL_LAST if (io, size) == ("M", "L") else BUFFER_SIZE - 1
    if addr > limit:
        out.append(
            f"{where}: {location}: address {addr} beyond OpenPLC's buffers; expected <= {limit}"
        )
    if size == "X" and (bit is None or int(bit) > 7):
        out.append(f"{where}: {location}: expected a bit address byte.bit with bit 0..7")
    if type_name.upper() not in _SIZE_TYPES[size]:
        allowed = ", ".join(sorted(_SIZE_TYPES[size]))
        out.append(f"{where}: {type_name} at {location}; expected one of {allowed}")
    return out


def _array_of(
    tdecl: A.TypeDecl | None,
) -> tuple[str, int, int] | None:
    """(element type, lower bound, count) of ``T : ARRAY[l..u] OF ELEMENTARY``, else None."""
    if tdecl is None or not isinstance(tdecl.spec, A.ArrayTypeSpec):
        return None
    spec = tdecl.spec
    if len(spec.ranges) != 1 or not isinstance(spec.element, A.NamedTypeSpec):
        return None
    lo, hi = spec.ranges[0]
    if not (isinstance(lo, A.Literal) and isinstance(hi, A.Literal)):
        return None
    return spec.element.name, int(lo.value), int(hi.value) - int(lo.value) + 1


def _section_lines(src: S.Source) -> tuple[int, int]:
    """Lines of the GVL_Gateway and GVL_Status section markers of the configuration."""
    lines = src.text.splitlines()
    found = {}
    for marker in ("GVL_Gateway", "GVL_Status"):
        hits = [i + 1 for i, t in enumerate(lines) if re.search(rf"=+\s*{marker}\s*=+", t)]
        if not hits:
            raise S.ExportError(
                [f"{src.path}:1: no '(* ==== {marker} ==== *)' section marker; expected the "
                 "configuration's GVL sections (they give each %M array its direction)"]
            )  # fmt: skip
        found[marker] = hits[0]
    return found["GVL_Gateway"], found["GVL_Status"]


def _decl_line(src: S.Source, d: A.VarDecl, problems: list[str]) -> str:
    """The source line of a one-line declaration (its comment kept)."""
    text = src.line_text(d.pos.line)
    if ";" not in S.strip_comments(text):
        problems.append(f"{src.path}:{d.pos.line}: expected the declaration on one line")
    return text.rstrip()


def _block_lines(src: S.Source, block: A.VarBlock) -> list[str]:
    """The text of a VAR block, from its keyword to its END_VAR."""
    lines = src.text.splitlines()
    bare = S.strip_comments(src.text).splitlines()
    i = block.pos.line - 1
    while i < len(bare) and not re.search(r"\bEND_VAR\b", bare[i]):
        i += 1
    return lines[block.pos.line - 1 : i + 1]


@dataclass
class _Globals:
    """The configuration's globals split as OpenPLC needs them."""

    constants: list[str]  # declaration lines of CONSTANT globals (become program constants)
    plain: list[str]  # declaration lines of non-located globals (become program variables)
    located: list[str]  # declaration lines of located scalars (stay globals)
    located_names: list[tuple[str, str]]  # (name, type) of every located scalar global
    arrays: list[LocatedArray]
    names: set[str]


def split_globals(
    src: S.Source, config: A.Configuration, types: dict[str, tuple[S.Source, A.TypeDecl]]
) -> _Globals:
    """Sort the configuration's globals; located arrays expanded into located scalars."""
    gateway_line, status_line = _section_lines(src)
    problems: list[str] = []
    g = _Globals([], [], [], [], [], set())
    blocks = list(config.var_blocks)
    for r in config.resources:
        blocks += r.var_blocks
    for block in blocks:
        for d in block.decls:
            name, pos = d.names[0]
            g.names |= {n.upper() for n, _ in d.names}
            where = f"{src.path}:{pos.line}: {name}"
            if block.constant:
                g.constants.append(_decl_line(src, d, problems))
                continue
            if not d.location:
                g.plain.append(_decl_line(src, d, problems))
                continue
            tname = d.spec.name if isinstance(d.spec, A.NamedTypeSpec) else ""
            tdecl = types.get(tname.upper(), (None, None))[1]
            if tdecl is None:
                problems += _location_problems(where, d.location, tname or "?")
                g.located.append(_decl_line(src, d, problems))
                g.located_names.append((name, tname))
                continue
            shape = _array_of(tdecl)
            m = _LOCATION.match(d.location.upper())
            if shape is None or not m:
                problems.append(
                    f"{where}: located {tname} is not ARRAY[l..u] OF an elementary type; "
                    "expected a scalar or such an array (OpenPLC binds scalars only)"
                )
                continue
            element, first, count = shape
            io, size = m.group(1), m.group(2) or "X"
            inbound = io == "I" or (io == "M" and gateway_line < pos.line < status_line)
            a = LocatedArray(
                name, tname, element, first, count, io, size, int(m.group(3)),
                int(m.group(4) or 0), inbound,
            )  # fmt: skip
            for i in range(count):
                problems += _location_problems(where, a.element_location(i), element)
            g.arrays.append(a)
            comment = src.line_text(pos.line).split(";", 1)[1].strip()
            g.plain.append(f"        {name} : {tname};  {comment}".rstrip())
    if problems:
        raise S.ExportError(problems)
    for a in g.arrays:
        for i in range(a.count):
            g.located.append(f"        {a.scalar(i)} AT {a.element_location(i)} : {a.element};")
            g.located_names.append((a.scalar(i), a.element))
    return g


def merged_program(
    name: str,
    programs: list[tuple[S.Source, A.POU]],
    g: _Globals,
) -> str:
    """The resource's programs as one program that owns every non-located global.

    MatIEC (beremiz/matiec) writes the name of every non-located global into
    LOCATED_VARIABLES.h, which OpenPLC's glue includes as C; so the constants become program
    constants, the other non-located globals (the arrays behind the located scalars, the
    platform's clock source) program variables, and the bodies run in the resource's order:
    copy the located inputs in, each program's body, copy the located outputs out.
    """
    problems: list[str] = []
    seen: dict[str, str] = {n: "the configuration" for n in g.names}
    seen |= {n.upper(): "the configuration" for n, _ in g.located_names}
    local_blocks: list[str] = []
    bodies: list[str] = []
    for src, pou in programs:
        for block in pou.var_blocks:
            if block.kind == "VAR_EXTERNAL":
                for d in block.decls:
                    for n, pos in d.names:
                        if n.upper() not in g.names:
                            problems.append(
                                f"{src.path}:{pos.line}: {pou.name}: VAR_EXTERNAL {n} is not a "
                                "global of the configuration"
                            )
                continue
            if block.kind not in ("VAR", "VAR_TEMP"):
                problems.append(
                    f"{src.path}:{block.pos.line}: {pou.name}: {block.kind} in a program the "
                    "resource runs; expected VAR, VAR_TEMP or VAR_EXTERNAL only"
                )
                continue
            for d in block.decls:
                for n, pos in d.names:
                    if n.upper() in seen:
                        problems.append(
                            f"{src.path}:{pos.line}: {pou.name}: {n} is also declared in "
                            f"{seen[n.upper()]}; expected names unique across the programs of "
                            "the resource (OpenPLC's export merges them)"
                        )
                    seen[n.upper()] = pou.name
            local_blocks += [f"(* {pou.name} *)", *_block_lines(src, block)]
        for st in statements(pou.body):
            if isinstance(st, A.Return):
                problems.append(
                    f"{src.path}:{st.pos.line}: {pou.name}: RETURN in a program the resource "
                    "runs; expected none (the export runs the programs as one body)"
                )
        bodies += [f"(* ---- {pou.name} ---- *)", S.body_text(src, pou).rstrip("\n")]
    if problems:
        raise S.ExportError(problems)
    names = ", ".join(p.name for _, p in programs)
    out = [
        f"(* {name} (generated): the resource's programs {names} run as one program, in this",
        "   order, between the copies of the located inputs into their arrays and of the arrays",
        "   into the located outputs. It owns the configuration's non-located globals (OpenPLC",
        "   binds located scalars only, and MatIEC writes the name of any non-located global",
        "   into LOCATED_VARIABLES.h). *)",
        f"PROGRAM {name}",
        "VAR CONSTANT",
        *g.constants,
        "END_VAR",
        "VAR",
        *g.plain,
        "END_VAR",
        "VAR_EXTERNAL",
        *[f"    {n} : {t};" for n, t in g.located_names],
        "END_VAR",
        *local_blocks,
        "(* ---- copy in: located inputs into their arrays ---- *)",
    ]
    for a in g.arrays:
        if a.inbound:
            out += [f"{a.name}[{a.first + i}] := {a.scalar(i)};" for i in range(a.count)]
    out += bodies
    out.append("(* ---- copy out: arrays into their located outputs ---- *)")
    for a in g.arrays:
        if not a.inbound:
            out += [f"{a.scalar(i)} := {a.name}[{a.first + i}];" for i in range(a.count)]
    out.append("END_PROGRAM")
    return "\n".join(out) + "\n"


def configuration_text(
    src: S.Source, config: A.Configuration, g: _Globals, program: str
) -> tuple[str, list[tuple[S.Source, A.POU]]]:
    """``Config0`` / ``Res0`` with the located scalars only, running ``program``."""
    if len(config.resources) != 1:
        raise S.ExportError([f"{src.path}:{config.pos.line}: expected exactly one RESOURCE"])
    r = config.resources[0]
    tasks = {p.task for p in r.programs}
    if not r.programs or len(tasks) != 1 or None in tasks:
        raise S.ExportError(
            [f"{src.path}:{r.pos.line}: expected every program of the resource on one task"]
        )
    header = src.text.splitlines()[: config.pos.line - 1]
    out = [*header, f"CONFIGURATION {CONFIG_NAME}"]
    out += ["    (* the located variables: GVL_Io, GVL_Gateway, GVL_Status; arrays expanded *)"]
    out += ["    VAR_GLOBAL", *g.located, "    END_VAR", "", f"    RESOURCE {RESOURCE_NAME} ON PLC"]
    out += [f"        {src.line_text(t.pos.line).strip()}" for t in r.tasks]
    last = r.programs[-1]  # the application's main program: its instance name is kept
    out += [f"        PROGRAM {last.instance} WITH {last.task} : {program};"]
    out += ["    END_RESOURCE", "END_CONFIGURATION"]
    return "\n".join(out) + "\n", []


def export(sources: list[S.Source]) -> str:
    """The single OpenPLC file; :class:`ExportError` lists everything OpenPLC cannot take."""
    problems = strict_problems(sources)
    ordered = S.dependency_order(sources)
    try:
        src, config = S.configuration(ordered)
    except S.ExportError as exc:
        raise S.ExportError(problems + exc.problems) from None
    types = S.types(ordered)
    pous = S.pous(ordered)
    run = [p.type_name.upper() for r in config.resources for p in r.programs]
    for s in ordered:
        for pou in s.unit.pous:
            for block in pou.var_blocks:
                if block.kind == "VAR_EXTERNAL" and pou.name.upper() not in run:
                    problems.append(
                        f"{s.path}:{block.pos.line}: {pou.name}: VAR_EXTERNAL outside the "
                        "programs the resource runs; expected globals passed as parameters"
                    )
                for d in block.decls:
                    if d.location and isinstance(d.spec, A.NamedTypeSpec):
                        where = f"{s.path}:{d.pos.line}: {d.names[0][0]}"
                        problems += _location_problems(where, d.location, d.spec.name)
    missing = [n for n in run if n not in pous]
    problems += [f"{src.path}:{config.pos.line}: program {n} is not declared" for n in missing]
    if problems:
        raise S.ExportError(problems)
    g = split_globals(src, config, types)
    programs = [pous[n] for n in run]
    merged = merged_program(PROGRAM_NAME, programs, g)
    config_text, _ = configuration_text(src, config, g, PROGRAM_NAME)
    for s, pou in programs:
        if len(s.declares) != 1:
            raise S.ExportError(
                [f"{s.path}:1: {pou.name} shares its file with {', '.join(s.declares)}; "
                 "expected a program the resource runs alone in its file"]
            )  # fmt: skip
    skip = {id(s) for s, _ in programs} | {id(src)}
    parts = [s.text for s in ordered if id(s) not in skip]
    parts += [merged, config_text]
    header = (
        "(* The weed-control PLC program for OpenPLC v3, generated by "
        "'softplc export --target openplc'; do not edit. *)\n"
    )
    return header + "\n".join(p.rstrip() + "\n" for p in parts)
