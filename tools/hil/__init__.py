"""idlemon's HIL kit: test an ECU against the simulated engine with pytest (docs/hil.md).

The pytest plugin (``idlemon.hil.plugin``, on after ``pip install idlemon``) gives the fixtures; these modules are
what they are built from, usable without pytest too:

- ``bench``: the bus configuration (``BusConfig``, ``resolve``) and the python-can-remote ``Hub`` on 127.0.0.1
- ``sim``: the simulator ECU as a test drives it (``Simulator``, ``scenario_rows``)
- ``harness``: fault and load injection (``Harness``)
- ``tester``: the OBD-II tester with decoded answers (``ObdTester``, ``status_bits``)
- ``dut``: the device under test (``MonitorDut``, ``ExternalDut``)
- ``plan``: the test-plan steps (``Hil``, ``Detection``)
- ``checks``: assertion helpers (``assert_dtcs``, ``assert_status``, ``assert_values``, ``assert_delay``)
"""

__all__ = ["assert_delay", "assert_dtcs", "assert_status", "assert_values"]


def __getattr__(name):  # the helpers on first use: importing the plugin stays cheap for every pytest run
    if name in __all__:
        from idlemon.hil import checks

        return getattr(checks, name)
    raise AttributeError(f"module 'idlemon.hil' has no attribute {name!r}")
