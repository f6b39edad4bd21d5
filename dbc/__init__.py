"""The project DBC file(s), shipped as package data."""
