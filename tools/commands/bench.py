"""`idlemon bench NAME`: benchmarks that print figures (speed targets are checked here, never in unit tests).

Each benchmark module defines add_arguments(parser) and run(args) -> exit code, and a one-line docstring.
"""

from __future__ import annotations

import importlib

# name -> module path
BENCHES = {
    "plant": "idlemon.simbench.bench_plant",
    "ecu": "idlemon.simbench.bench_ecu",
    "monitor": "idlemon.simbench.bench_monitor",
    "obd": "idlemon.simbench.bench_obd",
    "fdi": "idlemon.simbench.bench_fdi",
    "robustness": "idlemon.simbench.bench_robustness",
}


def add_subparser(subparsers) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark and print its figures")
    sub = parser.add_subparsers(dest="bench", metavar="NAME", required=True)
    for name, path in BENCHES.items():
        mod = importlib.import_module(path)
        p = sub.add_parser(name, help=(mod.__doc__ or "").strip().splitlines()[0])
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
