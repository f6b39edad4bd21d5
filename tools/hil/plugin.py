"""pytest plugin of the HIL kit (entry point ``idlemon_hil`` in the ``pytest11`` group: on after ``pip install``).

Options (python-can's bus arguments, pytest style)::

    --can-interface NAME   python-can interface (default virtual: every node in this process)
    --can-channel CH       its channel (virtual: a fresh one per test; socketcan: vcan0, can0 ...)
    --can-bitrate BPS      bit rate for hardware interfaces
    --can-hub              start a python-can-remote hub on 127.0.0.1 for the session; every node joins it
    --hil-speed S          fast (default: simulated time as fast as the bus goes), real, or a factor (paced x S)
    --hil-dut WHICH        monitor (default: the project's monitor ECU, started per test) or none (your ECU)
    --hil-dut-cmd CMD      the ECU under test is this program, started per test (e.g. a PC build of your ECU)
    --hil-core CORE        with --hil-dut monitor: the monitor's core, python (default) or c (the C port)
    --hil-protocol P       the tester's protocol: j1979 (OBD-II, default) or uds (OBD on UDS, SAE J1979-2)
    --hil-timeout S        seconds the tester waits for each answer (default 2)

Fixtures: ``hil`` (the test plan: drive, inject, wait for DTCs, expect, clear, power-cycle), and its parts
``sim_ecu``, ``harness``, ``obd_tester``, ``ecu_under_test``, ``hil_bus`` (the bus configuration), ``can_bus`` (a
raw handle on the bench bus), ``can_hub``; ``hil_power_cycle`` (override it to switch your ECU's supply);
``uds_tester`` (the tester with ``--hil-protocol uds``). Marker ``hil_scenario(...)``: the simulator's scenario.
"""

from __future__ import annotations

import pytest

SPEEDS = "fast, real, or a factor of real time (e.g. 5)"


def pytest_addoption(parser):
    g = parser.getgroup("idlemon-hil", "idlemon HIL kit (simulator ECU, harness, tester)")
    g.addoption("--can-interface", default=None, metavar="NAME",
                help="python-can interface of the bench bus (default: virtual, in this process)")
    g.addoption("--can-channel", default=None, metavar="CH",
                help="channel of the bench bus (default for virtual: a fresh channel per test)")
    g.addoption("--can-bitrate", type=int, default=None, metavar="BPS", help="bit rate (hardware interfaces)")
    g.addoption("--can-hub", action="store_true",
                help="start a python-can-remote hub on 127.0.0.1 for the session and join every node to it")
    g.addoption("--hil-speed", default="fast", metavar="S", help=f"simulator pacing: {SPEEDS} (default fast)")
    g.addoption("--hil-dut", default="monitor", choices=("monitor", "none"),
                help="the ECU under test: monitor (the project's monitor ECU, per test) or none (yours, on the bus)")
    g.addoption("--hil-dut-cmd", default=None, metavar="CMD",
                help="the ECU under test is this program, started per test ({bus}: the bus as idlemon arguments, "
                     "{nvm}: a file in the test's directory), e.g. 'idlemon monitor {bus} --clock sim --nvm {nvm}'")
    g.addoption("--hil-core", default="python", choices=("python", "c"),
                help="with --hil-dut monitor: the monitor's core, python (default) or c (the C port, built by "
                     "`make cport`)")  # fmt: skip
    g.addoption("--hil-protocol", default="j1979", choices=("j1979", "uds"),
                help="the tester's protocol: j1979 (OBD-II, default) or uds (OBD on UDS, SAE J1979-2)")
    g.addoption("--hil-timeout", type=float, default=2.0, metavar="S",
                help="seconds the tester waits for each answer (default 2)")  # fmt: skip


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "hil_scenario(name=None, *, file=None, cycles=3, seed=None, off_time_s=0.5, truth=True, **settings): "
        "the idlemon simulator ECU's scenario for this test",
    )
    _check_options(config.option)  # a bad option stops the run at once (exit 4), before any test


def pytest_report_header(config):
    """One header line: what the kit runs as the ECU under test."""
    o = config.option
    if getattr(o, "hil_speed", None) is None:
        return None
    if o.hil_dut_cmd is not None:
        dut = f"the program {o.hil_dut_cmd!r}"
    elif o.hil_dut == "none":
        dut = "the ECU on the bus"
    else:
        dut = f"the monitor ECU ({o.hil_core} core)"
    return f"idlemon HIL kit: ECU under test {dut}, tester {o.hil_protocol}"


def _check_options(o) -> None:
    if getattr(o, "hil_speed", None) is None:  # the plugin's options are not registered (a nested config)
        return
    _speed(o.hil_speed)
    if o.hil_timeout <= 0:
        raise pytest.UsageError("--hil-timeout: must be > 0 seconds")
    if o.can_hub and o.can_interface not in (None, "remote"):
        raise pytest.UsageError(f"--can-hub joins every node through a hub: no --can-interface {o.can_interface}")
    if o.can_hub and o.can_channel is not None:
        raise pytest.UsageError("--can-hub starts its own hub: no --can-channel")
    if o.hil_dut_cmd is not None and not o.can_hub and o.can_interface in (None, "virtual"):
        raise pytest.UsageError("--hil-dut-cmd: the virtual bus does not cross processes (--can-hub, socketcan ...)")
    if o.can_interface is not None and not o.can_hub:
        from idlemon.hil.bench import resolve

        from idlemon.errors import ConfigError

        try:
            resolve(o.can_interface, o.can_channel, o.can_bitrate)
        except ConfigError as exc:
            raise pytest.UsageError(f"--can-{exc.field}: {str(exc).split(': ', 1)[-1]}") from None


