"""`idlemon obd`: an OBD-II tester on the bus (ISO-TP, 0x7DF/0x7E0 -> 0x7E8) printing decoded answers.

Exit codes: 0 answered, 1 no answer (NO DATA) or a negative answer, 2 bad arguments / bus.
"""

from __future__ import annotations

import argparse
import json
import sys

import can
from idlemon.firmware.core import dtc
from idlemon.tools import busargs
from idlemon.tools.tester import obd_client as oc
from idlemon.tools.tester.uds_client import UdsTester

from idlemon.errors import ConfigError

ACTIONS = ("dtc", "pending", "permanent", "clear", "status", "freeze", "mode6", "pid", "vin")
FREEZE_PIDS = (0x0B, 0x0C, 0x0D, 0x05, 0x4C)


class NoData(Exception):
    pass


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser(
        "obd",
        help="OBD-II tester: read DTCs, freeze frames, mode 06, PIDs, VIN from the monitor",
        description="OBD-II tester (ISO-TP on 0x7DF/0x7E0, answers on 0x7E8). Actions: dtc (mode 03 + MIL), "
        "pending (07), permanent (0A), clear (04), status (01 01/41, UDS status per DTC, counters), "
        "freeze (02), mode6 (06), pid PID... (01, hex PIDs, at most 6), vin (09).",
    )
    busargs.add_bus_arguments(p)
    p.add_argument("action", choices=ACTIONS, help="what to read")
    p.add_argument("pids", nargs="*", help="for 'pid': hex PIDs, e.g. 0C 0B 05")
    p.add_argument("--json", action="store_true", help="print the decoded answer as JSON")
    p.add_argument("--timeout", type=float, default=1.0, help="seconds to wait for each answer (default 1)")
    p.add_argument(
        "--physical", action="store_true", help="send requests to 0x7E0 instead of the functional 0x7DF"
    )
    p.add_argument("--protocol", choices=("j1979", "uds"), default="j1979",
                   help="j1979: services 01-0A (default); uds: OBD on UDS (SAE J1979-2: 22 F4xx/F6xx/F8xx, 19, 14)")
    p.set_defaults(func=run)


def _parse_pids(texts: list[str]) -> list[int]:
    if not texts:
        raise ConfigError("pids", "'pid' needs at least one PID (hex, e.g. 0C)")
    if len(texts) > 6:
        raise ConfigError("pids", f"{len(texts)} PIDs: a service 01 request carries at most 6")
    out = []
    for t in texts:
        try:
            v = int(t, 16)
        except ValueError:
            raise ConfigError("pids", f"{t!r} is not a hex PID") from None
        if not 0 <= v <= 0xFF:
            raise ConfigError("pids", f"{t!r} is not a PID (00-FF)")
        out.append(v)
    return out


def run(args: argparse.Namespace) -> int:
    if args.timeout <= 0:
        raise ConfigError("timeout", "must be > 0")
    pids = _parse_pids(args.pids) if args.action == "pid" else None
    if args.action != "pid" and args.pids:
        raise ConfigError("pids", f"'{args.action}' takes no PIDs")
    bus = busargs.open_bus(args)
    notifier = can.Notifier(bus, [], timeout=0.05)
    client = None
    try:
        client = oc.ObdClient(bus, notifier, timeout=args.timeout)
        if args.protocol == "uds":
            client = UdsTester(client)  # the same actions, asked in J1979-2's requests
        result, text = ACTION_FUNCS[args.action](client, not args.physical, pids)
    except NoData as exc:
        print(
            f"NO DATA ({exc}: no answer within {args.timeout:g} s on "
            f"{busargs.describe(busargs.bus_config(args))})",
            file=sys.stderr,
        )
        return 1
    except oc.ObdError as exc:
        print(f"idlemon obd {args.action}: {exc}", file=sys.stderr)
        return 1
    except ConfigError:
        raise
    except ValueError as exc:  # an answer that does not fit its own layout (the decoders say why)
        print(f"idlemon obd {args.action}: malformed answer: {exc}", file=sys.stderr)
        return 1
    finally:
        if client is not None:
            client.close()
        notifier.stop()
        bus.shutdown()
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(text)
    return 0


