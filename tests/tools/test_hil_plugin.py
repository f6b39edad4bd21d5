"""The HIL kit's pytest plugin: its options checked before any test runs (pytester sessions in this process), the
scenario marker and the fixtures reaching a test (this session: the plugin is loaded from its entry point here)."""

from __future__ import annotations

import idlemon.hil.bench  # noqa: F401  (imported before the nested sessions, which must import nothing new)
import pytest

pytest_plugins = ["pytester"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--hil-speed", "x"], "--hil-speed: fast, real, or a factor of real time"),
        (["--hil-timeout", "0"], "--hil-timeout: must be > 0 seconds"),
        (["--can-interface", "udp_multicast"], "--can-interface: 'udp_multicast' is not allowed"),
        (["--can-interface", "nonsuch"], "--can-interface: unknown CAN interface 'nonsuch'"),
        (["--can-hub", "--can-interface", "socketcan"], "--can-hub joins every node through a hub"),
        (["--hil-dut-cmd", "my_ecu {bus}"], "--hil-dut-cmd: the virtual bus does not cross processes"),
        (["--hil-protocol", "kwp"], "--hil-protocol: invalid choice: 'kwp'"),
    ],
)
def test_bad_options_stop_the_run_naming_the_option(pytester, args, message):
    pytester.makepyfile("def test_never():\n    raise AssertionError('must not run')\n")
    result = pytester.runpytest(*args)
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    assert message in "\n".join(result.errlines)


def test_the_uds_tester_without_its_option_skips_saying_which(pytester):
    pytester.makepyfile("def test_uds(uds_tester):\n    raise AssertionError('must not run')\n")
    result = pytester.runpytest("-rs")
    result.assert_outcomes(skipped=1)
    result.stdout.fnmatch_lines(["*the UDS tester needs --hil-protocol uds*"])


@pytest.mark.hil_scenario("load-step", cycles=2, seed=7)
def test_marker_and_fixtures_reach_a_test(hil, sim_ecu, harness, obd_tester, ecu_under_test, hil_bus):
    assert sim_ecu is hil.sim and harness is hil.harness and obd_tester is hil.tester and ecu_under_test is hil.dut
    assert hil_bus.interface == "virtual" and hil_bus.config["channel"].startswith("hil-")
    assert len(sim_ecu.core.rows) == 2 and [r[0] for r in sim_ecu.core.rows] == [7.0, 8.0]  # seed, seed + 1
    hil.drive(1.0)
    assert obd_tester.confirmed() == [] and obd_tester.mil() is False
