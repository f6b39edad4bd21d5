"""`idlemon structural`: structural analysis of the idle model (the paper's section 2.3), both readings.

Needs the optional extra `structural` (the Fault Diagnosis Toolbox); without it the command exits with 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import textwrap
from pathlib import Path

from idlemon.errors import ConfigError

TITLES = {
    "fault": "T_fri+dist as a fault (the paper's reading, its Figures 4 and 5)",
    "unknown": "T_fri+dist as an unknown input (the paper's variable list; what its UIO does)",
}


def _structural():
    """The analysis module, or a ConfigError that says how to install the toolbox."""
    try:
        return importlib.import_module("idlemon.simbench.structural")
    except ModuleNotFoundError as exc:
        if exc.name != "faultdiagnosistoolbox":
            raise
        raise ConfigError(
            "faultdiagnosistoolbox",
            "not installed; the structural analysis is an optional extra: pip install idlemon[structural]",
        ) from exc


def _set(names) -> str:
    return "{" + ", ".join(names) + "}" if names else "none"


def _list(names) -> str:
    return ", ".join(names) or "none"


def _table(rows: list[str], cols: list[str], matrix, notes=None) -> list[str]:
    w = max(len(r) for r in rows) + 2
    out = ["  " + " " * w + " ".join(f"{c:>5}" for c in cols)]
    for n, (name, row) in enumerate(zip(rows, matrix, strict=True)):
        out.append(f"  {name:<{w}}" + " ".join(f"{v:>5}" for v in row) + (f"   {notes[n]}" if notes else ""))
    return out


def _paper(res: dict) -> str:
    if res["paper_faults"] is None:
        return "-"
    return _set(res["paper_faults"]) + ("" if res["agrees_with_paper"] else " (differs)")


def format_reading(reading: str, r: dict, pairs_text) -> str:
    m, dm, iso, fsm = r["model"], r["dm"], r["isolability"], r["fsm"]
    lines = [
        f"== {TITLES[reading]} ==",
        f"model: {r['unknowns']} unknowns, {r['known']} known ({_list(m['known'])}), {r['faults']} faults "
        f"({_list(m['faults'])}), {r['equations']} equations",
        f"redundancy: {r['redundancy']}; whole model over-determined: "
        + ("yes" if r["whole_model_overdetermined"] else "no"),
        f"DM: under-determined {_set(dm['under']['equations'])}; just-determined "
        f"{' '.join(_set(b['equations']) for b in dm['just']) or 'none'}; "
        f"over-determined {_set(dm['over']['equations'])}",
        "equivalence classes of M+: " + " ".join(_set(c) for c in r["equivalence_classes"]),
        f"detectable: {_list(r['detectable'])}; not detectable: {_list(r['not_detectable'])}",
        f"isolable: {pairs_text(iso['isolable'])}; not isolable: {pairs_text(iso['not_isolable'])}",
        "isolability matrix (toolbox convention, 1 = row fault NOT isolable from column fault):",
        *_table(iso["faults"], iso["faults"], iso["matrix"]),
    ]
    for c, name in (("int", "integral"), ("der", "derivative")):
        cr = r["causality"][c]
        lines.append(
            f"{name} causality: detectable {_list(cr['detectable'])}; isolable {pairs_text(cr['isolable'])}"
        )
    if "isolability_with_load" in r:
        lines.append(
            "with T_fd present at the same time: isolable "
            + pairs_text(r["isolability_with_load"]["isolable"])
        )
    sensors = r["sensor_placement"]
    lines.append(
        "extra sensors for full isolability: "
        + ("none needed" if sensors == [[]] else "one of the sets " + " ".join(_set(s) for s in sensors))
    )
    lines.append("MSO sets:")
    lines += [
        f"  {s['name']}: faults {_set(s['faults'])}, known {_set(s['known'])}, "
        f"equations {' '.join(s['equations'])}"
        for s in r["mso"]
    ]
    lines.append("the monitor's residuals (T_fd decoupled), signatures derived from their equations:")
    notes = [f"realises {_list(x['realises_mso'])}; paper: {_paper(x)}" for x in fsm["residuals"]]
    lines += _table([x["name"] for x in fsm["residuals"]], fsm["faults"], fsm["matrix"], notes)
    lines.append(
        f"isolable with these residuals: {pairs_text(fsm['isolable'])}; structurally: "
        f"{pairs_text(fsm['structurally_isolable'])}; lost: {pairs_text(fsm['lost'])}"
    )
    lines.append("what it means:")
    for sentence in r["explanation"]:
        lines += textwrap.wrap(
            sentence, 110, initial_indent="  - ", subsequent_indent="    ", break_on_hyphens=False
        )
    return "\n".join(lines)


def _run(args: argparse.Namespace) -> int:
    structural = _structural()
    plots_dir = None if args.plots is None else Path(args.plots)
    if plots_dir is not None and plots_dir.exists() and not plots_dir.is_dir():
        raise ConfigError("--plots", f"{plots_dir} exists and is not a directory")
    results = structural.analyse_all()
    if args.json:
        json.dump(results, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(
            "Structural analysis of the idle model e1..e11 (Yang & Rizzoni, section 2.3), "
            f"faultdiagnosistoolbox {structural.fdt.__version__}\n"
        )
        print("\n\n".join(format_reading(k, v, structural.pairs_text) for k, v in results.items()))
    if plots_dir is not None:
        written = structural.write_plots(plots_dir)
        print("plots: " + ", ".join(map(str, written)), file=sys.stderr if args.json else sys.stdout)
    return 0


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser(
        "structural",
        help="structural analysis of the idle model (needs: pip install idlemon[structural])",
        description=__doc__.splitlines()[0],
    )
    p.add_argument(
        "--json", action="store_true", help="one object per reading, under the keys 'fault' and 'unknown'"
    )
    p.add_argument("--plots", metavar="DIR", help="write PNGs like the paper's Figures 4 and 5 into DIR")
    p.set_defaults(func=_run)
