"""Shared CAN bus arguments of the idlemon commands (python-can conventions).

Every command that opens a bus calls ``add_bus_arguments(parser)`` and later ``open_bus(args)``. The flags are
python-can's own (``can.cli.add_bus_arguments``): ``-i/--interface``, ``-c/--channel``, ``-b/--bitrate``,
``--fd``, ``--data-bitrate``, ``--timing``, ``--bus-kwargs``; plus ``--can-config FILE`` /
``--can-context NAME`` to read a python-can config file section explicitly.

Where nothing names the bus, python-can's own sources are consulted (``can.rc``, ``CAN_INTERFACE`` /
``CAN_CHANNEL`` / ``CAN_BITRATE`` / ``CAN_CONFIG``, ``~/.canrc`` ...). If they do not name an interface
either, the default is ``interface="virtual", channel="idlemon"``: every idlemon program in one process
meets there.
Across processes use a python-can-remote hub (``-i remote -c ws://127.0.0.1:PORT/``) or socketcan.

Failures to open the bus become ``ConfigError`` naming the field (``interface`` or ``channel``), so the CLI
prints one line and exits 2.
"""

from __future__ import annotations

import argparse
from typing import Any

import can
import can.cli
import can.util

from idlemon.errors import ConfigError

DEFAULT_INTERFACE = "virtual"
DEFAULT_CHANNEL = "idlemon"

# Interfaces refused outright: udp_multicast sends multicast datagrams, which idlemon never does.
REFUSED_INTERFACES = {"udp_multicast": "sends multicast traffic; use a python-can-remote hub on 127.0.0.1"}

_KEYS = ("channel", "interface", "bitrate", "fd", "data_bitrate", "timing", "can_filters")


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """Add python-can's bus arguments (and --can-config/--can-context) to ``parser``."""
    can.cli.add_bus_arguments(parser)
    group = next(g for g in parser._action_groups if g.title == "bus arguments")
    group.add_argument(
        "--can-config",
        metavar="FILE",
        default=None,
        help="python-can config file to read the bus from (default: python-can's usual files / environment)",
    )
    group.add_argument(
        "--can-context",
        metavar="SECTION",
        default=None,
        help="section of the python-can config (default: 'default')",
    )


def bus_config(args: argparse.Namespace | None = None, **overrides: Any) -> dict[str, Any]:
    """The keyword arguments ``open_bus`` passes to ``can.Bus``, resolved but not opened (for messages/tests).

    Order: explicit arguments (and ``overrides``), then the ``--can-config`` file section, then python-can's
    usual config sources, then the idlemon default (virtual / "idlemon").
    """
    given: dict[str, Any] = {}
    ns = vars(args) if args is not None else {}
    for key in _KEYS:
        if ns.get(key) is not None:
            given[key] = ns[key]
    given.update(ns.get("bus_kwargs") or {})
    given.update({k: v for k, v in overrides.items() if v is not None})

    path = ns.get("can_config")
    context = ns.get("can_context")
    if path is not None:
        try:
            with open(path, encoding="utf-8"):
                pass
        except OSError as exc:
            raise ConfigError("can-config", f"cannot read {path!r}: {exc.strerror}") from None
        section = can.util.load_file_config(path, context or "default")
        if not section:
            raise ConfigError("can-config", f"{path!r} has no section [{context or 'default'}]")
        for key, val in section.items():
            given.setdefault(key, can.util.cast_from_string(val) if isinstance(val, str) else val)

    interface = given.get("interface") or given.get("bustype")
    if interface is None and _python_can_names_interface(context):
        try:
            found = can.util.load_config(config=dict(given), context=context)
        except can.CanInterfaceNotImplementedError as exc:
            msg = f"python-can configuration names an unknown interface ({exc})"
            raise ConfigError("interface", msg) from None
        for key, val in found.items():
            given.setdefault(key, val)
    elif interface is None:
        given["interface"] = DEFAULT_INTERFACE
        given.setdefault("channel", DEFAULT_CHANNEL)
    if given.get("interface") is None:
        given["interface"] = interface
    given.pop("bustype", None)

    iface = given["interface"]
    if iface in REFUSED_INTERFACES:
        raise ConfigError("interface", f"{iface!r} is not allowed: {REFUSED_INTERFACES[iface]}")
    if iface not in can.VALID_INTERFACES:
        known = ", ".join(sorted(can.VALID_INTERFACES))
        raise ConfigError("interface", f"unknown CAN interface {iface!r} (python-can knows: {known})")
    if iface == "virtual" and given.get("channel") is None:
        given["channel"] = DEFAULT_CHANNEL
    if iface in ("remote", "socketcan", "socketcand") and given.get("channel") is None:
        raise ConfigError("channel", f"interface {iface!r} needs a channel (-c)")
    return given


def _python_can_names_interface(context: str | None) -> bool:
    """Whether python-can's own config sources (can.rc, environment, config files) name an interface."""
    sources = [can.rc, can.util.load_environment_config(context), can.util.load_environment_config()]
    sources += [can.util.load_file_config(None, context or "default"), can.util.load_file_config(None)]
    return any(src.get("interface") or src.get("bustype") for src in sources)


def describe(config: dict[str, Any]) -> str:
    """One line naming the bus, e.g. ``virtual:idlemon``."""
    return f"{config.get('interface')}:{config.get('channel')}"


def open_bus(args: argparse.Namespace | None = None, **overrides: Any) -> can.BusABC:
    """Open the bus the arguments name; ConfigError (field interface/channel) when that fails.

    ``overrides`` (e.g. ``receive_own_messages=False``) are passed to ``can.Bus`` as well. The caller shuts
    the bus down (use it as a context manager).
    """
    config = bus_config(args, **overrides)
    # Ask python-can not to re-read its config sources: bus_config() already resolved them.
    try:
        return can.Bus(ignore_config=True, **config)
    except can.CanInterfaceNotImplementedError as exc:
        raise ConfigError("interface", f"cannot use {config['interface']!r}: {exc}") from None
    except (can.CanInitializationError, OSError, ValueError, TypeError, ImportError) as exc:
        raise ConfigError("channel", f"cannot open {describe(config)}: {exc}") from None
    except can.CanError as exc:
        raise ConfigError("channel", f"cannot open {describe(config)}: {exc}") from None
    except Exception as exc:  # third-party backends raise their own types (e.g. can_remote.RemoteError)
        raise ConfigError("channel", f"cannot open {describe(config)}: {type(exc).__name__}: {exc}") from None
