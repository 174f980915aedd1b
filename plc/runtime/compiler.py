"""Compiler: a checked Project -> one Python module (source text, compiled with compile()).

Layout of the generated module:
  * ``S_<struct>`` classes with ``__slots__`` for structures, ``_copy()`` for value semantics;
  * ``P_<pou>`` classes for FUNCTION_BLOCKs and PROGRAMs (``body(self)`` runs one call/scan);
    the body keeps the instance's variables in Python locals and writes them back in ``finally``;
  * ``F_<pou>`` functions for FUNCTIONs (inputs positional; outputs returned in a tuple);
  * ``Globals`` (one instance, module global ``G``) for VAR_GLOBAL;
  * ``_make_io(di, co, ir, hr, G, I)`` returns ``(latch, publish, invalidate)``: closures that
    copy the located variables from/to the image (see ``Compiler._latch_publish``).

Integers are plain Python ints kept inside their type's range: + - * chains are wrapped once at
the end (two's complement arithmetic is a ring, so wrapping intermediate results is redundant),
other operations wrap where they can overflow. ``line_map[i]`` gives (POU, file, line) of
generated line i+1, so a run-time error is reported on the ST line that caused it.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from typing import Any

from . import ast as A
from . import types as T
from .checker import NOCONST, EnumValue, NativeSym, PouInfo, Project, VarInfo
from .stdlib import STD_FUNCTIONS, StdFunc, conv_code, implicit_code, wrap_code

log = logging.getLogger(__name__)

GEN_FILENAME = "<softplc>"
_PLACEHOLDER = re.compile("\x00(\\d+)\x00")


@dataclass
class Compiled:
    source: str
    code: Any
    line_map: list[tuple[str, str, str, int]]  # (pou kind, pou name, file, line)
    struct_classes: dict[str, str]  # struct type name (upper) -> class name
    pou_classes: dict[str, str]  # POU name (upper) -> class or function name


def _is_aggregate(t: T.Type) -> bool:
    return isinstance(t, (T.ArrayType, T.StructType, T.FBType))


def _lit(v: Any, t: T.Type | None = None) -> str:
    if t is not None and T.base_of(t).kind == "real" and not isinstance(v, bool):
        v = float(v)
    if isinstance(v, bool):
        return "True" if v else "False"
    if isinstance(v, float):
        if v != v:
            return "_NAN"
        if v in (float("inf"), float("-inf")):
            return "_INF" if v > 0 else "(-_INF)"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return repr(v)
    raise TypeError(f"no literal for {v!r}")


class _Loop:
    def __init__(self, cont: list[str]) -> None:
        self.cont = cont  # statements to run before 'continue'


class _Ctx:
    """State while compiling one POU body."""

    def __init__(self, pou: PouInfo) -> None:
        self.pou = pou
        self.used: set[VarInfo] = set()  # own vars referenced (loaded into locals)
        self.assigned: set[VarInfo] = set()  # own vars rebound (written back)
        self.ranges: dict[VarInfo, tuple[int, int]] = {}
        self.uses: dict[VarInfo, int] = {}
        self.hot: set[VarInfo] = set()  # used inside a loop (or a FOR variable)
        self.index: dict[VarInfo, int] = {}
        self.order: list[VarInfo] = []
        self.elem_cache: dict[Any, str] = {}  # _path_info key of a bound object -> its local
        self.loops: list[_Loop] = []
        self.tmp = 0

    def new_tmp(self, base: str = "_t") -> str:
        self.tmp += 1
        return f"{base}{self.tmp}"


class Compiler:
    def __init__(self, project: Project) -> None:
        self.p = project
        self.lines: list[str] = []
        self.line_map: list[tuple[str, str, str, int]] = []
        self.struct_cls: dict[int, str] = {}  # id(StructType) -> class name
        self.struct_order: list[T.StructType] = []
        self.helpers: list[str] = []  # extra module-level functions (initializers)
        self.helper_n = 0
        self._cur: tuple[str, str, str, int] = ("", "", "", 0)
        self.pre: list[str] = []
        self.ctx: _Ctx | None = None

    # -------------------------------------------------------------- output
    def out(self, indent: int, text: str, pos: A.Pos | None = None) -> None:
        if pos is not None:
            self._cur = (self._cur[0], self._cur[1], pos.file, pos.line)
        self.lines.append("    " * indent + text)
        self.line_map.append(self._cur)

    # -------------------------------------------------------------- names
    def struct_class(self, st: T.StructType) -> str:
        k = id(st)
        if k not in self.struct_cls:
            self.struct_cls[k] = f"S{len(self.struct_cls)}_{_pyident(st.name)}"
            self.struct_order.append(st)
            for f in st.fields.values():
                self._walk_types(f.type)
        return self.struct_cls[k]

    def _walk_types(self, t: T.Type) -> None:
        if isinstance(t, T.ArrayType):
            self._walk_types(t.element)
        elif isinstance(t, T.StructType):
            self.struct_class(t)

    @staticmethod
    def pou_class(p: PouInfo) -> str:
        return ("F_" if p.kind == "FUNCTION" else "P_") + _pyident(p.name)

    # -------------------------------------------------------------- values
    def default_code(self, t: T.Type) -> str:
        """Code creating the default initial value of type t."""
        if isinstance(t, T.ArrayType):
            return self._array_code(t, None)
        if isinstance(t, T.StructType):
            return f"{self.struct_class(t)}()"
        if isinstance(t, (T.FBType,)):
            return f"{self.pou_class(t.pou)}()"
        return _lit(T.default_value(t), t)

    def init_code(self, t: T.Type, init: Any) -> str:
        if init is None:
            return self.default_code(t)
        if isinstance(t, T.ArrayType):
            return self._array_code(t, init)
        if isinstance(t, (T.StructType, T.FBType)):
            if not isinstance(init, A.StructInit):
                return self.default_code(t)
            cls = self.struct_class(t) if isinstance(t, T.StructType) else self.pou_class(t.pou)
            self.helper_n += 1
            name = f"_mk{self.helper_n}"
            body = [f"def {name}():", f"    o = {cls}()"]
            for fname, fval, _fpos in init.fields:
                if isinstance(t, T.StructType):
                    f = t.fields[fname.upper()]
                    ft, attr = f.type, "v_" + f.name
                else:
                    v = t.pou.vars[fname.upper()]
                    ft, attr = v.type, v.attr
                body.append(f"    o.{attr} = {self.init_code(ft, fval)}")
            body.append("    return o")
            self.helpers.append("\n".join(body))
            return f"{name}()"
        c = getattr(init, "const", NOCONST)
        if c is NOCONST:
            return self.default_code(t)
        return self.const_code(c, init.ty, t)

    def const_code(self, c: Any, src: T.Type | None, dst: T.Type) -> str:
        db = T.base_of(dst)
        if db.kind == "real":
            from .stdlib import f32

            v = float(c)
            return _lit(f32(v) if db is T.REAL else v)
        if isinstance(dst, T.StringType) and isinstance(c, str):
            return _lit(c[: dst.length])
        if db is T.LTIME and src is not None and T.base_of(src) is T.TIME:
            return _lit(c * 1000)
        return _lit(c)

    def _array_code(self, t: T.ArrayType, init: Any) -> str:
        n = t.count
        et = t.element
        flat: list[str] | None = None
        if isinstance(init, A.ArrayInit):
            flat = []
            for count, item in init.items:
                code = self.init_code(et, item) if item is not None else self.default_code(et)
                for _ in range(count):
                    flat.append(code)
                    if len(flat) >= n:
                        break
            flat = flat[:n]
        shape = [hi - lo + 1 for lo, hi in t.dims]
        if (flat is None or not flat) and t.elem_init is None:
            return self._nested_default(shape, et)
        flat = flat or []
        dflt = self.default_code(et) if t.elem_init is None else self.init_code(et, t.elem_init)
        if t.elem_init is not None and not _is_aggregate(et) and not flat:
            return self._nested_fill(shape, dflt)
        while len(flat) < n:
            flat.append(dflt)
        return self._nest(flat, shape)

    def _nested_fill(self, shape: list[int], code: str) -> str:
        if len(shape) == 1:
            return f"[{code}] * {shape[0]}"
        return f"[{self._nested_fill(shape[1:], code)} for _ in range({shape[0]})]"

    def _nested_default(self, shape: list[int], et: T.Type) -> str:
        if len(shape) == 1:
            if _is_aggregate(et):
                return f"[{self.default_code(et)} for _ in range({shape[0]})]"
            return f"[{self.default_code(et)}] * {shape[0]}"
        return f"[{self._nested_default(shape[1:], et)} for _ in range({shape[0]})]"

    def _nest(self, flat: list[str], shape: list[int]) -> str:
        if len(shape) == 1:
            return "[" + ", ".join(flat) + "]"
        step = len(flat) // shape[0]
        return (
            "["
            + ", ".join(
                self._nest(flat[i * step : (i + 1) * step], shape[1:]) for i in range(shape[0])
            )
            + "]"
        )

    def copy_code(self, t: T.Type, code: str) -> str:
        """Value semantics for aggregate assignment."""
        if isinstance(t, T.StructType):
            return f"{code}._copy()"
        if isinstance(t, T.ArrayType):
            return self._copy_array(t.element, len(t.dims), code)
        return code

    def _copy_array(self, et: T.Type, ndims: int, code: str) -> str:
        if ndims == 1:
            if _is_aggregate(et) and not isinstance(et, T.FBType):
                return f"[{self.copy_code(et, '_e')} for _e in {code}]"
            return f"{code}[:]"
        v = f"_d{ndims}"
        return f"[{self._copy_array(et, ndims - 1, v)} for {v} in {code}]"

    # -------------------------------------------------------------- module
    def compile(self) -> Compiled:
        p = self.p
        # make sure every struct class is known before emitting classes
        for t in p.types.values():
            self._walk_types(t)
        for pou in p.pous.values():
            for v in pou.vars.values():
                if v.type is not None:
                    self._walk_types(v.type)
        for g in p.globals.values():
            if g.type is not None:
                self._walk_types(g.type)

        self.out(0, "# generated by plc.runtime.compiler: do not edit")
        self.out(0, "_NAN = float('nan')")
        self.out(0, "_INF = float('inf')")
        self.out(0, "_now = 0")
        body_lines_start = len(self.lines)
        _ = body_lines_start
        # POUs
        for pou in p.pous.values():
            self._cur = (pou.kind, pou.name, pou.ast.pos.file if pou.ast else "", 0)
            if pou.kind == "FUNCTION":
                self.function(pou)
            else:
                self.fb_class(pou)
        # globals
        self._cur = ("CONFIGURATION", "globals", "", 0)
        gl = [g for g in p.globals.values()]
        self.out(0, "class Globals:")
        self.out(
            1, f"__slots__ = ({', '.join(repr(g.attr) for g in gl)}{',' if len(gl) == 1 else ''})"
        )
        self.out(1, "def __init__(self):")
        if not gl:
            self.out(2, "pass")
        for g in gl:
            self.out(2, f"self.{g.attr} = {self.init_code(g.type, g.init)}", g.pos)
        self.out(0, "G = Globals()")
        self._latch_publish()
        # structs last in text, but classes are only instantiated at run time, so order is free
        for st in list(self.struct_order):
            self.struct_def(st)
        for h in self.helpers:
            for ln in h.split("\n"):
                self.out(0, ln)
        src = "\n".join(self.lines) + "\n"
        code = compile(src, GEN_FILENAME, "exec")
        return Compiled(
            src,
            code,
            self.line_map,
            {st.name.upper(): self.struct_cls[id(st)] for st in self.struct_order},
            {k: self.pou_class(v) for k, v in p.pous.items()},
        )

    def struct_def(self, st: T.StructType) -> None:
        cls = self.struct_cls[id(st)]
        fields = list(st.fields.values())
        self._cur = ("TYPE", st.name, fields[0].pos.file if fields and fields[0].pos else "", 0)
        self.out(0, f"class {cls}:")
        attrs = [f"'v_{f.name}'" for f in fields]
        self.out(1, f"__slots__ = ({', '.join(attrs)}{',' if len(attrs) == 1 else ''})")
        self.out(1, "def __init__(self):")
        if not fields:
            self.out(2, "pass")
        for f in fields:
            self.out(2, f"self.v_{f.name} = {self.init_code(f.type, f.init)}", f.pos)
        self.out(1, "def _copy(self):")
        self.out(2, f"o = {cls}.__new__({cls})")
        for f in fields:
            self.out(2, f"o.v_{f.name} = {self.copy_code(f.type, 'self.v_' + f.name)}")
        self.out(2, "return o")

    # -------------------------------------------------------------- POUs
    def _instance_vars(self, pou: PouInfo) -> list[VarInfo]:
        return [
            v
            for v in pou.vars.values()
            if v.kind in ("VAR", "VAR_INPUT", "VAR_OUTPUT", "VAR_IN_OUT")
        ]

    def fb_class(self, pou: PouInfo) -> None:
        cls = self.pou_class(pou)
        iv = self._instance_vars(pou)
        self.out(0, f"class {cls}:", pou.ast.pos)
        attrs = [repr(v.attr) for v in iv]
        self.out(1, f"__slots__ = ({', '.join(attrs)}{',' if len(attrs) == 1 else ''})")
        self.out(1, "def __init__(self):")
        if not iv:
            self.out(2, "pass")
        for v in iv:
            if v.kind == "VAR_IN_OUT":
                self.out(
                    2,
                    f"self.{v.attr} = {self.default_code(v.type) if not _is_aggregate(v.type) else 'None'}",
                    v.pos,
                )
            else:
                self.out(2, f"self.{v.attr} = {self.init_code(v.type, v.init)}", v.pos)
        # body
        ctx = _Ctx(pou)
        self.ctx = ctx
        body_lines, body_map = self._body_apart(pou.ast.body, 3)
        cached = {v for v in ctx.used if v in ctx.hot or ctx.uses.get(v, 0) >= 3}
        names = [f"x_{v.name}" if v in cached else f"self.{v.attr}" for v in ctx.order]
        body_lines = [
            _PLACEHOLDER.sub(lambda m: names[int(m.group(1))], ln) if "\x00" in ln else ln
            for ln in body_lines
        ]
        self.out(1, "def body(self):", pou.ast.pos)
        temps = [v for v in pou.vars.values() if v.kind == "VAR_TEMP"]
        for v in temps:
            self.out(2, f"x_{v.name} = {self.init_code(v.type, v.init)}", v.pos)
        own = [v for v in iv if v in cached]
        for v in own:
            self.out(2, f"x_{v.name} = self.{v.attr}")
        wb = [v for v in own if v in ctx.assigned]
        if wb:
            self.out(2, "try:")
            self._append(body_lines, body_map, 0)
            self.out(2, "finally:")
            for v in wb:
                self.out(3, f"self.{v.attr} = x_{v.name}")
        else:
            self._append(body_lines, body_map, -1)
        self.ctx = None

    def _append(self, lines: list[str], lmap: list[Any], shift: int) -> None:
        for ln, m in zip(lines, lmap, strict=True):
            if shift < 0:
                ln = ln[4:]
            self.lines.append(ln)
            self.line_map.append(m)
        if not lines:
            self.lines.append("    " * (3 if shift >= 0 else 2) + "pass")
            self.line_map.append(self._cur)

    def _fn_returns(self, pou: PouInfo) -> list[VarInfo]:
        return [
            v
            for v in pou.vars.values()
            if v.kind == "VAR_OUTPUT" or (v.kind == "VAR_IN_OUT" and not _is_aggregate(v.type))
        ]

    def _body_apart(self, body: Any, indent: int) -> tuple[list[str], list[Any]]:
        """Compile a POU body into lines of its own (and their line map), leaving the module's
        output untouched: the caller wraps them once it knows which variables the body used."""
        saved_lines, saved_map = self.lines, self.line_map
        self.lines, self.line_map = [], []
        try:
            self.block(body, indent)
            return self.lines, self.line_map
        finally:
            self.lines, self.line_map = saved_lines, saved_map

    def function(self, pou: PouInfo) -> None:
        name = self.pou_class(pou)
        params = pou.inputs
        ctx = _Ctx(pou)
        self.ctx = ctx
        body_lines, body_map = self._body_apart(pou.ast.body, 1)
        self.out(0, f"def {name}({', '.join('x_' + v.name for v in params)}):", pou.ast.pos)
        rv = pou.vars.get(pou.key)
        if rv is not None and pou.return_type is not T.VOID:
            self.out(1, f"x_{rv.name} = {self.default_code(pou.return_type)}")
        for v in pou.vars.values():
            if v.kind in ("VAR", "VAR_TEMP", "VAR_OUTPUT"):
                self.out(1, f"x_{v.name} = {self.init_code(v.type, v.init)}", v.pos)
        for ln, m in zip(body_lines, body_map, strict=True):
            self.lines.append(ln)
            self.line_map.append(m)
        self.out(1, self._fn_return_stmt(pou))
        self.ctx = None

    def _fn_return_stmt(self, pou: PouInfo) -> str:
        rets = self._fn_returns(pou)
        rv = pou.vars.get(pou.key)
        r = f"x_{rv.name}" if rv is not None and pou.return_type is not T.VOID else "None"
        if not rets:
            return f"return {r}"
        return "return (" + ", ".join([r] + [f"x_{v.name}" for v in rets]) + ")"

    # -------------------------------------------------------------- statements
    def block(self, stmts: list[A.Stmt], ind: int) -> None:
        if not stmts:
            self.out(ind, "pass")
            return
        known: dict[VarInfo, int] = {}  # integer variables holding a known constant here
        for s in stmts:
            if isinstance(s, A.For) and known:
                _mark_bounded_increments(s, known)
            self.stmt(s, ind)
            for v in list(known):
                if _assigns_var([s], v):
                    del known[v]
            if (
                isinstance(s, A.Assign)
                and isinstance(s.target, A.Name)
                and isinstance(s.target.sym, VarInfo)
                and s.target.sym.owner is not None
                and s.target.sym.global_ref is None
            ):
                c = getattr(s.value, "const", NOCONST)
                if isinstance(c, int) and not isinstance(c, bool):
                    known[s.target.sym] = c

    def flush_pre(self, ind: int, pos: A.Pos) -> None:
        for ln in self.pre:
            self.out(ind, ln, pos)
        self.pre = []

    def stmt(self, s: A.Stmt, ind: int) -> None:
        pos = s.pos
        self._cur = (self._cur[0], self._cur[1], pos.file, pos.line)
        if isinstance(s, A.Assign):
            self.assign(s.target, s.value, ind, pos)
        elif isinstance(s, A.CallStmt):
            if isinstance(s.sym, A.Call):
                code = self.expr(s.sym)
                self.flush_pre(ind, pos)
                self.out(ind, code, pos)
            else:
                self.fb_call(s, ind)
        elif isinstance(s, A.If):
            self.if_stmt(s.branches, s.else_body, ind, first=True)
        elif isinstance(s, A.Case):
            self.case_stmt(s, ind)
        elif isinstance(s, A.For):
            self.for_stmt(s, ind)
        elif isinstance(s, A.While):
            c = self.cond(s.cond)
            if self.pre:
                pre = self.pre
                self.pre = []
                self.out(ind, "while True:", pos)
                for ln in pre:
                    self.out(ind + 1, ln, pos)
                self.out(ind + 1, f"if not {c}: break", pos)
            else:
                self.out(ind, f"while {c}:", pos)
            self.ctx.loops.append(_Loop([]))
            self.block(s.body, ind + 1)
            self.ctx.loops.pop()
        elif isinstance(s, A.Repeat):
            c = self.cond(s.cond)
            pre = self.pre
            self.pre = []
            self.out(ind, "while True:", pos)
            self.ctx.loops.append(_Loop([*pre, f"if {c}: break"]))
            self.block(s.body, ind + 1)
            self.ctx.loops.pop()
            for ln in pre:
                self.out(ind + 1, ln, s.cond.pos)
            self.out(ind + 1, f"if {c}: break", s.cond.pos)
        elif isinstance(s, A.Exit):
            self.out(ind, "break", pos)
        elif isinstance(s, A.Continue):
            for ln in self.ctx.loops[-1].cont:
                self.out(ind, ln, pos)
            self.out(ind, "continue", pos)
        elif isinstance(s, A.Return):
            if self.ctx.pou.kind == "FUNCTION":
                self.out(ind, self._fn_return_stmt(self.ctx.pou), pos)
            else:
                self.out(ind, "return", pos)
        else:
            raise NotImplementedError(type(s).__name__)

    def if_stmt(
        self,
        branches: list[tuple[A.Expr, list[A.Stmt]]],
        else_body: list[A.Stmt] | None,
        ind: int,
        first: bool,
    ) -> None:
        for i, (cond, body) in enumerate(branches):
            c = self.cond(cond)
            if self.pre and i > 0:
                # the condition needs statements first: nest the rest in 'else'
                pre = self.pre
                self.pre = []
                self.out(ind, "else:", cond.pos)
                for ln in pre:
                    self.out(ind + 1, ln, cond.pos)
                self.out(ind + 1, f"if {c}:", cond.pos)
                self.block(body, ind + 2)
                rest = branches[i + 1 :]
                if rest:
                    self.if_stmt(rest, else_body, ind + 1, first=False)
                elif else_body:
                    self.out(ind + 1, "else:")
                    self.block(else_body, ind + 2)
                return
            self.flush_pre(ind, cond.pos)
            kw = "if" if i == 0 else "elif"
            if not first and i == 0:
                kw = "if"
            self.out(ind, f"{kw} {c}:", cond.pos)
            self.block(body, ind + 1)
        if else_body:
            self.out(ind, "else:")
            self.block(else_body, ind + 1)

    def case_stmt(self, s: A.Case, ind: int) -> None:
        sel = self.expr(s.selector)
        self.flush_pre(ind, s.pos)
        if not _simple(sel):
            t = self.ctx.new_tmp()
            self.out(ind, f"{t} = {sel}", s.pos)
            sel = t
        first_sel = sel
        n_labels = sum(len(labels) for labels, _ in s.elements)
        if n_labels > 1 and "." in sel.replace("\x00", ""):
            # a member (list[i].state): read once, in the first test, not in every branch
            t = self.ctx.new_tmp()
            first_sel, sel = f"({t} := {sel})", t
        first = True
        for labels, body in s.elements:
            conds = []
            for lab in labels:
                lo = lab.lo.const
                cur, first_sel = first_sel, sel
                if lab.hi is None:
                    conds.append(f"{cur} == {_lit(lo)}")
                else:
                    conds.append(f"{_lit(lo)} <= {cur} <= {_lit(lab.hi.const)}")
            self.out(ind, f"{'if' if first else 'elif'} {' or '.join(conds)}:", labels[0].pos)
            self.block(body, ind + 1)
            first = False
        if s.else_body:
            if first:
                self.block(s.else_body, ind)
            else:
                self.out(ind, "else:")
                self.block(s.else_body, ind + 1)

    def for_stmt(self, s: A.For, ind: int) -> None:
        ctx = self.ctx
        v: VarInfo = s.var.sym
        vt = v.type
        start = self.coerced(s.start, vt)
        end = self.coerced(s.end, vt)
        step_c = getattr(s.step, "const", NOCONST) if s.step is not None else 1
        step = self.coerced(s.step, vt) if s.step is not None else "1"
        self.flush_pre(ind, s.pos)
        target = self.lvalue_name(s.var)
        assigned = _assigns_var(s.body, v)
        is_local = target.startswith(("x_", "\x00"))
        if isinstance(step_c, int) and step_c != 0 and not assigned:
            # range() over the bounds evaluated once (IEC 61131-3 2nd ed. 3.3.2.4: the
            # control variable, initial and final values shall not be changed by the body)
            bound = f"{end} + 1" if step_c > 0 else f"{end} - 1"
            r = ctx.new_tmp("_r")
            self.out(ind, f"{r} = range({start}, {bound}, {step})", s.pos)
            loopvar = target if is_local else ctx.new_tmp("_i")
            mark = len(self.lines)
            self.out(ind, f"for {loopvar} in {r}:", s.pos)
            if not is_local:
                self.out(ind + 1, f"{target} = {loopvar}", s.pos)
            lo_c, hi_c = getattr(s.start, "const", NOCONST), getattr(s.end, "const", NOCONST)
            saved = ctx.ranges.get(v)
            if isinstance(lo_c, int) and isinstance(hi_c, int):
                ctx.ranges[v] = (min(lo_c, hi_c), max(lo_c, hi_c))
            ctx.loops.append(_Loop([]))
            direct = self._direct_iteration(s, v, step_c)
            if direct is not None:
                # FOR i := lo TO hi over every element of one array, i only used as its index:
                # iterate the (live) list itself. i is set after the loop, or from the element
                # when the body raises (a fault reports the variables as the loop left them).
                base, lo = direct
                el = ctx.new_tmp("_el")
                arr = self.var_ref(base)
                key = (id(base), (("I", id(v)),))  # the key _path_info gives base[v]
                ctx.elem_cache[key] = el
                del self.lines[mark:], self.line_map[mark:]  # the 'for ... in range': replaced
                self.out(ind, f"{el} = None", s.pos)
                self.out(ind, "try:", s.pos)
                self.out(ind + 1, f"for {el} in {arr}:", s.pos)
                self.block(s.body, ind + 2)
                ctx.elem_cache.pop(key, None)
                ctx.loops.pop()
                if saved is None:
                    ctx.ranges.pop(v, None)
                else:
                    ctx.ranges[v] = saved
                self.out(ind + 1, "else:")
                self.out(ind + 2, f"{target} = {wrap_code(f'{start} + len({r}) * {step}', vt)}")
                self.out(ind, "except BaseException:")
                self.out(ind + 1, f"if {el} is not None: {target} = {arr}.index({el}) + {lo}")
                self.out(ind + 1, "raise")
                return
            guard = None if v in ctx.ranges else self._index_guard(s.body, v, r)
            if guard is not None:
                # bounds known only at run time: when the range and the loop-invariant index
                # variables lie inside the bounds of every array they index (checked once),
                # run a copy of the body without those index checks; otherwise the checked one
                cond, known = guard
                del self.lines[mark:], self.line_map[mark:]  # the 'for': emitted per branch
                self.out(ind, f"if {cond}:", s.pos)
                before = {w: ctx.ranges.get(w) for w in known}
                ctx.ranges.update(known)
                inv = tuple(w for w in known if w is not v)
                self._range_loop(s, v, r, target, loopvar, is_local, start, step, ind + 1, inv)
                for w, old in before.items():
                    if old is None:
                        ctx.ranges.pop(w, None)
                    else:
                        ctx.ranges[w] = old
                self.out(ind, "else:", s.pos)
                ctx.loops.pop()
                ctx.loops.append(_Loop([]))
                self._range_loop(s, v, r, target, loopvar, is_local, start, step, ind + 1)
                ctx.loops.pop()
                if saved is None:
                    ctx.ranges.pop(v, None)
                else:
                    ctx.ranges[v] = saved
                return
            cached = self._cache_elements(s.body, v, ind + 1)
            self.block(s.body, ind + 1)
            for key in cached:
                ctx.elem_cache.pop(key, None)
            ctx.loops.pop()
            if saved is None:
                ctx.ranges.pop(v, None)
            else:
                ctx.ranges[v] = saved
            # after normal termination the variable holds the first value past the end
            self.out(ind, "else:")
            self.out(ind + 1, f"{target} = {wrap_code(f'{start} + len({r}) * {step}', vt)}")
            return
        # general form: the body may change the variable, the step's sign may be unknown
        e_t, st_t = ctx.new_tmp("_e"), ctx.new_tmp("_s")
        self.out(ind, f"{target} = {start}", s.pos)
        self.out(ind, f"{e_t} = {end}", s.pos)
        self.out(ind, f"{st_t} = {step}", s.pos)
        self.out(ind, f"if {st_t} == 0: raise PlcFault('FOR step is 0')", s.pos)
        self.out(ind, f"while ({target} <= {e_t}) if {st_t} > 0 else ({target} >= {e_t}):", s.pos)
        inc = f"{target} = {wrap_code(f'{target} + {st_t}', vt)}"
        ctx.loops.append(_Loop([inc]))
        self.block(s.body, ind + 1)
        ctx.loops.pop()
        self.out(ind + 1, inc, s.pos)

    def _range_loop(
        self,
        s: A.For,
        v: VarInfo,
        r: str,
        target: str,
        loopvar: str,
        is_local: bool,
        start: str,
        step: str,
        ind: int,
        invariants: tuple[VarInfo, ...] = (),
    ) -> None:
        """``for`` over range ``r`` with the body, then the control variable's final value;
        elements indexed by the loop-invariant ``invariants`` (known in range) bound before it."""
        ctx = self.ctx
        hoisted = self._cache_elements(s.body, v, ind, invariant=True) if invariants else []
        self.out(ind, f"for {loopvar} in {r}:", s.pos)
        if not is_local:
            self.out(ind + 1, f"{target} = {loopvar}", s.pos)
        cached = self._cache_elements(s.body, v, ind + 1)
        self.block(s.body, ind + 1)
        for key in cached + hoisted:
            ctx.elem_cache.pop(key, None)
        self.out(ind, "else:")
        self.out(ind + 1, f"{target} = {wrap_code(f'{start} + len({r}) * {step}', v.type)}")

    def _index_guard(
        self, body: list[A.Stmt], v: VarInfo, r: str
    ) -> tuple[str, dict[VarInfo, tuple[int, int]]] | None:
        """The run-time condition under which every array index in ``body`` that is the loop
        variable ``v``, or a plain local variable the body never writes, is inside its array's
        bounds, and the ranges that then hold; None when ``v`` indexes no array.

        Only variables of this POU count (not globals, not VAR_IN_OUT: another name could change
        them while the loop runs)."""
        ctx = self.ctx
        bounds: dict[VarInfo, tuple[int, int]] = {}
        for e in _walk_exprs(body):
            if not isinstance(e, A.Index) or not isinstance(e.base.ty, T.ArrayType):
                continue
            for ix, (lo, hi) in zip(e.indices, e.base.ty.dims, strict=True):
                if not isinstance(ix, A.Name) or not isinstance(ix.sym, VarInfo):
                    continue
                w = ix.sym
                if w is not v:
                    if w in ctx.ranges or w.owner is None or w.global_ref is not None:
                        continue
                    if w.kind == "VAR_IN_OUT" or not isinstance(T.base_of(w.type), T.ElemType):
                        continue
                    if T.base_of(w.type).kind != "int" or _assigns_var(body, w):
                        continue
                old = bounds.get(w, (lo, hi))
                bounds[w] = (max(old[0], lo), min(old[1], hi))
        if v not in bounds or any(lo > hi for lo, hi in bounds.values()):
            return None
        lo, hi = bounds[v]
        conds = [f"(not {r} or ({lo} <= {r}[0] <= {hi} and {lo} <= {r}[-1] <= {hi}))"]
        for w, (wlo, whi) in bounds.items():
            if w is not v:
                conds.append(f"{wlo} <= {self.var_ref(w)} <= {whi}")
        return " and ".join(conds), bounds

    def cond(self, e: A.Expr) -> str:
        return self.expr(e)

    def _direct_iteration(self, s: A.For, v: VarInfo, step_c: Any) -> tuple[VarInfo, int] | None:
        """(array, lower bound) when the FOR visits every element of one 1-D array of
        structs/FBs in order (step 1, constant bounds equal to the array's), the body uses the
        loop variable only as that array's index, never replaces an element, has no EXIT or
        RETURN, and the variable is a plain instance or local variable."""
        lo_c, hi_c = getattr(s.start, "const", NOCONST), getattr(s.end, "const", NOCONST)
        if step_c != 1 or not isinstance(lo_c, int) or not isinstance(hi_c, int):
            return None
        if v.global_ref is not None or v.owner is None or v.kind == "VAR_IN_OUT":
            return None  # another name may see the variable change during the loop
        if _has_exit_or_return(s.body):
            return None
        bases: dict[int, tuple[VarInfo, int]] = {}
        uses = indexed = 0
        for e in _walk_exprs(s.body):
            if isinstance(e, A.Name) and e.sym is v:
                uses += 1
            if not (isinstance(e, A.Index) and len(e.indices) == 1 and isinstance(e.base, A.Name)):
                continue
            ix = e.indices[0]
            if not (isinstance(ix, A.Name) and ix.sym is v):
                continue
            base, at = e.base.sym, e.base.ty
            if not isinstance(base, VarInfo) or base.owner is None or base.global_ref is not None:
                return None
            if not isinstance(at, T.ArrayType) or len(at.dims) != 1:
                return None
            if not isinstance(at.element, (T.StructType, T.FBType)):
                return None
            if at.dims[0] != (lo_c, hi_c):
                return None
            bases[id(base)] = (base, lo_c)
            indexed += 1
        if len(bases) != 1 or uses != indexed:
            return None
        base, lo = next(iter(bases.values()))
        if _replaces(s.body, base):
            return None
        return base, lo

    def _cache_elements(
        self, body: list[A.Stmt], v: VarInfo, ind: int, invariant: bool = False
    ) -> list[Any]:
        """Bind aggregate objects the loop body reaches through in-range indexes to locals.

        With ``invariant`` False: paths that index with the loop variable ``v`` (``arr[i]``,
        ``Lists[b].Slot[i]``), bound once per iteration (emitted at ``ind``, the body's level)
        when used twice or more. With ``invariant`` True: paths without ``v`` whose indexes are
        variables the body never writes (``Lists[ListIndex]``, ``Lists[ListIndex].Slot``), bound
        once before the loop (``ind`` the loop's level). Every index on the path must be provably
        in range (``ctx.ranges``), the value a struct, array or FB instance (an object: its
        fields may change, it stays the same object), and the body must not write the path, a
        prefix of it or one of its siblings (no assignment, output or VAR_IN_OUT argument at that
        depth or above on the same root, nor on another VAR_IN_OUT root that could alias it)."""
        ctx = self.ctx
        if not invariant and v not in ctx.ranges:
            return []
        writes = _write_depths(body)
        found: dict[Any, tuple[int, A.Expr]] = {}
        counts: dict[Any, int] = {}
        for e in _walk_exprs(body):
            if not isinstance(e, (A.Index, A.Member)) or not _is_aggregate(e.ty):
                continue
            info = _path_info(e)
            if info is None:
                continue
            key, root, depth, index_vars = info
            if root.owner is None or root.global_ref is not None:
                continue
            if (v in index_vars) == invariant:
                continue
            if not all(self._index_in_range(node) for node in _path_indexes(e)):
                continue
            if invariant and any(_assigns_var(body, w) for w in index_vars):
                continue
            if _written_at_or_above(writes, root, depth):
                continue
            counts[key] = counts.get(key, 0) + 1
            found[key] = (depth, e)
        keys = []
        for key, (_depth, e) in sorted(found.items(), key=lambda kv: kv[1][0]):
            if key in ctx.elem_cache or (not invariant and counts[key] < 2):
                continue
            code = self.expr(e)  # through the shorter paths already bound
            name = ctx.new_tmp("_el")
            self.out(ind, f"{name} = {code}")
            ctx.elem_cache[key] = name
            keys.append(key)
        return keys

    def _index_in_range(self, e: A.Index) -> bool:
        at = e.base.ty
        if not isinstance(at, T.ArrayType) or len(at.dims) != 1 or len(e.indices) != 1:
            return False
        r = self._range_of(e.indices[0])
        lo, hi = at.dims[0]
        return r is not None and lo <= r[0] and r[1] <= hi

    # -------------------------------------------------------------- assignment
    def coerced(self, e: A.Expr, t: T.Type) -> str:
        """Code for e converted implicitly to t (with range checks for subranges)."""
        c = getattr(e, "const", NOCONST)
        if (
            c is not NOCONST
            and T.is_elementary(t)
            and not isinstance(t, T.EnumType)
            or (c is not NOCONST and isinstance(t, T.EnumType))
        ):
            code = self.const_code(c, e.ty, t)
            return code
        code = self.expr(e)
        src = e.ty
        code = implicit_code(code, src, t)
        if isinstance(t, T.SubrangeType):
            sr = self._range_of(e)
            if sr is None or sr[0] < t.lo or sr[1] > t.hi:
                code = f"_chk({code}, {t.lo}, {t.hi})"
        if isinstance(t, T.StringType) and isinstance(src, T.StringType) and src.length > t.length:
            code = f"({code})[:{t.length}]"
        return code

    def assign(self, target: A.Expr, value: A.Expr, ind: int, pos: A.Pos) -> None:
        tt = target.ty
        if self._increment(target, value, ind, pos):
            return
        vcode = self.coerced(value, tt)
        if _is_aggregate(tt) and not (isinstance(value, A.Call)):
            vcode = self.copy_code(tt, vcode)
        if isinstance(target, A.BitAccess):
            base = self.expr(target.base)
            self.flush_pre(ind, pos)
            m = 1 << target.bit
            bt = target.base.ty
            new = wrap_code(f"(({base}) | {m}) if ({vcode}) else (({base}) & {~m})", bt)
            self.store(target.base, new, ind, pos)
            return
        self.store(target, vcode, ind, pos)

    def _increment(self, target: A.Expr, value: A.Expr, ind: int, pos: A.Pos) -> bool:
        """``x := x + c`` on an integer local: an in-place add and a one-sided range test."""
        if not (
            isinstance(target, A.Name)
            and isinstance(target.sym, VarInfo)
            and isinstance(value, A.BinOp)
            and value.op in ("+", "-")
            and isinstance(value.left, A.Name)
            and value.left.sym is target.sym
            and getattr(value, "const", NOCONST) is NOCONST
        ):
            return False
        t = T.base_of(target.ty)
        c = getattr(value.right, "const", NOCONST)
        if not (
            isinstance(t, T.ElemType)
            and t.kind in ("int", "bit")
            and not isinstance(target.ty, T.SubrangeType)
            and isinstance(c, int)
            and not isinstance(c, bool)
            and T.base_of(value.ty) is t
        ):
            return False
        ce = c if value.op == "+" else -c
        m = 1 << t.bits
        if not 0 < abs(ce) < m:
            return False
        lv = self.lvalue(target)
        self.out(ind, f"{lv} += {ce}" if ce > 0 else f"{lv} -= {-ce}", pos)
        if getattr(value, "nowrap", False):
            return True  # proven in range (see _mark_bounded_increments)
        if ce > 0:
            self.out(ind, f"if {lv} > {t.hi}: {lv} -= {m}", pos)
        else:
            self.out(ind, f"if {lv} < {t.lo}: {lv} += {m}", pos)
        return True

    def store(self, target: A.Expr, vcode: str, ind: int, pos: A.Pos) -> None:
        lv = self.lvalue(target)
        self.flush_pre(ind, pos)
        self.out(ind, f"{lv} = {vcode}", pos)

    def lvalue_name(self, e: A.Name) -> str:
        if isinstance(e.sym, VarInfo):
            return self.var_ref(e.sym, write=True, force_local=True)
        return self.lvalue(e)

    def lvalue(self, e: A.Expr) -> str:
        if isinstance(e, A.Name):
            v = e.sym
            assert isinstance(v, VarInfo)
            return self.var_ref(v, write=True)
        if isinstance(e, A.Member):
            return f"{self.expr(e.base)}.{self._member_attr(e)}"
        if isinstance(e, A.Index):
            return self.index_code(e)
        raise NotImplementedError(type(e).__name__)

    # -------------------------------------------------------------- calls
    def fb_call(self, s: A.CallStmt, ind: int) -> None:
        inst = self.expr(s.target)
        self.flush_pre(ind, s.pos)
        if not _simple(inst):
            t = self.ctx.new_tmp("_f")
            self.out(ind, f"{t} = {inst}", s.pos)
            inst = t
        post: list[str] = []
        for p, a in s.bound:
            if p.kind == "VAR_OUTPUT":
                continue
            if p.kind == "VAR_IN_OUT":
                src = self.expr(a.value)
                self.flush_pre(ind, s.pos)
                self.out(ind, f"{inst}.{p.attr} = {src}", s.pos)
                if not _is_aggregate(p.type):
                    post.append(f"{self.lvalue(a.value)} = {inst}.{p.attr}")
                continue
            code = self.coerced(a.value, p.type)
            self.flush_pre(ind, s.pos)
            self.out(ind, f"{inst}.{p.attr} = {code}", s.pos)
        self.out(ind, f"{inst}.body()", s.pos)
        for ln in post:
            self.out(ind, ln, s.pos)
        for p, a in s.bound:
            if p.kind == "VAR_OUTPUT":
                self._store_output(a.value, f"{inst}.{p.attr}", p.type, ind, s.pos)

    def _store_output(self, target: A.Expr, code: str, src: T.Type, ind: int, pos: A.Pos) -> None:
        tt = target.ty
        c = implicit_code(code, src, tt)
        if _is_aggregate(tt):
            c = self.copy_code(tt, c)
        if isinstance(target, A.BitAccess):
            base = self.expr(target.base)
            m = 1 << target.bit
            new = wrap_code(f"(({base}) | {m}) if ({c}) else (({base}) & {~m})", target.base.ty)
            self.store(target.base, new, ind, pos)
            return
        self.store(target, c, ind, pos)

    def _inline_form(self, pou: PouInfo) -> tuple[Any, ...] | None:
        """("expr", E) or ("if", C, E1, E2) when FUNCTION ``pou`` is one assignment of its result
        (``F := E;``) or an IF/ELSE assigning it in each branch, over VAR_INPUTs only: no other
        variable, no outputs, no VAR_IN_OUT, no call of a user POU or a native, elementary result;
        None otherwise. Cached per POU."""
        cache = self.__dict__.setdefault("_inline_cache", {})
        if id(pou) in cache:
            return cache[id(pou)]
        form = None
        ast = pou.ast
        rv = pou.vars.get(pou.key)
        simple_vars = all(v is rv or v.kind == "VAR_INPUT" for v in pou.vars.values())
        if (
            pou.kind == "FUNCTION"
            and ast is not None
            and rv is not None
            and simple_vars
            and pou.return_type is not None
            and T.is_elementary(pou.return_type)
        ):

            def assigns_result(stmts: list[A.Stmt]) -> A.Expr | None:
                if len(stmts) == 1 and isinstance(stmts[0], A.Assign):
                    tg = stmts[0].target
                    if isinstance(tg, A.Name) and tg.sym is rv:
                        return stmts[0].value
                return None

            body = ast.body
            if (e1 := assigns_result(body)) is not None:
                form = ("expr", e1)
            elif (
                len(body) == 1
                and isinstance(body[0], A.If)
                and len(body[0].branches) == 1
                and body[0].else_body is not None
            ):
                c, b1 = body[0].branches[0]
                e1, e2 = assigns_result(b1), assigns_result(body[0].else_body)
                if e1 is not None and e2 is not None:
                    form = ("if", c, e1, e2)
            if form is not None and not all(_cannot_fault(x) for x in _walk_exprs(list(form[1:]))):
                form = None  # a fault keeps its place: the function's own line
        cache[id(pou)] = form
        return form

    def _inline_call(self, pou: PouInfo, form: tuple[Any, ...], args: list[str]) -> str | None:
        """The call as an expression: the arguments bound to temporaries in order (simple ones
        used as they are), then the function's expression over them. None when the expression
        could fault (division, range checks) or needs statements before it."""
        caller, pre = self.ctx, self.pre
        cctx = _Ctx(pou)
        cctx.tmp = caller.tmp
        self.ctx, self.pre = cctx, []
        try:
            rt = pou.return_type
            if form[0] == "expr":
                body = self.coerced(form[1], rt)
            else:
                body = f"({self.coerced(form[2], rt)} if {self.cond(form[1])} else {self.coerced(form[3], rt)})"
            needs_pre = bool(self.pre)
        finally:
            caller.tmp = cctx.tmp
            self.ctx, self.pre = caller, pre
        if needs_pre or any(s in body for s in ("_oob", "_chk", "Fault")):
            return None
        binds = []
        for v, code in zip(pou.inputs, args, strict=True):
            if _simple(code):
                sub = code
            else:
                sub = caller.new_tmp("_a")
                binds.append(f"({sub} := {code})")
            body = re.sub(rf"\bx_{re.escape(v.name)}\b", lambda _m, s=sub: s, body)
        if not binds:
            return f"({body})"
        return f"({', '.join(binds)}, {body})[-1]"

    def user_call(self, e: A.Call) -> str:
        pou: PouInfo = e.sym
        bound = {p.key: a for p, a in e.bound}
        args = []
        post: list[tuple[A.Expr, int, T.Type]] = []
        rets = self._fn_returns(pou)
        for p in pou.inputs:
            a = bound.get(p.key)
            if a is None:
                args.append(self.init_code(p.type, p.init))
            elif p.kind == "VAR_IN_OUT":
                args.append(self.expr(a.value))
            else:
                args.append(self.coerced(a.value, p.type))
        if not rets:
            form = self._inline_form(pou)
            if form is not None:
                inline = self._inline_call(pou, form, args)
                if inline is not None:
                    return inline
        call = f"{self.pou_class(pou)}({', '.join(args)})"
        if not rets:
            return call
        for i, rv in enumerate(rets, start=1):
            a = bound.get(rv.key)
            if a is not None:
                post.append((a.value, i, rv.type))
        t = self.ctx.new_tmp("_c")
        self.pre.append(f"{t} = {call}")
        for target, i, rt in post:
            tt = target.ty
            c = implicit_code(f"{t}[{i}]", rt, tt)
            lv = self.lvalue(target)
            self.pre.append(f"{lv} = {c}")
        return f"{t}[0]"

    def std_call(self, e: A.Call) -> str:
        spec: StdFunc = e.sym
        args = []
        for x, at in zip(e.ordered, e.argtypes, strict=True):
            if at is None:
                args.append(self.expr(x))
            else:
                args.append(self.coerced(x, at))
        argtypes = [
            at if at is not None else x.ty for x, at in zip(e.ordered, e.argtypes, strict=True)
        ]
        return spec.emit(args, argtypes, e.ty)

    def native_call(self, e: A.Call) -> str:
        nat: NativeSym = e.sym
        args = [self.coerced(x, pt) for x, (_, pt) in zip(e.ordered, nat.params, strict=True)]
        return f"n_{_pyident(nat.native.name)}({', '.join(args)})"

    # -------------------------------------------------------------- expressions
    def var_ref(self, v: VarInfo, write: bool = False, force_local: bool = False) -> str:
        if v.global_ref is not None:
            v = v.global_ref
        if v.owner is None:
            return f"G.{v.attr}"
        ctx = self.ctx
        assert ctx is not None
        if v.owner is ctx.pou and ctx.pou.kind != "FUNCTION" and v.kind != "VAR_TEMP":
            # an instance variable: a placeholder, resolved after the body is compiled to a
            # local (loaded at entry, written back at exit) or to self.v_x (rarely used ones)
            ctx.used.add(v)
            ctx.uses[v] = ctx.uses.get(v, 0) + 1
            if write:
                ctx.assigned.add(v)
            if ctx.loops or force_local:
                ctx.hot.add(v)
            idx = ctx.index.get(v)
            if idx is None:
                idx = ctx.index[v] = len(ctx.order)
                ctx.order.append(v)
            return f"\x00{idx}\x00"
        return f"x_{v.name}"

    def _member_attr(self, e: A.Member) -> str:
        sym = e.sym
        if isinstance(sym, VarInfo):
            return sym.attr
        return "v_" + sym.name

    def _range_of(self, e: A.Expr) -> tuple[int, int] | None:
        c = getattr(e, "const", NOCONST)
        if isinstance(c, int) and not isinstance(c, bool):
            return (c, c)
        if isinstance(e, A.Name) and isinstance(e.sym, VarInfo):
            r = self.ctx.ranges.get(e.sym) if self.ctx else None
            if r is not None:
                return r
            t = e.sym.type
            if isinstance(t, T.SubrangeType):
                return (t.lo, t.hi)
            if isinstance(t, T.ElemType) and t.kind in ("int", "bit") and t.bits <= 16:
                return (t.lo, t.hi)
        if isinstance(e, A.BinOp) and e.op in ("+", "-"):
            a, b = self._range_of(e.left), self._range_of(e.right)
            if a is not None and b is not None:
                lo, hi = (a[0] + b[0], a[1] + b[1]) if e.op == "+" else (a[0] - b[1], a[1] - b[0])
                t = T.base_of(e.ty)
                if isinstance(t, T.ElemType) and t.lo <= lo and hi <= t.hi:
                    return (lo, hi)
        return None

    def index_code(self, e: A.Index) -> str:
        if self.ctx is not None and self.ctx.elem_cache:
            info = _path_info(e)
            if info is not None:
                hit = self.ctx.elem_cache.get(info[0])
                if hit is not None:
                    return hit
        base = self.expr(e.base)
        at = e.base.ty
        assert isinstance(at, T.ArrayType)
        parts = []
        for ix, (lo, hi) in zip(e.indices, at.dims, strict=True):
            r = self._range_of(ix)
            code = self.expr(ix)
            off = f" - {lo}" if lo > 0 else (f" + {-lo}" if lo < 0 else "")
            if r is not None and lo <= r[0] and r[1] <= hi:
                c = getattr(ix, "const", NOCONST)
                if isinstance(c, int):
                    parts.append(f"[{c - lo}]")
                else:
                    parts.append(f"[{code}{off}]" if off else f"[{code}]")
                continue
            if _simple(code):
                k = code
                parts.append(f"[({k}{off}) if {lo} <= {k} <= {hi} else _oob({k}, {lo}, {hi})]")
            else:
                k = self.ctx.new_tmp("_k")
                parts.append(
                    f"[({k}{off}) if {lo} <= ({k} := {code}) <= {hi} else _oob({k}, {lo}, {hi})]"
                )
        return base + "".join(parts)

    def expr(self, e: A.Expr) -> str:
        c = getattr(e, "const", NOCONST)
        if (
            c is not NOCONST
            and not isinstance(e, A.Call)
            or (c is not NOCONST and isinstance(e, A.Call) and e.name.upper() != "__NOW")
        ):
            t = e.ty
            if isinstance(c, (bool, int, float, str)):
                if t in (T.ANY_INT_LIT, T.ANY_REAL_LIT):
                    return _lit(c)
                return self.const_code(c, t, t)
        code, dirty = self.expr_ring(e)
        if dirty:
            return self.fast_wrap(e, code, e.ty)
        return code

    def fast_wrap(self, e: A.Expr, code: str, t: T.Type) -> str:
        """Wrap an integer result into its type with a range test (cheaper than masking when,
        as almost always, the value is already in range)."""
        b = T.base_of(t)
        if self.ctx is None or not isinstance(b, T.ElemType):
            return wrap_code(code, t)
        lo, hi, m = b.lo, b.hi, 1 << b.bits
        v = self.ctx.new_tmp("_w")
        if isinstance(e, A.BinOp) and e.op in ("+", "-"):
            c = getattr(e.right, "const", NOCONST)
            left_clean = not (isinstance(e.left, (A.BinOp, A.UnOp)) and T.base_of(e.left.ty) is b)
            if isinstance(c, int) and not isinstance(c, bool) and left_clean:
                ce = c if e.op == "+" else -c
                if 0 < ce < m:
                    return f"({v} if ({v} := {code}) <= {hi} else {v} - {m})"
                if -m < ce < 0:
                    return f"({v} if ({v} := {code}) >= {lo} else {v} + {m})"
        return f"({v} if {lo} <= ({v} := {code}) <= {hi} else _wrap({v}, {b.bits}, {b.signed}))"

    def expr_ring(self, e: A.Expr) -> tuple[str, bool]:
        """(code, needs_wrap): + - * on integers leave the wrap to the consumer."""
        if (
            isinstance(e, A.BinOp)
            and e.op in ("+", "-", "*")
            and getattr(e, "const", NOCONST) is NOCONST
        ):
            ot = e.optype
            if (
                ot is not None
                and T.base_of(ot).kind in ("int", "bit")
                and isinstance(T.base_of(ot), T.ElemType)
            ):
                lt = self._ring_operand(e.left, ot)
                rt = self._ring_operand(e.right, ot)
                return f"({lt} {e.op} {rt})", True
        if isinstance(e, A.UnOp) and e.op == "-" and getattr(e, "const", NOCONST) is NOCONST:
            t = T.base_of(e.ty)
            if t.kind == "int" and isinstance(t, T.ElemType):
                return f"(-{self._ring_operand(e.operand, t)})", True
        return self._expr(e), False

    def _ring_operand(self, e: A.Expr, ot: T.Type) -> str:
        c = getattr(e, "const", NOCONST)
        if c is not NOCONST:
            return _lit(c)
        if isinstance(e, (A.BinOp, A.UnOp)) and T.base_of(e.ty) is T.base_of(ot):
            code, _ = self.expr_ring(e)
            return code
        return self.expr(e)

    def _expr(self, e: A.Expr) -> str:
        if isinstance(e, A.Name):
            sym = e.sym
            if isinstance(sym, EnumValue):
                return str(sym.value)
            return self.var_ref(sym)
        if isinstance(e, A.Literal):
            return _lit(e.const, e.ty)
        if isinstance(e, A.Member):
            if isinstance(e.sym, EnumValue):
                return str(e.sym.value)
            if self.ctx is not None and self.ctx.elem_cache:
                info = _path_info(e)
                if info is not None and info[0] in self.ctx.elem_cache:
                    return self.ctx.elem_cache[info[0]]
            return f"{self.expr(e.base)}.{self._member_attr(e)}"
        if isinstance(e, A.Index):
            return self.index_code(e)
        if isinstance(e, A.BitAccess):
            return f"((({self.expr(e.base)}) >> {e.bit}) & 1 == 1)"
        if isinstance(e, A.UnOp):
            t = T.base_of(e.ty)
            x = self.expr(e.operand)
            if e.op == "NOT":
                if t is T.BOOL:
                    return f"(not {x})"
                return f"(({x}) ^ {(1 << t.bits) - 1})"
            if e.op == "-":
                if t.kind == "real":
                    return f"(-{x})"
                return f"(-{x})"
            return x
        if isinstance(e, A.BinOp):
            return self.binop(e)
        if isinstance(e, A.Call):
            sym = e.sym
            if isinstance(sym, PouInfo):
                return self.user_call(e)
            if isinstance(sym, NativeSym):
                return self.native_call(e)
            return self.std_call(e)
        raise NotImplementedError(type(e).__name__)

    def _operand(self, e: A.Expr, t: T.Type | None) -> str:
        if t is None:
            return self.expr(e)
        return self.coerced(e, t)

    def binop(self, e: A.BinOp) -> str:
        op = e.op
        ot = e.optype
        rt = T.base_of(e.ty)
        if op in ("AND", "OR", "XOR"):
            a, b = self._operand(e.left, ot), self._operand(e.right, ot)
            if rt is T.BOOL:
                if op == "XOR":
                    return f"({a} != {b})"
                return f"({a} {'and' if op == 'AND' else 'or'} {b})"
            pyop = {"AND": "&", "OR": "|", "XOR": "^"}[op]
            return f"({a} {pyop} {b})"
        if op in ("=", "<>", "<", ">", "<=", ">="):
            a, b = self._operand(e.left, ot), self._operand(e.right, ot)
            pyop = {"=": "==", "<>": "!="}.get(op, op)
            return f"({a} {pyop} {b})"
        # arithmetic
        lb, rb = T.base_of(e.left.ty), T.base_of(e.right.ty)
        if rt.kind in ("time", "ltime", "dt", "tod", "date") or lb.kind in (
            "time",
            "ltime",
            "dt",
            "tod",
            "date",
        ):
            a, b = self.expr(e.left), self.expr(e.right)
            if ot is not None:
                a, b = self._operand(e.left, ot), self._operand(e.right, ot)
            if op == "+":
                return f"({a} + {b})"
            if op == "-":
                return f"({a} - {b})"
            if op == "*":
                if (
                    lb.kind == "real"
                    or rb.kind == "real"
                    or lb is T.ANY_REAL_LIT
                    or rb is T.ANY_REAL_LIT
                ):
                    return f"int({a} * {b})"
                return f"({a} * {b})"
            if op == "/":
                return f"_tdiv({a}, {b})"
        a, b = self._operand(e.left, ot), self._operand(e.right, ot)
        if rt.kind == "real" or rt is T.ANY_REAL_LIT:
            single = rt is T.REAL
            if op == "/":
                code = f"_rdiv({a}, {b})"
            elif op == "**":
                if ot is None:
                    a = self.coerced(e.left, rt)
                    b = self.expr(e.right)
                code = f"_expt({a}, {b})"
            else:
                code = f"({a} {op} {b})"
            return f"_f32({code})" if single else code
        if op == "/":
            code = f"_idiv({a}, {b})"
            return wrap_code(code, rt) if getattr(rt, "signed", False) else code
        if op == "MOD":
            return f"_imod({a}, {b})"
        if op == "**":
            return wrap_code(f"_iexpt({a}, {b})", rt)
        code = f"({a} {op} {b})"
        return wrap_code(code, rt)

    # -------------------------------------------------------------- located variables
    def _latch_publish(self) -> None:
        locs: list[tuple[str, VarInfo]] = []
        binds: list[str] = []
        for g in self.p.globals.values():
            if g.location is not None:
                locs.append((f"G.{g.attr}", g))
        for inst in self.p.instances:
            here = [v for v in inst.pou.vars.values() if v.location is not None]
            if here:
                o = f"_o{len(binds)}"
                binds.append(f"{o} = I[{inst.name.upper()!r}]")
                locs.extend((f"{o}.{v.attr}", v) for v in here)
        self._cur = ("CONFIGURATION", "image", "", 0)
        # _make_io binds the instances once (a restart builds new ones and calls it again) and
        # keeps, per converted located array, the image words and the variable's values of the
        # last exchange: an array whose image and variable did not change is not converted again.
        shadows = [f"_sh{k}" for k, (_, v) in enumerate(locs) if _needs_shadow(v)]
        self.out(0, "def _make_io(di, co, ir, hr, G, I):")
        for b in binds:
            self.out(1, b)
        for sh in shadows:
            self.out(1, f"{sh}i = {sh}v = None")
        nl = ", ".join(f"{sh}i, {sh}v" for sh in shadows)
        for fn, gen in (("_latch", _latch_lines), ("_publish", _publish_lines)):
            self.out(1, f"def {fn}():")
            if nl:
                self.out(2, f"nonlocal {nl}")
            n = 0
            for k, (ref, v) in enumerate(locs):
                for ln in gen(ref, v, f"_sh{k}"):
                    self.out(2, ln, v.pos)
                    n += 1
            if not n:
                self.out(2, "pass")
        self.out(1, "def _invalidate():")
        if nl:
            self.out(2, f"nonlocal {nl}")
            for sh in shadows:
                self.out(2, f"{sh}i = {sh}v = None")
        else:
            self.out(2, "pass")
        self.out(1, "return _latch, _publish, _invalidate")


def _elem_read(area: str, et: T.Type, idx: str) -> str:
    """Expression reading one element of type et from the image at index expression idx."""
    b = T.base_of(et)
    if area in ("IX", "QX"):
        src = "di" if area == "IX" else "co"
        return f"bool({src}[{idx}])"
    src = "ir" if area == "IW" else "hr"
    if area in ("IW", "QW", "MW"):
        raw = f"{src}[{idx}]"
        if isinstance(b, T.ElemType) and b.bits == 8:
            raw = f"({raw} & 255)"
            return f"((({raw}) + 128) & 255) - 128" if b.signed else raw
        if isinstance(b, T.ElemType) and b.signed:
            return f"((({raw}) + 32768) & 65535) - 32768"
        return raw
    if area == "MD":
        raw = f"(({src}[{idx}] << 16) | {src}[{idx} + 1])"
        if b is T.REAL:
            return f"_u2f({raw})"
        if isinstance(b, T.ElemType) and b.signed:
            return f"((({raw}) + 2147483648) & 4294967295) - 2147483648"
        return raw
    raw = f"(({src}[{idx}] << 48) | ({src}[{idx} + 1] << 32) | ({src}[{idx} + 2] << 16) | {src}[{idx} + 3])"
    if b is T.LREAL:
        return f"_u2d({raw})"
    if isinstance(b, T.ElemType) and b.signed:
        return f"((({raw}) + 9223372036854775808) & 18446744073709551615) - 9223372036854775808"
    return raw


def _elem_write(area: str, et: T.Type, idx: str, val: str) -> list[str]:
    b = T.base_of(et)
    if area == "QX":
        return [f"co[{idx}] = bool({val})"]
    if area in ("QW", "MW"):
        return [f"hr[{idx}] = {val} & 65535"]
    if area == "MD":
        u = f"_f2u({val})" if b is T.REAL else f"({val} & 4294967295)"
        return [f"_u = {u}", f"hr[{idx}] = _u >> 16", f"hr[{idx} + 1] = _u & 65535"]
    if area == "ML":
        u = f"_d2u({val})" if b is T.LREAL else f"({val} & 18446744073709551615)"
        return [
            f"_u = {u}",
            f"hr[{idx}] = _u >> 48",
            f"hr[{idx} + 1] = (_u >> 32) & 65535",
            f"hr[{idx} + 2] = (_u >> 16) & 65535",
            f"hr[{idx} + 3] = _u & 65535",
        ]
    return []


_BASE = {"IX": 0, "QX": 0, "IW": 0, "QW": 0, "MW": 1024, "MD": 2048, "ML": 4096}
_WORDS = {"IW": 1, "QW": 1, "MW": 1, "MD": 2, "ML": 4}


def _start_index(v: VarInfo) -> int:
    loc = v.location
    if loc.bit is not None:
        return loc.address * 8 + loc.bit
    return _BASE[loc.area] + loc.address * _WORDS[loc.area]


def _conv16(et: T.Type, x: str) -> str:
    """Unsigned register value x -> value of a 16-bit (or 8-bit) located element."""
    b = T.base_of(et)
    if isinstance(b, T.ElemType) and b.bits == 8:
        return f"((({x} & 255) + 128) & 255) - 128" if b.signed else f"({x} & 255)"
    if isinstance(b, T.ElemType) and b.signed:
        return f"(({x} + 32768) & 65535) - 32768"
    return x


def _conv_wide(area: str, et: T.Type, u: str) -> str:
    b = T.base_of(et)
    if area == "MD":
        if b is T.REAL:
            return f"_u2f({u})"
        if isinstance(b, T.ElemType) and b.signed:
            return f"(({u} + 2147483648) & 4294967295) - 2147483648"
        return u
    if b is T.LREAL:
        return f"_u2d({u})"
    if isinstance(b, T.ElemType) and b.signed:
        return f"(({u} + 9223372036854775808) & 18446744073709551615) - 9223372036854775808"
    return u


def _identity16(et: T.Type) -> bool:
    """A 16-bit located element whose register value is the variable's value both ways."""
    b = T.base_of(et)
    return isinstance(b, T.ElemType) and not b.signed and b.bits == 16


def _needs_shadow(v: VarInfo) -> bool:
    """Located arrays keep shadows: the image words and the values of the last exchange."""
    return isinstance(v.type, T.ArrayType)


def _array_span(v: VarInfo) -> tuple[int, int]:
    t = v.type
    start = _start_index(v)
    area = v.location.area
    n = t.count if isinstance(t, T.ArrayType) else 1
    return start, start + n * _WORDS.get(area, 1)


_SRC = {"IX": "di", "QX": "co", "IW": "ir", "QW": "hr", "MW": "hr", "MD": "hr", "ML": "hr"}


def _latch_lines(ref: str, v: VarInfo, sh: str) -> list[str]:
    """Latch of one located variable. An array is converted only when its image words differ
    from those of the last exchange (an input: or the program wrote it, as it is never
    published); otherwise the variable still holds what they decode to."""
    loc = v.location
    t = v.type
    start = _start_index(v)
    if not isinstance(t, T.ArrayType):
        return [f"{ref} = {_elem_read(loc.area, t, str(start))}"]
    et = t.element
    area = loc.area
    src = _SRC[area]
    _, end = _array_span(v)
    same = False
    if area in ("IX", "QX"):
        dec = "map(bool, _s)"
    elif area in ("IW", "QW", "MW"):
        same = _identity16(et)
        dec = "_s" if same else f"[{_conv16(et, '_x')} for _x in _s]"
    elif area == "MD":
        u = "((_h << 16) | _l)"
        dec = f"[{_conv_wide(area, et, u)} for _h, _l in zip(_s[0::2], _s[1::2])]"
    else:
        u = "((_a << 48) | (_b << 32) | (_c << 16) | _d)"
        dec = (
            f"[{_conv_wide(area, et, u)} for _a, _b, _c, _d in "
            "zip(_s[0::4], _s[1::4], _s[2::4], _s[3::4])]"
        )
    cond = f"_s != {sh}i" + (f" or {ref} != {sh}v" if area in ("IX", "IW") else "")
    return [
        f"_s = {src}[{start}:{end}]",
        f"if {cond}:",
        f"    {ref}[:] = {dec}",
        f"    {sh}i = _s" + ("" if not same else f"; {sh}v = _s"),
        *([] if same else [f"    {sh}v = {ref}[:]"]),
    ]


def _publish_lines(ref: str, v: VarInfo, sh: str) -> list[str]:
    """Publish of one located output or memory variable; an array unchanged since the last
    exchange is skipped (the image still holds its words)."""
    loc = v.location
    if loc.area in ("IX", "IW"):
        return []
    t = v.type
    start = _start_index(v)
    if not isinstance(t, T.ArrayType):
        return _elem_write(loc.area, t, str(start), ref)
    et = t.element
    b = T.base_of(et)
    area = loc.area
    _, end = _array_span(v)
    same = False
    if area == "QX":
        enc = [f"co[{start}:{end}] = {ref}"]
    elif area in ("QW", "MW"):
        same = _identity16(et)
        if same:
            enc = [f"hr[{start}:{end}] = {ref}"]
        else:
            enc = [f"hr[{start}:{end}] = [_x & 65535 for _x in {ref}]"]
    elif area == "MD":
        u = (
            "[_f2u(_x) for _x in " + ref + "]"
            if b is T.REAL
            else f"[_x & 4294967295 for _x in {ref}]"
        )
        enc = [
            f"_us = {u}",
            f"hr[{start}:{end}:2] = [_u >> 16 for _u in _us]",
            f"hr[{start + 1}:{end}:2] = [_u & 65535 for _u in _us]",
        ]
    else:
        u = (
            "[_d2u(_x) for _x in " + ref + "]"
            if b is T.LREAL
            else f"[_x & 18446744073709551615 for _x in {ref}]"
        )
        enc = [
            f"_us = {u}",
            f"hr[{start}:{end}:4] = [_u >> 48 for _u in _us]",
            f"hr[{start + 1}:{end}:4] = [(_u >> 32) & 65535 for _u in _us]",
            f"hr[{start + 2}:{end}:4] = [(_u >> 16) & 65535 for _u in _us]",
            f"hr[{start + 3}:{end}:4] = [_u & 65535 for _u in _us]",
        ]
    after = (
        [f"    {sh}v = {sh}i = {ref}[:]"]
        if same
        else [f"    {sh}v = {ref}[:]", f"    {sh}i = {_SRC[area]}[{start}:{end}]"]
    )
    return [f"if {ref} != {sh}v:", *("    " + e for e in enc), *after]


def _for_trip_count(s: A.For) -> int | None:
    lo = getattr(s.start, "const", NOCONST)
    hi = getattr(s.end, "const", NOCONST)
    st = getattr(s.step, "const", NOCONST) if s.step is not None else 1
    if not all(isinstance(x, int) and not isinstance(x, bool) for x in (lo, hi, st)) or st == 0:
        return None
    return len(range(lo, hi + (1 if st > 0 else -1), st))


def _mark_bounded_increments(loop: A.For, known: dict[VarInfo, int]) -> None:
    """Counters set to a constant just before a FOR with a constant trip count and only
    incremented by constants (outside nested loops) in its body cannot overflow when
    start + trips * (sum of increments) fits the type: their increments need no wrap test."""
    if not isinstance(loop.var.sym, VarInfo) or _assigns_var(loop.body, loop.var.sym):
        return
    n = _for_trip_count(loop)
    if n is None:
        return
    for v, c0 in known.items():
        t = v.type
        if not (isinstance(t, T.ElemType) and t.kind in ("int", "bit")) or v is loop.var.sym:
            continue
        incs: list[A.BinOp] = []
        if not _only_increments(loop.body, v, incs) or not incs:
            continue
        total = sum(x.right.const for x in incs)
        if t.lo <= c0 and c0 + n * total <= t.hi:
            for x in incs:
                x.nowrap = True  # type: ignore[attr-defined]


def _only_increments(stmts: list[A.Stmt], v: VarInfo, incs: list[A.BinOp]) -> bool:
    """True if the statements write v only as ``v := v + c`` (c >= 0), none in a nested loop;
    the increments found are appended to incs."""

    def is_v(e: Any) -> bool:
        return isinstance(e, A.Name) and e.sym is v

    def calls_touch(e: Any) -> bool:
        for x in _walk_exprs(e):
            if isinstance(x, A.Call) and any(is_v(a.value) for a in x.args):
                return True
        return False

    for st in stmts:
        if isinstance(st, A.Assign) and is_v(st.target):
            val = st.value
            c = getattr(val.right, "const", NOCONST) if isinstance(val, A.BinOp) else NOCONST
            if not (
                isinstance(val, A.BinOp)
                and val.op == "+"
                and is_v(val.left)
                and isinstance(c, int)
                and not isinstance(c, bool)
                and c >= 0
            ):
                return False
            incs.append(val)
        elif isinstance(st, A.If):
            for cond, body in st.branches:
                if calls_touch(cond) or not _only_increments(body, v, incs):
                    return False
            if st.else_body and not _only_increments(st.else_body, v, incs):
                return False
        elif isinstance(st, A.Case):
            if calls_touch(st.selector):
                return False
            for _, body in st.elements:
                if not _only_increments(body, v, incs):
                    return False
            if st.else_body and not _only_increments(st.else_body, v, incs):
                return False
        elif _assigns_var([st], v):
            return False
    return True


def _walk_exprs(node: Any) -> Any:
    """Every expression node below statements/expressions (depth first)."""
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, list):
            stack.extend(n)
            continue
        if isinstance(n, tuple):
            stack.extend(n)
            continue
        if isinstance(n, A.Expr):
            yield n
        if isinstance(n, (A.Expr, A.Stmt, A.Arg, A.CaseLabel)):
            for f in n.__dataclass_fields__:
                if f in ("pos", "ty", "sym"):
                    continue
                stack.append(getattr(n, f))


def _has_exit_or_return(node: Any) -> bool:
    """True if an EXIT or RETURN occurs anywhere in the statements."""
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, (list, tuple)):
            stack.extend(n)
        elif isinstance(n, (A.Exit, A.Return)):
            return True
        elif isinstance(n, A.Stmt):
            stack.extend(getattr(n, f) for f in n.__dataclass_fields__ if f != "pos")
    return False


def _replaces(stmts: list[A.Stmt], base: VarInfo) -> bool:
    """True if the statements may rebind array ``base`` or replace one of its elements."""

    def hits(e: Any) -> bool:
        if isinstance(e, A.Name):
            return e.sym is base
        if isinstance(e, A.Index):
            return isinstance(e.base, A.Name) and e.base.sym is base
        return False

    stack: list[Any] = list(stmts)
    while stack:
        n = stack.pop()
        if isinstance(n, list):
            stack.extend(n)
        elif isinstance(n, tuple):
            stack.extend(n)
        elif isinstance(n, A.Assign):
            if hits(n.target):
                return True
        elif isinstance(n, A.CallStmt):
            for a in n.args:
                # an output into it, or the whole array handed to another POU (VAR_IN_OUT)
                if (a.is_output and hits(a.value)) or (
                    isinstance(a.value, A.Name) and a.value.sym is base
                ):
                    return True
        elif isinstance(n, A.If):
            stack.extend(b for _, b in n.branches)
            if n.else_body:
                stack.append(n.else_body)
        elif isinstance(n, A.Case):
            stack.extend(b for _, b in n.elements)
            if n.else_body:
                stack.append(n.else_body)
        elif isinstance(n, (A.For, A.While, A.Repeat)):
            stack.append(n.body)
    for e in _walk_exprs(list(stmts)):
        if isinstance(e, A.Call):
            for a in e.args:
                if (a.is_output and hits(a.value)) or (
                    isinstance(a.value, A.Name) and a.value.sym is base
                ):
                    return True
    return False


_NO_FAULT_STD = {
    "SHL",
    "SHR",
    "ROL",
    "ROR",
    "AND",
    "OR",
    "XOR",
    "NOT",
    "MIN",
    "MAX",
    "LIMIT",
    "SEL",
}
_CONVERSION = re.compile(r"^[A-Z]+_TO_[A-Z]+$")


def _cannot_fault(x: A.Expr) -> bool:
    """True for an expression node that evaluates without a run-time error: integer, bit and
    BOOL operands, no division or MOD, no index, only shifts, bit logic, MIN/MAX/LIMIT/SEL and
    integer conversions (no BCD, no REAL, TIME or STRING)."""
    if isinstance(x, A.Literal):
        return True
    t = T.base_of(x.ty) if x.ty is not None else None
    if t is None or getattr(t, "kind", None) not in ("int", "bit", "bool", "enum"):
        return False
    if isinstance(x, (A.Index, A.Member, A.BitAccess)):
        return False
    if isinstance(x, A.BinOp):
        return x.op not in ("/", "MOD", "**")
    if isinstance(x, A.Call):
        name = x.name.upper()
        if isinstance(x.sym, (PouInfo, NativeSym)):
            return False
        return name in _NO_FAULT_STD or (_CONVERSION.match(name) is not None and "BCD" not in name)
    return isinstance(x, (A.Name, A.UnOp))


def _path_info(e: A.Expr) -> tuple[Any, VarInfo, int, set[VarInfo]] | None:
    """(key, root variable, depth, index variables) of a chain like ``Lists[b].Slot[i]`` made
    of members and one-dimensional indexes by plain variables; None for anything else."""
    steps: list[tuple[str, Any]] = []
    index_vars: set[VarInfo] = set()
    while True:
        if isinstance(e, A.Member) and not isinstance(e.sym, EnumValue):
            steps.append(("M", e.name.upper()))
            e = e.base
        elif (
            isinstance(e, A.Index)
            and len(e.indices) == 1
            and isinstance(e.indices[0], A.Name)
            and isinstance(e.indices[0].sym, VarInfo)
        ):
            steps.append(("I", id(e.indices[0].sym)))
            index_vars.add(e.indices[0].sym)
            e = e.base
        elif isinstance(e, A.Name) and isinstance(e.sym, VarInfo):
            return (id(e.sym), tuple(reversed(steps))), e.sym, len(steps), index_vars
        else:
            return None


def _path_indexes(e: A.Expr) -> list[A.Index]:
    out = []
    while isinstance(e, (A.Member, A.Index)):
        if isinstance(e, A.Index):
            out.append(e)
        e = e.base
    return out


def _target_root(e: Any) -> tuple[VarInfo, int] | None:
    """Root variable and depth of anything written (name, member, index, bit)."""
    depth = 0
    while isinstance(e, (A.Member, A.Index, A.BitAccess)):
        if not isinstance(e, A.BitAccess):
            depth += 1
        e = e.base
    if isinstance(e, A.Name) and isinstance(e.sym, VarInfo):
        return e.sym, depth
    return None


def _write_depths(body: list[A.Stmt]) -> list[tuple[VarInfo, int]]:
    """(root, depth) of every place the statements may write: assignment targets, FOR
    variables, call outputs and arguments bound to VAR_IN_OUT (unknown bindings: every
    argument that is a variable or part of one)."""
    out: list[tuple[VarInfo, int]] = []

    def add(e: Any) -> None:
        r = _target_root(e)
        if r is not None:
            out.append(r)

    def call_args(node: Any) -> None:
        inout = _inout_args(node)
        bound = getattr(node, "bound", None)
        fb_inout = {id(a) for p, a in bound if p.kind == "VAR_IN_OUT"} if bound else set()
        for a in getattr(node, "args", []):
            if a.is_output or id(a) in inout or id(a) in fb_inout:
                add(a.value)

    stack: list[Any] = list(body)
    while stack:
        n = stack.pop()
        if isinstance(n, (list, tuple)):
            stack.extend(n)
        elif isinstance(n, A.Assign):
            add(n.target)
        elif isinstance(n, A.CallStmt):
            call_args(n.sym if isinstance(n.sym, A.Call) else n)
            call_args(n)
        elif isinstance(n, A.If):
            stack.extend(b for _, b in n.branches)
            stack.append(n.else_body or [])
        elif isinstance(n, A.Case):
            stack.extend(b for _, b in n.elements)
            stack.append(n.else_body or [])
        elif isinstance(n, A.For):
            add(n.var)
            stack.append(n.body)
        elif isinstance(n, (A.While, A.Repeat)):
            stack.append(n.body)
    for e in _walk_exprs(list(body)):
        if isinstance(e, A.Call):
            call_args(e)
    return out


def _written_at_or_above(writes: list[tuple[VarInfo, int]], root: VarInfo, depth: int) -> bool:
    for w, d in writes:
        if d > depth:
            continue
        if w is root or (w.kind == "VAR_IN_OUT" and root.kind == "VAR_IN_OUT"):
            return True
    return False


def _simple(code: str) -> bool:
    return (
        code.replace("_", "a").replace(".", "a").replace("\x00", "a").isalnum()
        and not code[0].isdigit()
        or code.lstrip("-").isdigit()
    )


def _pyident(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in name)


def _inout_args(node: Any) -> set[int]:
    """ids of the arguments of a call bound to VAR_IN_OUT (the callee may write them).

    Unchecked calls (no binding known) count every argument, to stay on the safe side."""
    bound = getattr(node, "bound", None)
    if bound is None:
        sym = getattr(node, "sym", None)
        if isinstance(sym, (PouInfo, NativeSym)) or sym is None:
            return {id(a) for a in getattr(node, "args", [])} if sym is None else set()
        return set()  # standard functions have no VAR_IN_OUT
    return {id(a) for p, a in bound if p.kind == "VAR_IN_OUT"}


def _assigns_var(stmts: list[A.Stmt], v: VarInfo) -> bool:
    """True when the statements may write variable v (assignment, FOR, output, VAR_IN_OUT)."""

    def is_v(e: A.Expr) -> bool:
        while isinstance(e, A.BitAccess):
            e = e.base
        return isinstance(e, A.Name) and (
            e.sym is v or (isinstance(e.sym, VarInfo) and e.sym.global_ref is v)
        )

    def in_expr(e: Any) -> bool:
        if isinstance(e, A.Call):
            inout = _inout_args(e)
            for a in e.args:
                if (a.is_output or id(a) in inout) and is_v(a.value):
                    return True
                if in_expr(a.value):
                    return True
        for attr in ("left", "right", "operand", "base"):
            sub = getattr(e, attr, None)
            if isinstance(sub, A.Expr) and in_expr(sub):
                return True
        if isinstance(e, A.Index):
            return any(in_expr(i) for i in e.indices)
        return False

    for s in stmts:
        if isinstance(s, A.Assign):
            if is_v(s.target) or in_expr(s.value) or in_expr(s.target):
                return True
        elif isinstance(s, A.CallStmt):
            inout = _inout_args(s.sym if isinstance(s.sym, A.Call) else s)
            for a in s.args:
                if ((a.is_output or id(a) in inout) and is_v(a.value)) or in_expr(a.value):
                    return True
        elif isinstance(s, A.If):
            for c, b in s.branches:
                if in_expr(c) or _assigns_var(b, v):
                    return True
            if s.else_body and _assigns_var(s.else_body, v):
                return True
        elif isinstance(s, A.Case):
            if in_expr(s.selector):
                return True
            for _, b in s.elements:
                if _assigns_var(b, v):
                    return True
            if s.else_body and _assigns_var(s.else_body, v):
                return True
        elif isinstance(s, A.For):
            if (
                is_v(s.var)
                or _assigns_var(s.body, v)
                or any(in_expr(x) for x in (s.start, s.end, s.step) if x is not None)
            ):
                return True
        elif isinstance(s, (A.While, A.Repeat)):
            if in_expr(s.cond) or _assigns_var(s.body, v):
                return True
    return False


STD = STD_FUNCTIONS  # re-export for tests
__all__ = ["Compiled", "Compiler", "GEN_FILENAME", "conv_code"]
