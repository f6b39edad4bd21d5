"""The exception of bad configuration or user input (defined in the core, which validates its calibration)."""

from idlemon.firmware.core.errors import ConfigError

__all__ = ["ConfigError"]