def _ask(client, req: bytes, functional: bool) -> bytes:
    ans = client.request(req, functional)
    if ans is None:
        raise NoData(f"request {req.hex(' ').upper()}")
    return ans


def _dtcs(sid, title):
    def action(client, functional, _):
        codes = oc.decode_dtc_list(_ask(client, bytes((sid,)), functional))
        result = {"dtcs": codes}
        lines = []
        if sid == 0x03:
            st = oc.decode_pid_01(_ask(client, b"\x01\x01", functional))[0]["value"]
            result["mil"] = st["mil"]
            lines.append(f"MIL {'ON' if st['mil'] else 'off'}, {len(codes)} {title}")
        else:
            lines.append(f"{len(codes)} {title}")
        lines += [f"  {c['code']}  {c['description']}" for c in codes]
        return result, "\n".join(lines)

    return action


def _clear(client, functional, _):
    _ask(client, b"\x04", functional)
    return {"cleared": True}, "DTCs cleared (permanent DTCs remain until their monitor passes)"


def _status(client, functional, _):
    ans = _ask(client, b"\x01\x01\x41", functional)
    since_clear, this_cycle = (p["value"] for p in oc.decode_pid_01(ans))
    result = {"since_clear": since_clear, "this_cycle": this_cycle}
    lines = [
        f"MIL {'ON' if since_clear['mil'] else 'off'}, {since_clear['dtc_count']} confirmed DTC(s)",
        f"comprehensive component monitoring: since clear "
        f"{'incomplete' if since_clear['ccm_incomplete'] else 'complete'}, this cycle "
        f"{'incomplete' if this_cycle['ccm_incomplete'] else 'complete'}",
    ]
    try:
        records = oc.decode_dtc_records(_ask(client, b"\x22\xfd\x01", functional))
        counters = oc.decode_counters(_ask(client, b"\x22\xfd\x00", functional))
    except (NoData, oc.ObdError):
        records, counters = None, None
    if records is not None:
        result["dtc_records"] = records
        result["counters"] = counters
        lines.append("DTC    status  failing/passing cycles  aging  permanent  bits")
        for r in records:
            lines.append(
                f"{r['code']}  {r['status']}      {r['failing_cycles']:>3}/{r['passing_cycles']:<3}"
                f"                {r['aging_warmups']:>3}   {'yes' if r['permanent'] else 'no ':<9}  "
                f"{', '.join(r['bits'])}"
            )
        lines.append("counters: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in counters.items()))
    try:
        sup = oc.decode_supervision(_ask(client, b"\x22\xfd\x03", functional))
    except (NoData, oc.ObdError):
        sup = None  # an ECU without frame supervision
    if sup is not None:
        result["frame_supervision"] = sup
        lines.append("frame supervision: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in sup.items()))
    try:
        ena = oc.decode_enable(_ask(client, b"\x22\xfd\x04", functional))
    except (NoData, oc.ObdError):
        ena = None  # an ECU without enable statistics
    if ena is not None:
        result["valve_test_enable"] = ena
        lines.append(
            f"IAC valve test this cycle: {ena['valve_frames_tested']} frames tested, "
            f"{ena['valve_frames_suspended']} suspended ({ena['valve_suspended_pct']} %)"
        )
    return result, "\n".join(lines)


def _freeze(client, functional, _):
    frames, lines = [], []
    for n in range(8):
        try:
            ans = client.request(bytes((0x02, 0x02, n)), functional)
        except oc.ObdError:
            break
        if ans is None:
            if n == 0:
                raise NoData("request 02 02 00")
            break
        first = oc.decode_freeze(ans)[0]
        if first["value"] is None:
            break
        values = []
        for k in range(0, len(FREEZE_PIDS), 3):  # 3 PID/frame pairs fill one single frame (7 bytes)
            req = bytearray((0x02,))
            for pid in FREEZE_PIDS[k : k + 3]:
                req += bytes((pid, n))
            values += oc.decode_freeze(_ask(client, bytes(req), functional))
        frames.append({"frame": n, "dtc": first["value"], "values": values})
        lines.append(
            f"frame {n}: stored by {first['value']} "
            f"{oc.DTC_TEXT.get(dtc.dtc_from_str(first['value']), '')}"
        )
        lines += [f"  {v['name']}: {v['value']} {v['unit']}" for v in values]
    if not frames:
        lines.append("no freeze frame stored")
    result = {"freeze_frames": frames}
    try:  # the manufacturer record at full resolution (service 02's PIDs are 1 kPa / 0.39 % coarse)
        records = oc.decode_freeze_records(_ask(client, b"\x22\xfd\x02", functional))
    except (NoData, oc.ObdError, ValueError):
        records = None
    if records:
        result["full_resolution"] = records
        lines.append("full resolution (22 FD02):")
        lines += [
            f"  frame {r['frame']} {r['dtc']}: MAP {r['map_kpa']:.2f} kPa, {r['rpm']:.2f} rpm, "
            f"{r['speed_kph']} km/h, coolant {r['coolant_c']} C, IAC {r['iac_pct']:.2f} %, tick {r['tick']}"
            for r in records
        ]
    try:  # the fault estimator's estimates of each frame (an ECU without DID FD05 answers with a negative response)
        estimates = oc.decode_freeze_estimates(_ask(client, b"\x22\xfd\x05", functional))
    except (NoData, oc.ObdError, ValueError):
        estimates = None
    shown = [e for e in estimates or () if e["valve_bias_pct"] is not None or e["map_bias_kpa"] is not None]
    if shown:  # all "not available" = the estimator was not running: nothing to show
        result["fault_estimates"] = estimates
        lines.append("fault estimates when stored (22 FD05):")
        lines += [
            f"  frame {e['frame']} {e['dtc']}: IAC valve bias {_est(e['valve_bias_pct'], '%')}, "
            f"MAP bias {_est(e['map_bias_kpa'], 'kPa')}"
            for e in estimates
        ]
    return result, "\n".join(lines)


def _est(value, unit):
    return "not available" if value is None else f"{value:+.2f} {unit}"


def _mode6(client, functional, _):
    supported, base = [], 0x00
    while True:
        ids = oc.decode_bitmap_answer(_ask(client, bytes((0x06, base)), functional))
        supported += [int(i, 16) for i in ids if int(i, 16) % 0x20]
        nxt = base + 0x20
        if f"{nxt:02X}" not in ids or nxt > 0xE0:
            break
        base = nxt
    tests, lines = [], []
    for mid in supported:
        for t in oc.decode_mode6(_ask(client, bytes((0x06, mid)), functional)):
            tests.append(t)
            verdict = "not completed" if not t["completed"] else ("pass" if t["passed"] else "FAIL")
            lines.append(
                f"MID {t['mid']} TID {t['tid']} {t['monitor']}: {t['value']:g} {t['unit']} "
                f"(limits {t['min']:g} .. {t['max']:g}) {verdict}"
            )
    return {"tests": tests}, "\n".join(lines) if lines else "no monitor results"


def _pid(client, functional, pids):
    values = oc.decode_pid_01(_ask(client, bytes([0x01] + pids), functional))
    lines = []
    for v in values:
        val = v["value"]
        if isinstance(val, dict):
            val = ", ".join(f"{k} {x}" for k, x in val.items())
        elif isinstance(val, list):
            val = " ".join(val)
        lines.append(f"{v['pid']} {v['name']}: {val} {v['unit']}".rstrip())
    return {"pids": values}, "\n".join(lines)


def _vin(client, functional, _):
    vin = oc.decode_vehicle_info(_ask(client, b"\x09\x02", functional))
    result = {"vin": vin}
    for key, it in (("calid", 0x04), ("cvn", 0x06), ("ecu_name", 0x0A)):
        try:
            ans = client.request(bytes((0x09, it)), functional)
        except oc.ObdError:
            ans = None
        if ans is not None:
            v = oc.decode_vehicle_info(ans)
            result[key] = v.hex().upper() if isinstance(v, bytes) else v
    text = "\n".join(f"{k.upper().replace('_', ' ')}: {v}" for k, v in result.items())
    return result, text


ACTION_FUNCS = {
    "dtc": _dtcs(0x03, "confirmed DTC(s)"),
    "pending": _dtcs(0x07, "pending DTC(s)"),
    "permanent": _dtcs(0x0A, "permanent DTC(s)"),
    "clear": _clear,
    "status": _status,
    "freeze": _freeze,
    "mode6": _mode6,
    "pid": _pid,
    "vin": _vin,
}
