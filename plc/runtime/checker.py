"""Semantic checker: resolves names and types, reports every error it finds.

The checker annotates the AST for the compiler: expression nodes get ``ty`` (their type) and,
when the value is known at compile time, ``const``; names get ``sym`` (a VarInfo, an enum value or
a POU). It collects all diagnostics instead of stopping at the first.
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass, field
from typing import Any

from . import ast as A
from . import types as T
from .diagnostics import Diagnostic
from .stdlib import STD_FUNCTIONS, StdFunc, conversion_spec

log = logging.getLogger(__name__)

NOCONST = object()  # marker: expression has no compile-time value


@dataclass(eq=False)
class Location:
    area: str  # IX QX IW QW MW MD ML
    address: int
    bit: int | None
    text: str


@dataclass(eq=False)
class VarInfo:
    name: str
    kind: str  # VAR VAR_INPUT VAR_OUTPUT VAR_IN_OUT VAR_GLOBAL VAR_EXTERNAL VAR_TEMP RETURN
    spec: Any
    init: Any
    pos: A.Pos
    constant: bool = False
    retain: bool = False
    location: Location | None = None
    owner: Any = None  # PouInfo or None for globals
    type: T.Type | None = None
    global_ref: VarInfo | None = None
    _resolving: bool = False
    const_value: Any = NOCONST
    _const_state: int = 0  # 0 not tried, 1 in progress, 2 done

    @property
    def key(self) -> str:
        return self.name.upper()

    @property
    def attr(self) -> str:
        return "v_" + self.name


@dataclass(eq=False)
class PouInfo:
    name: str
    kind: str  # PROGRAM FUNCTION_BLOCK FUNCTION
    ast: A.POU | None
    vars: dict[str, VarInfo] = field(default_factory=dict)
    return_type: T.Type | None = None
    builtin: bool = False
    fbtype: T.Type | None = None
    loops: int = 0

    @property
    def key(self) -> str:
        return self.name.upper()

    @property
    def inputs(self) -> list[VarInfo]:
        return [v for v in self.vars.values() if v.kind in ("VAR_INPUT", "VAR_IN_OUT")]

    @property
    def outputs(self) -> list[VarInfo]:
        return [v for v in self.vars.values() if v.kind == "VAR_OUTPUT"]

    def var(self, name: str) -> VarInfo | None:
        return self.vars.get(name.upper())


@dataclass(eq=False)
class EnumValue:
    type: T.EnumType
    name: str
    value: int


@dataclass(eq=False)
class NativeSym:
    native: Any  # NativeFunction
    params: list[tuple[str, T.Type]]
    return_type: T.Type


@dataclass(eq=False)
class TaskInfo:
    name: str
    interval_us: int
    priority: int
    pos: A.Pos | None


@dataclass(eq=False)
class InstanceInfo:
    name: str
    pou: PouInfo
    task: str
    pos: A.Pos | None


@dataclass(eq=False)
class Project:
    """The checked project the compiler turns into Python."""

    files: list[A.SourceFile]
    types: dict[str, T.Type]
    pous: dict[str, PouInfo]
    globals: dict[str, VarInfo]
    tasks: list[TaskInfo]
    instances: list[InstanceInfo]
    natives: dict[str, NativeSym]
    diagnostics: list[Diagnostic]


_LOC_RE = re.compile(r"%([IQM])([XBWDL]?)(\d+)(?:\.(\d+))?$", re.I)
_ELEM_BITS = {"IW": 16, "QW": 16, "MW": 16, "MD": 32, "ML": 64}
_AREA_SIZE = {"IX": 8192, "QX": 8192, "IW": 1024, "QW": 1024, "MW": 1024, "MD": 1024, "ML": 1024}


def _is_fb(t: T.Type) -> bool:
    return isinstance(t, T.FBType)


class _Scope:
    """Name lookup inside one POU (or the configuration when pou is None)."""

    def __init__(self, checker: Checker, pou: PouInfo | None) -> None:
        self.c = checker
        self.pou = pou

    def lookup(self, name: str) -> Any:
        k = name.upper()
        if self.pou is not None:
            v = self.pou.vars.get(k)
            if v is not None:
                return v
        g = self.c.globals.get(k)
        if g is not None:
            return g
        ev = self.c.enum_values.get(k)
        if ev:
            return ev
        return None


class Checker:
    def __init__(self, files: list[A.SourceFile], natives: dict[str, Any] | None = None) -> None:
        self.files = files
        self.diags: list[Diagnostic] = []
        self.types: dict[str, T.Type] = dict(T.ELEMENTARY)
        self.type_decls: dict[str, A.TypeDecl] = {}
        self._type_state: dict[str, int] = {}
        self.pous: dict[str, PouInfo] = {}
        self.globals: dict[str, VarInfo] = {}
        self.enum_values: dict[str, list[EnumValue]] = {}
        self.natives: dict[str, NativeSym] = {}
        self._native_defs = natives or {}
        self.tasks: list[TaskInfo] = []
        self.instances: list[InstanceInfo] = []
        self._loop_depth = 0
        self._calls: dict[str, dict[str, A.Pos]] = {}  # caller -> callee -> first call position

    # -------------------------------------------------------------- diagnostics
    def err(self, pos: A.Pos, msg: str) -> None:
        self.diags.append(Diagnostic(pos.file, pos.line, pos.col, "error", msg))

    def warn(self, pos: A.Pos, msg: str) -> None:
        self.diags.append(Diagnostic(pos.file, pos.line, pos.col, "warning", msg))

    # -------------------------------------------------------------- driver
    def run(self, *, default_interval_us: int = 10_000, program: str | None = None) -> Project:
        self._register()
        self._register_natives()
        for k in list(self.type_decls):
            self.resolve_named_type(k, self.type_decls[k].pos)
        for p in self.pous.values():
            if not p.builtin or p.ast is not None:
                self._interface(p)
        for g in list(self.globals.values()):
            self.var_type(g)
        self._check_containment()
        for g in list(self.globals.values()):
            self._check_var(g, _Scope(self, None))
        for p in self.pous.values():
            self._check_pou(p)
        self._check_recursion()
        self._configuration(default_interval_us, program)
        self._check_locations()
        self._types_by_name_check()
        return Project(
            self.files,
            self.types,
            self.pous,
            self.globals,
            self.tasks,
            self.instances,
            self.natives,
            self.diags,
        )

    def _types_by_name_check(self) -> None:
        pass

    # -------------------------------------------------------------- configuration
    def _configuration(self, default_interval_us: int, program: str | None) -> None:
        cfgs = [c for sf in self.files for c in sf.configurations]
        if len(cfgs) > 1:
            for c in cfgs[1:]:
                self.err(c.pos, f"second CONFIGURATION {c.name} (the soft PLC runs one)")
        user_programs = [p for p in self.pous.values() if p.kind == "PROGRAM" and not p.builtin]
        if program is not None:
            p = self.pous.get(program.upper())
            if p is None or p.kind != "PROGRAM":
                f = self.files[0].path if self.files else "<none>"
                self.diags.append(Diagnostic(f, 1, 1, "error", f"no PROGRAM named {program}"))
                return
            self.tasks.append(TaskInfo("DEFAULT", default_interval_us, 0, None))
            self.instances.append(InstanceInfo(p.name, p, "DEFAULT", None))
            return
        if not cfgs:
            if len(user_programs) == 1:
                p = user_programs[0]
                self.tasks.append(TaskInfo("DEFAULT", default_interval_us, 0, None))
                self.instances.append(InstanceInfo(p.name, p, "DEFAULT", None))
            elif len(user_programs) > 1:
                names = ", ".join(p.name for p in user_programs)
                pos = user_programs[1].ast.pos if user_programs[1].ast else A.Pos("?", 0, 0)
                self.err(
                    pos, f"several PROGRAMs ({names}) and no CONFIGURATION saying which to run"
                )
            return
        cfg = cfgs[0]
        names: set[str] = set()
        for res in cfg.resources:
            for td in res.tasks:
                k = td.name.upper()
                if k in names:
                    self.err(td.pos, f"task {td.name} is already declared")
                    continue
                names.add(k)
                interval = default_interval_us
                prio = 0
                for pname, (pexpr, ppos) in td.params.items():
                    if pname == "INTERVAL":
                        self.expr(pexpr, _Scope(self, None), expected=T.TIME)
                        c = getattr(pexpr, "const", NOCONST)
                        if pexpr.ty is not T.ERROR and (
                            T.base_of(pexpr.ty) is not T.TIME or c is NOCONST
                        ):
                            self.err(ppos, "INTERVAL must be a constant TIME (e.g. T#10ms)")
                        elif isinstance(c, int):
                            if c <= 0:
                                self.err(ppos, f"INTERVAL must be positive, got {c} us")
                            else:
                                interval = c
                    elif pname == "PRIORITY":
                        v = self.const_int(pexpr, _Scope(self, None), "PRIORITY")
                        if v is not None:
                            prio = v
                    elif pname == "SINGLE":
                        self.err(ppos, "event tasks (SINGLE) are not supported; use INTERVAL")
                    else:
                        self.err(
                            ppos, f"unknown task parameter {pname} (expected INTERVAL, PRIORITY)"
                        )
                self.tasks.append(TaskInfo(td.name, interval, prio, td.pos))
        inst_names: set[str] = set()
        for res in cfg.resources:
            for pc in res.programs:
                p = self.pous.get(pc.type_name.upper())
                if p is None or p.kind != "PROGRAM":
                    self.err(pc.pos, f"{pc.type_name} is not a PROGRAM")
                    continue
                if pc.instance.upper() in inst_names or pc.instance.upper() in self.globals:
                    self.err(pc.pos, f"program instance {pc.instance} is already declared")
                    continue
                inst_names.add(pc.instance.upper())
                task = pc.task
                if task is None:
                    # IEC 61131-3 2.7.2: a program with no task runs at the lowest priority
                    # cyclically; the soft PLC gives it the default interval
                    if "DEFAULT" not in names:
                        names.add("DEFAULT")
                        self.tasks.append(TaskInfo("DEFAULT", default_interval_us, 1 << 30, None))
                    task = "DEFAULT"
                elif task.upper() not in names:
                    self.err(pc.pos, f"unknown task {task}")
                    continue
                tname = next(t.name for t in self.tasks if t.name.upper() == task.upper())
                self.instances.append(InstanceInfo(pc.instance, p, tname, pc.pos))

    # -------------------------------------------------------------- located variables
    def located_vars(self) -> list[tuple[str, VarInfo]]:
        out: list[tuple[str, VarInfo]] = []
        for g in self.globals.values():
            if g.location is not None:
                out.append((g.name, g))
        for inst in self.instances:
            for v in inst.pou.vars.values():
                if v.location is not None:
                    out.append((f"{inst.name}.{v.name}", v))
        return out

    def _check_locations(self) -> None:
        used: dict[tuple[str, int], tuple[str, VarInfo]] = {}
        for qname, v in self.located_vars():
            loc = v.location
            assert loc is not None
            t = v.type
            n = t.count if isinstance(t, T.ArrayType) else 1
            start = loc.address * 8 + loc.bit if loc.bit is not None else loc.address
            for k in range(start, start + n):
                key = (loc.area, k)
                prev = used.get(key)
                if prev is not None:
                    where = (
                        f"%{loc.area}{k // 8}.{k % 8}" if loc.bit is not None else f"%{loc.area}{k}"
                    )
                    pv = prev[1]
                    self.err(
                        v.pos,
                        f"{qname} at {loc.text} overlaps {prev[0]} "
                        f"(declared at {pv.pos.file}:{pv.pos.line}) on {where}",
                    )
                    break
                used[key] = (qname, v)

    # -------------------------------------------------------------- registration
    def _register(self) -> None:
        from .stdlib import std_fb_files

        all_files = [*std_fb_files(self.files), *self.files]
        for sf in all_files:
            builtin = sf.path.startswith("<std")
            for td in sf.types:
                k = td.name.upper()
                if k in self.types or k in self.type_decls:
                    self.err(td.pos, f"type {td.name} is already defined")
                    continue
                self.type_decls[k] = td
            for pou in sf.pous:
                k = pou.name.upper()
                if k in self.pous:
                    prev = self.pous[k]
                    what = "a standard" if prev.builtin else "already a"
                    self.err(pou.pos, f"{pou.name} is {what} POU name")
                    continue
                if k in self.types or k in self.type_decls:
                    self.err(pou.pos, f"{pou.name} is already a type name")
                    continue
                if k in STD_FUNCTIONS or conversion_spec(k) is not None:
                    self.err(pou.pos, f"{pou.name} is a standard function name")
                    continue
                info = PouInfo(pou.name, pou.kind, pou, builtin=builtin)
                if pou.kind == "FUNCTION_BLOCK":
                    info.fbtype = T.FBType(pou.name, info)
                elif pou.kind == "PROGRAM":
                    info.fbtype = T.ProgramType(pou.name, info)
                self.pous[k] = info
            for gb in sf.globals:
                if gb.block.kind != "VAR_GLOBAL":
                    self.err(gb.pos, f"{gb.block.kind} outside a POU (only VAR_GLOBAL is allowed)")
                    continue
                self._add_block_vars(gb.block, None, self.globals)
        for sf in self.files:
            for cfg in sf.configurations:
                for vb in cfg.var_blocks:
                    self._config_block(vb)
                for res in cfg.resources:
                    for vb in res.var_blocks:
                        self._config_block(vb)

    def _config_block(self, vb: A.VarBlock) -> None:
        if vb.kind != "VAR_GLOBAL":
            self.err(vb.pos, f"{vb.kind} in a CONFIGURATION or RESOURCE (expected VAR_GLOBAL)")
            return
        self._add_block_vars(vb, None, self.globals)

    def _add_block_vars(
        self, vb: A.VarBlock, owner: PouInfo | None, into: dict[str, VarInfo]
    ) -> None:
        for d in vb.decls:
            loc = None
            if d.location:
                loc = self._parse_location(d.location, d.pos)
            for nm, npos in d.names:
                k = nm.upper()
                if "__" in nm and not (owner is not None and owner.builtin):
                    self.err(npos, f"name {nm} has consecutive underscores (IEC 61131-3 6.1.2)")
                if k in into:
                    self.err(npos, f"{nm} is already declared")
                    continue
                if owner is None and k in self.pous:
                    self.err(npos, f"global {nm} has the name of a POU")
                vi = VarInfo(
                    nm,
                    vb.kind,
                    d.spec,
                    d.init,
                    npos,
                    constant=vb.constant,
                    retain=vb.retain,
                    location=loc,
                    owner=owner,
                )
                if loc is not None and len(d.names) > 1:
                    self.err(npos, "one located address for several variables")
                into[k] = vi

    def _parse_location(self, text: str, pos: A.Pos) -> Location | None:
        m = _LOC_RE.match(text)
        if not m:
            self.err(pos, f"malformed address {text}")
            return None
        io, size, a, b = m.group(1).upper(), m.group(2).upper() or "X", m.group(3), m.group(4)
        area = io + size
        if area not in _AREA_SIZE:
            self.err(
                pos,
                f"address {text}: area %{area} is not supported "
                "(expected %IX %QX %IW %QW %MW %MD %ML)",
            )
            return None
        if size == "X":
            if b is None:
                self.err(pos, f"address {text}: a bit address needs byte.bit (e.g. %{area}0.0)")
                return None
            bit = int(b)
            if bit > 7:
                self.err(pos, f"address {text}: bit {bit} out of range 0..7")
                return None
            addr = int(a)
            if addr * 8 + bit >= _AREA_SIZE[area]:
                self.err(pos, f"address {text} out of range (max byte {_AREA_SIZE[area] // 8 - 1})")
                return None
            return Location(area, addr, bit, text)
        if b is not None:
            self.err(pos, f"address {text}: word addresses take no bit part")
            return None
        addr = int(a)
        if addr >= _AREA_SIZE[area]:
            self.err(pos, f"address {text} out of range (max {_AREA_SIZE[area] - 1})")
            return None
        return Location(area, addr, None, text)

    def _register_natives(self) -> None:
        for key, nf in self._native_defs.items():
            params = []
            ok = True
            for pname, tname in nf.params:
                t = self.types.get(tname.upper())
                if t is None:
                    log.error("native %s: unknown parameter type %s", nf.name, tname)
                    ok = False
                    continue
                params.append((pname, t))
            rt = self.types.get(nf.return_type.upper()) if nf.return_type else T.VOID
            if rt is None:
                log.error("native %s: unknown return type %s", nf.name, nf.return_type)
                ok = False
            if ok:
                self.natives[key.upper()] = NativeSym(nf, params, rt)

    # -------------------------------------------------------------- types
    def resolve_named_type(self, key: str, pos: A.Pos) -> T.Type:
        k = key.upper()
        t = self.types.get(k)
        if t is not None:
            return t
        p = self.pous.get(k)
        if p is not None and p.fbtype is not None:
            return p.fbtype
        td = self.type_decls.get(k)
        if td is None:
            self.err(pos, f"unknown type {key}")
            return T.ERROR
        st = self._type_state.get(k, 0)
        if st == 1:
            self.err(td.pos, f"type {td.name} is defined in terms of itself")
            return T.ERROR
        self._type_state[k] = 1
        spec = td.spec
        if isinstance(spec, A.StructTypeSpec):
            # register before fields so that errors elsewhere do not cascade
            ty: T.Type = T.StructType(td.name)
            self.types[k] = ty
            self._struct_fields(ty, spec)
        elif isinstance(spec, A.EnumTypeSpec):
            ty = self._enum(td.name, spec)
            self.types[k] = ty
        else:
            inner = self.resolve_spec(spec, _Scope(self, None))
            if isinstance(inner, (T.ArrayType, T.SubrangeType, T.StringType)):
                # alias of a derived type keeps its own name
                ty = inner
            else:
                ty = inner
            self.types[k] = ty
        self._type_state[k] = 2
        if td.init is not None and isinstance(spec, (A.ArrayTypeSpec, A.StructTypeSpec)):
            # the element/field initial values are the way to give these a default
            self.check_initializer(td.init, ty, _Scope(self, None))
        elif td.init is not None:
            self.check_initializer(td.init, ty, _Scope(self, None))
        return ty

    def type_default_init(self, spec: Any) -> Any:
        """Initial value declared with a derived type (``TYPE T : INT := 5; END_TYPE``)."""
        seen = 0
        while isinstance(spec, A.NamedTypeSpec) and seen < 50:
            td = self.type_decls.get(spec.name.upper())
            if td is None:
                return None
            if td.init is not None:
                return td.init
            spec = td.spec
            seen += 1
        return None

    def _struct_fields(self, st: T.StructType, spec: A.StructTypeSpec) -> None:
        for f in spec.fields:
            ft = self.resolve_spec(f.spec, _Scope(self, None))
            for nm in f.names:
                if nm.upper() in st.fields:
                    self.err(f.pos, f"field {nm} is already declared in {st.name}")
                    continue
                init = f.init if f.init is not None else self.type_default_init(f.spec)
                st.fields[nm.upper()] = T.StructField(nm, ft, init, f.pos)
        for sf in st.fields.values():
            if sf.init is not None:
                self.check_initializer(sf.init, sf.type, _Scope(self, None))

    def _enum(self, name: str, spec: A.EnumTypeSpec) -> T.EnumType:
        et = T.EnumType(name)
        nxt = 0
        first = True
        for vname, vexpr, vpos in spec.values:
            if vexpr is not None:
                v = self.const_int(vexpr, _Scope(self, None), "enumeration value")
                if v is None:
                    v = nxt
            else:
                v = nxt
            if vname.upper() in et.values:
                self.err(vpos, f"enumeration value {vname} repeated in {name}")
                continue
            et.values[vname.upper()] = v
            et.display.setdefault(v, vname)
            if first:
                et.default = v
                first = False
            nxt = v + 1
            self.enum_values.setdefault(vname.upper(), []).append(EnumValue(et, vname, v))
        return et

    def resolve_spec(self, spec: A.TypeSpec, scope: _Scope) -> T.Type:
        if isinstance(spec, A.NamedTypeSpec):
            return self.resolve_named_type(spec.name, spec.pos)
        if isinstance(spec, A.StringTypeSpec):
            n = 80
            if spec.length is not None:
                v = self.const_int(spec.length, scope, "string length")
                if v is not None:
                    if v < 1 or v > 65535:
                        self.err(spec.pos, f"string length {v} out of range 1..65535")
                    else:
                        n = v
            return T.StringType(n, wide=spec.wide)
        if isinstance(spec, A.ArrayTypeSpec):
            dims = []
            for lo_e, hi_e in spec.ranges:
                lo = self.const_int(lo_e, scope, "array bound")
                hi = self.const_int(hi_e, scope, "array bound")
                if lo is None or hi is None:
                    return T.ERROR
                if hi < lo:
                    self.err(lo_e.pos, f"array range {lo}..{hi} is empty")
                    return T.ERROR
                if (hi - lo + 1) > 1_000_000:
                    self.err(lo_e.pos, f"array range {lo}..{hi} too large")
                    return T.ERROR
                dims.append((lo, hi))
            et = self.resolve_spec(spec.element, scope)
            if et is T.ERROR:
                return T.ERROR
            if isinstance(et, T.ProgramType):
                self.err(spec.element.pos, "arrays of PROGRAM are not allowed")
                return T.ERROR
            if isinstance(et, T.ArrayType):
                # ARRAY[a] OF ARRAY[b] OF X == ARRAY[a, b] OF X for our purposes
                return T.ArrayType(et.element, dims + et.dims, elem_init=et.elem_init)
            return T.ArrayType(et, dims, elem_init=self.type_default_init(spec.element))
        if isinstance(spec, A.StructTypeSpec):
            st = T.StructType(f"STRUCT@{spec.pos.line}")
            self._struct_fields(st, spec)
            return st
        if isinstance(spec, A.EnumTypeSpec):
            return self._enum(f"ENUM@{spec.pos.line}", spec)
        if isinstance(spec, A.SubrangeTypeSpec):
            base = self.resolve_named_type(spec.base, spec.pos)
            if base is T.ERROR:
                return T.ERROR
            if not (isinstance(base, T.ElemType) and base.kind == "int"):
                self.err(spec.pos, f"subrange of {base.name}: expected an integer type")
                return T.ERROR
            lo = self.const_int(spec.lo, scope, "subrange bound")
            hi = self.const_int(spec.hi, scope, "subrange bound")
            if lo is None or hi is None:
                return T.ERROR
            if hi < lo or not (base.lo <= lo and hi <= base.hi):
                self.err(spec.pos, f"subrange {lo}..{hi} is empty or outside {base.name}")
                return T.ERROR
            return T.SubrangeType(base, lo, hi)
        self.err(spec.pos, "unsupported type")
        return T.ERROR

    def var_type(self, v: VarInfo) -> T.Type:
        if v.type is not None:
            return v.type
        if v._resolving:
            self.err(v.pos, f"declaration of {v.name} depends on itself")
            v.type = T.ERROR
            return v.type
        v._resolving = True
        scope = _Scope(self, v.owner)
        if v.kind == "VAR_EXTERNAL":
            t = self.resolve_spec(v.spec, scope)
            g = self.globals.get(v.key)
            if g is None:
                self.err(v.pos, f"VAR_EXTERNAL {v.name}: no VAR_GLOBAL of that name")
            else:
                gt = self.var_type(g)
                if not T.same(gt, t) and t is not T.ERROR and gt is not T.ERROR:
                    self.err(v.pos, f"VAR_EXTERNAL {v.name} : {t} but the global is {gt}")
                if g.constant and not v.constant:
                    self.err(
                        v.pos,
                        f"VAR_EXTERNAL {v.name}: the global is CONSTANT; declare VAR_EXTERNAL CONSTANT",
                    )
                v.global_ref = g
                t = gt
        else:
            t = self.resolve_spec(v.spec, scope)
        v.type = t
        v._resolving = False
        if v.init is None and v.kind not in ("VAR_EXTERNAL", "VAR_IN_OUT", "RETURN"):
            v.init = self.type_default_init(v.spec)
        return t

    # -------------------------------------------------------------- POUs
    def _interface(self, p: PouInfo) -> None:
        pou = p.ast
        assert pou is not None
        for vb in pou.var_blocks:
            allowed = {
                "PROGRAM": {
                    "VAR",
                    "VAR_INPUT",
                    "VAR_OUTPUT",
                    "VAR_IN_OUT",
                    "VAR_EXTERNAL",
                    "VAR_TEMP",
                },
                "FUNCTION_BLOCK": {
                    "VAR",
                    "VAR_INPUT",
                    "VAR_OUTPUT",
                    "VAR_IN_OUT",
                    "VAR_EXTERNAL",
                    "VAR_TEMP",
                },
                "FUNCTION": {
                    "VAR",
                    "VAR_INPUT",
                    "VAR_OUTPUT",
                    "VAR_IN_OUT",
                    "VAR_EXTERNAL",
                    "VAR_TEMP",
                },
            }[p.kind]
            if vb.kind not in allowed:
                self.err(vb.pos, f"{vb.kind} is not allowed in a {p.kind}")
                continue
            if vb.retain and p.kind == "FUNCTION":
                self.err(vb.pos, "RETAIN is not allowed in a FUNCTION")
            self._add_block_vars(vb, p, p.vars)
        if p.kind == "FUNCTION":
            if pou.return_spec is None:
                p.return_type = T.VOID
            else:
                p.return_type = self.resolve_spec(pou.return_spec, _Scope(self, p))
                if p.key in p.vars:
                    self.err(p.vars[p.key].pos, f"{p.name} is the function's own name")
                rv = VarInfo(p.name, "RETURN", pou.return_spec, None, pou.pos, owner=p)
                rv.type = p.return_type
                p.vars[p.key] = rv
        for v in p.vars.values():
            t = self.var_type(v)
            if v.location is not None and p.kind != "PROGRAM":
                self.err(
                    v.pos, f"located variable {v.name} in a {p.kind} (only PROGRAM or VAR_GLOBAL)"
                )
            if (
                p.kind == "FUNCTION"
                and (_is_fb(t) or isinstance(t, T.ProgramType))
                and v.kind != "VAR_IN_OUT"
            ):
                self.err(
                    v.pos,
                    f"function block instance {v.name} in a FUNCTION (functions keep no state)",
                )
            if isinstance(t, T.ProgramType):
                self.err(v.pos, f"{v.name}: a PROGRAM cannot be instantiated as a variable")
            if v.kind == "VAR_INPUT" and v.constant:
                pass

    def _check_recursion(self) -> None:
        """IEC 61131-3 3rd ed. 6.6.1.1: POUs shall not call themselves, directly or not."""
        state: dict[str, int] = {}
        reported: set[str] = set()

        def visit(k: str, path: list[str]) -> None:
            st = state.get(k, 0)
            if st == 2:
                return
            if st == 1:
                cyc = path[path.index(k) :]
                caller = cyc[-1]
                if k not in reported:
                    reported.add(k)
                    pos = self._calls[caller][k]
                    names = " -> ".join(self.pous[c].name for c in [*cyc, k])
                    self.err(pos, f"recursive call {names} (recursion is not allowed)")
                return
            state[k] = 1
            for callee in self._calls.get(k, {}):
                visit(callee, [*path, k])
            state[k] = 2

        for k in list(self._calls):
            visit(k, [])

    def _check_containment(self) -> None:
        """A struct or FB that contains itself (directly or through others) has no size."""

        def children(t: T.Type) -> list[tuple[T.Type, A.Pos | None]]:
            if isinstance(t, T.ArrayType):
                return (
                    children(t.element)
                    if isinstance(t.element, (T.StructType, T.FBType))
                    else (
                        [(t.element, None)]
                        if isinstance(t.element, (T.StructType, T.FBType))
                        else []
                    )
                )
            if isinstance(t, T.StructType):
                out = []
                for f in t.fields.values():
                    ft = f.type.element if isinstance(f.type, T.ArrayType) else f.type
                    if isinstance(ft, (T.StructType, T.FBType)):
                        out.append((ft, f.pos))
                return out
            if isinstance(t, T.FBType):
                out = []
                for v in t.pou.vars.values():
                    if v.kind in ("VAR_IN_OUT", "VAR_EXTERNAL", "RETURN") or v.type is None:
                        continue
                    vt = v.type.element if isinstance(v.type, T.ArrayType) else v.type
                    if isinstance(vt, (T.StructType, T.FBType)):
                        out.append((vt, v.pos))
                return out
            return []

        state: dict[int, int] = {}
        reported: set[int] = set()

        def visit(t: T.Type, pos: A.Pos | None) -> None:
            k = id(t)
            st = state.get(k, 0)
            if st == 2:
                return
            if st == 1:
                if k not in reported and pos is not None:
                    reported.add(k)
                    self.err(pos, f"{t.name} contains itself (recursive structure or FB instance)")
                return
            state[k] = 1
            for ct, cpos in children(t):
                visit(ct, cpos)
            state[k] = 2

        roots: list[T.Type] = [t for t in self.types.values() if isinstance(t, T.StructType)]
        roots += [p.fbtype for p in self.pous.values() if isinstance(p.fbtype, T.FBType)]
        for t in roots:
            visit(t, None)
        self._recursive = reported

    def _check_var(self, v: VarInfo, scope: _Scope) -> None:
        t = self.var_type(v)
        if v.location is not None:
            self._check_location_type(v, t)
        if v.init is not None:
            if v.kind in ("VAR_EXTERNAL", "VAR_IN_OUT"):
                self.err(v.pos, f"{v.kind} {v.name} cannot have an initial value")
            else:
                self.check_initializer(v.init, t, scope)
        if v.constant and v.kind not in ("VAR_EXTERNAL",):
            if v.init is None:
                self.warn(v.pos, f"CONSTANT {v.name} has no initial value")
            if _is_fb(t):
                self.err(v.pos, f"function block instance {v.name} cannot be CONSTANT")

    def _check_location_type(self, v: VarInfo, t: T.Type) -> None:
        loc = v.location
        assert loc is not None
        et = t.element if isinstance(t, T.ArrayType) else t
        if isinstance(t, T.ArrayType) and len(t.dims) != 1:
            self.err(v.pos, f"located array {v.name} must have one dimension")
        et = T.base_of(et)
        if loc.area in ("IX", "QX"):
            if et is not T.BOOL:
                self.err(v.pos, f"%{loc.area} holds BOOL, but {v.name} is {t}")
        else:
            bits = _ELEM_BITS[loc.area]
            ok = isinstance(et, (T.ElemType, T.EnumType)) and (
                (isinstance(et, T.EnumType) and bits == 16)
                or (
                    isinstance(et, T.ElemType)
                    and et.kind in ("int", "bit")
                    and et.bits in (bits, 8)
                )
                or (isinstance(et, T.ElemType) and et.kind == "real" and et.bits == bits)
                or (
                    isinstance(et, T.ElemType)
                    and et.kind in ("time", "ltime", "dt", "date", "tod")
                    and bits == 64
                )
            )
            if (
                isinstance(et, T.ElemType)
                and et.kind in ("int", "bit")
                and et.bits == 8
                and bits != 16
            ):
                ok = False
            if not ok:
                self.err(v.pos, f"%{loc.area} holds {bits}-bit values, but {v.name} is {t}")
        n = t.count if isinstance(t, T.ArrayType) else 1
        if loc.bit is not None:
            last = loc.address * 8 + loc.bit + n - 1
            if last >= _AREA_SIZE[loc.area]:
                self.err(v.pos, f"located array {v.name} runs past the end of %{loc.area}")
        elif loc.address + n - 1 >= _AREA_SIZE[loc.area]:
            self.err(v.pos, f"located array {v.name} runs past the end of %{loc.area}")

    def _check_pou(self, p: PouInfo) -> None:
        if p.ast is None:
            return
        scope = _Scope(self, p)
        for v in p.vars.values():
            if v.kind != "RETURN":
                self._check_var(v, scope)
        self._pou = p
        self._loop_depth = 0
        self.check_body(p.ast.body, scope)

    # -------------------------------------------------------------- constants
    def const_int(self, e: Any, scope: _Scope, what: str) -> int | None:
        if not isinstance(e, A.Expr):
            self.err(getattr(e, "pos", A.Pos("?", 0, 0)), f"{what}: expected a constant integer")
            return None
        self.expr(e, scope)
        c = getattr(e, "const", NOCONST)
        if c is NOCONST or isinstance(c, bool) or not isinstance(c, int):
            if e.ty is not T.ERROR:
                self.err(e.pos, f"{what}: expected a constant integer expression")
            return None
        return c

    def const_of_var(self, v: VarInfo) -> Any:
        if not v.constant:
            return NOCONST
        if v.global_ref is not None:
            return self.const_of_var(v.global_ref)
        if v._const_state == 2:
            return v.const_value
        if v._const_state == 1:
            self.err(v.pos, f"constant {v.name} is defined in terms of itself")
            v._const_state = 2
            return NOCONST
        v._const_state = 1
        t = self.var_type(v)
        val: Any = NOCONST
        if v.init is None:
            if isinstance(t, T.ElemType | T.EnumType | T.SubrangeType | T.StringType):
                val = T.default_value(t)
        elif isinstance(v.init, A.Expr) and T.is_elementary(t):
            self.expr(v.init, _Scope(self, v.owner), expected=t)
            c = getattr(v.init, "const", NOCONST)
            if c is not NOCONST and T.widens_to(v.init.ty, t):
                val = convert_const(c, v.init.ty, t)
        v.const_value = val
        v._const_state = 2
        return val

    # -------------------------------------------------------------- initializers
    def check_initializer(self, init: Any, t: T.Type, scope: _Scope) -> None:
        if t is T.ERROR:
            return
        if isinstance(init, A.ArrayInit):
            if not isinstance(t, T.ArrayType):
                self.err(init.pos, f"array initializer for a {t}")
                return
            total = 0
            for count, item in init.items:
                if item is not None:
                    self.check_initializer(item, t.element, scope)
                total += count
            if total > t.count:
                self.err(init.pos, f"{total} initial values for an array of {t.count} elements")
            return
        if isinstance(init, A.StructInit):
            if isinstance(t, T.StructType):
                fields = t.fields
                for fname, fval, fpos in init.fields:
                    f = fields.get(fname.upper())
                    if f is None:
                        self.err(fpos, f"{t.name} has no field {fname}")
                        continue
                    self.check_initializer(fval, f.type, scope)
                return
            if isinstance(t, T.FBType):
                pou = t.pou
                for fname, fval, fpos in init.fields:
                    v = pou.vars.get(fname.upper())
                    if v is None or v.kind in ("VAR_TEMP", "VAR_EXTERNAL", "VAR_IN_OUT", "RETURN"):
                        self.err(fpos, f"{t.name} has no parameter {fname}")
                        continue
                    self.check_initializer(fval, self.var_type(v), scope)
                return
            self.err(init.pos, f"structure initializer for a {t}")
            return
        if isinstance(t, T.ArrayType):
            # a single value fills element 0 only in some tools; require the array form
            self.err(
                init.pos, f"initial value of an array must be [ ... ] (got an expression for {t})"
            )
            return
        if isinstance(t, (T.StructType, T.FBType)):
            self.err(init.pos, f"initial value of {t} must be ( field := value, ... )")
            return
        self.expr(init, scope, expected=t)
        c = getattr(init, "const", NOCONST)
        if c is NOCONST and init.ty is not T.ERROR:
            self.err(init.pos, "initial value must be a constant expression")
            return
        self.coerce(init, t, "initial value")

    # -------------------------------------------------------------- statements
    def check_body(self, stmts: list[A.Stmt], scope: _Scope) -> None:
        for s in stmts:
            self.stmt(s, scope)

    def stmt(self, s: A.Stmt, scope: _Scope) -> None:
        if isinstance(s, A.Assign):
            self.expr(s.target, scope)
            tt = s.target.ty
            self.expr(s.value, scope, expected=tt)
            self.check_writable(s.target, scope, "assign to")
            if tt is not T.ERROR and s.value.ty is not T.ERROR:
                if _is_fb(tt):
                    self.err(s.pos, "function block instances cannot be assigned")
                else:
                    self.coerce(s.value, tt, "assignment")
        elif isinstance(s, A.CallStmt):
            self.call_stmt(s, scope)
        elif isinstance(s, A.If):
            for cond, body in s.branches:
                self.cond(cond, scope, "IF")
                self.check_body(body, scope)
            if s.else_body:
                self.check_body(s.else_body, scope)
        elif isinstance(s, A.Case):
            self.expr(s.selector, scope)
            st = s.selector.ty
            if st is not T.ERROR and not (T.is_anyint_or_bit(st) or isinstance(st, T.EnumType)):
                self.err(
                    s.selector.pos, f"CASE selector is {st}; expected an integer or enumeration"
                )
                st = T.ERROR
            seen: dict[int, A.Pos] = {}
            for labels, body in s.elements:
                for lab in labels:
                    for e in (lab.lo, lab.hi):
                        if e is None:
                            continue
                        self.expr(e, scope, expected=st if st is not T.ERROR else None)
                        if getattr(e, "const", NOCONST) is NOCONST:
                            if e.ty is not T.ERROR:
                                self.err(e.pos, "CASE label must be a constant")
                        elif st is not T.ERROR:
                            self.coerce(e, st, "CASE label")
                    lo = getattr(lab.lo, "const", NOCONST)
                    hi = getattr(lab.hi, "const", NOCONST) if lab.hi is not None else lo
                    if isinstance(lo, int) and isinstance(hi, int) and not isinstance(lo, bool):
                        if hi < lo:
                            self.err(lab.pos, f"CASE range {lo}..{hi} is empty")
                        elif hi - lo < 10000:
                            for v in range(lo, hi + 1):
                                if v in seen:
                                    self.err(
                                        lab.pos,
                                        f"CASE value {v} already used at line {seen[v].line}",
                                    )
                                    break
                                seen[v] = lab.pos
                self.check_body(body, scope)
            if s.else_body:
                self.check_body(s.else_body, scope)
        elif isinstance(s, A.For):
            self.expr(s.var, scope)
            vt = s.var.ty
            if vt is not T.ERROR and not T.is_int(vt):
                self.err(s.var.pos, f"FOR variable {s.var.name} is {vt}; expected an integer type")
                vt = T.ERROR
            self.check_writable(s.var, scope, "use as FOR variable")
            for e in (s.start, s.end, s.step):
                if e is None:
                    continue
                self.expr(e, scope, expected=vt if vt is not T.ERROR else None)
                if vt is not T.ERROR:
                    self.coerce(e, vt, "FOR bound")
            if s.step is not None and getattr(s.step, "const", NOCONST) == 0:
                self.err(s.step.pos, "FOR step is 0 (the loop would never end)")
            self._loop_depth += 1
            self.check_body(s.body, scope)
            self._loop_depth -= 1
        elif isinstance(s, A.While):
            self.cond(s.cond, scope, "WHILE")
            self._loop_depth += 1
            self.check_body(s.body, scope)
            self._loop_depth -= 1
        elif isinstance(s, A.Repeat):
            self._loop_depth += 1
            self.check_body(s.body, scope)
            self._loop_depth -= 1
            self.cond(s.cond, scope, "UNTIL")
        elif isinstance(s, (A.Exit, A.Continue)):
            if self._loop_depth == 0:
                kw = "EXIT" if isinstance(s, A.Exit) else "CONTINUE"
                self.err(s.pos, f"{kw} outside a FOR, WHILE or REPEAT loop")
        elif isinstance(s, A.Return):
            pass
        else:
            self.err(s.pos, f"unsupported statement {type(s).__name__}")

    def cond(self, e: A.Expr, scope: _Scope, what: str) -> None:
        self.expr(e, scope, expected=T.BOOL)
        if e.ty is not T.ERROR and T.base_of(e.ty) is not T.BOOL:
            self.err(e.pos, f"{what} condition is {e.ty}; expected BOOL")

    def check_writable(self, e: A.Expr, scope: _Scope, what: str) -> None:
        """Report writes to CONSTANT, to own VAR_INPUT, to outputs of other FBs, to non-lvalues."""
        root = e
        path: list[A.Expr] = []
        while isinstance(root, (A.Member, A.Index, A.BitAccess)):
            path.append(root)
            root = root.base
        if not isinstance(root, A.Name):
            self.err(e.pos, f"cannot {what} this expression")
            return
        sym = root.sym
        if sym is None:
            return
        if isinstance(sym, (EnumValue, list)):
            self.err(root.pos, f"cannot {what} enumeration value {root.name}")
            return
        if isinstance(sym, PouInfo):
            self.err(root.pos, f"cannot {what} {root.name}")
            return
        if not isinstance(sym, VarInfo):
            return
        if sym.constant or (sym.global_ref is not None and sym.global_ref.constant):
            self.err(root.pos, f"cannot {what} CONSTANT {sym.name}")
            return
        if sym.kind == "VAR_INPUT" and scope.pou is not None and sym.owner is scope.pou:
            # IEC 61131-3 3rd ed. 6.5.2.2: an input is read-only inside its POU (also its
            # elements and fields: inputs are passed without a copy)
            self.err(root.pos, f"cannot {what} input {sym.name} inside {scope.pou.name}")
            return
        # writing an FB member from outside: only inputs
        for node in reversed(path):
            if (
                isinstance(node, A.Member)
                and isinstance(node.sym, VarInfo)
                and node.sym.owner is not None
            ):
                if isinstance(node.sym.owner, PouInfo) and node.sym.owner.kind == "FUNCTION_BLOCK":
                    if node.sym.kind in ("VAR_OUTPUT",):
                        self.err(node.pos, f"cannot {what} output {node.name} of a function block")
                        return

    # -------------------------------------------------------------- calls
    def call_stmt(self, s: A.CallStmt, scope: _Scope) -> None:
        tgt = s.target
        if isinstance(tgt, A.Name):
            sym = scope.lookup(tgt.name)
            if sym is None or isinstance(sym, list):
                k = tgt.name.upper()
                if k in self.pous or k in STD_FUNCTIONS or k in self.natives or conversion_spec(k):
                    call = A.Call(s.pos, name=tgt.name, args=s.args)
                    self.expr(call, scope)
                    s.sym = call
                    return
        self.expr(tgt, scope)
        t = tgt.ty
        if t is T.ERROR:
            for a in s.args:
                self.expr(a.value, scope)
            return
        if not _is_fb(t):
            self.err(tgt.pos, f"{_describe(tgt)} is {t}, not a function block instance")
            for a in s.args:
                self.expr(a.value, scope)
            return
        pou: PouInfo = t.pou
        s.sym = pou
        params_in = pou.inputs
        positional = [a for a in s.args if a.name is None]
        if len(positional) > len(params_in):
            self.err(
                s.pos,
                f"{pou.name} takes {len(params_in)} inputs, got {len(positional)} positional arguments",
            )
        s.bound = self._bind_call_args(pou, s.args, s.pos, scope)  # type: ignore[attr-defined]

    def _bind_arg(self, pou: PouInfo, p: VarInfo, a: A.Arg, scope: _Scope) -> None:
        pt = self.var_type(p)
        if p.kind == "VAR_OUTPUT":
            if not a.is_output:
                self.err(a.pos, f"{p.name} is an output of {pou.name}: use {p.name} => variable")
                self.expr(a.value, scope)
                return
            self.expr(a.value, scope)
            self.check_writable(a.value, scope, "write output to")
            if a.value.ty is not T.ERROR and pt is not T.ERROR and not T.widens_to(pt, a.value.ty):
                self.err(a.pos, f"output {p.name} is {pt}, cannot be stored in {a.value.ty}")
            return
        if a.is_output:
            self.err(a.pos, f"{p.name} is an input of {pou.name}: use {p.name} := value")
            self.expr(a.value, scope)
            return
        self.expr(a.value, scope, expected=pt)
        if p.kind == "VAR_IN_OUT":
            if not _is_lvalue(a.value):
                self.err(a.value.pos, f"VAR_IN_OUT {p.name} needs a variable, not an expression")
                return
            self.check_writable(a.value, scope, "pass as VAR_IN_OUT")
            if (
                a.value.ty is not T.ERROR
                and pt is not T.ERROR
                and not T.same(T.base_of(a.value.ty), T.base_of(pt))
            ):
                self.err(a.pos, f"VAR_IN_OUT {p.name} is {pt}, got {a.value.ty}")
            return
        self.coerce(a.value, pt, f"parameter {p.name}")

    def call_expr(self, e: A.Call, scope: _Scope, expected: T.Type | None) -> T.Type:
        k = e.name.upper()
        pou = self.pous.get(k)
        if pou is not None:
            if pou.kind != "FUNCTION":
                self.err(e.pos, f"{pou.name} is a {pou.kind}; call it through an instance")
                for a in e.args:
                    self.expr(a.value, scope)
                return T.ERROR
            e.sym = pou
            if scope.pou is not None:
                self._calls.setdefault(scope.pou.key, {}).setdefault(pou.key, e.pos)
            return self._user_function_call(e, pou, scope)
        nat = self.natives.get(k)
        if nat is not None:
            e.sym = nat
            return self._native_call(e, nat, scope)
        spec = STD_FUNCTIONS.get(k) or conversion_spec(k)
        if spec is not None:
            e.sym = spec
            return self._std_call(e, spec, scope, expected)
        self.err(e.pos, f"undeclared function {e.name}")
        for a in e.args:
            self.expr(a.value, scope)
        return T.ERROR

    def _user_function_call(self, e: A.Call, pou: PouInfo, scope: _Scope) -> T.Type:
        params_in = pou.inputs
        positional = [a for a in e.args if a.name is None]
        formal = [a for a in e.args if a.name is not None]
        if positional and not formal and len(positional) != len(params_in):
            self.err(e.pos, f"{pou.name} takes {len(params_in)} arguments, got {len(positional)}")
        elif len(positional) > len(params_in):
            self.err(
                e.pos,
                f"{pou.name} takes {len(params_in)} inputs, got {len(positional)} positional arguments",
            )
        e.bound = self._bind_call_args(pou, e.args, e.pos, scope)  # type: ignore[attr-defined]
        return pou.return_type or T.VOID

    def _bind_call_args(
        self, pou: PouInfo, args: list[A.Arg], call_pos: Any, scope: _Scope
    ) -> list[tuple[VarInfo, A.Arg]]:
        """Bind the arguments of a call of an FB or a user function to its parameters:
        positional ones to the inputs in order, formal ones by name; report unknown and doubled
        parameters and a missing VAR_IN_OUT. Arguments that bind to nothing are still checked."""
        params_in = pou.inputs
        seen: set[str] = set()
        bound: list[tuple[VarInfo, A.Arg]] = []
        for i, a in enumerate(args):
            if a.name is None:
                if i >= len(params_in):
                    self.expr(a.value, scope)
                    continue
                p = params_in[i]
            else:
                p = pou.vars.get(a.name.upper())
                if p is None or p.kind not in ("VAR_INPUT", "VAR_OUTPUT", "VAR_IN_OUT"):
                    self.err(a.pos, f"{pou.name} has no parameter {a.name}")
                    self.expr(a.value, scope)
                    continue
            if p.key in seen:
                self.err(a.pos, f"parameter {p.name} given twice")
            seen.add(p.key)
            self._bind_arg(pou, p, a, scope)
            bound.append((p, a))
        for p in pou.vars.values():
            if p.kind == "VAR_IN_OUT" and p.key not in seen:
                self.err(call_pos, f"VAR_IN_OUT {p.name} of {pou.name} must be given in the call")
        return bound

    def _native_call(self, e: A.Call, nat: NativeSym, scope: _Scope) -> T.Type:
        names = [n.upper() for n, _ in nat.params]
        ordered: list[A.Expr | None] = [None] * len(nat.params)
        for i, a in enumerate(e.args):
            if a.name is None:
                idx = i
            else:
                idx = names.index(a.name.upper()) if a.name.upper() in names else -1
            if idx < 0 or idx >= len(nat.params):
                self.err(
                    a.pos,
                    f"{nat.native.name}: unexpected argument" + (f" {a.name}" if a.name else ""),
                )
                self.expr(a.value, scope)
                continue
            pt = nat.params[idx][1]
            self.expr(a.value, scope, expected=pt)
            self.coerce(a.value, pt, f"argument {nat.params[idx][0]}")
            ordered[idx] = a.value
        missing = [nat.params[i][0] for i, x in enumerate(ordered) if x is None]
        if missing:
            self.err(
                e.pos,
                f"{nat.native.name} takes {len(nat.params)} arguments; missing {', '.join(missing)}",
            )
        e.ordered = ordered  # type: ignore[attr-defined]
        return nat.return_type

    def _std_call(self, e: A.Call, spec: StdFunc, scope: _Scope, expected: T.Type | None) -> T.Type:
        # order arguments by the standard's parameter names
        ordered: list[A.Expr] = []
        named: dict[int, A.Expr] = {}
        pnames = spec.params
        for a in e.args:
            if a.is_output:
                self.err(a.pos, f"{spec.name} has no output {a.name}")
                continue
            if a.name is None:
                if named:
                    self.err(a.pos, "positional argument after a named one")
                ordered.append(a.value)
            else:
                nm = a.name.upper()
                idx = -1
                if nm in pnames:
                    idx = pnames.index(nm)
                elif spec.extensible and re.fullmatch(r"IN\d+", nm):
                    idx = int(nm[2:]) - (1 if pnames[0] == "IN1" else 0)
                    idx = (
                        idx
                        + (
                            len(pnames) - 1
                            if pnames[-1].startswith("IN")
                            and pnames[0] != "IN1"
                            and pnames[0] != "IN0"
                            else 0
                        )
                        if False
                        else idx
                    )
                    if pnames[0] in ("K", "G"):
                        idx = int(nm[2:]) + 1
                if idx < 0:
                    self.err(
                        a.pos,
                        f"{spec.name} has no parameter {a.name} (parameters: {', '.join(pnames)})",
                    )
                    self.expr(a.value, scope)
                    continue
                named[idx] = a.value
        if named:
            n = max(len(ordered), max(named) + 1)
            full: list[A.Expr | None] = list(ordered) + [None] * (n - len(ordered))
            for i, v in named.items():
                if i < len(ordered):
                    self.err(
                        v.pos,
                        f"{spec.name}: parameter {pnames[min(i, len(pnames) - 1)]} given twice",
                    )
                full[i] = v
            if any(x is None for x in full):
                self.err(e.pos, f"{spec.name}: missing arguments")
                return T.ERROR
            ordered = [x for x in full if x is not None]
        nmin = spec.min_args if spec.min_args is not None else len(pnames)
        nmax = None if spec.extensible else len(pnames)
        if len(ordered) < nmin or (nmax is not None and len(ordered) > nmax):
            want = (
                f"at least {nmin}"
                if nmax is None
                else (f"{nmin}" if nmin == nmax else f"{nmin}..{nmax}")
            )
            self.err(e.pos, f"{spec.name} takes {want} arguments, got {len(ordered)}")
            for x in ordered:
                self.expr(x, scope)
            return T.ERROR
        for x in ordered:
            self.expr(x, scope)
        if any(x.ty is T.ERROR for x in ordered):
            return T.ERROR
        e.ordered = ordered  # type: ignore[attr-defined]
        try:
            rt, argtypes = spec.typing(ordered, expected)
        except TypeError as ex:
            self.err(e.pos, f"{spec.name}: {ex}")
            return T.ERROR
        for x, at in zip(ordered, argtypes, strict=True):
            if at is not None:
                self.coerce(x, at, f"argument of {spec.name}")
        e.argtypes = argtypes  # type: ignore[attr-defined]
        # constant folding of pure functions on constant arguments
        if spec.fold is not None and all(
            getattr(x, "const", NOCONST) is not NOCONST for x in ordered
        ):
            try:
                vals = [
                    convert_const(x.const, x.ty, at or x.ty)
                    for x, at in zip(ordered, argtypes, strict=True)
                ]
                e.const = spec.fold(vals, rt, argtypes)
            except (ValueError, ZeroDivisionError, OverflowError, IndexError, TypeError):
                pass
        return rt

    # -------------------------------------------------------------- expressions
    def coerce(self, e: A.Expr, t: T.Type, what: str) -> bool:
        """Check that expression ``e`` may be used where a ``t`` is expected."""
        if e.ty is T.ERROR or t is T.ERROR:
            return True
        src = e.ty
        c = getattr(e, "const", NOCONST)
        if isinstance(src, T.EnumType) or isinstance(t, T.EnumType):
            if src is t:
                return True
            self.err(e.pos, f"{what}: expected {t}, got {src}")
            return False
        if not T.widens_to(src, t):
            hint = ""
            if T.is_num(src) and T.is_num(t):
                hint = (
                    f" (implicit narrowing; use {T.base_of(src).name}_TO_{T.base_of(t).name})"
                    if src.kind != "anyreal"
                    else ""
                )
            self.err(e.pos, f"{what}: expected {t}, got {src}{hint}")
            return False
        if c is not NOCONST and isinstance(c, int) and not isinstance(c, bool):
            tb = t
            if (isinstance(tb, (T.ElemType, T.SubrangeType))) and T.base_of(tb).kind in (
                "int",
                "bit",
            ):
                if not T.fits(c, tb):
                    self.err(e.pos, f"{what}: value {c} out of range for {t}")
                    return False
        return True

    def expr(self, e: A.Expr, scope: _Scope, expected: T.Type | None = None) -> T.Type:
        if e.ty is not None:
            return e.ty
        try:
            t = self._expr(e, scope, expected)
        except RecursionError:
            self.err(e.pos, "expression nested too deeply")
            t = T.ERROR
        e.ty = t
        if not hasattr(e, "const"):
            e.const = NOCONST  # type: ignore[attr-defined]
        return t

    def _expr(self, e: A.Expr, scope: _Scope, expected: T.Type | None) -> T.Type:
        if isinstance(e, A.Literal):
            return self.literal(e, expected)
        if isinstance(e, A.Name):
            return self.name(e, scope, expected)
        if isinstance(e, A.Member):
            return self.member(e, scope)
        if isinstance(e, A.Index):
            bt = self.expr(e.base, scope)
            for ix in e.indices:
                self.expr(ix, scope)
            if bt is T.ERROR:
                return T.ERROR
            if not isinstance(bt, T.ArrayType):
                self.err(e.pos, f"{_describe(e.base)} is {bt}, not an array")
                return T.ERROR
            if len(e.indices) != len(bt.dims):
                self.err(
                    e.pos,
                    f"{_describe(e.base)} has {len(bt.dims)} dimension(s), got {len(e.indices)} index(es)",
                )
                return T.ERROR
            for ix, (lo, hi) in zip(e.indices, bt.dims, strict=True):
                if ix.ty is T.ERROR:
                    continue
                if not T.is_anyint_or_bit(ix.ty) and not isinstance(ix.ty, T.EnumType):
                    self.err(ix.pos, f"array index is {ix.ty}; expected an integer")
                    continue
                c = getattr(ix, "const", NOCONST)
                if isinstance(c, int) and not (lo <= c <= hi):
                    self.err(ix.pos, f"index {c} out of range {lo}..{hi}")
            return bt.element
        if isinstance(e, A.BitAccess):
            bt = self.expr(e.base, scope)
            if bt is T.ERROR:
                return T.ERROR
            b0 = T.base_of(bt)
            if not (isinstance(b0, T.ElemType) and b0.kind in ("int", "bit")):
                self.err(e.pos, f"bit access .{e.bit} on {bt}")
                return T.ERROR
            if e.bit >= b0.bits:
                self.err(e.pos, f"bit {e.bit} out of range for {bt} ({b0.bits} bits)")
                return T.ERROR
            return T.BOOL
        if isinstance(e, A.UnOp):
            return self.unop(e, scope, expected)
        if isinstance(e, A.BinOp):
            return self.binop(e, scope, expected)
        if isinstance(e, A.Call):
            return self.call_expr(e, scope, expected)
        self.err(e.pos, "unsupported expression")
        return T.ERROR

    def literal(self, e: A.Literal, expected: T.Type | None) -> T.Type:
        k = e.kind
        if e.type_name:
            tn = e.type_name.upper()
            if k == "enum":
                et = self.types.get(tn)
                if et is None and tn in self.type_decls:
                    et = self.resolve_named_type(tn, e.pos)
                if not isinstance(et, T.EnumType):
                    self.err(e.pos, f"{e.type_name} is not an enumeration type")
                    return T.ERROR
                v = et.values.get(str(e.value).upper())
                if v is None:
                    self.err(e.pos, f"{et.name} has no value {e.value}")
                    return T.ERROR
                e.const = v  # type: ignore[attr-defined]
                return et
            t = self.types.get(tn)
            if t is None:
                t = self.resolve_named_type(tn, e.pos)
                if t is T.ERROR:
                    return T.ERROR
            tb = T.base_of(t)
            if k == "int":
                if tb.kind in ("int", "bit"):
                    if not T.fits(e.value, t):
                        self.err(e.pos, f"{e.text}: value out of range for {t}")
                        return T.ERROR
                    e.const = e.value  # type: ignore[attr-defined]
                    return t
                if tb.kind == "real":
                    e.const = float(e.value)  # type: ignore[attr-defined]
                    return t
                if tb is T.BOOL and e.value in (0, 1):
                    e.const = bool(e.value)  # type: ignore[attr-defined]
                    return t
            if k == "real" and tb.kind == "real":
                e.const = convert_const(e.value, T.LREAL, t)  # type: ignore[attr-defined]
                return t
            if k == "bool" and tb is T.BOOL:
                e.const = e.value  # type: ignore[attr-defined]
                return t
            if k == "string" and isinstance(t, T.StringType):
                e.const = e.value  # type: ignore[attr-defined]
                return t
            self.err(e.pos, f"{e.text}: not a valid {t} literal")
            return T.ERROR
        e.const = e.value  # type: ignore[attr-defined]
        if k == "int":
            return T.ANY_INT_LIT
        if k == "real":
            return T.ANY_REAL_LIT
        if k == "bool":
            return T.BOOL
        if k == "string":
            return T.StringType(max(1, len(e.value)))
        if k == "wstring":
            return T.StringType(max(1, len(e.value)), wide=True)
        return {"time": T.TIME, "ltime": T.LTIME, "date": T.DATE, "tod": T.TOD, "dt": T.DT}[k]

    def name(self, e: A.Name, scope: _Scope, expected: T.Type | None) -> T.Type:
        sym = scope.lookup(e.name)
        if sym is None:
            k = e.name.upper()
            if k in self.pous:
                self.err(e.pos, f"{e.name} is a POU, not a variable")
            else:
                self.err(e.pos, f"undeclared name {e.name}")
            return T.ERROR
        if isinstance(sym, list):  # enumeration values
            cands = sym
            if len(cands) > 1 and isinstance(expected, T.EnumType):
                cands = [c for c in cands if c.type is expected] or cands
            if len(cands) > 1:
                self.err(
                    e.pos,
                    f"{e.name} is ambiguous ({', '.join(c.type.name for c in cands)}); write Type#{e.name}",
                )
                return T.ERROR
            ev = cands[0]
            e.sym = ev
            e.const = ev.value  # type: ignore[attr-defined]
            return ev.type
        e.sym = sym
        t = self.var_type(sym)
        if sym.constant:
            c = self.const_of_var(sym)
            if c is not NOCONST:
                e.const = c  # type: ignore[attr-defined]
        if isinstance(t, T.ProgramType):
            self.err(e.pos, f"{e.name} is a PROGRAM instance")
            return T.ERROR
        return t

    def member(self, e: A.Member, scope: _Scope) -> T.Type:
        if isinstance(e.base, A.Name) and scope.lookup(e.base.name) is None:
            # E_State.Idle: qualified enumeration value (CODESYS style)
            et = self.types.get(e.base.name.upper())
            if et is None and e.base.name.upper() in self.type_decls:
                et = self.resolve_named_type(e.base.name, e.base.pos)
            if isinstance(et, T.EnumType):
                v = et.values.get(e.name.upper())
                if v is None:
                    self.err(e.pos, f"{et.name} has no value {e.name}")
                    return T.ERROR
                e.const = v  # type: ignore[attr-defined]
                e.sym = EnumValue(et, e.name, v)
                return et
        bt = self.expr(e.base, scope)
        if bt is T.ERROR:
            return T.ERROR
        if isinstance(bt, T.StructType):
            f = bt.fields.get(e.name.upper())
            if f is None:
                self.err(e.pos, f"{bt.name} has no field {e.name}")
                return T.ERROR
            e.sym = f
            return f.type
        if isinstance(bt, T.FBType):
            v = bt.pou.vars.get(e.name.upper())
            if v is None or v.kind in ("VAR_TEMP", "RETURN"):
                self.err(e.pos, f"function block {bt.name} has no member {e.name}")
                return T.ERROR
            if v.kind in ("VAR", "VAR_EXTERNAL") and not (
                scope.pou is not None and scope.pou is bt.pou
            ):
                self.err(
                    e.pos,
                    f"{e.name} is internal to function block {bt.name} (only inputs and outputs are visible)",
                )
                return T.ERROR
            e.sym = v
            return self.var_type(v)
        self.err(e.pos, f"{_describe(e.base)} is {bt}, it has no member {e.name}")
        return T.ERROR

    def unop(self, e: A.UnOp, scope: _Scope, expected: T.Type | None) -> T.Type:
        t = self.expr(e.operand, scope, expected)
        if t is T.ERROR:
            return T.ERROR
        c = getattr(e.operand, "const", NOCONST)
        b = T.base_of(t)
        if e.op == "-":
            if not (T.is_num(t) or b.kind in ("time", "ltime")):
                self.err(e.pos, f"unary minus on {t}")
                return T.ERROR
            if isinstance(b, T.ElemType) and b.kind == "int" and not b.signed:
                self.err(e.pos, f"unary minus on unsigned {t}")
                return T.ERROR
            if c is not NOCONST:
                e.const = fold_arith("-", 0 if not isinstance(c, float) else 0.0, c, b)  # type: ignore[attr-defined]
            return b
        if e.op == "NOT":
            if b is T.BOOL:
                if c is not NOCONST:
                    e.const = not c  # type: ignore[attr-defined]
                return T.BOOL
            if t is T.ANY_INT_LIT:
                # An untyped integer literal has no width of its own to invert: it takes the
                # bit string type the context asks for (w := NOT 16#00FF for a WORD w), or the
                # program is refused here (the compiler would have no width to mask with).
                eb = T.base_of(expected) if expected is not None else None
                if not (isinstance(eb, T.ElemType) and eb.kind == "bit"):
                    ctx = f" in a {expected} context" if expected not in (None, T.ERROR) else ""
                    self.err(
                        e.pos,
                        f"NOT on an untyped integer literal{ctx}: expected a BOOL or bit string "
                        "operand; write a typed literal (e.g. WORD#16#00FF)",
                    )
                    return T.ERROR
                if c is not NOCONST:
                    if not T.fits(c, eb):
                        self.err(e.pos, f"NOT of {c}: value out of range for {eb}")
                        return T.ERROR
                    e.const = (~c) & ((1 << eb.bits) - 1)  # type: ignore[attr-defined]
                return eb
            if b.kind == "bit":
                if c is not NOCONST:
                    e.const = (~c) & ((1 << b.bits) - 1)  # type: ignore[attr-defined]
                return b
            self.err(e.pos, f"NOT on {t}; expected BOOL or a bit string")
            return T.ERROR
        return t

    def binop(self, e: A.BinOp, scope: _Scope, expected: T.Type | None) -> T.Type:
        op = e.op
        lt = self.expr(e.left, scope, expected if op not in _CMP else None)
        rt = self.expr(
            e.right, scope, lt if lt not in (T.ANY_INT_LIT, T.ANY_REAL_LIT, T.ERROR) else None
        )
        if lt in (T.ANY_INT_LIT, T.ANY_REAL_LIT) and rt not in (T.ANY_INT_LIT, T.ANY_REAL_LIT):
            pass
        if lt is T.ERROR or rt is T.ERROR:
            return T.ERROR
        lb, rb = T.base_of(lt), T.base_of(rt)
        lc, rc = getattr(e.left, "const", NOCONST), getattr(e.right, "const", NOCONST)
        result: T.Type | None = None
        optype: T.Type | None = None  # type the operands are converted to
        if op in ("AND", "OR", "XOR"):
            if lb is T.BOOL and rb is T.BOOL:
                result = optype = T.BOOL
            else:
                ct = T.common_type(lb, rb)
                if ct is not None and (ct.kind == "bit" or ct is T.ANY_INT_LIT):
                    result = optype = ct
                else:
                    self.err(e.pos, f"{op} of {lt} and {rt}; expected BOOL or bit strings")
                    return T.ERROR
        elif op in _CMP:
            if isinstance(lb, T.EnumType) or isinstance(rb, T.EnumType):
                if lb is not rb:
                    self.err(e.pos, f"comparison of {lt} and {rt}")
                    return T.ERROR
                optype = lb
            else:
                ct = T.common_type(lb, rb)
                if ct is None:
                    self.err(e.pos, f"comparison of {lt} and {rt}: no common type")
                    return T.ERROR
                if isinstance(ct, (T.ArrayType, T.StructType, T.FBType)):
                    self.err(e.pos, f"comparison of {lt} values is not defined")
                    return T.ERROR
                if ct is T.BOOL and op not in ("=", "<>"):
                    pass
                optype = ct
            result = T.BOOL
        elif op in ("+", "-", "*", "/", "MOD", "**"):
            result, optype = self._arith_type(e, op, lt, rt)
            if result is None:
                return T.ERROR
        else:
            self.err(e.pos, f"unknown operator {op}")
            return T.ERROR
        e.optype = optype  # type: ignore[attr-defined]
        if optype is not None:
            for side in (e.left, e.right):
                if (
                    optype.kind not in ("time", "ltime", "dt", "tod", "date")
                    or T.base_of(side.ty).kind == optype.kind
                ):
                    if not isinstance(optype, T.EnumType):
                        c2 = getattr(side, "const", NOCONST)
                        if (
                            c2 is not NOCONST
                            and isinstance(c2, int)
                            and not isinstance(c2, bool)
                            and optype.kind in ("int", "bit")
                        ):
                            if not T.fits(c2, optype):
                                self.err(side.pos, f"value {c2} out of range for {optype}")
                                return T.ERROR
        if lc is not NOCONST and rc is not NOCONST:
            try:
                e.const = fold_binop(op, lc, rc, lt, rt, optype, result)  # type: ignore[attr-defined]
            except ZeroDivisionError:
                self.err(e.pos, "division by zero in a constant expression")
                return T.ERROR
            except (ValueError, OverflowError, TypeError):
                pass
        return result

    def _arith_type(
        self, e: A.BinOp, op: str, lt: T.Type, rt: T.Type
    ) -> tuple[T.Type | None, T.Type | None]:
        lb, rb = T.base_of(lt), T.base_of(rt)
        tk = ("time", "ltime")
        dk = ("dt", "tod", "date")
        if lb.kind in tk or rb.kind in tk or lb.kind in dk or rb.kind in dk:
            lk, rk = lb.kind, rb.kind
            if op in ("+", "-") and lk in tk and lb is rb:
                return lb, lb
            if op in ("*", "/") and lk in tk and T.is_num(rb):
                return lb, None
            if op == "*" and rk in tk and T.is_num(lb):
                return rb, None
            if op == "-" and lk in dk and lb is rb:
                return T.TIME, None
            if op in ("+", "-") and lk in ("dt", "tod") and rk == "time":
                return lb, None
            if op == "+" and lk == "time" and rk in ("dt", "tod"):
                return rb, None
            self.err(e.pos, f"{lt} {op} {rt} is not defined")
            return None, None
        if not (T.is_num(lb) and T.is_num(rb)):
            self.err(e.pos, f"arithmetic {op} on {lt} and {rt}; expected numbers")
            return None, None
        if op == "MOD" and not (T.is_int(lb) and T.is_int(rb)):
            self.err(e.pos, f"MOD of {lt} and {rt}; expected integers")
            return None, None
        if op == "**":
            if T.is_real(lb):
                r = (
                    lb
                    if lb is not T.ANY_REAL_LIT
                    else (
                        T.LREAL
                        if rb is T.ANY_INT_LIT or rb is T.ANY_REAL_LIT
                        else T.common_type(lb, rb) or T.LREAL
                    )
                )
                return r, None
            ct = T.common_type(lb, rb)
            if ct is None or not T.is_num(ct):
                self.err(e.pos, f"{lt} ** {rt}: no common type")
                return None, None
            return ct, ct
        ct = T.common_type(lb, rb)
        if ct is None:
            self.err(e.pos, f"{lt} {op} {rt}: no common type (convert one side explicitly)")
            return None, None
        return ct, ct


_CMP = ("=", "<>", "<", ">", "<=", ">=")


def _is_lvalue(e: A.Expr) -> bool:
    return isinstance(e, (A.Name, A.Member, A.Index, A.BitAccess)) and not isinstance(
        getattr(e, "sym", None), EnumValue
    )


def _describe(e: A.Expr) -> str:
    if isinstance(e, A.Name):
        return e.name
    if isinstance(e, A.Member):
        return f"{_describe(e.base)}.{e.name}"
    if isinstance(e, A.Index):
        return f"{_describe(e.base)}[...]"
    return "expression"


# ------------------------------------------------------------------ constant folding


def wrap_int(v: int, t: T.Type) -> int:
    b = T.base_of(t)
    if isinstance(b, T.ElemType) and b.kind in ("int", "bit"):
        m = (1 << b.bits) - 1
        v &= m
        if b.signed and v >> (b.bits - 1):
            v -= 1 << b.bits
    return v


def f32(x: float) -> float:
    import struct

    try:
        return struct.unpack("f", struct.pack("f", x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def convert_const(v: Any, src: T.Type, dst: T.Type) -> Any:
    """Implicit conversion of a compile-time value (src widens to dst)."""
    db = T.base_of(dst)
    if db.kind == "real":
        fv = float(v)
        return f32(fv) if db is T.REAL else fv
    return v


def idiv(a: int, b: int) -> int:
    """Integer division truncating toward zero (IEC 61131-3 2.5.1.5.2: like C, not floor)."""
    q = abs(a) // abs(b)
    return q if (a < 0) == (b < 0) else -q


def fold_arith(op: str, a: Any, b: Any, t: T.Type) -> Any:
    tb = T.base_of(t)
    isreal = tb.kind == "real" or isinstance(a, float) or isinstance(b, float)
    if op == "+":
        r = a + b
    elif op == "-":
        r = a - b
    elif op == "*":
        r = a * b
    elif op == "/":
        if isreal:
            r = a / b
        else:
            r = idiv(a, b)
    elif op == "MOD":
        r = 0 if b == 0 else a - b * idiv(a, b)
    elif op == "**":
        r = float(a) ** float(b) if isreal else a**b
    else:
        raise ValueError(op)
    if isreal:
        return f32(float(r)) if tb is T.REAL else float(r)
    if isinstance(tb, T.ElemType) and tb.kind in ("int", "bit"):
        return wrap_int(r, tb)
    return r


def fold_binop(
    op: str, a: Any, b: Any, lt: T.Type, rt: T.Type, optype: T.Type | None, result: T.Type
) -> Any:
    if op in ("AND", "OR", "XOR"):
        if isinstance(a, bool):
            return {"AND": a and b, "OR": a or b, "XOR": a != b}[op]
        return {"AND": a & b, "OR": a | b, "XOR": a ^ b}[op]
    if op in _CMP:
        if optype is not None and T.base_of(optype).kind == "real":
            a, b = float(a), float(b)
        return {
            "=": a == b,
            "<>": a != b,
            "<": a < b,
            ">": a > b,
            "<=": a <= b,
            ">=": a >= b,
        }[op]
    rb = T.base_of(result)
    if rb.kind in ("time", "ltime", "dt", "tod", "date"):
        if op in ("*", "/"):
            r = a * b if op == "*" else (a / b if isinstance(b, float) else idiv(a, b))
            return int(r)
        return a + b if op == "+" else a - b
    return fold_arith(op, a, b, result)
