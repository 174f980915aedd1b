"""The application as a PLCopen TC6 XML project (schema tc6_xml_v201), for import into CODESYS,
TwinCAT, Beremiz or the OpenPLC Editor.

Types become ``dataType`` elements with a structured ``baseType`` (array, struct, enum,
subrange, derived or elementary), POUs ``pou`` elements with their interface (one variable list
per VAR block, with addresses, initial values and the trailing comment as documentation) and the
body as Structured Text text, the configuration an ``instances/configurations`` entry with its
resource, task, program instances and global variable lists. Each commented GVL section of the
configuration (``(* ==== GVL_Io ==== *)``) becomes a ``globalVars`` list of that name, which
CODESYS and TwinCAT import as a GVL.

Bodies and initial values are copied as written; the XML layer adds no semantics. What the schema
cannot carry (an array bound that is not an integer literal) raises :class:`ExportError` with the
file and line.
"""

from __future__ import annotations

import datetime as dt
import re
from importlib.resources import files
from xml.etree import ElementTree as ET

from plc.runtime import ast as A

from . import sources as S

NS = "http://www.plcopen.org/xml/tc6_0201"
XHTML = "http://www.w3.org/1999/xhtml"
SCHEMA = files(__package__) / "schema" / "tc6_xml_v201.xsd"

ELEMENTARY = {
    "BOOL", "BYTE", "WORD", "DWORD", "LWORD", "SINT", "INT", "DINT", "LINT", "USINT", "UINT",
    "UDINT", "ULINT", "REAL", "LREAL", "TIME", "DATE", "DT", "TOD",
}  # fmt: skip
_ALIASES = {"DATE_AND_TIME": "DT", "TIME_OF_DAY": "TOD"}
_LIST_OF_BLOCK = {
    "VAR": "localVars",
    "VAR_TEMP": "tempVars",
    "VAR_INPUT": "inputVars",
    "VAR_OUTPUT": "outputVars",
    "VAR_IN_OUT": "inOutVars",
    "VAR_EXTERNAL": "externalVars",
    "VAR_GLOBAL": "globalVars",
}
_POU_TYPE = {"FUNCTION": "function", "FUNCTION_BLOCK": "functionBlock", "PROGRAM": "program"}
_SECTION = re.compile(r"\(\*\s*=+\s*(\w+)\s*=+\s*\*\)")
_TRAILING = re.compile(r";\s*\(\*(.*?)\*\)\s*$")

ET.register_namespace("", NS)
ET.register_namespace("xhtml", XHTML)


def _q(tag: str) -> str:
    return f"{{{NS}}}{tag}"


