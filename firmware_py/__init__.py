"""Portable monitor core (what an ECU C port copies) and the monitor ECU host layer."""
