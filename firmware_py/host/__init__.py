"""The monitor ECU's host layer around the core: bus, ISO-TP server, NVM files, recording, calibration files."""
