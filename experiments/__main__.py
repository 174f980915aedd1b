"""``python -m experiments``: the paper's experiments on the simulated unit, on virtual time.

    python -m experiments                  # everything: table5 leaves table6 learned delay tracking
    python -m experiments table5 leaves    # some of them
    python -m experiments --quick table5   # short passes (a smoke run, not figures to publish)

Every pass runs the real sidecar, gateway, clock sync and ST program on one simulated clock
(``python -m demo --clock virtual``), at the unit file's frame rate and resolution unless
``--scale`` or ``--frame-rate-hz`` say otherwise; the report states both. Results go to
``--out`` (default ``out/experiments``): ``experiments.md``, ``experiments.json``, PNG figures,
and one JSON file per pass under ``passes/`` (an interrupted run resumes from them).
"""

from __future__ import annotations

import argparse
import datetime as dt
import logging
import os
import platform
import signal
import sys
import time
from dataclasses import replace
from pathlib import Path

from experiments import cells as C
from experiments.report import write
from experiments.runner import run_cells

EXPERIMENTS = ("table5", "leaves", "table6", "learned", "delay", "tracking")
REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments", description=__doc__.splitlines()[0])
    ap.add_argument("which", nargs="*", help=f"experiments to run: {', '.join(EXPERIMENTS)} (all)")
    ap.add_argument("--config", help="unit configuration file (default: config/unit.toml)")
    ap.add_argument("--out", type=Path, default=REPO / "out" / "experiments", help="output folder")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")
    ap.add_argument("--quick", action="store_true", help="short passes, 10 weeds a cell")
    ap.add_argument("--scale", type=float, default=None, help="image scale (default: the unit's)")
    ap.add_argument("--frame-rate-hz", type=float, default=None, help="default: the unit's")
    ap.add_argument("--speeds", type=float, nargs="*", help="only these speeds (table5, leaves)")
    ap.add_argument("--no-resume", action="store_true", help="run every pass again")
    ap.add_argument(
        "--report-only", action="store_true",
        help="run nothing: the tables of the passes already kept in --out (cells without all "
        "their passes are marked)",
    )  # fmt: skip
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    from unitconfig import ConfigError, load_unit_config

    try:
        cfg = load_unit_config(args.config)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return 2
    unknown = sorted(set(args.which) - set(EXPERIMENTS))
    if unknown:
        ap.error(f"unknown experiment {', '.join(unknown)}: expected {', '.join(EXPERIMENTS)}")
    which = args.which or list(EXPERIMENTS)
    q = args.quick
    cells: list[C.Cell] = []
    if "table5" in which:
        speeds = tuple(args.speeds) if args.speeds else C.TABLE5_SPEEDS_MPS
        cells += C.table5_cells(speeds=speeds, quick=q)
    if "leaves" in which:
        speeds = tuple(args.speeds) if args.speeds else C.LEAF_SPEEDS_MPS
        cells += C.leaf_cells(speeds=speeds, quick=q)
    if "table6" in which:
        cells += C.table6_cells(quick=q)
    if "learned" in which:
        cells += C.table6_cells(detector="model", quick=q)
    if "delay" in which:
        cells += C.delay_cells(cfg, quick=q)
    scale = args.scale if args.scale is not None else 1.0
    cells = [
        replace(c, base=replace(c.base, scale=scale, frame_rate_hz=args.frame_rate_hz))
        for c in cells
    ]
    cam = cfg.detection_camera
    frame_rate = args.frame_rate_hz or cam.frame_rate_hz
    res = f"{round(cam.width_px * scale)}x{round(cam.height_px * scale)}"
    # SIGTERM ends a sweep like Ctrl-C: the workers are stopped, finished passes are kept
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    t0 = time.monotonic()
    try:
        results = run_cells(
            cells, args.out, args.config, jobs=args.jobs, resume=not args.no_resume,
            progress=not args.no_progress and not args.report_only,
            run_missing=not args.report_only,
        )  # fmt: skip
    except KeyboardInterrupt:
        kept = len(list((args.out / "passes").glob("*.json")))
        print(f"\ninterrupted: {kept} finished passes kept in {args.out / 'passes'}; "
              "the same command goes on from there", file=sys.stderr)  # fmt: skip
        return 130
    tracking = []
    if "tracking" in which and not args.report_only:
        from experiments.tracking import run_point, tracking_points

        pts = tracking_points(quick=q)
        for k, p in enumerate(pts):
            print(
                f"tracking {k + 1}/{len(pts)}: {p.figure} {p.stage} {p.terrain} "
                f"{p.speed_mps:g} m/s",
                file=sys.stderr,
            )
            tracking.append(run_point(p, args.config, scale=min(scale, 0.5)))
    wall_min = (time.monotonic() - t0) / 60.0
    how = (
        "report only: the tables of the passes kept in the output folder"
        if args.report_only
        else f"{wall_min:.1f} min wall with {args.jobs} worker processes"
    )
    machine = f"{os.cpu_count()} cores ({platform.processor() or platform.machine()})"
    from sim.scoring import CENTRE_RULES

    centres = sorted(
        {p.get("meta", {}).get("centre", "centroid") for r in results for p in r.passes}
    )
    rule = "; ".join(f"{c}: {CENTRE_RULES.get(c, c)}" for c in centres) or "no pass run"
    command = " ".join(argv if argv is not None else sys.argv[1:])
    header = "\n".join(
        [
            "# Experiments (the paper's section 5, on the simulated unit)",
            "",
            f"Run {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC on {machine}, Python "
            f"{platform.python_version()}; {how}.",
            f"Command: `python -m experiments {command}`",
            f"Frames: {frame_rate:g} frames/s per camera at {res} px (camera 1; the unit file's "
            "rate and resolution unless overridden). Passes on virtual time: the same seeds give "
            "the same figures on any machine.",
            f"Treated (the scoring rule of these passes): {rule}.",
            "",
        ]
    )
    paths = write(results, tracking, args.out, header)
    print(paths["md"].read_text(encoding="utf-8"))
    print(f"\nfiles: {', '.join(str(p) for p in paths.values())}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
