"""``softplc export``: declarations in dependency order whatever the file order, PLCopen XML that
validates against the TC6 schema (tc6_xml_v201.xsd, shipped in plc/export/schema), an OpenPLC
file whose LOCATED_VARIABLES.h (as MatIEC writes it, plc/tests/matiec_model.py) is valid C for
OpenPLC's glue, and clear errors (file, line, what was expected) for what a target cannot take."""

from __future__ import annotations

import random
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from lxml import etree

from plc.export import APP_DIR, TARGETS, ExportError, export, sources_for
from plc.export.plcopen import NS, SCHEMA
from plc.export.portability import strict_problems
from plc.export.sources import body_text, dependency_order, read, undeclared_before_use
from plc.runtime import ast as A
from plc.runtime.cli import main as softplc
from plc.runtime.parser import parse_text
from plc.tests.matiec_model import GLUE_PRELUDE, located_variables_h

XML_TARGETS = [t for t in TARGETS if TARGETS[t].suffix == ".xml"]
P = {"p": NS}


@pytest.fixture(scope="module")
def schema() -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(SCHEMA)))


_EXPORTS: dict[str, str] = {}


def _export(target: str) -> str:
    """Each target exported once per run (parsing the application takes about a second)."""
    if target not in _EXPORTS:
        _EXPORTS[target] = export(target)
    return _EXPORTS[target]


@pytest.fixture(scope="module")
def openplc_text() -> str:
    return _export("openplc")


def _declarations_in_order(text: str) -> list[tuple[str, set[str]]]:
    """(name, words used) of each top-level declaration of one file, in file order."""
    unit = parse_text(text, "export.st", [])
    starts = sorted(
        [(t.pos.line, t.name) for t in unit.types]
        + [(p.pos.line, p.name) for p in unit.pous]
        + [(c.pos.line, c.name) for c in unit.configurations]
    )
    bare = re.sub(r"\(\*.*?\*\)", lambda m: re.sub(r"[^\n]", " ", m.group(0)), text, flags=re.S)
    lines = bare.splitlines()
    out = []
    for i, (line, name) in enumerate(starts):
        end = starts[i + 1][0] - 1 if i + 1 < len(starts) else len(lines)
        words = {w.upper() for w in re.findall(r"\b\w+\b", "\n".join(lines[line - 1 : end]))}
        out.append((name.upper(), words))
    return out


def _forward_references(text: str) -> list[str]:
    decls = _declarations_in_order(text)
    names = {n for n, _ in decls}
    seen: set[str] = set()
    bad = []
    for name, words in decls:
        bad += [f"{name} uses {w}" for w in sorted((words & names) - seen - {name})]
        seen.add(name)
    return bad


def test_file_order_has_forward_references_the_export_has_none(openplc_text: str) -> None:
    plain = "\n".join(s.text for s in sources_for(platform="openplc"))  # path order
    assert len(_forward_references(plain)) > 0
    assert _forward_references(openplc_text) == []


@pytest.mark.parametrize("seed", range(4))
def test_dependency_order_whatever_the_file_order(seed: int) -> None:
    sources = sources_for(platform="openplc")
    random.Random(seed).shuffle(sources)
    ordered = dependency_order(sources)
    assert undeclared_before_use(ordered) == []
    assert ordered[-1].is_configuration
    assert sorted(map(id, ordered)) == sorted(map(id, sources))


def test_circular_references_are_refused(tmp_path: Path) -> None:
    (tmp_path / "F_A.st").write_text("FUNCTION F_A : INT\nF_A := F_B();\nEND_FUNCTION\n")
    (tmp_path / "F_B.st").write_text("FUNCTION F_B : INT\nF_B := F_A();\nEND_FUNCTION\n")
    with pytest.raises(ExportError) as exc:
        dependency_order(read([tmp_path]))
    assert "circular references" in str(exc.value)
    assert "F_A.st" in str(exc.value) and "F_B.st" in str(exc.value)


# -- PLCopen TC6 XML ---------------------------------------------------------------------------


@pytest.mark.parametrize("target", XML_TARGETS)
def test_xml_validates_against_the_tc6_schema(target: str, schema: etree.XMLSchema) -> None:
    doc = etree.fromstring(_export(target).encode())
    assert schema.validate(doc), schema.error_log
    pou = doc.find(".//p:pou", P)
    del pou.attrib["pouType"]  # the schema requires it: the check is live
    assert not schema.validate(doc)


@pytest.mark.parametrize("target", XML_TARGETS)
def test_xml_carries_every_type_pou_body_and_address(target: str) -> None:
    doc = etree.fromstring(_export(target).encode())
    sources = sources_for(platform=TARGETS[target].platform)
    types = {t.name for s in sources for t in s.unit.types}
    pous = {p.name: (s, p) for s in sources for p in s.unit.pous}
    assert {e.get("name") for e in doc.iterfind(".//p:dataType", P)} == types
    assert {e.get("name") for e in doc.iterfind(".//p:pou", P)} == set(pous)
    for el in doc.iterfind(".//p:pou", P):
        src, pou = pous[el.get("name")]
        st = el.find("p:body/p:ST/{http://www.w3.org/1999/xhtml}p", P)
        assert st.text == body_text(src, pou)
        assert el.get("pouType") == {"PROGRAM": "program", "FUNCTION": "function"}.get(
            pou.kind, "functionBlock"
        )
    located = {
        (n, d.location)
        for s in sources
        for c in s.unit.configurations
        for b in c.var_blocks
        for d in b.decls
        if d.location
        for n, _ in d.names
    }
    conf = doc.find(".//p:configuration", P)
    addresses = {(v.get("name"), v.get("address")) for v in conf.iterfind(".//p:variable", P)}
    assert located <= addresses
    gvls = [g.get("name") for g in conf.iterfind("p:globalVars", P)]
    assert gvls == ["GVL_Param", "GVL_Io", "GVL_Gateway", "GVL_Platform", "GVL_Status"]
    task = conf.find("p:resource/p:task", P)
    assert (task.get("interval"), task.get("priority")) == ("T#1ms", "1")
    assert [i.get("typeName") for i in task] == ["PRG_Platform", "PRG_Main"]


