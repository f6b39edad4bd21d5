"""`idlemon bench NAME`: benchmarks that print figures (speed targets are checked here, never in unit tests).

Each benchmark module defines add_arguments(parser) and run(args) -> exit code, and is imported only when chosen.
"""

from __future__ import annotations

from idlemon.tools.subcommands import LazyParser, module_loader

# name -> (module path, help). A benchmark module is imported only when its benchmark runs (or shows its --help).
BENCHES = {
    "plant": ("idlemon.simbench.bench_plant", "plant speed: simulated 5 ms steps per second, beside scipy's solve_ivp"),
    "ecu": ("idlemon.simbench.bench_ecu", "simulator ECU on a bus: frames/s in fast mode, period jitter in realtime"),
    "monitor": ("idlemon.simbench.bench_monitor", "monitor throughput: sensor frames/s through the monitor ECU"),
    "obd": ("idlemon.simbench.bench_obd", "OBD request -> complete answer latency while sensor frames stream"),
    "fdi": ("idlemon.simbench.bench_fdi", "FDI evaluation as in the paper: ROC-tuned thresholds, rates on test runs"),
    "robustness": ("idlemon.simbench.bench_robustness", "robustness soak: fuzzed frames, gaps, floods, SIGKILLs"),
    "campaign": ("idlemon.simbench.campaign.bench", "campaign engine: Dask overhead, 1 vs 2 workers, memory"),
    "estimator": ("idlemon.simbench.estimator_campaign",
                  "the fault estimator beside the paper's methods: detection against fault size, false alarms"),
    "estimator-cycles": ("idlemon.simbench.estimator_cycles",
                         "the fault estimator's learned values: a fault kept or repaired at the next key-on"),
    "estimator-floor": ("idlemon.simbench.estimator_floor",
                        "the fault estimator's valve estimate: its noise floor, the model's error, the smallest bias"),
}


def add_subparser(subparsers) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark and print its figures")
    sub = parser.add_subparsers(dest="bench", metavar="NAME", required=True, parser_class=LazyParser)
    for name, (path, text) in BENCHES.items():
        sub.add_parser(name, help=text, description=text, loader=module_loader(path, f"bench {name}"))
