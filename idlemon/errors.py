"""The few exceptions host code raises. Step functions of the core never raise: they report."""


class ConfigError(ValueError):
    """Bad configuration or user input, found while validating it. The message names the field."""

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")
