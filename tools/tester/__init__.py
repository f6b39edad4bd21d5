"""Tester-side libraries: the OBD-II client and its decoders, the ELM327 engine and its bus bridge."""
