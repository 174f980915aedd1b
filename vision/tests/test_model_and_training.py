"""The committed default model, and the training script's reproducibility (needs the train extra)."""

from __future__ import annotations

import hashlib
import importlib.util
import json

import pytest

from vision import DEFAULT_MODEL_PATH, Classifier
from vision.classifier import PixelClassifier
from vision.config import MODELS_DIR, PIXELWISE_MODEL_PATH
from vision.training.train import HELD_OUT_FROM, TrainSpec, train

HAVE_SKLEARN = importlib.util.find_spec("sklearn") is not None
HAVE_TORCH = importlib.util.find_spec("torch") is not None
V1_MODEL = MODELS_DIR / "crop_weed_v1.onnx"
V2_MODEL = PIXELWISE_MODEL_PATH


def _says_how_it_was_made(path):
    data = path.read_bytes()
    assert len(data) < 1_000_000
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["model"]["sha256"] == hashlib.sha256(data).hexdigest()
    spec = meta["training"]["spec"]
    assert isinstance(spec["seed"], int)
    used = set(spec["train_seeds"]) | set(spec["val_seeds"])
    assert used and max(used) < HELD_OUT_FROM  # held-out seeds never seen by the training
    return meta


def test_committed_pixelwise_model_meets_contract_v2_and_says_how_it_was_made():
    model = PixelClassifier(V2_MODEL)
    assert model.classes == ["soil", "crop", "weed"]
    meta = _says_how_it_was_made(V2_MODEL)
    assert meta["inputs"]["image"]["shape"] == [1, 4, "H", "W"]
    assert meta["input_mm_per_px"] == model.input_mm_per_px > 0


def test_committed_default_model_meets_contract_v1():
    assert DEFAULT_MODEL_PATH == V1_MODEL
    clf = Classifier(V1_MODEL)
    assert clf.classes == ["crop", "weed"] and clf.uses_geometry
    meta = _says_how_it_was_made(V1_MODEL)
    assert meta["inputs"]["patch"]["shape"][1:] == [5, clf.patch_size, clf.patch_size]


def test_spec_refuses_held_out_or_overlapping_seeds():
    with pytest.raises(ValueError, match="held out"):
        TrainSpec(train_seeds=(1, HELD_OUT_FROM))
    with pytest.raises(ValueError, match="overlap"):
        TrainSpec(train_seeds=(1, 2), val_seeds=(2,))
    with pytest.raises(ValueError, match="unknown stages"):
        TrainSpec(stages=("seedling",))


@pytest.mark.skipif(not HAVE_SKLEARN, reason="training needs the train extra (scikit-learn)")
@pytest.mark.filterwarnings("ignore:Stochastic Optimizer")
def test_training_is_reproducible_from_its_seed(tmp_path):
    from unitconfig import load_unit_config

    spec = TrainSpec(
        seed=7,
        train_seeds=(1, 2, 3),
        val_seeds=(500,),
        scales=(0.25,),
        frames_per_seed=2,
        hidden=(8,),
        max_iter=30,
    )
    unit = load_unit_config()
    a = train(unit, spec, tmp_path / "a.onnx")
    b = train(unit, spec, tmp_path / "b.onnx")
    assert (tmp_path / "a.onnx").read_bytes() == (tmp_path / "b.onnx").read_bytes()
    assert a["model"]["sha256"] == b["model"]["sha256"]
    assert a["training"]["spec"]["seed"] == 7 and a["training"]["data"]["train_frames"] == 6
    clf = Classifier(tmp_path / "a.onnx")  # what the script writes meets the contract
    assert clf.classes == ["crop", "weed"]


@pytest.mark.skipif(not HAVE_SKLEARN, reason="training needs the train extra (scikit-learn)")
@pytest.mark.filterwarnings("ignore:Stochastic Optimizer")
def test_training_cli_segments_with_the_vision_overrides(tmp_path):
    from vision.training.objectwise import main

    out = tmp_path / "split.onnx"
    args = ["--out", str(out), "--train-seeds", "1-3", "--val-seeds", "500", "--scales", "0.25"]
    args += ["--frames-per-seed", "2", "--hidden", "8", "--vision", "split_core_mm=3"]
    assert main(args) == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["training"]["vision_config"]["split_core_mm"] == 3.0
    assert Classifier(out).classes == ["crop", "weed"]
    with pytest.raises(SystemExit):
        main(["--vision", "split_core_mm"])  # not key=value


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_TORCH, reason="training needs the train extra (torch)")
def test_pixelwise_training_is_reproducible_from_its_seed(tmp_path):
    from unitconfig import load_unit_config
    from vision.training.pixelwise import PixelSpec, train_pixelwise

    spec = PixelSpec(
        seed=3,
        train_seeds=(1, 2),
        val_seeds=(),
        scales=(0.25,),
        frames_per_seed=1,
        crop_px=64,
        batch=2,
        steps=3,
        threads=1,
    )
    unit = load_unit_config()
    a = train_pixelwise(unit, spec, tmp_path / "a.onnx", validate_after=False)
    b = train_pixelwise(unit, spec, tmp_path / "b.onnx", validate_after=False)
    assert (tmp_path / "a.onnx").read_bytes() == (tmp_path / "b.onnx").read_bytes()
    assert a["model"]["sha256"] == b["model"]["sha256"]
    assert a["training"]["data"]["train_frames"] == 2
    assert a["training"]["export_max_abs_diff"] < 1e-4  # the ONNX graph is the torch network
    model = PixelClassifier(tmp_path / "a.onnx")  # what the script writes meets contract v2
    assert model.classes == ["soil", "crop", "weed"]
