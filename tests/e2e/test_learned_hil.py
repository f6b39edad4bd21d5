"""End-to-end on the virtual bus: a harness-forced valve fault that persists into the next operation cycle
(the simulator ECU builds each new cycle's plant with it from t = 0) is confirmed as P0507 with the MIL on in
cycle 2, thanks to the learned values; also across a monitor restart with --nvm (the FILE.learn image), in
this process (for both monitor cores) and as `idlemon monitor` processes on a python-can-remote hub, the Python
core's process restarted as the C core's (`--core c`), which reads the images the Python core wrote.

The harness frame is sent while the ECU is paused (``max_slots``, then ``run`` again): no race with the
fast-forwarded ECU.
"""

from __future__ import annotations

import can
import pytest
from idlemon.firmware.core import dtc, learned_image, model_fdi
from idlemon.firmware.core import frames as F
from idlemon.firmware.core import supervision as SV
from idlemon.firmware.host.monitor_ecu import MonitorEcu
from idlemon.simbench import scenarios as S
from idlemon.simbench.ecu import SimulatorEcu, send_harness
from idlemon.tools.commands import obd as cmd_obd
from idlemon.tools.tester.obd_client import ObdClient

from ..buses import unique_channel
from ..monitor_process import MonitorProcess

pytestmark = pytest.mark.usefixtures("no_bus_leaks")

HEALTHY = S.from_args(seed=2, cold=0.3, duration=30.0).table[0]
ONSET_SLOTS = 3000  # 15 s into cycle 1


def _wait(mon, n, timeout=60.0):
    assert mon.wait_received(n, timeout)
    assert mon.core.sup[SV.S_N_RX] == n


def _bus(channel):
    return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)


def _cycle_one_with_harness_fault(channel, ecu_rows, mon):
    """Run the ECU to 15 s of cycle 1, force the valve fault through the harness, run the rest."""
    ecu_bus, harness_bus = _bus(channel), _bus(channel)
    try:
        ecu = SimulatorEcu(ecu_bus, ecu_rows, realtime=False, off_time_s=0.5, max_slots=ONSET_SLOTS)
        ecu.run()
        send_harness(harness_bus, 0, valve=F.CMD_ON)
        ecu.max_slots = None
        ecu.run()
        assert ecu.counters.harness_ok == 1 and ecu.counters.frames_failed == 0
        if mon is not None:
            _wait(mon, ecu.counters.sent[F.SENSOR_ID])
    finally:
        ecu_bus.shutdown()
        harness_bus.shutdown()
    return ecu


def test_persistent_valve_fault_confirms_in_cycle_two():
    ch = unique_channel("learn")
    mon_bus = _bus(ch)
    mon = MonitorEcu(mon_bus, clock="sim", serve_obd=False).start()
    try:
        ecu = _cycle_one_with_harness_fault(ch, [HEALTHY, HEALTHY], mon)
        st = mon.status()
        events = [t for _, t in mon.events]
    finally:
        mon.stop()
        mon_bus.shutdown()
    assert ecu.counters.cycles_done == 2
    assert st["dtcs"]["P0507"] & (dtc.CONFIRMED | dtc.WIR) == dtc.CONFIRMED | dtc.WIR and st["mil"]
    assert st["dtcs"]["P0106"] & (dtc.TF | dtc.PENDING) == 0
    assert any(t.startswith("P0507: pending") for t in events)
    assert any("P0507: confirmed" in t for t in events)
    assert any(t.startswith("learned values kept") for t in events)


