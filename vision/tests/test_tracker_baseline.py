"""Tracking quality gated against the committed baseline (vision/tracker/baseline.json).

Two sequences, both short and at quarter size:

- the synthetic pass of ``vision/tracker/synthetic.py`` (textured soil, round plants, different
  lighting per camera, odometry slip, sonar noise, terrain wobble): owned by the tracker, so it
  changes only with the tracker's code. Always gated.
- a simulator pass (1.2 m at 0.4 m/s, 40 weeds/m^2, ground-truth detections delayed by 0.138 s).
  Gated while the simulator renders exactly the frames the baseline was made on
  (``frames_sha256``); when the simulator changes, the figures move without any change of the
  tracker, so the test is skipped with the instruction to regenerate the baseline.

A change that makes an RMSE worse by more than 10 % (+0.2 px for the noise of a short run),
loses hand-overs or treats a crop fails here. After an improvement, regenerate the file with
``python -m sim.tracker_eval --write-baseline`` and commit it.
"""

from __future__ import annotations

import json

import pytest

from sim.tracker_eval import (
    BASELINE_METRICS,
    BASELINE_PATH,
    BASELINE_SEQUENCE,
    SYNTHETIC_SETTINGS,
    run_baseline_sequence,
    run_synthetic_baseline,
)
from unitconfig import load_unit_config

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def baseline() -> dict:
    return json.loads(BASELINE_PATH.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def synthetic() -> dict:
    return run_synthetic_baseline(load_unit_config())


@pytest.fixture(scope="module")
def simulated(baseline) -> dict:
    res = run_baseline_sequence(load_unit_config())
    if res["frames_sha256"] != baseline["simulator"]["frames_sha256"]:
        pytest.skip(
            "the simulator renders the baseline pass differently than when the baseline was "
            "made; regenerate it: python -m sim.tracker_eval --write-baseline"
        )
    return res


def test_baseline_file_matches_the_sequences(baseline) -> None:
    assert baseline["simulator"]["sequence"] == BASELINE_SEQUENCE
    assert baseline["synthetic"]["settings"] == SYNTHETIC_SETTINGS
    for part in ("simulator", "synthetic"):
        assert set(baseline[part]["metrics"]) == set(BASELINE_METRICS)


@pytest.mark.parametrize("metric", BASELINE_METRICS)
def test_synthetic_tracking_error_not_worse(baseline, synthetic, metric) -> None:
    limit = baseline["synthetic"]["metrics"][metric] * 1.10 + 0.2
    assert synthetic[metric] <= limit, f"{metric} {synthetic[metric]:.2f} px > {limit:.2f} px"


def test_synthetic_handovers_and_decisions_not_worse(baseline, synthetic) -> None:
    assert synthetic["handovers"] >= baseline["synthetic"]["handovers"] - 1
    assert synthetic["crops_as_weed"] <= baseline["synthetic"]["crops_as_weed"]
    # the hand-over must remove the drift it sees (the synthetic odometry slips 2 %)
    assert synthetic["handover_rmse_px"] < synthetic["pre_handover_rmse_px"]


@pytest.mark.parametrize("metric", BASELINE_METRICS)
def test_simulated_tracking_error_not_worse(baseline, simulated, metric) -> None:
    limit = baseline["simulator"]["metrics"][metric] * 1.10 + 0.2
    assert simulated[metric] <= limit, f"{metric} {simulated[metric]:.2f} px > {limit:.2f} px"


def test_simulated_handovers_and_classification_not_worse(baseline, simulated) -> None:
    assert simulated["handovers"] >= baseline["simulator"]["handovers"] - 1
    assert simulated["crops_as_weeds"] <= baseline["simulator"]["crops_as_weeds"]
    # the paper: about 2 px intra-camera at full resolution with its 3-D tracker; this planar
    # tracker with a per-object height stays within a few pixels (about 1-2 mm on the ground)
    assert simulated["intra_rmse_px"] < 8.0
