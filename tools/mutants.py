"""Hand-written mutation testing of the safety-critical set: small plausible bugs, one at a time.

Each mutant names a file, an exact snippet of it (which must occur exactly once), the snippet that
replaces it, and the tests that must notice. The working tree is copied once (the files git
tracks or would track: ``git ls-files -co --exclude-standard``) into a temporary directory; each
mutant is applied to the copy, its tests run there (``python -m pytest -q -x TESTS`` with the copy
as cwd and PYTHONPATH, no bytecode written), and the file is put back before the next. The
working tree is never written. A mutant is *killed* when its tests fail (or time out), *survived*
when they pass; a snippet no longer found is reported as *stale* (the code moved: update the
mutant) and counts in neither. Before the mutants, the union of their tests runs unmutated on
the copy: a red baseline stops the run (a kill would mean nothing).

    .venv/bin/python tools/mutants.py            # all mutants, summary line at the end
    .venv/bin/python tools/mutants.py --list     # names only
    .venv/bin/python tools/mutants.py -k ring    # the mutants whose name contains "ring"

Exit status: 0 when the kill rate is at least ``--target`` (95 %) and nothing is stale, else 1.
Python mutants could also come from mutmut; these are hand-written because most of the set is
IEC 61131-3 ST (which mutmut cannot mutate) and a chosen bug says what it stands for.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

ST_FN = "plc/st_src/app/POUs/Functions/"
ST_FB = "plc/st_src/app/POUs/FunctionBlocks/"
ST_UNITS = "plc/tests/test_st_units.py"
APP_TESTS = (
    "plc/tests/test_app_firing.py",
    "plc/tests/test_app_safety.py",
    "plc/tests/test_app_manual.py",
)
GW_TESTS = (
    "gateway/tests/test_gateway_finished_ids.py",
    "gateway/tests/test_mailbox_sequence.py",
    "gateway/tests/test_mailbox_results.py",
    "gateway/tests/test_gateway_fake.py",
    "gateway/tests/test_outcomes.py",
)
GW_FAULT_TESTS = ("gateway/tests/test_fault_fates.py",)
PC_TESTS = (
    "vision/tests/test_predictive_control_edges.py",
    "vision/tests/test_predictive_control.py",
)
BAYES_TESTS = ("vision/tests/test_bayes_filter.py", "vision/tests/test_bayes_mutants.py")


@dataclass(frozen=True)
class Mutant:
    name: str
    path: str
    original: str
    mutated: str
    tests: tuple[str, ...]
    why: str


MUTANTS: tuple[Mutant, ...] = (
    # ------------------------------------------------------------ ST: list apply / fire / clear
    Mutant("st-recent-ring-skips-last-slot", ST_FN + "F_RecentContains.st",
           "FOR i := 0 TO RingSize - 1 DO", "FOR i := 0 TO RingSize - 2 DO",
           (ST_UNITS,), "a re-added id from the ring's last slot is ACCEPTED: a second shot"),
    Mutant("st-recent-ring-not-remembered", ST_FN + "F_ListRemove.st",
           "    Lists[ListIndex].Recent[Lists[ListIndex].RecentNext] := "
           "Lists[ListIndex].Slot[SlotIndex].Id;\n", "",
           (ST_UNITS,), "a fired, missed or cancelled id is forgotten at once"),
    Mutant("st-apply-add-skips-recent", ST_FN + "F_ApplyRecord.st",
           "    IF F_RecentContains(Lists := Lists, ListIndex := ListIndex, Id := Id, "
           "RingSize := RingSize) THEN\n        F_ApplyRecord := TR_DUPLICATE;\n        RETURN;",
           "    IF FALSE THEN\n        F_ApplyRecord := TR_DUPLICATE;\n        RETURN;",
           (ST_UNITS,), "an ADD of a finished id is accepted again"),
    Mutant("st-apply-late-edge", ST_FN + "F_ApplyRecord.st",
           "IF TriggerUs < NowUs THEN", "IF TriggerUs <= NowUs THEN",
           (ST_UNITS,), "fire - lead = now (fires this scan) refused LATE"),
    Mutant("st-apply-spray-max", ST_FN + "F_ApplyRecord.st",
           "Duration > SprayMaxMs", "Duration > SprayMaxMs + 1",
           (ST_UNITS,), "a spray longer than SprayMaxMs accepted"),
    Mutant("st-apply-lane-bound", ST_FN + "F_ApplyRecord.st",
           "Lane >= Lanes", "Lane > Lanes", (ST_UNITS,), "lane 9 of 0..8 accepted"),
    Mutant("st-fire-tolerance-edge", ST_FN + "F_ListFire.st",
           "IF NowUs > TriggerUs + ToleranceUs THEN", "IF NowUs >= TriggerUs + ToleranceUs THEN",
           (ST_UNITS,), "a target exactly at the tolerance is dropped MISSED"),
    Mutant("st-fire-late-fires", ST_FN + "F_ListFire.st",
           "                ELSIF Enabled THEN", "                END_IF;\n                IF Enabled THEN",
           (ST_UNITS,), "a target past its tolerance is fired late"),
    Mutant("st-fire-not-removed", ST_FN + "F_ListFire.st",
           "                    Fired := Fired + 1;",
           "                    Fired := Fired + 1;\n                    Lists[ListIndex].Slot[i].State := TS_PENDING;",
           (ST_UNITS,), "a fired target stays pending and fires again"),
    Mutant("st-clear-no-outcome", ST_FN + "F_ListClear.st",
           "Outcome := OC_CLEARED", "Outcome := OC_MISSED",
           (ST_UNITS,), "a cleared target is reported MISSED"),
    # ------------------------------------------------------------ ST: on-time guard, watchdog
    Mutant("st-guard-nozzle0-cyl-limit", ST_FB + "FB_OnTimeGuard.st",
           "IF i >= FirstNozzle THEN", "IF i > FirstNozzle THEN",
           (ST_UNITS, *APP_TESTS), "nozzle 0 gets the cylinders' limit: a legal 250 ms spray trips"),
    Mutant("st-guard-limit-edge", ST_FB + "FB_OnTimeGuard.st",
           "IF NowUs - OnSinceUs[i] >= LimitUs THEN", "IF NowUs - OnSinceUs[i] > LimitUs THEN",
           (ST_UNITS, *APP_TESTS), "a valve stays on one scan past its limit"),
    Mutant("st-guard-restart-never", ST_FB + "FB_OnTimeGuard.st",
           "    ELSE\n        WasOn[i] := FALSE;", "    ELSE\n        WasOn[i] := WasOn[i];",
           (ST_UNITS, *APP_TESTS), "the on-time never restarts after an off"),
    Mutant("st-guard-valve-left-on", ST_FB + "FB_OnTimeGuard.st",
           "            Valve[i] := FALSE;\n            Tripped := TRUE;",
           "            Tripped := TRUE;", (ST_UNITS, *APP_TESTS), "a tripped valve is not switched off"),
    Mutant("st-heartbeat-timeout-edge", ST_FB + "FB_Heartbeat.st",
           "Ok := SinceChangeUs < TimeoutUs;", "Ok := SinceChangeUs <= TimeoutUs;",
           (ST_UNITS, *APP_TESTS), "the watchdog trips one scan late"),
    Mutant("st-heartbeat-ok-before-first", ST_FB + "FB_Heartbeat.st",
           "    SinceChangeUs := 0;\n    Ok := FALSE;", "    SinceChangeUs := 0;\n    Ok := TRUE;",
           (ST_UNITS, *APP_TESTS), "heartbeat OK before the gateway ever wrote it"),
    Mutant("st-mode-heartbeat-ignored", ST_FB + "FB_ModeManager.st",
           "    ELSIF NOT HeartbeatOk THEN", "    ELSIF FALSE THEN",
           (ST_UNITS, *APP_TESTS), "a lost heartbeat does not enter SAFE"),
    Mutant("st-mode-ack-while-cause", ST_FB + "FB_ModeManager.st",
           "FLT_MAX_ON_TIME: CauseGone := NOT MaxOnTrip;", "FLT_MAX_ON_TIME: CauseGone := TRUE;",
           (ST_UNITS, *APP_TESTS), "an on-time fault acknowledged while the valve is held on"),
    # ------------------------------------------------------------ ST: mailbox idempotency
    Mutant("st-mailbox-seq-reapplied", ST_FB + "FB_Mailbox.st",
           "IF Sequence <> 0 AND Sequence <> LastSequence THEN", "IF Sequence <> 0 THEN",
           APP_TESTS, "a retried write of the same sequence is applied twice"),
    Mutant("st-mailbox-zero-applied", ST_FB + "FB_Mailbox.st",
           "IF Sequence <> 0 AND Sequence <> LastSequence THEN",
           "IF Sequence <> LastSequence THEN", APP_TESTS, "sequence 0 (empty) is applied"),
    Mutant("st-mailbox-count-bound", ST_FB + "FB_Mailbox.st",
           "IF Request[1] > INT_TO_WORD(MbxMaxRecords) THEN",
           "IF Request[1] > INT_TO_WORD(MbxMaxRecords + 1) THEN",
           APP_TESTS, "a count above MbxMaxRecords is applied"),
    Mutant("st-mailbox-list-bound", ST_FB + "FB_Mailbox.st",
           "IF Request[Base + 1] >= INT_TO_WORD(ListCount) THEN",
           "IF Request[Base + 1] > INT_TO_WORD(ListCount) THEN",
           APP_TESTS, "list 3 of 0..2 reaches F_ApplyRecord"),
    # ------------------------------------------------------------ soft PLC compiler fast path
    Mutant("compiler-fast-path-at-max", "plc/runtime/compiler.py",
           'return f"({v} if ({v} := {code}) <= {hi} else {v} - {m})"',
           'return f"({v} if ({v} := {code}) < {hi} else {v} - {m})"',
           ("plc/runtime/tests/test_semantics.py",), "x + 1 landing exactly on INT max wraps"),
    Mutant("compiler-fast-path-at-min", "plc/runtime/compiler.py",
           'return f"({v} if ({v} := {code}) >= {lo} else {v} + {m})"',
           'return f"({v} if ({v} := {code}) > {lo} else {v} + {m})"',
           ("plc/runtime/tests/test_semantics.py",), "x - 1 landing exactly on INT min wraps"),
    Mutant("compiler-bounded-loop-overshoot", "plc/runtime/compiler.py",
           "if t.lo <= c0 and c0 + n * total <= t.hi:",
           "if t.lo <= c0 and c0 + n * total <= t.hi + 1:",
           ("plc/runtime/tests/test_semantics.py",), "a loop counter one past max is not wrapped"),
    # ------------------------------------------------------------ gateway: fates, ids, batching
    Mutant("gw-finished-stale-as-duplicate", "gateway/targets.py",
           "m.Fate.STALE if msg.seq < seq else m.Fate.DUPLICATE",
           "m.Fate.DUPLICATE", GW_TESTS, "an older message of a finished id is not STALE"),
    Mutant("gw-finished-id-reused", "gateway/targets.py",
           "        if t is None and msg.id in self.finished:",
           "        if t is None and msg.id in self.finished and False:",
           GW_TESTS, "a finished id is sent to the PLC again"),
    Mutant("gw-stale-seq-taken", "gateway/targets.py",
           "            if msg.seq < t.msg.seq:", "            if msg.seq < t.msg.seq - 1:",
           GW_TESTS, "a message one seq older replaces the newer one"),
    Mutant("gw-mbx-seq-zero", "gateway/mailbox.py",
           "        self._mbx_seq = self._mbx_seq % 65535 + 1\n        return self._mbx_seq",
           "        self._mbx_seq = (self._mbx_seq + 1) % 65536\n        return self._mbx_seq",
           GW_TESTS, "the mailbox sequence can be 0 (the PLC ignores it)"),
    Mutant("gw-batch-limit", "gateway/mailbox.py",
           "        while self.queue and len(batch) < limit:",
           "        while self.queue and len(batch) <= limit:",
           GW_TESTS, "a batch one record longer than the mailbox"),
    Mutant("gw-dup-add-not-in-plc", "gateway/mailbox.py",
           "            code in (TargetResult.ACCEPTED, TargetResult.UPDATED)\n"
           "            or code == TargetResult.DUPLICATE\n            and op == MbxOp.ADD\n        ):",
           "            code in (TargetResult.ACCEPTED, TargetResult.UPDATED)\n        ):",
           GW_TESTS, "a DUPLICATE ADD is not known to be in the PLC: ADDed again"),
    Mutant("gw-result-seq-check", "gateway/mailbox.py",
           "        if res[0] == p.seq and res[1] == len(p.entries):\n            self._pending = None\n"
           "            self._resolve(p, res[2 : 2 + len(p.entries)])\n            return",
           "        if res[1] == len(p.entries):\n            self._pending = None\n"
           "            self._resolve(p, res[2 : 2 + len(p.entries)])\n            return",
           GW_TESTS, "an old batch's result taken for the pending one"),
    Mutant("gw-outcome-lost-count", "gateway/outcomes.py",
           "lost = max(0, new - self.size)", "lost = 0", GW_TESTS,
           "outcomes overwritten unread are not counted lost"),
    Mutant("gw-restart-window-silent", "gateway/session.py",
           "        for t in gone:\n            # its time came",
           "        for t in []:\n            # its time came",
           GW_FAULT_TESTS, "a target whose time passed before a PLC restart was noticed: no fate"),
    Mutant("gw-journal-sent-ignored", "gateway/targets.py",
           "t.maybe_in_plc = sent", "t.maybe_in_plc = False", GW_FAULT_TESTS,
           "a target taken back from the journal is not known to be perhaps in the PLC"),
    Mutant("gw-restored-unknown-silent", "gateway/targets.py",
           "self._fate(t, m.Fate.CLEARED, True, detail=RESTORED_UNKNOWN)", "pass",
           GW_FAULT_TESTS, "a target taken back after its time, not in the ring: no fate"),
    Mutant("gw-journal-finished-lost", "gateway/journal.py",
           'self._append({"f": tid, "q": seq})', "pass", GW_FAULT_TESTS,
           "finished ids not written to the journal: a restarted gateway takes them back"),
    # ------------------------------------------------------------ controller: Eq. 8, tool, crop
    Mutant("pc-eq8-sign", "vision/predictive_control.py",
           "    t = (x_mm - x_tool_mm) / v.vx_mps\n", "    t = (x_tool_mm - x_mm) / v.vx_mps\n",
           PC_TESTS, "time to the tool of the wrong sign"),
    Mutant("pc-eq8-turn-ignored", "vision/predictive_control.py",
           "    if v.yaw_rate_rad_s == 0.0:\n        return t\n    t_turn",
           "    return t\n    t_turn", PC_TESTS, "the yaw rate is ignored in Eq. 8"),
    Mutant("pc-spray-delay-ignored", "vision/predictive_control.py",
           "t_fire = t_hit - self.spray.delay_ns - round(duration_ms * _NS_PER_MS / 2)",
           "t_fire = t_hit - round(duration_ms * _NS_PER_MS / 2)",
           PC_TESTS, "the nozzle's latency is not compensated"),
    Mutant("pc-tool-choice-edge", "vision/predictive_control.py",
           "else w.area_mm2 >= self.spray_min_area_mm2", "else w.area_mm2 > self.spray_min_area_mm2",
           PC_TESTS, "a weed exactly at spray_min_area_mm2 is stamped"),
    Mutant("pc-crop-rule-off", "vision/predictive_control.py",
           "return _Option(p, rank, offset, clearance, clearance > keepout)",
           "return _Option(p, rank, offset, clearance, True)",
           PC_TESTS, "a shot near a crop's centre is not withheld"),
    Mutant("pc-reach-ignored", "vision/predictive_control.py",
           "return o.offset_mm <= o.rank.radius_mm + self.control.reach_margin_mm",
           "return True", PC_TESTS, "a cylinder beside the weed is fired on nothing"),
    Mutant("pc-busy-ignored", "vision/predictive_control.py",
           "            if start_ns < p.busy_until_ns + g and p.t_fire_ns < end_ns + g:\n"
           "                return p\n        # a target cancelled",
           "            if False:\n                return p\n        # a target cancelled",
           PC_TESTS, "two targets planned on one busy lane"),
    # ------------------------------------------------------------ Bayes filter
    Mutant("bayes-prior-inverted", "vision/bayes_filter.py",
           "math.log(self.prior_weed / (1.0 - self.prior_weed))",
           "math.log((1.0 - self.prior_weed) / self.prior_weed)",
           BAYES_TESTS, "the prior counts for crop"),
    Mutant("bayes-threshold-edge", "vision/bayes_filter.py",
           "WEED if belief.p_weed >= self.weed_threshold else CROP",
           "WEED if belief.p_weed > self.weed_threshold else CROP",
           BAYES_TESTS, "an object exactly at the threshold is decided crop"),
    Mutant("bayes-same-frame-twice", "vision/bayes_filter.py",
           "            if frame_id in belief.frame_ids:\n                return",
           "            if False:\n                return",
           BAYES_TESTS, "a duplicate detection of one frame counts twice"),
    Mutant("bayes-labels-after-final", "vision/bayes_filter.py",
           "        if belief.finalised:\n            logger.debug",
           "        if False:\n            logger.debug",
           BAYES_TESTS, "labels after finalisation change the belief"),
    # ------------------------------------------------------------ scorer
    Mutant("scoring-tolerance-edge", "sim/scoring.py",
           "            if d <= tol and s.tool not in covered:",
           "            if d < tol and s.tool not in covered:",
           ("sim/tests/test_scoring_edges.py", "sim/tests/test_scoring.py"),
           "a weed exactly at radius + tolerance is not covered"),
)  # fmt: skip


def tree_files(root: Path) -> list[str]:
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"],
        cwd=root,
        check=True,
        capture_output=True,
    ).stdout
    return [f for f in out.decode().split("\0") if f]


def copy_tree(root: Path, dest: Path) -> None:
    for rel in tree_files(root):
        src = root / rel
        if not src.is_file():  # deleted in the work tree but still tracked
            continue
        dst = dest / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)


def run_tests(copy: Path, tests: Sequence[str], timeout_s: float) -> tuple[str, float]:
    """'pass', 'fail' or 'timeout', and the seconds it took."""
    env = dict(os.environ, PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests]
    t0 = time.monotonic()
    try:
        r = subprocess.run(
            cmd, cwd=copy, env=env, timeout=timeout_s, capture_output=True, check=False
        )
    except subprocess.TimeoutExpired:
        return "timeout", time.monotonic() - t0
    return ("pass" if r.returncode == 0 else "fail"), time.monotonic() - t0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-k", dest="pattern", default="", help="only mutants whose name contains this")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per test run (300)")
    ap.add_argument("--target", type=float, default=95.0, help="kill rate to reach, %% (95)")
    ap.add_argument("--no-baseline", action="store_true", help="skip the unmutated run")
    args = ap.parse_args(argv)
    chosen = [mu for mu in MUTANTS if args.pattern in mu.name]
    if args.list:
        for mu in chosen:
            print(f"{mu.name:34s} {mu.path}: {mu.why}")
        return 0
    if not chosen:
        print(f"no mutant matches {args.pattern!r}", file=sys.stderr)
        return 1
    killed = survived = stale = 0
    with tempfile.TemporaryDirectory(prefix="mutants-") as tmp:
        copy = Path(tmp) / "tree"
        copy_tree(ROOT, copy)
        if not args.no_baseline:
            union = sorted({t for mu in chosen for t in mu.tests})
            res, dt = run_tests(copy, union, args.timeout)
            print(f"baseline (unmutated, {len(union)} test files): {res} in {dt:.0f} s", flush=True)
            if res != "pass":
                print("the baseline is not green: no kill rate", file=sys.stderr)
                return 1
        for mu in chosen:
            target = copy / mu.path
            text = target.read_text()
            if text.count(mu.original) != 1:
                stale += 1
                n = text.count(mu.original)
                print(f"STALE     {mu.name}: snippet found {n} times in {mu.path}", flush=True)
                continue
            target.write_text(text.replace(mu.original, mu.mutated))
            try:
                res, dt = run_tests(copy, mu.tests, args.timeout)
            finally:
                target.write_text(text)
            if res == "pass":
                survived += 1
                verdict = "SURVIVED"
            else:
                killed += 1
                verdict = "killed" + (" (timeout)" if res == "timeout" else "")
            print(f"{verdict:9s} {mu.name} ({dt:.0f} s): {mu.why}", flush=True)
    ran = killed + survived
    rate = 100.0 * killed / ran if ran else 0.0
    print(
        f"mutants: {len(chosen)}, killed {killed}, survived {survived}, stale {stale}; "
        f"kill rate {rate:.1f} % (target {args.target:g} %)"
    )
    return 0 if ran and rate >= args.target and not stale else 1


if __name__ == "__main__":
    sys.exit(main())
