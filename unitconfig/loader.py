"""Loading the unit configuration file."""

from __future__ import annotations

import logging
import tomllib
from pathlib import Path

from unitconfig.errors import ConfigError, validation_error
from unitconfig.model import UnitConfig, validate_strict

log = logging.getLogger(__name__)

#: The embedded default: the Flourish unit of the paper.
DEFAULT_CONFIG_PATH = Path(__file__).resolve().parent.parent / "config" / "unit.toml"


def parse_unit_config(text: str, source: Path | None = None) -> UnitConfig:
    """Validate a TOML text; errors name ``source``, the line and the key."""
    where = str(source) if source is not None else "<unit config>"
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError([f"{where}: TOML syntax error: {exc}"]) from None
    try:
        cfg = validate_strict(UnitConfig, raw)
    except Exception as exc:  # pydantic.ValidationError
        raise validation_error(exc, source, text) from None
    cfg._source = source
    cfg._text = text
    return cfg


def load_unit_config(path: str | Path | None = None) -> UnitConfig:
    """Load and validate the unit file; ``None`` loads the embedded default ``config/unit.toml``."""
    p = Path(path) if path is not None else DEFAULT_CONFIG_PATH
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([f"{p}: cannot read the unit configuration: {exc.strerror}"]) from None
    cfg = parse_unit_config(text, p)
    log.debug("unit configuration %s loaded (unit %s)", p, cfg.unit.name)
    return cfg
