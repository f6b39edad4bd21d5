"""The bus leak guard (``no_bus_leaks``, tests/conftest.py) fails a test that drops a virtual bus without shutting
it down also when only the garbage collector frees the bus (a reference cycle made in the test), with the objects
alive before the test set aside from the collector."""

pytest_plugins = ["pytester"]

INNER = """
import can


def test_dropped_in_a_cycle(no_bus_leaks):
    holder = {"bus": can.Bus(interface="virtual", channel="guard-cycle")}
    holder["self"] = holder  # only the collector frees it
    del holder


def test_shut_down(no_bus_leaks):
    holder = {"bus": can.Bus(interface="virtual", channel="guard-ok")}
    holder["self"] = holder
    holder["bus"].shutdown()
"""


def test_the_guard_catches_a_bus_dropped_in_a_cycle(pytester):
    pytester.makeconftest("from tests.conftest import no_bus_leaks  # noqa: F401\n")
    pytester.makepyfile(test_inner=INNER)
    result = pytester.runpytest_inprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=2, errors=1)
    result.stdout.fnmatch_lines(["*ERROR at teardown of test_dropped_in_a_cycle*",
                                 "E *AssertionError: test dropped buses without shutting them down*"])  # fmt: skip
