"""The HIL kit as a library (idlemon.hil, without its pytest plugin): bounded waits in simulated time with what
the tester read in the failure, harness commands at an exact slot, the shared bench handle's ordering, helpers."""

from __future__ import annotations

import can
import pytest
from idlemon.hil import assert_delay, assert_dtcs, assert_status, assert_values
from idlemon.hil.bench import NodeBus, SharedBus, unique_channel
from idlemon.hil.checks import bit_mask
from idlemon.hil.plan import open_hil
from idlemon.hil.sim import scenario_rows

pytestmark = pytest.mark.usefixtures("no_bus_leaks")

ROWS = scenario_rows(cold=0.3, duration=8.0, cycles=2)


def test_a_wait_that_cannot_succeed_fails_at_its_simulated_bound_saying_what_the_tester_read(tmp_path):
    with open_hil(rows=ROWS, nvm_path=tmp_path / "dtc.bin") as hil:
        hil.drive_to(2.0)
        with pytest.raises(AssertionError) as exc:
            hil.wait_for("P0507", "confirmed", within_s=1.5)
        assert hil.sim.elapsed_s == pytest.approx(3.5)  # 1.5 s of simulated time, not wall time
    msg = str(exc.value)
    assert "P0507 not read as confirmed within 1.5 s of simulated time" in msg
    assert "from cycle 1, t = 2.00 s to cycle 1, t = 3.50 s" in msg
    assert "[cycle 1, t = 2.00 s] confirmed: none" in msg
    assert "last full read: {'confirmed': [], 'pending': [], 'permanent': [], 'mil': False}" in msg
    assert "ECU under test: idlemon monitor ECU" in msg


def test_harness_command_applied_at_the_slot_the_test_drove_to(tmp_path):
    with open_hil(rows=ROWS, nvm_path=tmp_path / "dtc.bin") as hil:
        hil.inject(valve=True, at=2.0)
        hil.inject(load_nm=7.5, at=3.0)
        hil.drive(0.2)
        events = list(hil.sim.ecu.counters.events)
        assert hil.sim.core.force_valve is True and hil.sim.core.extra_load_nm == 7.5
        assert hil.sim.ecu.counters.harness_ok == 2 and hil.sim.ecu.counters.harness_counter_errors == 0
        assert any("valve fault on" in line for line in hil.log)
    assert (400, "harness: valve fault on") in events  # slot 400 = 2.0 s
    assert (600, "harness: extra load 7.50 Nm") in events


def test_drive_to_refuses_the_past_and_a_finished_run_says_so(tmp_path):
    with open_hil(rows=scenario_rows(cold=0.0, duration=3.0, cycles=1), nvm_path=tmp_path / "dtc.bin") as hil:
        hil.drive_to(1.0)
        with pytest.raises(AssertionError, match="cannot drive back to cycle 1, t = 0.5 s"):
            hil.drive_to(0.5)
        with pytest.raises(AssertionError, match="the ignition of cycle 1 goes off at 3 s"):
            hil.drive_to(3.0)
        with pytest.raises(AssertionError, match=r"the scenario has cycles 1..1"):
            hil.drive_to(1.0, cycle=2)
        hil.finish_cycle()
        assert hil.sim.done
        with pytest.raises(AssertionError, match="operation cycles are over"):
            hil.drive(1.0)


def test_shared_bench_handle_keeps_send_order_and_delivers_locally():
    ch = unique_channel("shared")
    wire = can.Bus(interface="virtual", channel=ch)
    other = can.Bus(interface="virtual", channel=ch)  # another node on the bus (the ECU under test)
    shared = SharedBus(can.Bus(interface="virtual", channel=ch))
    a = shared.handle()
    b = shared.handle([{"can_id": 0x6F0, "can_mask": 0x7FF, "extended": False}])
    try:
        assert isinstance(a, NodeBus)
        for k in range(50):
            a.send(can.Message(arbitration_id=0x100, data=bytes([k]), is_extended_id=False))
        b.send(can.Message(arbitration_id=0x7DF, data=b"\x01\x03", is_extended_id=False))
        a.send(can.Message(arbitration_id=0x6F0, data=bytes(8), is_extended_id=False))
        seen = [other.recv(1.0) for _ in range(52)]
        assert [m.arbitration_id for m in seen] == [0x100] * 50 + [0x7DF, 0x6F0]  # one wire, the send order
        assert [m.data[0] for m in seen[:50]] == list(range(50))
        assert b.recv(1.0).arbitration_id == 0x6F0 and b.recv(0.05) is None  # local, filtered
        assert a.recv(1.0).arbitration_id == 0x7DF  # b's frame reached a locally, a's own did not come back
        wire.send(can.Message(arbitration_id=0x6F0, data=bytes(8), is_extended_id=False))
        assert b.recv(1.0).arbitration_id == 0x6F0  # from the bus, through the shared handle
    finally:
        a.shutdown()
        b.shutdown()
        shared.close()
        other.shutdown()
        wire.shutdown()


