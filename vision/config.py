"""The ``[vision]`` table of the unit configuration: thresholds, morphology, sizes and the model.

Validated with ``cfg.section("vision", VisionConfig)``; every key has a default, so a unit file
without a ``[vision]`` table runs the committed model with the defaults below.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

logger = logging.getLogger(__name__)

MODELS_DIR = Path(__file__).resolve().parent / "models"
DEFAULT_MODEL_PATH = MODELS_DIR / "crop_weed_v1.onnx"
PIXELWISE_MODEL_PATH = MODELS_DIR / "crop_weed_v2.onnx"


class VisionConfig(BaseModel):
    """Tunables of plant detection and classification (camera 1).

    Sizes are physical (mm, mm^2) so that they hold at any image scale; the detector converts them
    to pixels with the detection camera's ground sampling distance.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    index: Literal["auto", "ndvi", "exg"] = Field(
        default="auto",
        description="vegetation index: NDVI when the frame has NIR ('auto'), else excess green",
    )
    ndvi_threshold: float = Field(
        default=0.18, ge=-1.0, le=1.0, description="vegetation if NDVI > t"
    )
    exg_threshold: float = Field(
        default=0.10,
        ge=-1.0,
        le=2.0,
        description="vegetation if (2g - r - b) > t, chromatic coords",
    )
    opening_mm: float = Field(
        default=0.0, ge=0.0, le=20.0, description="diameter of the opening (speckle removal)"
    )
    closing_mm: float = Field(
        default=0.0, ge=0.0, le=20.0, description="diameter of the closing (joins a plant's leaves)"
    )
    group_mm: float = Field(
        default=3.0,
        ge=0.0,
        le=50.0,
        description="vegetation pieces closer than this are one plant (petioles, grass blades)",
    )
    split_core_mm: float = Field(
        default=0.0,
        ge=0.0,
        le=50.0,
        description="> 0: split a component at the necks between its cores (parts at least this "
        "far from its outline): plants that touch become separate components; 0: no split",
    )
    min_area_mm2: float = Field(
        default=8.0, ge=0.0, description="components smaller than this are not plants (noise)"
    )
    border_margin_px: int = Field(
        default=0, ge=0, description="drop components whose box comes closer than this to the edge"
    )
    weed_share_threshold: float = Field(
        default=0.5,
        gt=0.0,
        lt=1.0,
        description="pixel-wise model: a vegetation pixel is weed where P(weed) / (P(crop) + "
        "P(weed)) > this",
    )
    share_blur_mm: float = Field(
        default=0.0,
        ge=0.0,
        le=20.0,
        description="pixel-wise model: Gaussian sigma of the smoothing of that share before the "
        "threshold (0: none)",
    )
    min_crop_confidence: float = Field(
        default=0.7,
        ge=0.0,
        le=1.0,
        description="pixel-wise model: a crop plant whose mean crop share is below this is "
        "labelled weed (uncertain plants are treated as weeds; 0: off)",
    )
    min_weed_confidence: float = Field(
        default=0.7,
        ge=0.0,
        le=1.0,
        description="pixel-wise model: a weed plant whose mean weed share is below this and that "
        "touches crop pixels becomes part of the crop (a doubtful fragment on a beet leaf; 0: "
        "off)",
    )
    patch_margin: float = Field(
        default=0.15, ge=0.0, le=2.0, description="context around a box, fraction of its side"
    )
    model_path: str = Field(default="", description="ONNX model; empty: the committed default")
    metadata_path: str = Field(
        default="", description="model metadata JSON; empty: model_path with suffix .json"
    )
    intra_op_threads: int = Field(default=1, ge=1, le=64, description="onnxruntime threads")

    @model_validator(mode="after")
    def _paths(self) -> VisionConfig:
        if self.metadata_path and not self.model_path:
            raise ValueError("metadata_path is set but model_path is empty")
        return self

    def resolved_model_path(self, base_dir: Path | None = None) -> Path:
        """The model file: ``model_path`` (relative to ``base_dir`` if relative) or the default."""
        if not self.model_path:
            return DEFAULT_MODEL_PATH
        path = Path(self.model_path)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        return path

    def resolved_metadata_path(self, base_dir: Path | None = None) -> Path:
        """The metadata JSON of the model (``metadata_path`` or the model's path with ``.json``)."""
        if self.metadata_path:
            path = Path(self.metadata_path)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            return path
        return self.resolved_model_path(base_dir).with_suffix(".json")