def _speed(text: str) -> float | None:
    if text == "fast":
        return None
    if text == "real":
        return 1.0
    try:
        v = float(text)
    except ValueError:
        raise pytest.UsageError(f"--hil-speed: {SPEEDS}; got {text!r}") from None
    if not 0 < v <= 1000:
        raise pytest.UsageError(f"--hil-speed: a factor in (0, 1000], got {text!r}")
    return v


@pytest.fixture(scope="session")
def hil_options(pytestconfig) -> dict:
    """The kit's command-line options, checked."""
    o = pytestconfig.option
    return {"interface": o.can_interface, "channel": o.can_channel, "bitrate": o.can_bitrate, "hub": o.can_hub,
            "speed": _speed(o.hil_speed), "dut": o.hil_dut, "dut_cmd": o.hil_dut_cmd,
            "protocol": o.hil_protocol, "core": o.hil_core,
            "timeout": o.hil_timeout}  # fmt: skip


@pytest.fixture(scope="session")
def can_hub(hil_options):
    """The session's python-can-remote hub on 127.0.0.1 (with ``--can-hub``; None otherwise)."""
    if not hil_options["hub"]:
        yield None
        return
    from idlemon.hil.bench import Hub

    hub = Hub()
    try:
        yield hub
    finally:
        hub.close()


@pytest.fixture(scope="session")
def _hil_bus_session(hil_options, can_hub):
    from idlemon.hil.bench import resolve

    from idlemon.errors import ConfigError

    try:
        return resolve(hil_options["interface"], hil_options["channel"], hil_options["bitrate"], hub=can_hub)
    except ConfigError as exc:
        raise pytest.UsageError(f"--can-{exc.field}: {str(exc).split(': ', 1)[-1]}") from None


@pytest.fixture
def hil_bus(_hil_bus_session):
    """The bench bus of this test (``BusConfig``: ``open()`` a handle, ``describe()``, ``cli_args()``)."""
    return _hil_bus_session.for_test()


@pytest.fixture
def can_bus(hil_bus):
    """A raw ``can.Bus`` handle on the bench bus, receiving everything (shut down after the test)."""
    bus = hil_bus.open()
    try:
        yield bus
    finally:
        bus.shutdown()


@pytest.fixture
def hil_power_cycle():
    """Override in your conftest.py: a function that switches your ECU's supply off and on (None: the kit can
    power-cycle only the monitor ECU it starts)."""
    return None


def _scenario(request) -> dict:
    m = request.node.get_closest_marker("hil_scenario")
    if m is None:
        return {}
    kw = dict(m.kwargs)
    if m.args:
        if len(m.args) > 1:
            raise pytest.UsageError("hil_scenario takes at most one positional argument (a scenario name)")
        kw["scenario"] = m.args[0]
    return kw


@pytest.fixture
def hil(request, hil_bus, hil_options, hil_power_cycle, tmp_path):
    """The bench as a test plan (``Hil``): drive / drive_to / finish_cycle / end_cycle, inject / release /
    load_pulse, pull_connector / plug_connector, wait_for (a DTC pending / confirmed / permanent), expect,
    expect_status, clear_dtcs, power_cycle; its parts are ``hil.sim``, ``hil.harness``, ``hil.tester``,
    ``hil.dut``. Scenario from ``@pytest.mark.hil_scenario``; the ECU under test's memory in tmp_path."""
    from idlemon.hil.plan import open_hil
    from idlemon.hil.sim import scenario_rows

    kw = _scenario(request)
    off_time_s = kw.pop("off_time_s", 0.5)
    truth = kw.pop("truth", True)
    rows = scenario_rows(**kw)
    o = hil_options
    with open_hil(hil_bus, rows=rows, speed=o["speed"], dut=o["dut"], nvm_path=tmp_path / "dtc.bin",
                  power_cycle=hil_power_cycle, timeout=o["timeout"], off_time_s=off_time_s, truth=truth,
                  dut_cmd=o["dut_cmd"], protocol=o["protocol"], core=o["core"]) as h:  # fmt: skip
        yield h


@pytest.fixture
def sim_ecu(hil):
    """The simulator ECU (``Simulator``): drive, drive_to, finish_cycle, pull / plug, where it is in time."""
    return hil.sim


@pytest.fixture
def harness(hil):
    """The harness (``Harness``): valve / pressure faults, extra loads, end of cycle, applied by the simulator."""
    return hil.harness


@pytest.fixture
def obd_tester(hil):
    """The OBD-II tester (``ObdTester``): decoded DTC lists, MIL, freeze frames, PIDs, status bytes."""
    return hil.tester


@pytest.fixture
def ecu_under_test(hil):
    """The device under test: ``MonitorDut`` (``--hil-dut monitor``) or ``ExternalDut`` (``--hil-dut none``)."""
    return hil.dut


@pytest.fixture
def uds_tester(request, hil_options):
    """The tester speaking OBD on UDS (SAE J1979-2): ``hil.tester`` with ``--hil-protocol uds``. One tester per
    bench (two ISO-TP stacks on 0x7E8 would both send flow control): without that option, a test asking for it is
    skipped, saying so."""
    if hil_options["protocol"] != "uds":
        pytest.skip("the UDS tester needs --hil-protocol uds (one tester per bench)")
    return request.getfixturevalue("hil").tester
