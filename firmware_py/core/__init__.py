"""The portable monitor core: what an ECU's C port copies (numpy, numba, math; no I/O). See docs/architecture.md."""
