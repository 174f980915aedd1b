"""The sidecar end to end: simulated pass -> tracker -> Bayes -> control -> targets over Zenoh.

Tolerances. A target is right when the tool touches the plant at the predicted time: along x the
plant's stem is within the plant's radius plus the tool's (the 30 mm spray spot: 15 mm; the 10 mm
bolt: 5 mm) of the tool; across, the lane is the one nearest the plant, or the neighbouring one
when the plant is within 8 mm of the boundary between the two (the tracker's lateral error at
the tools is a few mm). At least 80 % of targets must be right, the median along-x error must stay
under 6 mm (the tracker is precise, not just lucky with large plants), and no target may hit a
crop (the paper's first requirement: no crop treated).
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import threading
from types import SimpleNamespace

import numpy as np
import pytest

from gateway.messages import TargetMessage, decode_target
from sim.tracker_eval import score_targets
from sim.truth_detector import TruthDetector
from testkit.ports import free_port
from unitconfig import load_unit_config
from vision.delays import DelayInjector
from vision.sidecar import Sidecar, main, zenoh_config

SPEED_MPS = 0.4
SCALE = 0.25


@pytest.fixture(scope="module")
def cfg():
    return load_unit_config()


@pytest.mark.slow
def test_simulated_pass_targets_weeds_not_crops_over_zenoh(cfg, caplog) -> None:
    from sim import Scenario, World

    caplog.set_level(logging.INFO)
    import zenoh

    port = free_port()
    sub_conf = zenoh_config(cfg.endpoints.zenoh, listen=[f"tcp/127.0.0.1:{port}"], connect=[])
    pub_conf = zenoh_config(cfg.endpoints.zenoh, listen=[], connect=[f"tcp/127.0.0.1:{port}"])
    received: list[TargetMessage] = []
    lock = threading.Lock()
    enough = threading.Event()
    want = {"n": None}

    def on_sample(sample) -> None:
        with lock:
            received.append(decode_target(bytes(sample.payload)))
            if want["n"] is not None and len(received) >= want["n"]:
                enough.set()

    scenario = Scenario.model_validate(
        {"seed": 5, "distance_m": 1.8, "scale": SCALE, "weed_density_per_m2": 40,
         "speed": {"kind": "constant", "speed_mps": SPEED_MPS}}
    )  # fmt: skip
    world = World(cfg, scenario)
    with zenoh.open(sub_conf) as session:
        sub = session.declare_subscriber(f"weeder/{cfg.unit.name}/targets", on_sample)
        counters = main(
            cfg, world, SCALE, TruthDetector(label_flip=0.05, seed=2), pub_conf,
            wait_subscriber_s=10.0,
        )  # fmt: skip
        published = counters["sidecar"]["published"]
        with lock:
            want["n"] = published
            if len(received) >= published:
                enough.set()
        assert enough.wait(10.0), f"{len(received)} of {published} targets arrived"
        sub.undeclare()
    assert "publishing targets on weeder/unit1/targets" in caplog.text
    assert published == len(received) and published > 0
    assert sorted(m.seq for m in received) == [m.seq for m in sorted(received, key=lambda m: m.seq)]
    results = score_targets(cfg, world, scenario.t0_ns, received)
    assert len(results) >= 4  # weeds that reach the tools before the pass ends
    crops = [(m.id, p.plant_id) for m, p, dx, _ in results if p.cls == "crop" and abs(dx) < 20]
    assert crops == [], f"targets on crops: {crops}"
    good = [
        (m, dx)
        for m, p, dx, lane_ok in results
        if lane_ok
        and abs(dx) <= np.sqrt(p.area_mm2 / np.pi) + (15.0 if m.list.value == "spray" else 5.0)
    ]
    assert len(good) >= 0.8 * len(results), [
        (m.id, m.list.value, round(dx, 1)) for m, _, dx, _ in results
    ]
    assert float(np.median([abs(dx) for _, _, dx, _ in results])) < 6.0
    # both tools were used: large weeds sprayed, small ones stamped
    assert {m.list.value for m, *_ in results} >= {"spray", "front_stamp"}
    small = [m for m, p, *_ in results if m.size_mm2 < cfg.tool_choice.spray_min_area_mm2]
    assert all(m.list.value != "spray" for m in small)


def test_bad_frames_are_rejected_and_logged(cfg, caplog) -> None:
    caplog.set_level(logging.WARNING)
    car = Sidecar(cfg, TruthDetector(), camera_scale=SCALE, delay=DelayInjector(0.0))
    bad = SimpleNamespace(
        camera_id=9, frame_id=1, t_exposure_ns=1, image=np.zeros((4, 4, 3), np.uint8)
    )
    assert car.process(bad) == []
    assert car.counters.rejected_frames == 1 and "frame rejected" in caplog.text
    car.close()
    with pytest.raises(ValueError, match="detection"):
        Sidecar(cfg, TruthDetector(), detection="magic")
    with pytest.raises(ValueError, match="detector"):
        Sidecar(cfg, object())


@pytest.mark.process
def test_entry_point_help_runs(tmp_path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "vision.sidecar", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0
    assert "--source" in out.stdout and "--detector" in out.stdout
    # a bad [tracker] table: exit status 2 and one line naming the file, line and key
    from unitconfig import DEFAULT_CONFIG_PATH

    bad = tmp_path / "unit.toml"
    bad.write_text(
        DEFAULT_CONFIG_PATH.read_text(encoding="utf-8").replace("min_ncc = 0.6", "min_ncc = 7.0"),
        encoding="utf-8",
    )
    out = subprocess.run(
        [sys.executable, "-m", "sim.sidecar", "--config", str(bad), "--detector", "truth"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 2
    assert "unit.toml:" in out.stderr and "tracker.min_ncc" in out.stderr
    # the same configuration helper the entry point uses: peer mode, no multicast
    conf = zenoh_config(load_unit_config().endpoints.zenoh, listen=[], connect=[])
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False


@pytest.mark.process
def test_the_simulator_is_offered_by_sim_sidecar_only(tmp_path) -> None:
    """``python -m vision.sidecar`` has the unit's cameras and the model; the simulator's cameras
    and truth detector come with ``python -m sim.sidecar``, which has every flag of the first."""
    live = subprocess.run([sys.executable, "-m", "vision.sidecar", "--help"],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    simulated = subprocess.run([sys.executable, "-m", "sim.sidecar", "--help"],
                               capture_output=True, text=True, timeout=60)  # fmt: skip
    assert live.returncode == 0 and simulated.returncode == 0
    assert "{camera,replay}" in live.stdout and "{model}" in live.stdout
    assert "{sim,replay,camera}" in simulated.stdout and "{model,truth}" in simulated.stdout
    flags = {w.strip("[],") for w in live.stdout.split() if w.startswith(("--", "[--"))}
    assert flags and all(f in simulated.stdout for f in flags)
    refused = subprocess.run(
        [sys.executable, "-m", "vision.sidecar", "--source", "sim"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert refused.returncode == 2 and "invalid choice: 'sim'" in refused.stderr
    # a bad [tracker] table through the live entry point: the same one-line error
    from unitconfig import DEFAULT_CONFIG_PATH

    bad = tmp_path / "unit.toml"
    bad.write_text(
        DEFAULT_CONFIG_PATH.read_text(encoding="utf-8").replace("min_ncc = 0.6", "min_ncc = 7.0"),
        encoding="utf-8",
    )
    out = subprocess.run([sys.executable, "-m", "vision.sidecar", "--config", str(bad)],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert out.returncode == 2
    assert "unit.toml:" in out.stderr and "tracker.min_ncc" in out.stderr


@pytest.mark.process
def test_entry_point_runs_a_short_simulated_pass() -> None:
    port = free_port()
    out = subprocess.run(
        [sys.executable, "-m", "sim.sidecar", "--source", "sim", "--distance-m", "0.3",
         "--scale", "0.25", "--detector", "truth", "--t0", "now", "--realtime",
         "--clock", "monotonic", "--listen", f"tcp/127.0.0.1:{port}"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert "publishing targets on weeder/unit1/targets" in out.stderr
    assert "sidecar started" in out.stderr and "done:" in out.stderr


def test_threaded_detection_service_feeds_the_tracker(cfg) -> None:
    from sim import Scenario, World

    sc = Scenario.model_validate({"seed": 5, "distance_m": 0.35, "scale": SCALE})
    with World(cfg, sc) as world:
        car = Sidecar(cfg, TruthDetector(), camera_scale=SCALE, detection="threaded")
        try:
            for f in world.frames():
                car.process(f)
        finally:
            car.close()
    assert car.counters.results > 0
    assert car.tracker.counters.created > 0
    assert car.tracker.counters.rejected_results == 0
