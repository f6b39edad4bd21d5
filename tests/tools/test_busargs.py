"""tools/busargs.py: python-can's bus arguments, its config sources, the idlemon default, clear errors."""

from __future__ import annotations

import argparse

import can
import pytest
from idlemon.tools import busargs, cli

from idlemon.errors import ConfigError

from ..buses import vcan0_skip_reason

pytestmark = pytest.mark.usefixtures("no_bus_leaks")


@pytest.fixture
def parser():
    p = argparse.ArgumentParser()
    busargs.add_bus_arguments(p)
    return p


@pytest.fixture(autouse=True)
def no_python_can_config(monkeypatch, tmp_path):
    """Tests see no user config: no CAN_* environment, no ~/.canrc, empty can.rc."""
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(can.util, "CONFIG_FILES", [str(tmp_path / "no.canrc")])
    monkeypatch.setattr(can, "rc", {})


def test_default_is_virtual_idlemon(parser):
    assert busargs.bus_config(parser.parse_args([])) == {"interface": "virtual", "channel": "idlemon"}
    with busargs.open_bus(parser.parse_args([])) as bus:
        assert bus.channel_info == "Virtual bus channel idlemon"


def test_python_can_flags(parser):
    args = parser.parse_args(["-i", "virtual", "-c", "x1", "-b", "250000", "--bus-kwargs", "rx_queue_size=4"])
    assert busargs.bus_config(args) == {
        "interface": "virtual",
        "channel": "x1",
        "bitrate": 250000,
        "rx_queue_size": 4,
    }
    with busargs.open_bus(args) as bus:
        assert bus.channel_id == "x1"


def test_virtual_without_channel_joins_the_idlemon_channel(parser):
    assert busargs.bus_config(parser.parse_args(["-i", "virtual"]))["channel"] == "idlemon"


def test_environment(parser, monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    assert busargs.bus_config(parser.parse_args([])) == {"interface": "virtual", "channel": "from-env"}
    # explicit flags win over the environment
    assert busargs.bus_config(parser.parse_args(["-c", "flag"]))["channel"] == "flag"


def test_python_can_config_file(parser, tmp_path):
    f = tmp_path / "can.ini"
    f.write_text(
        "[default]\ninterface = virtual\nchannel = from-file\nbitrate = 500000\n"
        "[bench]\ninterface = virtual\nchannel = other\n"
    )
    assert busargs.bus_config(parser.parse_args(["--can-config", str(f)])) == {
        "interface": "virtual",
        "channel": "from-file",
        "bitrate": 500000,
    }
    got = busargs.bus_config(parser.parse_args(["--can-config", str(f), "--can-context", "bench"]))
    assert got["channel"] == "other"


def test_users_canrc_is_honoured(parser, tmp_path, monkeypatch):
    rc = tmp_path / "canrc"
    rc.write_text("[default]\ninterface = virtual\nchannel = home\n")
    monkeypatch.setattr(can.util, "CONFIG_FILES", [str(rc)])
    assert busargs.bus_config(parser.parse_args([]))["channel"] == "home"


@pytest.mark.parametrize(
    ("argv", "env", "field", "text"),
    [
        (["-i", "udp_multicast"], {}, "interface", "not allowed: sends multicast"),
        ([], {"CAN_INTERFACE": "nosuch"}, "interface", "unknown interface"),
        (["-i", "remote"], {}, "channel", "needs a channel"),
        (["--can-config", "/nonexistent/can.ini"], {}, "can-config", "cannot read"),
    ],
)
def test_bad_bus_configuration(parser, monkeypatch, argv, env, field, text):
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    with pytest.raises(ConfigError, match=text) as exc:
        busargs.open_bus(parser.parse_args(argv))
    assert exc.value.field == field


def test_unknown_interface_in_code_and_in_the_cli(parser, capsys):
    with pytest.raises(ConfigError, match="unknown CAN interface 'nosuch'") as exc:
        busargs.bus_config(interface="nosuch")
    assert exc.value.field == "interface"
    with pytest.raises(SystemExit) as ex:
        cli.main(["ecu", "-i", "nosuch", "--fast"])
    assert ex.value.code == 2
    assert "invalid choice: 'nosuch'" in capsys.readouterr().err


def test_unreachable_remote_hub_is_a_channel_error(capsys):
    import socket

    with socket.socket() as s:  # a port that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert cli.main(["ecu", "-i", "remote", "-c", f"ws://127.0.0.1:{port}/", "--fast", "--warm"]) == 2
    err = capsys.readouterr().err
    assert "error: channel: cannot open remote:ws://127.0.0.1:" in err and "refused" in err


def test_missing_socketcan_channel_is_a_channel_error(capsys):
    if vcan0_skip_reason() is None:
        pytest.skip("this machine has SocketCAN: use a channel name that does not exist instead")
    assert cli.main(["ecu", "-i", "socketcan", "-c", "vcan0", "--fast", "--warm"]) == 2
    assert "error: channel: cannot open socketcan:vcan0" in capsys.readouterr().err


def test_nonexistent_socketcan_interface_is_a_channel_error(capsys):
    reason = vcan0_skip_reason()
    if reason is not None and "no vcan0" not in reason:
        pytest.skip(f"no SocketCAN here ({reason}); covered by the vcan0 case")
    assert cli.main(["ecu", "-i", "socketcan", "-c", "idlemon-nosuch0", "--fast"]) == 2
    assert "error: channel: cannot open socketcan:idlemon-nosuch0" in capsys.readouterr().err


def test_remote_hub_reaches_the_same_bus(hub):
    with (
        busargs.open_bus(interface="remote", channel=hub.url) as a,
        can.Bus(interface="virtual", channel=hub.channel) as b,
    ):
        a.send(can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False))
        msg = b.recv(timeout=5)
    assert msg is not None and msg.arbitration_id == 0x123 and bytes(msg.data) == b"\x01\x02"
