"""Model contract v2: a second pixel-wise model built with onnx.helper plugs in; bad ones are
refused with a message saying what differs; v1 models still load."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from vision import ContractError, Detector, VisionConfig
from vision.classifier import Classifier, PixelClassifier, load_model
from vision.config import MODELS_DIR
from vision.tests.synthetic import draw_scene

META = {"contract_version": 2, "input_mm_per_px": 0.5, "size_multiple": 4, "output_stride": 2}


def _save(tmp_path: Path, model: onnx.ModelProto, classes: list[str], **meta: object) -> Path:
    path = tmp_path / "pixel.onnx"
    onnx.save(model, path)
    path.with_suffix(".json").write_text(json.dumps({**META, "classes": classes, **meta}))
    return path


def nir_pixel_model(
    *,
    input_name: str = "image",
    channels: int = 4,
    spatial: tuple[object, object] = ("H", "W"),
    dtype: int = TensorProto.FLOAT,
    n_out: int = 2,
    stride: int = 2,
    softmax: bool = True,
    output_name: str = "scores",
) -> onnx.ModelProto:
    """Per pixel, at 1/stride of the input: P(class 0) = sigmoid(40 * (mean NIR - 0.5)).

    Its classes in the metadata used below are ``["crop", "weed"]``: bright NIR is crop, dim
    NIR is weed (the reverse of the committed model's class order, which starts with soil).
    """
    c = lambda name, v: numpy_helper.from_array(np.asarray(v), name)  # noqa: E731
    n = helper.make_node
    nodes = [
        n("Cast", [input_name], ["x"], to=TensorProto.FLOAT),
        n("Slice", ["x", "c3", "c4", "ax1"], ["nir"]),
        n("AveragePool", ["nir"], ["pooled"], kernel_shape=[stride, stride], strides=[stride] * 2),
        n("Sub", ["pooled", "thr"], ["d"]),
        n("Mul", ["d", "gain"], ["z"]),
        n("Neg", ["z"], ["mz"]),
        n("Concat", ["z", "mz"] + ["mz"] * (n_out - 2), ["logits"], axis=1),
        n(
            "Softmax" if softmax else "Identity",
            ["logits"],
            [output_name],
            **({"axis": 1} if softmax else {}),
        ),
    ]
    inits = [
        c("c3", np.array([3], np.int64)),
        c("c4", np.array([4], np.int64)),
        c("ax1", np.array([1], np.int64)),
        c("thr", np.float32(0.5)),
        c("gain", np.float32(40.0)),
    ]
    graph = helper.make_graph(
        nodes,
        "nir_pixels",
        [helper.make_tensor_value_info(input_name, dtype, [1, channels, *spatial])],
        [helper.make_tensor_value_info(output_name, TensorProto.FLOAT, [1, n_out, "h", "w"])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def test_second_pixel_model_plugs_in_by_configuration(tmp_path):
    path = _save(tmp_path, nir_pixel_model(), ["crop", "weed"])
    model = load_model(path)
    assert isinstance(model, PixelClassifier)
    assert model.classes == ["crop", "weed"] and model.output_stride == 2
    # a bright-NIR plant (crop for this model) touching a dim one (weed): two plants, not one
    image, nir, truth = draw_scene([(120, 120, 40, 25, 0), (178, 120, 20, 15, 0)])
    nir[truth == 2] = 115
    det = Detector(
        VisionConfig(model_path=str(path), ndvi_threshold=0.1),
        mm_per_px=0.5 * 320 / 320,
        width_px=320,
    )
    result = det.detect(image, nir, frame_id=7, t_exposure_ns=123456789, camera_id=1)
    by_x = sorted(result.detections, key=lambda d: d.centroid_px[0])
    assert [d.label for d in by_x] == ["crop", "weed"]
    assert all(d.confidence > 0.9 for d in by_x)
    assert all(d.frame_id == 7 and d.t_exposure_ns == 123456789 for d in by_x)
    crop, weed = by_x
    assert abs(crop.area_px - int((truth == 1).sum())) < 0.1 * crop.area_px
    assert weed.box_px[0] >= 150  # the weed's box starts where the crop ends


def test_the_image_is_resampled_to_the_models_resolution(tmp_path):
    """An image at half the model's mm/px is halved before the model (same plants found)."""
    path = _save(tmp_path, nir_pixel_model(), ["crop", "weed"], input_mm_per_px=1.0)
    image, nir, truth = draw_scene([(120, 120, 40, 25, 0), (230, 120, 20, 15, 0)])
    nir[truth == 2] = 115
    det = Detector(
        VisionConfig(model_path=str(path), ndvi_threshold=0.1), mm_per_px=0.5, width_px=320
    )
    labels = sorted((d.centroid_px[0], d.label) for d in det.detect(image, nir).detections)
    assert [lab for _, lab in labels] == ["crop", "weed"]


def test_v1_models_still_load_and_classify_components():
    model = load_model(MODELS_DIR / "crop_weed_v1.onnx")
    assert isinstance(model, Classifier) and model.contract_version == 1
    det = Detector(classifier=model)
    assert not det.pixelwise
    image, nir, _ = draw_scene([(120, 120, 40, 25, 0)])
    result = det.detect(image, nir)
    assert len(result.detections) == 1 and result.detections[0].label in ("crop", "weed")


@pytest.mark.parametrize(
    ("kwargs", "classes", "meta", "expected"),
    [
        ({"input_name": "rgbn"}, ["crop", "weed"], {}, "no input named 'image' (found ['rgbn'])"),
        ({"channels": 5}, ["crop", "weed"], {}, "input 'image' shape: expected [1, 4, H, W]"),
        ({"spatial": (64, 64)}, ["crop", "weed"], {}, "with H and W dynamic, got [1, 4, 64, 64]"),
        (
            {"dtype": TensorProto.DOUBLE},
            ["crop", "weed"],
            {},
            "input 'image' dtype: expected tensor(float), got tensor(double)",
        ),
        ({"n_out": 3}, ["crop", "weed"], {}, "class count: 3 in the model, 2 in the metadata"),
        ({"output_name": "probabilities"}, ["crop", "weed"], {}, "no output named 'scores'"),
        ({"softmax": False}, ["crop", "weed"], {}, "must be probabilities per pixel"),
        ({"stride": 4}, ["crop", "weed"], {}, "has shape [1, 2, 4, 6], expected [1, 2, 8, 12]"),
        ({}, ["crop", "grass"], {}, "must contain ['crop', 'weed'], missing ['weed']"),
        ({}, ["crop", "weed"], {"input_mm_per_px": 0}, "key 'input_mm_per_px': expected a number"),
        ({}, ["crop", "weed"], {"size_multiple": 0}, "key 'size_multiple': expected an integer"),
        ({}, ["crop", "weed"], {"output_stride": 3}, "must divide size_multiple 4, got 3"),
        ({}, ["crop", "weed"], {"contract_version": 3}, "expected 1 or 2, got 3"),
    ],
    ids=[
        "input-name",
        "channels",
        "static-size",
        "dtype",
        "class-count",
        "output-name",
        "logits",
        "stride",
        "class-names",
        "resolution",
        "multiple",
        "stride-divides",
        "version",
    ],
)
def test_pixel_models_off_contract_are_refused_saying_what_differs(
    tmp_path, kwargs, classes, meta, expected
):
    path = _save(tmp_path, nir_pixel_model(**kwargs), classes, **meta)
    with pytest.raises(ContractError) as err:
        load_model(path)
    assert expected in str(err.value)
    assert str(tmp_path) in str(err.value)


def test_a_v2_model_is_not_taken_for_v1_and_the_reverse(tmp_path):
    path = _save(tmp_path, nir_pixel_model(), ["crop", "weed"])
    with pytest.raises(ContractError, match="key 'contract_version': expected 1, got 2"):
        Classifier(path)
    v1 = MODELS_DIR / "crop_weed_v1.onnx"
    with pytest.raises(ContractError, match="expected 2, got 1"):
        PixelClassifier(v1)


def test_post_processing_settings_move_pixels_and_plants_to_weed(tmp_path):
    path = _save(tmp_path, nir_pixel_model(), ["crop", "weed"])
    image, nir, truth = draw_scene([(120, 120, 40, 25, 0), (178, 120, 20, 15, 0)])
    nir[truth == 2] = 115

    def area(**settings):
        cfg = VisionConfig(model_path=str(path), ndvi_threshold=0.1, **settings)
        det = Detector(cfg, mm_per_px=0.5, width_px=320)
        out = {"crop": 0, "weed": 0}
        for d in det.detect(image, nir).detections:
            out[d.label] += d.area_px
        return out

    plain = area()
    assert plain["crop"] > 0 and plain["weed"] > 0
    assert area(share_blur_mm=1.0)["crop"] > 0.8 * plain["crop"]
    # a lower threshold on the weed share moves the crop's outline (mixed with soil) to weed
    low = area(weed_share_threshold=0.01)
    assert low["weed"] > plain["weed"] and low["crop"] < plain["crop"]
    # the crop is certain (mean share ~ 0.99) but not certain enough for a bar of 1: all weed
    assert area(min_crop_confidence=1.0) == {"crop": 0, "weed": plain["crop"] + plain["weed"]}
