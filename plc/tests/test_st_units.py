"""The ST unit tests of the function blocks and functions (plc/st_src/tests, TcUnit style), run
by the soft PLC's test runner exactly as ``softplc test`` runs them:

    softplc test plc/st_src/app/DUTs plc/st_src/app/POUs/Functions \\
        plc/st_src/app/POUs/FunctionBlocks plc/st_src/tests

(The runner generates its own CONFIGURATION, so the application's configuration and PRG_Main,
which need its globals, are left out.)"""

from __future__ import annotations

from pathlib import Path

from plc.export.portability import strict_problems
from plc.export.sources import read
from plc.runtime.st_testing import declaration_natives, run_tests
from plc.sources import APP_DIR, ST_SRC

UNIT_SOURCES = [
    APP_DIR / "DUTs",
    APP_DIR / "POUs" / "Functions",
    APP_DIR / "POUs" / "FunctionBlocks",
    ST_SRC / "tests",
]
EXPECTED_SUITES = {
    "FB_TESTWORDS",
    "FB_TESTACTUATOR",
    "FB_TESTTARGETLIST",
    "FB_TESTHEARTBEAT",
    "FB_TESTONTIMEGUARD",
    "FB_TESTMODEMANAGER",
}


def test_st_unit_tests_pass() -> None:
    report = run_tests(UNIT_SOURCES)
    assert not [d for d in report.diagnostics if getattr(d, "severity", "") == "error"]
    suites = {s.name.upper() for s in report.suites}
    assert EXPECTED_SUITES <= suites, suites
    assert report.failed == 0, "\n".join(report.failure_lines())
    assert report.passed >= 20  # every TEST() of the suites ran to TEST_FINISHED


def test_suites_assign_every_function_result(tmp_path: Path) -> None:
    """Portable form: no function (test API included) called as a statement, which MatIEC's
    default flags refuse (``TEST_FINISHED();`` needs ``-i -b``); ``Ok := TEST_FINISHED();``."""
    natives = list(declaration_natives())
    assert strict_problems(read(UNIT_SOURCES), extra_functions=natives) == []
    suite = ST_SRC / "tests" / "FB_TestHeartbeat.st"
    bare = tmp_path / suite.name
    bare.write_text(suite.read_text().replace("Ok := TEST_FINISHED();", "TEST_FINISHED();"))
    problems = strict_problems(read([bare]), extra_functions=natives)
    assert problems and all("TEST_FINISHED called as a statement" in p for p in problems)
