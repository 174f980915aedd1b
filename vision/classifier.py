"""Crop/weed models behind the model contract (``docs/vision-model-contract.md``).

Two versions: v1 (:class:`Classifier`) labels one patch per plant component; v2
(:class:`PixelClassifier`) gives class scores per pixel of the whole image. :func:`load_model`
picks the class by the metadata's ``contract_version``. Any ONNX model that meets a contract plugs
in by configuration (``[vision] model_path``). A model that does not meet it is refused at load
with :class:`ContractError` listing every difference (input names, shapes, dtypes, output shape,
class count, metadata).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from vision.patches import CHANNELS, GEOMETRY
from vision.pixelwise import CHANNELS_V2

logger = logging.getLogger(__name__)

CONTRACT_VERSION = 1
CONTRACT_VERSIONS = (1, 2)
IMAGE_INPUT = "image"
SCORES_OUTPUT = "scores"
PATCH_INPUT = "patch"
GEOMETRY_INPUT = "geometry"
OUTPUT = "probabilities"
REQUIRED_CLASSES = ("crop", "weed")
PATCH_SIZE_RANGE = (8, 256)


class ContractError(ValueError):
    """The model or its metadata does not meet the contract; the message says what differs."""


def _dim_str(shape: list[Any]) -> str:
    return "[" + ", ".join("N" if not isinstance(d, int) or d < 0 else str(d) for d in shape) + "]"


def _is_batch_dim(d: Any) -> bool:
    return not isinstance(d, int) or d < 0


def read_metadata(path: Path, versions: tuple[int, ...] = CONTRACT_VERSIONS) -> dict[str, Any]:
    """Read and check a model's metadata JSON (contract version, class order; for v2 the input
    resolution, size multiple and output stride)."""
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise ContractError(f"{path}: model metadata file not found") from None
    except json.JSONDecodeError as exc:
        raise ContractError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg})") from None
    if not isinstance(meta, dict):
        raise ContractError(f"{path}: expected a JSON object, got {type(meta).__name__}")
    problems = []
    version = meta.get("contract_version")
    if version not in versions:
        expected = " or ".join(str(v) for v in versions)
        problems.append(f"key 'contract_version': expected {expected}, got {version!r}")
    if version == 2 and 2 in versions:
        problems.extend(_v2_metadata_problems(meta))
    classes = meta.get("classes")
    if (
        not isinstance(classes, list)
        or len(classes) < 2
        or not all(isinstance(c, str) and c for c in classes)
        or len(set(classes)) != len(classes)
    ):
        problems.append(
            f"key 'classes': expected a list of at least 2 distinct names, got {classes!r}"
        )
    else:
        missing = [c for c in REQUIRED_CLASSES if c not in classes]
        if missing:
            problems.append(
                f"key 'classes': must contain {list(REQUIRED_CLASSES)}, missing {missing}"
            )
    if problems:
        raise ContractError(f"{path}: " + "; ".join(problems))
    return meta


def _v2_metadata_problems(meta: dict[str, Any]) -> list[str]:
    problems = []
    mmpp = meta.get("input_mm_per_px")
    if isinstance(mmpp, bool) or not isinstance(mmpp, int | float) or not 0 < mmpp < 100:
        problems.append(f"key 'input_mm_per_px': expected a number in (0, 100), got {mmpp!r}")
    multiple = meta.get("size_multiple")
    ok_multiple = (
        isinstance(multiple, int) and not isinstance(multiple, bool) and 1 <= multiple <= 256
    )
    if not ok_multiple:
        problems.append(f"key 'size_multiple': expected an integer in [1, 256], got {multiple!r}")
    stride = meta.get("output_stride")
    if not (isinstance(stride, int) and not isinstance(stride, bool) and stride >= 1):
        problems.append(f"key 'output_stride': expected an integer >= 1, got {stride!r}")
    elif ok_multiple and multiple % stride:
        problems.append(f"key 'output_stride': must divide size_multiple {multiple}, got {stride}")
    return problems


def check_contract(
    session: ort.InferenceSession, classes: list[str], source: str
) -> dict[str, Any]:
    """Check the graph of a loaded model against contract v1.

    Returns
    -------
    dict
        ``{"patch_size": S, "uses_geometry": bool}``.

    Raises
    ------
    ContractError
        With every difference found, naming ``source``.
    """
    problems: list[str] = []
    inputs = {i.name: i for i in session.get_inputs()}
    outputs = {o.name: o for o in session.get_outputs()}
    known = {PATCH_INPUT, GEOMETRY_INPUT}
    unknown = sorted(set(inputs) - known)
    if unknown:
        problems.append(
            f"input name(s) {unknown} are not in the contract (expected '{PATCH_INPUT}' and "
            f"optionally '{GEOMETRY_INPUT}')"
        )
    patch_size = 0
    if PATCH_INPUT not in inputs:
        problems.append(f"no input named '{PATCH_INPUT}' (found {sorted(inputs)})")
    else:
        p = inputs[PATCH_INPUT]
        if p.type != "tensor(float)":
            problems.append(f"input '{PATCH_INPUT}' dtype: expected tensor(float), got {p.type}")
        shape = list(p.shape)
        expected = f"[N, {len(CHANNELS)}, S, S] with S static in {list(PATCH_SIZE_RANGE)}"
        ok = (
            len(shape) == 4
            and _is_batch_dim(shape[0])
            and shape[1] == len(CHANNELS)
            and isinstance(shape[2], int)
            and shape[2] == shape[3]
            and PATCH_SIZE_RANGE[0] <= shape[2] <= PATCH_SIZE_RANGE[1]
        )
        if ok:
            patch_size = shape[2]
        else:
            problems.append(
                f"input '{PATCH_INPUT}' shape: expected {expected}, got {_dim_str(shape)}"
            )
    uses_geometry = GEOMETRY_INPUT in inputs
    if uses_geometry:
        g = inputs[GEOMETRY_INPUT]
        if g.type != "tensor(float)":
            problems.append(f"input '{GEOMETRY_INPUT}' dtype: expected tensor(float), got {g.type}")
        shape = list(g.shape)
        if not (len(shape) == 2 and _is_batch_dim(shape[0]) and shape[1] == len(GEOMETRY)):
            problems.append(
                f"input '{GEOMETRY_INPUT}' shape: expected [N, {len(GEOMETRY)}], got {_dim_str(shape)}"
            )
    if OUTPUT not in outputs:
        problems.append(f"no output named '{OUTPUT}' (found {sorted(outputs)})")
    else:
        o = outputs[OUTPUT]
        if o.type != "tensor(float)":
            problems.append(f"output '{OUTPUT}' dtype: expected tensor(float), got {o.type}")
        shape = list(o.shape)
        if not (len(shape) == 2 and _is_batch_dim(shape[0])):
            problems.append(f"output '{OUTPUT}' shape: expected [N, K], got {_dim_str(shape)}")
        elif isinstance(shape[1], int) and shape[1] >= 0 and shape[1] != len(classes):
            problems.append(
                f"output '{OUTPUT}' class count: {shape[1]} in the model, {len(classes)} in the "
                f"metadata classes {classes}"
            )
    if problems:
        raise ContractError(
            f"{source} does not meet model contract v{CONTRACT_VERSION}: " + "; ".join(problems)
        )
    return {"patch_size": patch_size, "uses_geometry": uses_geometry}


def _session(model_path: Path, intra_op_threads: int) -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = intra_op_threads
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(
            str(model_path), sess_options=opts, providers=["CPUExecutionProvider"]
        )
    except Exception as exc:  # onnxruntime raises its own exception types
        raise ContractError(f"{model_path}: onnxruntime cannot load it: {exc}") from None


def _probabilities(x: np.ndarray) -> tuple[bool, np.ndarray]:
    """Whether ``x`` holds probabilities over its axis 1 (finite, >= 0, summing to 1, to
    float32 tolerance), and those sums."""
    sums = x.sum(axis=1)
    ok = bool(np.all(np.isfinite(x)) and np.all(x >= -1e-4) and np.allclose(sums, 1, atol=1e-3))
    return ok, sums


def _open(
    model_path: str | Path, metadata_path: str | Path | None, intra_op_threads: int, version: int
) -> tuple[Path, Path, dict[str, Any]]:
    """The checks every model class starts with: thread count, the model file there, its
    metadata (default: the model's path with ``.json``) read and of this contract version."""
    if intra_op_threads < 1:
        raise ValueError(f"intra_op_threads must be >= 1, got {intra_op_threads}")
    model = Path(model_path)
    meta = Path(metadata_path) if metadata_path else model.with_suffix(".json")
    if not model.is_file():
        raise ContractError(f"{model}: model file not found")
    return model, meta, read_metadata(meta, (version,))


class Classifier:
    """An ONNX crop/weed model that meets contract v1, run with onnxruntime on the CPU.

    Parameters
    ----------
    model_path : str or Path
        The ONNX file.
    metadata_path : str or Path, optional
        Its metadata JSON (``contract_version``, ``classes``). Defaults to ``model_path`` with the
        suffix ``.json``.
    intra_op_threads : int, optional
        onnxruntime intra-op threads. Defaults to 1 (the detection worker is one thread).

    Raises
    ------
    ContractError
        When the model or its metadata does not meet the contract, or it does not load.
    """

    contract_version = 1

    def __init__(
        self,
        model_path: str | Path,
        metadata_path: str | Path | None = None,
        intra_op_threads: int = 1,
    ) -> None:
        self.model_path, self.metadata_path, self.metadata = _open(
            model_path, metadata_path, intra_op_threads, 1
        )
        self.classes: list[str] = list(self.metadata["classes"])
        self._session = _session(self.model_path, intra_op_threads)
        spec = check_contract(self._session, self.classes, str(self.model_path))
        self.patch_size: int = spec["patch_size"]
        self.uses_geometry: bool = spec["uses_geometry"]
        self._self_test()
        logger.info(
            "loaded model %s: patch %dx%d, geometry %s, classes %s",
            self.model_path,
            self.patch_size,
            self.patch_size,
            self.uses_geometry,
            self.classes,
        )

    def _self_test(self) -> None:
        """Run two dummy rows: the output must be ``[2, K]`` probabilities (rows sum to 1)."""
        s = self.patch_size
        patch = np.zeros((2, len(CHANNELS), s, s), np.float32)
        patch[1] = 0.5
        geometry = np.array(
            [[50.0, 8.0, 8.0, 10.0, 30.0, 60.0, 1.0], [500.0, 30.0, 25.0, 40.0, 120.0, 600.0, 2.0]],
            np.float32,
        )
        try:
            probs = self.predict(patch, geometry)
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ContractError(f"{self.model_path}: a test batch fails to run: {exc}") from None
        k = len(self.classes)
        if probs.shape != (2, k):
            raise ContractError(
                f"{self.model_path}: output '{OUTPUT}' of a batch of 2 has shape {probs.shape}, "
                f"expected (2, {k}) for classes {self.classes}"
            )
        ok, sums = _probabilities(probs)
        if not ok:
            raise ContractError(
                f"{self.model_path}: output '{OUTPUT}' must be probabilities (each row in [0, 1] "
                f"summing to 1), got row sums {sums.tolist()}"
            )

    def predict(self, patch: np.ndarray, geometry: np.ndarray) -> np.ndarray:
        """Class probabilities ``[N, K]`` (float32, the metadata's class order) of N components."""
        if len(patch) == 0:
            return np.zeros((0, len(self.classes)), np.float32)
        feeds = {PATCH_INPUT: np.ascontiguousarray(patch, np.float32)}
        if self.uses_geometry:
            feeds[GEOMETRY_INPUT] = np.ascontiguousarray(geometry, np.float32)
        (probs,) = self._session.run([OUTPUT], feeds)
        return np.asarray(probs, np.float32)


def image_input_problems(inputs: dict[str, Any]) -> list[str]:
    """What differs from the contract's one image input (contracts v2 and v3): its name
    ``image``, float, shape [1, channels, H, W] with H and W dynamic. ``inputs``: the session's
    inputs by name."""
    problems: list[str] = []
    if IMAGE_INPUT not in inputs:
        problems.append(f"no input named '{IMAGE_INPUT}' (found {sorted(inputs)})")
    others = sorted(set(inputs) - {IMAGE_INPUT})
    if others:
        problems.append(f"input name(s) {others} are not in the contract (only '{IMAGE_INPUT}')")
    if IMAGE_INPUT in inputs:
        x = inputs[IMAGE_INPUT]
        if x.type != "tensor(float)":
            problems.append(f"input '{IMAGE_INPUT}' dtype: expected tensor(float), got {x.type}")
        shape = list(x.shape)
        ok = (
            len(shape) == 4
            and (shape[0] == 1 or _is_batch_dim(shape[0]))
            and shape[1] == len(CHANNELS_V2)
            and _is_batch_dim(shape[2])
            and _is_batch_dim(shape[3])
        )
        if not ok:
            problems.append(
                f"input '{IMAGE_INPUT}' shape: expected [1, {len(CHANNELS_V2)}, H, W] with H and "
                f"W dynamic, got {_dim_str(shape)}"
            )
    return problems


def check_contract_v2(session: ort.InferenceSession, classes: list[str], source: str) -> None:
    """Check the graph of a loaded model against contract v2 (one image in, scores per pixel).

    Raises
    ------
    ContractError
        With every difference found, naming ``source``.
    """
    problems: list[str] = []
    inputs = {i.name: i for i in session.get_inputs()}
    outputs = {o.name: o for o in session.get_outputs()}
    problems += image_input_problems(inputs)
    if SCORES_OUTPUT not in outputs:
        problems.append(f"no output named '{SCORES_OUTPUT}' (found {sorted(outputs)})")
    else:
        o = outputs[SCORES_OUTPUT]
        if o.type != "tensor(float)":
            problems.append(f"output '{SCORES_OUTPUT}' dtype: expected tensor(float), got {o.type}")
        shape = list(o.shape)
        if len(shape) != 4:
            problems.append(
                f"output '{SCORES_OUTPUT}' shape: expected [1, K, h, w], got {_dim_str(shape)}"
            )
        elif isinstance(shape[1], int) and shape[1] >= 0 and shape[1] != len(classes):
            problems.append(
                f"output '{SCORES_OUTPUT}' class count: {shape[1]} in the model, {len(classes)} "
                f"in the metadata classes {classes}"
            )
    if problems:
        raise ContractError(f"{source} does not meet model contract v2: " + "; ".join(problems))


class PixelClassifier:
    """An ONNX model of contract v2: class probabilities per pixel of the whole camera-1 image.

    Parameters
    ----------
    model_path : str or Path
        The ONNX file.
    metadata_path : str or Path, optional
        Its metadata JSON (``contract_version`` 2, ``classes``, ``input_mm_per_px``,
        ``size_multiple``, ``output_stride``). Defaults to ``model_path`` with suffix ``.json``.
    intra_op_threads : int, optional
        onnxruntime intra-op threads. Defaults to 1.

    Raises
    ------
    ContractError
        When the model or its metadata does not meet contract v2, or it does not load.
    """

    contract_version = 2

    def __init__(
        self,
        model_path: str | Path,
        metadata_path: str | Path | None = None,
        intra_op_threads: int = 1,
    ) -> None:
        self.model_path, self.metadata_path, self.metadata = _open(
            model_path, metadata_path, intra_op_threads, 2
        )
        self.classes: list[str] = list(self.metadata["classes"])
        self.input_mm_per_px = float(self.metadata["input_mm_per_px"])
        self.size_multiple = int(self.metadata["size_multiple"])
        self.output_stride = int(self.metadata["output_stride"])
        self.crop_index = self.classes.index("crop")
        self.weed_index = self.classes.index("weed")
        self._session = _session(self.model_path, intra_op_threads)
        check_contract_v2(self._session, self.classes, str(self.model_path))
        self._self_test()
        logger.info(
            "loaded model %s (contract v2): input %.4f mm/px, multiple %d, stride %d, classes %s",
            self.model_path,
            self.input_mm_per_px,
            self.size_multiple,
            self.output_stride,
            self.classes,
        )

    def _self_test(self) -> None:
        """Run a ``[1, 4, 2m, 3m]`` input: the output must be ``[1, K, 2m/s, 3m/s]``
        probabilities (summing to 1 over the classes at every pixel)."""
        m, s, k = self.size_multiple, self.output_stride, len(self.classes)
        h, w = 2 * max(m, 8), 3 * max(m, 8)
        x = np.zeros((1, len(CHANNELS_V2), h, w), np.float32)
        x[..., : w // 2] = 0.5
        try:
            scores = self.predict(x)
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ContractError(f"{self.model_path}: a test image fails to run: {exc}") from None
        expected = (1, k, h // s, w // s)
        if scores.shape != expected:
            raise ContractError(
                f"{self.model_path}: output '{SCORES_OUTPUT}' of a [1, {len(CHANNELS_V2)}, {h}, "
                f"{w}] input has shape {list(scores.shape)}, expected {list(expected)} (classes "
                f"{self.classes}, output_stride {s})"
            )
        ok, sums = _probabilities(scores)
        if not ok:
            raise ContractError(
                f"{self.model_path}: output '{SCORES_OUTPUT}' must be probabilities per pixel "
                f"(in [0, 1], summing to 1 over axis 1), got sums in "
                f"[{float(sums.min()):.3g}, {float(sums.max()):.3g}]"
            )

    def predict(self, image: np.ndarray) -> np.ndarray:
        """Class probabilities ``[1, K, H / s, W / s]`` (float32) of a ``[1, 4, H, W]`` input."""
        (scores,) = self._session.run(
            [SCORES_OUTPUT], {IMAGE_INPUT: np.ascontiguousarray(image, np.float32)}
        )
        return np.asarray(scores, np.float32)


def load_model(
    model_path: str | Path, metadata_path: str | Path | None = None, intra_op_threads: int = 1
) -> Classifier | PixelClassifier:
    """The model of the contract version its metadata states (v1 :class:`Classifier`, v2
    :class:`PixelClassifier`)."""
    model_path = Path(model_path)
    meta_path = Path(metadata_path) if metadata_path else model_path.with_suffix(".json")
    if not model_path.is_file():
        raise ContractError(f"{model_path}: model file not found")
    version = read_metadata(meta_path)["contract_version"]
    cls = PixelClassifier if version == 2 else Classifier
    return cls(model_path, meta_path, intra_op_threads)
