"""The one exception the core raises: a bad calibration or configuration, found while validating it (at
construction, never in a step function: those report faults). The host uses it for bad user input too."""


class ConfigError(ValueError):
    """Bad configuration or user input, found while validating it. The message names the field."""

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")