def test_assertion_helpers_say_what_differs():
    assert_dtcs(["P0507", "P0106"], {"P0106", "P0507"})
    with pytest.raises(AssertionError, match=r"missing \['P0106'\], unexpected \['U0100'\]"):
        assert_dtcs(["P0507", "U0100"], ["P0507", "P0106"], "confirmed DTCs")
    assert_status("P0507", 0xAF, set=["testFailed", "confirmed", "mil"], clear=["testNotCompletedSinceLastClear"])
    with pytest.raises(AssertionError, match=r"P0507 status 0x04 = \['pendingDTC'\].*wrong: \['confirmedDTC'\]"):
        assert_status("P0507", 0x04, set=["confirmed"])
    with pytest.raises(ValueError, match="unknown status bit 'lamp'"):
        bit_mask(["lamp"])
    assert_values({"rpm": 812.0, "map_kpa": 23}, {"rpm": (800, 50), "map_kpa": (22.5, 1)})
    with pytest.raises(AssertionError, match=r"rpm = 912.0, expected 800 \+- 50; coolant_c: not read"):
        assert_values({"rpm": 912.0}, {"rpm": (800, 50), "coolant_c": (90, 5)})
    assert_delay(0.8, max_s=2.0)
    with pytest.raises(AssertionError, match=r"detection delay 2.500 s outside \[0, 2\] s"):
        assert_delay(2.5, max_s=2.0)
    with pytest.raises(AssertionError, match="no delay measured"):
        assert_delay(None, max_s=2.0)


def test_scenario_rows_by_name_file_settings_and_cycles(tmp_path):
    from idlemon.simbench import scenarios as S

    rows = scenario_rows("fig3-faulty", cycles=2)
    assert len(rows) == 2 and rows[0][S.COL_T_VALVE] == 20.0 and rows[1][S.COL_SEED] == rows[0][S.COL_SEED] + 1
    f = tmp_path / "s.toml"
    f.write_text("duration = 9.0\n[[cycle]]\nvalve_fault_at = 3.0\n[[cycle]]\nwarm = true\n")
    rows = scenario_rows(file=f)
    assert [r[S.COL_DURATION] for r in rows] == [9.0, 9.0] and rows[0][S.COL_T_VALVE] == 3.0
    assert len(scenario_rows()) == 3  # the default: three healthy cycles
    with pytest.raises(ValueError, match="valve_fault_at"):
        scenario_rows(valve_fault_at=-1.0)
    with pytest.raises(ValueError, match="not several"):
        scenario_rows("fig3-faulty", file=f)


def test_with_your_own_ecu_the_bench_ends_each_test_with_a_key_off():
    from idlemon.firmware.host.monitor_ecu import MonitorEcu
    from idlemon.hil.bench import resolve

    cfg = resolve("virtual", unique_channel("own"), None)
    own_bus = cfg.open()
    own = MonitorEcu(own_bus, clock="sim", serve_obd=True).start()  # "your ECU", started by you, not the kit
    try:
        with open_hil(cfg, rows=ROWS, dut="none") as hil:
            hil.drive(3.0)
            assert hil.tester.pending() == []
            sent = hil.sim.ecu.counters.sent
        assert own.wait_received(sent[0x100], 30.0)
        events = [text for _, text in own.events]
    finally:
        own.stop()
        own_bus.shutdown()
    assert "operation cycle 1 ended (ignition off)" in events
    assert not any("cycle 2 started" in t for t in events)  # stopped before the next key-on


def _pending_p0507(bus, nvm, protocol="j1979"):
    with open_hil(bus, rows=ROWS, nvm_path=nvm, protocol=protocol) as hil:
        hil.inject(valve=True, at=4.0)
        det = hil.wait_for("P0507", "pending", within_s=3.0)
        status = hil.tester.dtc_status()
    # pendingDTC by either protocol's status read (19 02 FF leaves out a DTC whose status byte is 0)
    assert status["P0507"] & 0x04 and not status.get("P0106", 0) & 0x04
    return det


def test_the_tester_over_uds_sends_only_uds_requests_and_reads_the_same(tmp_path):
    ch = unique_channel("uds")
    wire = can.Bus(interface="virtual", channel=ch, can_filters=[{"can_id": 0x7DF, "can_mask": 0x7FF}])
    try:
        from idlemon.hil.bench import resolve

        over_uds = _pending_p0507(resolve("virtual", ch, None), tmp_path / "u.bin", protocol="uds")
        sids = set()
        while (msg := wire.recv(0.05)) is not None:
            sids.add(msg.data[1])  # single frames: PCI, then the service
    finally:
        wire.shutdown()
    assert sids <= {0x19, 0x22} and 0x19 in sids  # 19 42 (DTC lists), 19 02 (status), 22 F4xx (PIDs)
    assert over_uds == _pending_p0507(None, tmp_path / "j.bin")  # the same instant as over J1979


def test_through_a_hub_the_tester_reads_the_same_as_on_the_virtual_bus(tmp_path):
    from idlemon.hil.bench import Hub, resolve

    on_virtual = _pending_p0507(None, tmp_path / "v.bin")
    hub = Hub()
    try:
        on_hub = _pending_p0507(resolve(None, None, None, hub=hub), tmp_path / "h.bin")
    finally:
        hub.close()
    # the same simulated instant: the tester's requests leave on the simulator's own connection, behind its frames,
    # so each answer covers them (on connections of their own the hub let requests overtake: seconds late)
    assert on_hub == on_virtual and on_virtual.cycle == 1 and 0.0 < on_virtual.delay_s <= 1.5
