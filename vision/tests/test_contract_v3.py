"""Model contract v3 (stems): a second stem model built with onnx.helper plugs in and gives
plants with their stems; models and metadata off the contract are refused with a message naming
what is wrong."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from vision import ContractError, Detector, VisionConfig
from vision.stems import StemModel, load_any_model
from vision.tests.synthetic import draw_scene
from vision.tests.test_contract_v2 import nir_pixel_model

META = {
    "contract_version": 3,
    "classes": ["crop", "weed"],
    "stem_classes": ["crop", "weed"],
    "input_mm_per_px": 0.5,
    "size_multiple": 4,
    "output_stride": 2,
    "decode": {"stem_threshold": 0.3, "stem_min_distance_mm": 4.0, "vote_radius_mm": 30.0},
}


def _save(tmp_path: Path, model: onnx.ModelProto, **meta: object) -> Path:
    path = tmp_path / "stems.onnx"
    onnx.save(model, path)
    path.with_suffix(".json").write_text(json.dumps({**META, **meta}))
    return path


def nir_stem_model(
    *,
    stem_channels: int = 2,
    offset_channels: int = 2,
    stems_name: str = "stems",
    offsets_name: str = "offsets",
    stem_gain: float = 1.0,
    stride: int = 2,
) -> onnx.ModelProto:
    """A hand-made contract-v3 model, at 1/stride of the input:

    - scores: P(crop) = sigmoid(40 * (mean NIR - 0.5)) (classes ``["crop", "weed"]``);
    - stems: the vegetation (NIR above 0.42) blurred three times by a 9 x 9 mean, mapped to
      ``b / (b + 0.01)`` in [0, 1]: it peaks at the middle of each plant; the same map for both
      stem classes;
    - offsets: zero (every pixel votes for the place it lies at).
    """
    c = lambda name, v: numpy_helper.from_array(np.asarray(v), name)  # noqa: E731
    n = helper.make_node
    blur = {"kernel_shape": [9, 9], "pads": [4, 4, 4, 4], "count_include_pad": 1}
    nodes = [
        n("Slice", ["image", "c3", "c4", "ax1"], ["nir"]),
        n("AveragePool", ["nir"], ["pooled"], kernel_shape=[stride] * 2, strides=[stride] * 2),
        n("Sub", ["pooled", "thr"], ["d"]),
        n("Mul", ["d", "gain"], ["z"]),
        n("Neg", ["z"], ["mz"]),
        n("Concat", ["z", "mz"], ["logits"], axis=1),
        n("Softmax", ["logits"], ["scores"], axis=1),
        n("Sub", ["pooled", "veg"], ["v0"]),
        n("Relu", ["v0"], ["v"]),
        n("AveragePool", ["v"], ["b1"], **blur),
        n("AveragePool", ["b1"], ["b2"], **blur),
        n("AveragePool", ["b2"], ["b3"], **blur),
        n("Add", ["b3", "eps"], ["den"]),
        n("Div", ["b3", "den"], ["s1"]),
        n("Mul", ["s1", "sgain"], ["s"]),
        n("Concat", ["s"] * stem_channels, [stems_name], axis=1),
        n("Mul", ["pooled", "zero"], ["o"]),
        n("Concat", ["o"] * offset_channels, [offsets_name], axis=1),
    ]
    inits = [
        c("c3", np.array([3], np.int64)),
        c("c4", np.array([4], np.int64)),
        c("ax1", np.array([1], np.int64)),
        c("thr", np.float32(0.5)),
        c("gain", np.float32(40.0)),
        c("veg", np.float32(0.42)),
        c("eps", np.float32(0.01)),
        c("sgain", np.float32(stem_gain)),
        c("zero", np.float32(0.0)),
    ]
    hw = ["h", "w"]
    graph = helper.make_graph(
        nodes,
        "nir_stems",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 4, "H", "W"])],
        [
            helper.make_tensor_value_info("scores", TensorProto.FLOAT, [1, 2, *hw]),
            helper.make_tensor_value_info(stems_name, TensorProto.FLOAT, [1, stem_channels, *hw]),
            helper.make_tensor_value_info(
                offsets_name, TensorProto.FLOAT, [1, offset_channels, *hw]
            ),
        ],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def test_second_stem_model_plugs_in_by_configuration_and_gives_stems(tmp_path):
    path = _save(tmp_path, nir_stem_model())
    model = load_any_model(path)
    assert isinstance(model, StemModel) and model.contract_version == 3
    assert model.stem_classes == ["crop", "weed"] and model.decode["vote_radius_mm"] == 30.0
    # a bright-NIR plant (crop for this model) touching a dim one (weed): two plants, two stems
    image, nir, truth = draw_scene([(120, 120, 40, 25, 0), (178, 120, 20, 15, 0)])
    nir[truth == 2] = 115
    det = Detector(
        VisionConfig(model_path=str(path), ndvi_threshold=0.1), mm_per_px=0.5, width_px=320
    )
    assert det.stemwise and not det.pixelwise
    result = det.detect(image, nir, frame_id=7, t_exposure_ns=123456789, camera_id=1)
    by_x = sorted(result.detections, key=lambda d: d.centroid_px[0])
    assert [d.label for d in by_x] == ["crop", "weed"]
    crop, weed = by_x
    assert all(d.frame_id == 7 and d.t_exposure_ns == 123456789 for d in by_x)
    assert abs(crop.area_px - int((truth == 1).sum())) < 0.1 * crop.area_px
    # the crop's stem is the peak of the stem map at its middle; the weed's the median of its
    # pixels' votes (no peak of its own: its bump is lost in the crop's slope)
    assert np.hypot(crop.stem_px[0] - 120, crop.stem_px[1] - 120) < 3.0
    assert np.hypot(weed.stem_px[0] - 180, weed.stem_px[1] - 120) < 4.0


@pytest.mark.parametrize(
    ("kwargs", "meta", "expected"),
    [
        (
            {"stems_name": "heat"},
            {},
            "no output named 'stems' (found ['heat', 'offsets', 'scores'])",
        ),
        ({"offsets_name": "vectors"}, {}, "no output named 'offsets'"),
        ({"stem_channels": 3}, {}, "output 'stems' channels: 3 in the model, 2 for"),
        ({"offset_channels": 1}, {}, "output 'offsets' channels: 1 in the model, 2 for (dx, dy)"),
        ({"stem_gain": 5.0}, {}, "output 'stems' must lie in [0, 1]"),
        ({"stride": 4}, {}, "output 'scores' has shape [1, 2, 4, 6], expected [1, 2, 8, 12]"),
        ({}, {"stem_classes": None}, "key 'stem_classes': expected a non-empty list"),
        ({}, {"stem_classes": ["crop", "grass"]}, "['grass'] are not in 'classes'"),
        ({}, {"decode": {"stem_threshold": 1.5}}, "key 'decode.stem_threshold': expected a number"),
        ({}, {"decode": {"radius": 3}}, "key 'decode': unknown key(s) ['radius']"),
        ({}, {"contract_version": 4}, "key 'contract_version': expected 1 or 2 or 3, got 4"),
        ({}, {"output_stride": 3}, "must divide size_multiple 4, got 3"),
    ],
    ids=[
        "stems-name",
        "offsets-name",
        "stem-channels",
        "offset-channels",
        "stems-range",
        "stride",
        "stem-classes",
        "stem-class-names",
        "threshold",
        "decode-key",
        "version",
        "stride-divides",
    ],
)
def test_stem_models_off_contract_are_refused_saying_what_differs(tmp_path, kwargs, meta, expected):
    path = _save(tmp_path, nir_stem_model(**kwargs), **meta)
    with pytest.raises(ContractError) as err:
        load_any_model(path)
    assert expected in str(err.value)
    assert str(tmp_path) in str(err.value)


def test_v2_and_v3_models_are_not_taken_for_each_other(tmp_path):
    path = _save(tmp_path, nir_stem_model(), contract_version=2)
    with pytest.raises(ContractError) as err:
        StemModel(path)
    assert "key 'contract_version': expected 3, got 2" in str(err.value)
    # a pixel-wise (v2) graph under v3 metadata: no stems, no offsets
    path = _save(tmp_path, nir_pixel_model())
    with pytest.raises(ContractError) as err:
        load_any_model(path)
    assert "no output named 'stems' (found ['scores'])" in str(err.value)
    assert "no output named 'offsets'" in str(err.value)
