"""The OBD server and the tester over ISO-TP: on `virtual` in one process, across processes through a
python-can-remote hub on 127.0.0.1, and on socketcan vcan0 where the kernel has it.

Raw frames are checked byte-exact: padding 0x55 to 8 bytes, first/consecutive frames, the tester's flow
control on 0x7E0.
"""

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from idlemon.firmware.core import dtc
from idlemon.tools import cli
from idlemon.tools.tester import obd_client as oc

from .obd_rig import Ecu, ScanTool, settle, three_confirmed

pytestmark = pytest.mark.bus
ROOT = Path(__file__).resolve().parent.parent.parent
@pytest.fixture(autouse=True)
def no_leaks():
    """Fail a test that leaves a thread, a virtual bus channel or a child process behind."""
    import can.interfaces.virtual as virtual

    threads = set(threading.enumerate())
    channels = set(virtual.channels)
    yield
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        extra = [t for t in threading.enumerate() if t not in threads and t.is_alive()]
        if not extra:
            break
        time.sleep(0.05)
    assert not extra, f"threads leaked: {[t.name for t in extra]}"
    leaked = {ch for ch in virtual.channels if ch not in channels and virtual.channels[ch]}
    assert not leaked, f"virtual buses left open on {leaked}"


def test_functional_mode03_three_dtcs_is_multi_frame_with_flow_control(virtual_bus):
    ecu, tester, sniff, _ = virtual_bus
    assert tester.client.request(b"\x03", functional=True).hex() == "430305070106c100"
    assert settle(sniff, 4) == [
        "7DF 01 03 55 55 55 55 55 55",
        "7E8 10 08 43 03 05 07 01 06",  # first frame, 8 bytes in all
        "7E0 30 00 00 55 55 55 55 55",  # the tester's flow control: CTS, no block limit, STmin 0
        "7E8 21 C1 00 55 55 55 55 55",  # consecutive frame, padded
    ]


def test_physical_single_frame_and_negative_answer(virtual_bus):
    ecu, tester, sniff, _ = virtual_bus
    assert tester.client.request(b"\x01\x0c", functional=False).hex() == "410c0c80"
    with pytest.raises(oc.ObdError) as err:
        tester.client.request(b"\x27\x01", functional=False)  # SecurityAccess: not served
    assert err.value.nrc == 0x11
    assert settle(sniff, 4) == [
        "7E0 02 01 0C 55 55 55 55 55",
        "7E8 04 41 0C 0C 80 55 55 55",
        "7E0 02 27 01 55 55 55 55 55",
        "7E8 03 7F 27 11 55 55 55 55",
    ]


def test_functional_unsupported_is_silent(virtual_bus):
    ecu, tester, sniff, _ = virtual_bus
    assert tester.client.request(b"\x27\x01", functional=True, timeout=0.3) is None
    assert settle(sniff, 1) == ["7DF 02 27 01 55 55 55 55 55"]
    assert ecu.server.silent == 1 and ecu.server.answers == 0


def test_vin_three_frames(virtual_bus):
    ecu, tester, sniff, _ = virtual_bus
    ans = tester.client.request(b"\x09\x02")
    assert ans == b"\x49\x02\x01" + b"5DLMNTRS7S7000063"
    frames = settle(sniff, 5)
    assert frames[1] == "7E8 10 14 49 02 01 35 44 4C"  # 20 bytes
    assert frames[3] == "7E8 21 4D 4E 54 52 53 37 53"
    assert frames[4] == "7E8 22 37 30 30 30 30 36 33"


def test_clear_over_the_bus_keeps_permanent(virtual_bus):
    ecu, tester, sniff, _ = virtual_bus
    assert tester.client.request(b"\x04") == b"\x44"
    assert tester.client.request(b"\x03") == b"\x43\x00"
    assert tester.client.request(b"\x0a").hex() == "4a0305070106c100"