def test_codesys_and_twincat_carry_their_own_adapter() -> None:
    for target, call in (("codesys", "SysTimeGetUs"), ("twincat", "F_GetActualDcTime64")):
        text = _export(target)
        assert call in text and "%ML1025" not in text
    assert "%ML1025" in _export("plcopen-xml")  # Beremiz / OpenPLC Editor: the OpenPLC adapter


# -- OpenPLC -----------------------------------------------------------------------------------


def _compile_glue(header: str, tmp_path: Path) -> subprocess.CompletedProcess[str]:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    (tmp_path / "LOCATED_VARIABLES.h").write_text(header)
    (tmp_path / "glue.c").write_text(GLUE_PRELUDE)
    return subprocess.run(
        [cc, "-fsyntax-only", "-Wall", "-Werror", str(tmp_path / "glue.c")],
        capture_output=True,
        text=True,
        check=False,
    )


def test_openplc_located_header_is_valid_c(openplc_text: str, tmp_path: Path) -> None:
    unit = parse_text(openplc_text, "weeder.st", [])
    header = located_variables_h(unit)
    assert header.count("__LOCATED_VAR(") == header.count("\n") > 300
    result = _compile_glue(header, tmp_path)
    assert result.returncode == 0, result.stderr


def test_the_header_check_fails_on_a_non_located_global(tmp_path: Path) -> None:
    """The application as written (constants and arrays as globals) gives MatIEC's broken header."""
    text = "\n".join(s.text for s in dependency_order(sources_for(platform="openplc")))
    header = located_variables_h(parse_text(text, "plain.st", []))
    assert "TASKINTERVALTASKINTERVALUS" in header
    assert _compile_glue(header, tmp_path).returncode != 0


def test_openplc_export_has_only_located_globals_and_openplc_names(openplc_text: str) -> None:
    unit = parse_text(openplc_text, "weeder.st", [])
    (config,) = unit.configurations
    assert config.name == "Config0" and config.resources[0].name == "Res0"
    decls = [d for b in config.var_blocks for d in b.decls]
    assert decls and all(d.location for d in decls)
    assert all(isinstance(d.spec, A.NamedTypeSpec) for d in decls)
    programs = config.resources[0].programs
    assert [(p.instance, p.type_name) for p in programs] == [("Main", "PRG_OpenPlc")]
    assert strict_problems([s for s in read([APP_DIR]) if not s.is_configuration]) == []


# -- what a target cannot take -----------------------------------------------------------------

_BAD = """\
FUNCTION_BLOCK FB_Tick
VAR_OUTPUT Q : BOOL; END_VAR
Q := NOT Q;
END_FUNCTION_BLOCK
FUNCTION F_Done : BOOL
F_Done := TRUE;
END_FUNCTION
PROGRAM PRG_Bad
VAR
    Ticks : ARRAY[0..2] OF FB_Tick;
    Name : STRING[20];
    sel : INT;
    Ok : BOOL;
END_VAR
F_Done();
Ok := Ticks[0].Q;
END_PROGRAM
"""


def test_strict_problems_name_file_line_and_what_was_expected(tmp_path: Path) -> None:
    path = tmp_path / "bad.st"
    path.write_text(_BAD)
    problems = strict_problems(read([path]))
    expect = {
        10: "array of function-block instances",
        11: "sized STRING",
        12: "named like a standard function",
        15: "called as a statement",
    }
    assert len(problems) == len(expect)
    for line, what in expect.items():
        assert any(p.startswith(f"{path}:{line}: ") and what in p for p in problems), problems
    assert all("expected" in p for p in problems)


def test_openplc_refuses_addresses_its_glue_cannot_bind(tmp_path: Path) -> None:
    app = tmp_path / "app"
    shutil.copytree(APP_DIR, app)
    config = app / "Config" / "WeedControl.st"
    text = config.read_text()
    text = text.replace("HeartbeatIn AT %MW128 : WORD;", "HeartbeatIn AT %MX16.0 : WORD;")
    text = text.replace("FaultCount AT %MD88 : DINT;", "FaultCount AT %MD1024 : DINT;")
    config.write_text(text)
    lines = text.splitlines()
    line_of = {n: 1 + next(i for i, t in enumerate(lines) if n in t) for n in ("%MX16", "%MD1024")}
    with pytest.raises(ExportError) as exc:
        export("openplc", app=app)
    problems = exc.value.problems
    assert any(p.startswith(f"{config}:{line_of['%MX16']}: HeartbeatIn") for p in problems)
    assert any(p.startswith(f"{config}:{line_of['%MD1024']}: FaultCount") for p in problems)
    assert any("expected %MW, %MD or %ML" in p for p in problems)
    assert any("expected <= 1023" in p for p in problems)


def test_cli_export_writes_the_file_and_reports_problems(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "weeder.xml"
    assert softplc(["export", "--target", "codesys", "-o", str(out)]) == 0
    assert out.read_text().startswith("<?xml") and "SysTimeGetUs" in out.read_text()
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "bad.st").write_text(_BAD)
    assert softplc(["export", "--target", "openplc", "--app", str(bad)]) == 1
    err = capsys.readouterr().err
    assert f"{bad / 'bad.st'}:11: " in err and "problem(s): nothing written" in err
    assert softplc(["export", "--target", "nosuch"]) == 2
