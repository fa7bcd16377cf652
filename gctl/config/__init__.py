"""Configuration schemas (pydantic) and TOML loading."""

from gctl.config.loader import ConfigError, load_apparatus, preset_names, to_toml
from gctl.config.schema import ApparatusConfig

__all__ = ["ApparatusConfig", "ConfigError", "load_apparatus", "preset_names", "to_toml"]