def test_cli_dtc_json_and_text(virtual_bus, capsys):
    ecu, tester, sniff, channel = virtual_bus
    assert cli.main(["obd", "-i", "virtual", "-c", channel, "dtc", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mil"] is True
    assert [d["code"] for d in out["dtcs"]] == ["P0507", "P0106", "U0100"]
    assert cli.main(["obd", "-i", "virtual", "-c", channel, "dtc"]) == 0
    text = capsys.readouterr().out
    assert text.splitlines()[0] == "MIL ON, 3 confirmed DTC(s)"
    assert "  P0106  MAP/Barometric Pressure Circuit Range/Performance" in text
    assert cli.main(["obd", "-i", "virtual", "-c", channel, "pid", "0C", "05", "4C"]) == 0
    assert capsys.readouterr().out.splitlines() == [
        "0C engine speed: 800.0 rpm",
        "05 coolant temperature: 85 C",
        "4C commanded throttle actuator (IAC): 5.1 %",
    ]


def test_cli_freeze_shows_the_fault_estimates(virtual_bus, capsys):
    """DID FD05 beside the freeze frames: the estimates of the moment each frame was stored, "not available" for a
    frame stored while the estimator was not running; none at all shown when no frame has one."""
    ecu, tester, sniff, channel = virtual_bus
    base = ["obd", "-i", "virtual", "-c", channel, "freeze"]
    assert cli.main(base + ["--json"]) == 0
    assert "fault_estimates" not in json.loads(capsys.readouterr().out)  # three_confirmed: the estimator was off
    assert cli.main(base) == 0
    assert "FD05" not in capsys.readouterr().out
    d = ecu.state.d
    row = {ecu.state.code(i): i for i in range(d.shape[0])}
    d[row[0x0507], dtc.D_FF_FV], d[row[0x0507], dtc.D_FF_FP] = 23, -4  # 0.23 %, -0.04 kPa
    d[row[0x0106], dtc.D_FF_FV], d[row[0x0106], dtc.D_FF_FP] = -1, 178
    assert cli.main(base + ["--json"]) == 0
    assert json.loads(capsys.readouterr().out)["fault_estimates"] == [
        dict(frame=0, dtc="P0106", valve_bias_pct=-0.01, map_bias_kpa=1.78),
        dict(frame=1, dtc="P0507", valve_bias_pct=0.23, map_bias_kpa=-0.04),
        dict(frame=2, dtc="U0100", valve_bias_pct=None, map_bias_kpa=None),
    ]
    assert cli.main(base) == 0
    assert capsys.readouterr().out.splitlines()[-4:] == [
        "fault estimates when stored (22 FD05):",
        "  frame 0 P0106: IAC valve bias -0.01 %, MAP bias +1.78 kPa",
        "  frame 1 P0507: IAC valve bias +0.23 %, MAP bias -0.04 kPa",
        "  frame 2 U0100: IAC valve bias not available, MAP bias not available",
    ]


def test_cli_every_action(virtual_bus, capsys):
    ecu, tester, sniff, channel = virtual_bus
    assert dtc.set_monitor_result(ecu.state, 0xE1, 0x80, 3.5, 0.0, 1.0) == dtc.MON_OK  # P0507 is failed
    base = ["obd", "-i", "virtual", "-c", channel]
    assert cli.main(base + ["freeze", "--json"]) == 0
    ff = json.loads(capsys.readouterr().out)["freeze_frames"]
    assert [f["dtc"] for f in ff] == ["P0106", "P0507", "U0100"]
    assert ff[1]["values"][1] == dict(pid="0C", frame=1, name="engine speed", value=846.25, unit="rpm")
    assert cli.main(base + ["mode6", "--json"]) == 0
    tests = json.loads(capsys.readouterr().out)["tests"]
    assert len(tests) == 7 and tests[0]["value"] == 3.5 and tests[0]["max"] == 1.0 and not tests[0]["passed"]
    assert tests[2]["completed"] is False
    assert cli.main(base + ["status", "--json"]) == 0
    status = json.loads(capsys.readouterr().out)
    assert status["since_clear"] == dict(mil=True, ccm_supported=True, ccm_incomplete=True, dtc_count=3)
    assert [r["status"] for r in status["dtc_records"]] == ["AF", "AF", "AF", "50"]  # P0506 not completed
    assert cli.main(base + ["vin", "--json"]) == 0
    vin = json.loads(capsys.readouterr().out)
    assert vin["vin"] == "5DLMNTRS7S7000063" and vin["ecu_name"] == "ECM-IdleMonitor" and len(vin["cvn"]) == 8
    assert cli.main(base + ["pending"]) == 0
    assert capsys.readouterr().out.startswith("3 pending DTC(s)")
    assert cli.main(base + ["clear"]) == 0
    capsys.readouterr()
    assert cli.main(base + ["permanent", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["dtcs"]) == 3
    assert cli.main(base + ["dtc", "--physical"]) == 0
    assert capsys.readouterr().out.startswith("MIL off, 0 confirmed")


def test_cli_no_data_on_an_empty_bus(capsys):
    assert cli.main(["obd", "-i", "virtual", "-c", "obd-nobody", "dtc", "--timeout", "0.2"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("NO DATA (request 03: no answer within 0.2 s on virtual:obd-nobody)")


# --- across processes: python-can-remote hub on 127.0.0.1 ---------------------------------------------------
@pytest.fixture
def hub():
    from can_remote.server import RemoteServer

    server = RemoteServer("127.0.0.1", 0, interface="virtual", channel="obd-hub")
    assert server.server_address[0] == "127.0.0.1"
    thread = threading.Thread(target=server.serve_forever, kwargs=dict(poll_interval=0.05), daemon=True)
    thread.start()
    yield f"ws://127.0.0.1:{server.server_port}/"
    server.shutdown()
    server.server_close()
    thread.join(timeout=2)
    for client in list(server.clients):  # close the hub's per-client virtual buses
        try:
            client.bus.shutdown()
        except Exception:
            pass
    time.sleep(0.1)


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT))


def test_cli_in_another_process_through_the_hub(hub):
    ecu = Ecu(dict(interface="virtual", channel="obd-hub"), three_confirmed())  # joins the hub in-process
    try:
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "idlemon.tools.cli",
                "obd",
                "-i",
                "remote",
                "-c",
                hub,
                "dtc",
                "--json",
                "--timeout",
                "3",
            ],
            capture_output=True,
            text=True,
            timeout=60,
            env=_env(),
        )
    finally:
        ecu.close()
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["mil"] is True and [d["code"] for d in out["dtcs"]] == ["P0507", "P0106", "U0100"]


ECU_CHILD = r"""
import sys, can, time
from idlemon.firmware.core import dtc, obd_service
from idlemon.firmware.host.obd_isotp import ObdServer
st = dtc.init(dtc.make_cal())
for c in range(2):
    dtc.operation_cycle_start(st)
    dtc.report(st, dtc.VALVE, True, 10_000 * c, 22.5, 846.25, 3.0, 4.72, 61.0)
    if c == 0:
        for t in (5, 25):  # held for the pressure test's 20 ms fail debounce
            dtc.report(st, dtc.PRESSURE, True, t, 24.3, 800.0, 0.0, 4.9, 60.0)
        dtc.operation_cycle_end(st, True)
bus = can.Bus(interface="remote", channel=sys.argv[1])
notifier = can.Notifier(bus, [], timeout=0.02)
server = ObdServer(bus, notifier, lambda: st, lambda: obd_service.Live(rpm=812.0))
server.start()
print("ready", flush=True)
sys.stdin.readline()
server.stop(); notifier.stop(); bus.shutdown()
print("served", server.requests, server.answers, flush=True)
"""


def test_server_in_another_process_through_the_hub(hub):
    proc = subprocess.Popen(
        [sys.executable, "-c", ECU_CHILD, hub],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
        tester = ScanTool(dict(interface="remote", channel=hub), timeout=3.0)
        try:
            assert tester.client.request(b"\x03").hex() == "43010507"
            # P0106 failed in the first cycle only and was not tested in the second: still pending
            assert tester.client.request(b"\x07").hex() == "470205070106"
        finally:
            tester.close()
    finally:
        out, _ = proc.communicate("\n", timeout=20)
    assert proc.returncode == 0 and out.split()[:3] == ["served", "2", "2"]


def _has_vcan0():
    if not hasattr(socket, "AF_CAN"):
        return False
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        s.bind(("vcan0",))
        s.close()
        return True
    except OSError:
        return False


@pytest.mark.skipif(
    not _has_vcan0(),
    reason="no SocketCAN vcan0 on this kernel (AF_CAN unsupported or "
    "no vcan0: ip link add dev vcan0 type vcan && ip link set up vcan0)",
)
def test_socketcan_vcan0():
    kwargs = dict(interface="socketcan", channel="vcan0")
    ecu = Ecu(kwargs, three_confirmed())
    tester = ScanTool(kwargs)
    try:
        assert tester.client.request(b"\x03").hex() == "430305070106c100"
    finally:
        tester.close()
        ecu.close()


def test_latency_benchmark_runs_and_reports_every_kind():
    from idlemon.simbench import bench_obd

    for load in ("sensors", "fast"):
        res = bench_obd.measure(requests=5, rate=200.0, transport="virtual", load=load)
        assert set(res["kinds"]) == set(bench_obd.REQUESTS)
        for name, r in res["kinds"].items():
            assert r["n"] + r["timeouts"] == 5 and r["answer"]["median_ms"] > 0
            assert (r["responder"]["n"] > 0) == bench_obd.REQUESTS[name][1]  # the baseline answers functional ones
        assert res["sensor_frames_per_s"] > 0 and res["responder_answers"] >= 15


def test_physical_multi_frame_request_gets_flow_control(virtual_bus):
    ecu, tester, sniff, _ = virtual_bus
    req = bytes.fromhex("02 02 00 0C 00 0B 00 05 00 0D 00 4C 00")  # 13 bytes: FF + CF, the ECU sends the FC
    ans = tester.client.request(req, functional=False)
    assert ans.hex(" ").upper() == "42 02 00 01 06 0C 00 0C 84 0B 00 18 05 00 64 0D 00 00 4C 00 0C"
    frames = settle(sniff, 7)
    assert frames[:3] == [
        "7E0 10 0D 02 02 00 0C 00 0B",
        "7E8 30 00 00 55 55 55 55 55",  # our flow control: CTS, block size 0, STmin 0 (obd calibrations)
        "7E0 21 00 05 00 0D 00 4C 00",
    ]
    assert frames[3].startswith("7E8 10 15 42 02 00 01 06 0C")
