"""Vision sidecar: plant detection and crop/weed classification on camera 1.

Public nouns:

- :class:`Detector` labels one frame (vegetation mask, components, ONNX model);
- :class:`DetectionService` does it asynchronously beside the tracker, dropping frames rather than
  falling behind, with an optional :class:`DelayInjector`;
- :class:`Detection` is one plant of one frame, :class:`FrameDetections` one frame's result;
- :class:`PixelClassifier` (contract v2, per pixel, the default) and :class:`Classifier`
  (contract v1, per component) are models that meet the contract
  (``docs/vision-model-contract.md``), :func:`load_model` loads either by its metadata,
  :class:`ContractError` is what a model that does not meet it raises;
- :class:`VisionConfig` is the ``[vision]`` table of the unit configuration.
"""

from vision.classifier import Classifier, ContractError, PixelClassifier, load_model
from vision.config import DEFAULT_MODEL_PATH, VisionConfig
from vision.delays import DelayInjector
from vision.detection import Detection, FrameDetections
from vision.detection_service import DetectionService, ServiceStats
from vision.detector import Detector

__all__ = [
    "DEFAULT_MODEL_PATH",
    "Classifier",
    "ContractError",
    "DelayInjector",
    "Detection",
    "DetectionService",
    "Detector",
    "FrameDetections",
    "PixelClassifier",
    "ServiceStats",
    "VisionConfig",
    "load_model",
]