def _sub(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    return ET.SubElement(parent, _q(tag), {k: v for k, v in attrs.items() if v is not None})


def _xhtml(parent: ET.Element, tag: str, text: str) -> None:
    holder = _sub(parent, tag)
    p = ET.SubElement(holder, f"{{{XHTML}}}p")
    p.text = text


class _Writer:
    def __init__(self, sources: list[S.Source]) -> None:
        self.sources = sources
        self.problems: list[str] = []

    # -- text pieces -------------------------------------------------------------------------

    def expr_text(self, src: S.Source, node: object) -> str:
        """The initializer as written: from its position to the ';' (or ',' or ')' of a task's
        parameter list) that ends it on that line."""
        pos = node.pos  # type: ignore[attr-defined]
        line = src.line_text(pos.line)[pos.col - 1 :]
        depth, out = 0, []
        for ch in line:
            if ch in "([":
                depth += 1
            elif ch in ")]":
                depth -= 1
            if depth < 0 or (ch in ";," and depth == 0):
                break
            out.append(ch)
        text = "".join(out).strip()
        if isinstance(node, A.StructInit | A.ArrayInit) and not text.endswith((")", "]")):
            self.problems.append(
                f"{src.path}:{pos.line}: initializer spans lines; expected it on one line"
            )
        return text

    def comment_of(self, src: S.Source, line: int) -> str | None:
        m = _TRAILING.search(src.line_text(line))
        return m.group(1).strip() if m else None

    # -- types -------------------------------------------------------------------------------

    def type_el(self, parent: ET.Element, src: S.Source, spec: A.TypeSpec) -> None:
        if isinstance(spec, A.NamedTypeSpec):
            name = _ALIASES.get(spec.name.upper(), spec.name.upper())
            if name in ELEMENTARY:
                _sub(parent, name)
            elif name in ("STRING", "WSTRING"):
                _sub(parent, name.lower())
            else:
                _sub(parent, "derived", name=spec.name)
        elif isinstance(spec, A.StringTypeSpec):
            length = self.int_of(src, spec.length) if spec.length is not None else None
            _sub(parent, "wstring" if spec.wide else "string", length=length)
        elif isinstance(spec, A.ArrayTypeSpec):
            arr = _sub(parent, "array")
            for lo, hi in spec.ranges:
                _sub(arr, "dimension", lower=self.int_of(src, lo), upper=self.int_of(src, hi))
            self.type_el(_sub(arr, "baseType"), src, spec.element)
        elif isinstance(spec, A.StructTypeSpec):
            st = _sub(parent, "struct")
            for f in spec.fields:
                for name in f.names:
                    self.variable(st, src, name, None, f.spec, f.init, f.pos.line)
        elif isinstance(spec, A.EnumTypeSpec):
            values = _sub(_sub(parent, "enum"), "values")
            for name, value, _pos in spec.values:
                v = self.expr_text(src, value) if value is not None else None
                _sub(values, "value", name=name, value=v)
        elif isinstance(spec, A.SubrangeTypeSpec):
            signed = not spec.base.upper().startswith("U")
            sr = _sub(parent, "subrangeSigned" if signed else "subrangeUnsigned")
            _sub(sr, "range", lower=self.int_of(src, spec.lo), upper=self.int_of(src, spec.hi))
            self.type_el(_sub(sr, "baseType"), src, A.NamedTypeSpec(spec.pos, spec.base))
        else:  # pragma: no cover - the parser makes no other spec
            self.problems.append(f"{src.path}:{spec.pos.line}: type not representable in TC6")

    def int_of(self, src: S.Source, expr: A.Expr) -> str:
        if isinstance(expr, A.Literal) and isinstance(expr.value, int):
            return str(expr.value)
        if (
            isinstance(expr, A.UnOp)
            and expr.op == "-"
            and isinstance(expr.operand, A.Literal)
            and isinstance(expr.operand.value, int)
        ):
            return str(-expr.operand.value)
        self.problems.append(
            f"{src.path}:{expr.pos.line}: bound {self.expr_text(src, expr)!r}; expected an "
            "integer literal (TC6 XML carries array bounds and lengths as numbers)"
        )
        return "0"

    def value_el(self, parent: ET.Element, src: S.Source, init: object) -> None:
        iv = _sub(parent, "initialValue")
        if isinstance(init, A.StructInit):
            sv = _sub(iv, "structValue")
            for name, value, _pos in init.fields:
                self.value_el_member(sv, src, name, value)
        elif isinstance(init, A.ArrayInit):
            av = _sub(iv, "arrayValue")
            for count, item in init.items:
                v = _sub(av, "value", repetitionValue=str(count) if count != 1 else None)
                if item is not None:
                    _sub(v, "simpleValue", value=self.expr_text(src, item))
        else:
            _sub(iv, "simpleValue", value=self.expr_text(src, init))

    def value_el_member(self, sv: ET.Element, src: S.Source, name: str, value: object) -> None:
        member = _sub(sv, "value", member=name)
        if isinstance(value, A.StructInit | A.ArrayInit):
            inner = ET.Element("tmp")
            self.value_el(inner, src, value)
            for child in inner[0]:
                member.append(child)
        else:
            _sub(member, "simpleValue", value=self.expr_text(src, value))

    def variable(
        self,
        parent: ET.Element,
        src: S.Source,
        name: str,
        location: str | None,
        spec: A.TypeSpec,
        init: object,
        line: int,
    ) -> None:
        var = _sub(parent, "variable", name=name, address=location)
        self.type_el(_sub(var, "type"), src, spec)
        if init is not None:
            self.value_el(var, src, init)
        comment = self.comment_of(src, line)
        if comment:
            _xhtml(var, "documentation", comment)

    def var_list(self, parent: ET.Element, src: S.Source, block: A.VarBlock, **attrs: str) -> None:
        tag = _LIST_OF_BLOCK.get(block.kind)
        if tag is None:
            self.problems.append(f"{src.path}:{block.pos.line}: {block.kind} has no TC6 list")
            return
        if block.constant:
            attrs["constant"] = "true"
        if block.retain:
            attrs["retain"] = "true"
        lst = _sub(parent, tag, **attrs)
        for d in block.decls:
            for name, pos in d.names:
                self.variable(lst, src, name, d.location, d.spec, d.init, pos.line)

    # -- POUs and configuration --------------------------------------------------------------

    def header_comment(self, src: S.Source, line: int) -> str | None:
        """The comment that stands before the declaration on ``line`` (the purpose comment)."""
        before = "\n".join(src.text.splitlines()[: line - 1]).rstrip()
        m = re.search(r"\(\*(.*?)\*\)\s*$", before, re.DOTALL)
        if not m:
            return None
        return "\n".join(t.strip() for t in m.group(1).strip().splitlines())

    def pou(self, parent: ET.Element, src: S.Source, pou: A.POU) -> None:
        el = _sub(parent, "pou", name=pou.name, pouType=_POU_TYPE[pou.kind])
        iface = _sub(el, "interface")
        if pou.return_spec is not None:
            self.type_el(_sub(iface, "returnType"), src, pou.return_spec)
        for block in pou.var_blocks:
            self.var_list(iface, src, block)
        body = _sub(el, "body")
        _xhtml(body, "ST", S.body_text(src, pou))
        doc = self.header_comment(src, pou.pos.line)
        if doc:
            _xhtml(el, "documentation", doc)

    def data_type(self, parent: ET.Element, src: S.Source, t: A.TypeDecl) -> None:
        el = _sub(parent, "dataType", name=t.name)
        self.type_el(_sub(el, "baseType"), src, t.spec)
        if t.init is not None:
            self.value_el(el, src, t.init)
        doc = self.header_comment(src, _type_keyword_line(src, t))
        if doc:
            _xhtml(el, "documentation", doc)

    def configuration(self, parent: ET.Element, src: S.Source, c: A.Configuration) -> None:
        conf = _sub(parent, "configuration", name=c.name)
        for r in c.resources:
            res = _sub(conf, "resource", name=r.name)
            for t in r.tasks:
                attrs = {}
                for key, (value, _pos) in t.params.items():
                    attrs[key.lower()] = self.expr_text(src, value)
                attrs.setdefault("priority", "0")
                task = _sub(res, "task", name=t.name, **attrs)
                for p in r.programs:
                    if p.task and p.task.upper() == t.name.upper():
                        _sub(task, "pouInstance", name=p.instance, typeName=p.type_name)
            for b in r.var_blocks:
                self.var_list(res, src, b, name=self.section_of(src, b.pos.line))
            for p in r.programs:
                if not p.task:
                    _sub(res, "pouInstance", name=p.instance, typeName=p.type_name)
        for b in c.var_blocks:
            self.var_list(conf, src, b, name=self.section_of(src, b.pos.line))

    def section_of(self, src: S.Source, line: int) -> str | None:
        """The name of the ``(* ==== GVL_X ==== *)`` marker just above ``line``, if any."""
        for text in reversed(src.text.splitlines()[: line - 1]):
            m = _SECTION.search(text)
            if m:
                return m.group(1)
            if re.search(r"\bEND_VAR\b", text):
                return None
        return None

    def project(self, name: str, when: dt.datetime) -> ET.Element:
        stamp = when.replace(microsecond=0).isoformat()
        root = ET.Element(_q("project"))
        _sub(
            root,
            "fileHeader",
            companyName="weeder",
            productName="weed-control PLC program",
            productVersion="0.1.0",
            creationDateTime=stamp,
        )
        ch = _sub(root, "contentHeader", name=name, modificationDateTime=stamp)
        ci = _sub(ch, "coordinateInfo")
        for lang in ("fbd", "ld", "sfc"):
            _sub(_sub(ci, lang), "scaling", x="1", y="1")
        types_el = _sub(root, "types")
        dts = _sub(types_el, "dataTypes")
        pous_el = _sub(types_el, "pous")
        configs = _sub(_sub(root, "instances"), "configurations")
        for src in self.sources:
            for t in src.unit.types:
                self.data_type(dts, src, t)
            for p in src.unit.pous:
                self.pou(pous_el, src, p)
            for c in src.unit.configurations:
                self.configuration(configs, src, c)
        return root


def _type_keyword_line(src: S.Source, t: A.TypeDecl) -> int:
    """The line of the TYPE keyword above a type declaration (its comment stands before it)."""
    lines = S.strip_comments(src.text).splitlines()
    for i in range(t.pos.line - 1, -1, -1):
        if re.search(r"\bTYPE\b", lines[i]):
            return i + 1
    return t.pos.line


def export(sources: list[S.Source], when: dt.datetime | None = None) -> str:
    """The TC6 XML project of ``sources`` (in dependency order) as text."""
    ordered = S.dependency_order(sources)
    _src, config = S.configuration(ordered)
    w = _Writer(ordered)
    root = w.project(config.name, when or dt.datetime.now(dt.UTC))
    if w.problems:
        raise S.ExportError(w.problems)
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