def test_restart_between_cycles_with_nvm_still_confirms(tmp_path, monitor_core):
    ch = unique_channel("learn")
    nvm = tmp_path / "dtc.bin"
    learn = tmp_path / "dtc.bin.learn"
    mon_bus = _bus(ch)
    try:
        mon = MonitorEcu(mon_bus, clock="sim", serve_obd=False, nvm_path=nvm, core=monitor_core).start()
        try:
            _cycle_one_with_harness_fault(ch, [HEALTHY], mon)
            assert mon.status()["dtcs"]["P0507"] & dtc.PENDING
        finally:
            mon.stop()
        vals, status = learned_image.from_image(learn.read_bytes())
        assert status == learned_image.IMG_OK and vals[model_fdi.L_VALID] == 1.0
        good = learn.read_bytes()

        # restart: the same files, cycle 2 starts with the valve fault from t = 0 (the harness still forces it)
        faulty = S.from_args(seed=3, cold=0.0, duration=20.0, valve_fault_at=0.0).table[0]
        results = {}
        for name, image in (("kept", good), ("corrupt", good[:-1] + bytes([good[-1] ^ 0xFF]))):
            (tmp_path / name).mkdir()
            (tmp_path / name / "dtc.bin").write_bytes(nvm.read_bytes())
            (tmp_path / name / "dtc.bin.learn").write_bytes(image)
            mon2 = MonitorEcu(mon_bus, clock="sim", serve_obd=False, nvm_path=tmp_path / name / "dtc.bin",
                              core=monitor_core).start()  # fmt: skip
            ecu_bus = _bus(ch)
            try:
                ecu = SimulatorEcu(ecu_bus, [faulty], realtime=False, off_time_s=0.5, first_cycle=2)
                ecu.run()
                _wait(mon2, ecu.counters.sent[F.SENSOR_ID])
                results[name] = (mon2.status(), mon2.learn_nvm.load_status, mon2.nvm_status)
            finally:
                mon2.stop()
                ecu_bus.shutdown()
    finally:
        mon_bus.shutdown()
    st, lstatus, dstatus = results["kept"]
    assert lstatus == learned_image.IMG_OK and dstatus == dtc.IMG_OK
    assert st["dtcs"]["P0507"] & dtc.CONFIRMED and st["mil"]
    st, lstatus, dstatus = results["corrupt"]
    assert lstatus == learned_image.IMG_BAD_CRC and dstatus == dtc.IMG_OK  # reported and ignored, no crash
    assert not st["dtcs"]["P0507"] & dtc.CONFIRMED  # re-learned from scratch: the key-on fault is missed
    assert (tmp_path / "corrupt" / "dtc.bin.learn.bad").exists()
    rewritten = (tmp_path / "corrupt" / "dtc.bin.learn").read_bytes()
    assert learned_image.from_image(rewritten)[1] == learned_image.IMG_OK


def test_monitor_process_restarted_with_nvm_confirms_in_cycle_two(hub, tmp_path, c_library):
    nvm = tmp_path / "dtc.bin"
    tester_bus = _bus(hub.channel)
    notifier = can.Notifier(tester_bus, [], timeout=0.05)
    client = ObdClient(tester_bus, notifier, timeout=2.0)
    statuses = []
    try:
        mon = MonitorProcess(hub, nvm, "--core", "python")
        try:
            ecu = _cycle_one_with_harness_fault(hub.channel, [HEALTHY], None)
            mon.wait_for(client, ecu.counters.sent[F.SENSOR_ID])
        finally:
            statuses.append(mon.close())
        assert learned_image.from_image((tmp_path / "dtc.bin.learn").read_bytes())[1] == learned_image.IMG_OK
        # restarted as the C core: the DTC image and the learned values the Python core wrote are read back
        mon = MonitorProcess(hub, nvm, "--core", "c")
        try:
            assert any("learned values loaded" in line for line in mon.stderr), mon.stderr
            faulty = S.from_args(seed=3, cold=0.0, duration=20.0, valve_fault_at=0.0).table[0]
            ecu_bus = _bus(hub.channel)
            try:
                ecu = SimulatorEcu(ecu_bus, [faulty], realtime=False, off_time_s=0.5, first_cycle=2)
                ecu.run()
            finally:
                ecu_bus.shutdown()
            mon.wait_for(client, ecu.counters.sent[F.SENSOR_ID])
            confirmed = cmd_obd.ACTION_FUNCS["dtc"](client, True, None)[0]
        finally:
            statuses.append(mon.close())
    finally:
        client.close()
        notifier.stop()
        tester_bus.shutdown()
    first, second = statuses
    assert first["dtcs"]["P0507"] & dtc.PENDING and not first["dtcs"]["P0507"] & dtc.CONFIRMED
    assert (first["core"], second["core"]) == ("python", "c")
    assert second["dtcs"]["P0507"] & dtc.CONFIRMED and second["mil"]
    assert [c["code"] for c in confirmed["dtcs"]] == ["P0507"] and confirmed["mil"] is True
