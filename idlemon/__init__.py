"""idlemon: idle speed control fault monitor on CAN with OBD-II reporting."""

__version__ = "0.1.0"
