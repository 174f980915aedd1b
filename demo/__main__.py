"""``make demo``: the simulated field in closed loop on the embedded default unit.

python -m demo [--clock wall|virtual] [--config config/unit.toml] [--seed 3] [--distance-m 5]
               [--speed-mps 0.2] [--detector model|truth]

``--clock wall`` (the default) runs the live processes over Zenoh and Modbus TCP on the PC's
clock, the integrator's view of the stack: a demonstration that the deployed pieces work
together, in real time. It stays ``make demo``'s default because that is what a user shown the
system wants to see working. ``--clock virtual`` runs the same code in one process on simulated
time (``demo.virtual``): reproducible byte for byte, and on a slow or shared machine it is not
starved by the load (a wall run can miss targets when rendering and detection fall behind real
time); tests and experiments use it.
"""

from __future__ import annotations

import argparse
import logging
import sys
from dataclasses import fields
from pathlib import Path

from demo.closed_loop import DemoOptions, run
from demo.virtual import run_virtual
from gateway.config import GatewayConfig
from unitconfig import ConfigError, load_unit_config
from vision.tracker.config import TrackerConfig


def main(argv: list[str] | None = None) -> int:
    d = DemoOptions()
    ap = argparse.ArgumentParser(prog="python -m demo", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--clock", default=d.clock, choices=("wall", "virtual"),
        help="wall: live processes over Zenoh and Modbus TCP in real time (default); virtual: "
        "the same code in one process on simulated time, reproducible",
    )  # fmt: skip
    ap.add_argument("--config", help="unit configuration file (default: config/unit.toml)")
    ap.add_argument("--seed", type=int, default=d.seed, help=f"field seed (default {d.seed})")
    ap.add_argument("--distance-m", type=float, default=d.distance_m, help="pass length, m")
    ap.add_argument("--speed-mps", type=float, default=d.speed_mps, help="driving speed, m/s")
    ap.add_argument(
        "--frame-rate-hz", type=float, default=d.frame_rate_hz, help="frames/s per camera"
    )
    ap.add_argument("--scale", type=float, default=d.scale, help="image scale (1 = 1296x966)")
    ap.add_argument("--stage", default=d.stage, choices=("2-leaf", "4-leaf", "mature"))
    ap.add_argument("--terrain", default=d.terrain, choices=("flat", "rough"))
    ap.add_argument(
        "--detector", default=d.detector, choices=("model", "truth"),
        help="plant detector: the ONNX model, or the simulator's truth (checks the rest)",
    )  # fmt: skip
    ap.add_argument(
        "--truth-label-flip", type=float, default=d.truth_label_flip,
        help="--detector truth: chance that a label is swapped (default "
        f"{d.truth_label_flip:g}; 0: detection out of the picture)",
    )  # fmt: skip
    ap.add_argument(
        "--live-render", dest="prerender", action="store_false",
        help="render the frames during the pass (default: before it, so rendering does not "
        "compete with the pipeline for the CPU)",
    )  # fmt: skip
    ap.add_argument(
        "--modbus-rtt-us", type=float, default=d.modbus_rtt_us,
        help=f"virtual clock: Modbus round trip, us (default {d.modbus_rtt_us:g})",
    )  # fmt: skip
    ap.add_argument(
        "--zenoh-latency-us", type=float, default=d.zenoh_latency_us,
        help=f"virtual clock: Zenoh delivery delay, us (default {d.zenoh_latency_us:g})",
    )  # fmt: skip
    ap.add_argument("--out", type=Path, default=d.out_dir, help="output folder")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    if not 0.0 <= args.truth_label_flip <= 1.0:
        ap.error(f"--truth-label-flip {args.truth_label_flip:g}: expected a probability, 0 to 1")
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    try:
        cfg = load_unit_config(args.config)
        # the parts' tables, checked before anything starts (a bad one is one message, not a
        # part that exits early)
        GatewayConfig.from_unit_config(cfg)
        cfg.section("tracker", TrackerConfig)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return 2
    known = {f.name for f in fields(DemoOptions)}
    opts = DemoOptions(
        **{k: v for k, v in vars(args).items() if k in known},
        out_dir=args.out,
    )
    (run_virtual if opts.clock == "virtual" else run)(cfg, opts)
    return 0


if __name__ == "__main__":
    sys.exit(main())
