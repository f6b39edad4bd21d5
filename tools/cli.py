"""The `idlemon` command: one subcommand per module, each with add_subparser() (cantools style).

Errors in user input raise ConfigError, printed as one line with exit code 2; tracebacks only with --debug.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from idlemon.tools.subcommands import ErrorSubparser

from idlemon import __version__
from idlemon.errors import ConfigError

# Module paths of the subcommands, in --help order. Each defines add_subparser(subparsers).
SUBCOMMANDS = [
    "idlemon.tools.commands.demo",
    "idlemon.tools.commands.monitor",
    "idlemon.tools.commands.replay",
    "idlemon.tools.commands.sim",
    "idlemon.tools.commands.ecu",
    "idlemon.tools.commands.harness",
    "idlemon.tools.commands.linearize",
    "idlemon.tools.commands.bench",
    "idlemon.tools.commands.campaign",
    "idlemon.tools.commands.structural",
    "idlemon.tools.commands.train",
    "idlemon.tools.commands.obd",
    "idlemon.tools.commands.elm327",
    "idlemon.tools.commands.vectors",
    "idlemon.tools.commands.figures",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="idlemon", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"idlemon {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for path in SUBCOMMANDS:
        try:
            mod = importlib.import_module(path)
        except ImportError as exc:  # a missing optional dependency disables this command only
            mod = ErrorSubparser(path.rsplit(".", 1)[1], exc)
        mod.add_subparser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        if args.debug:
            raise
        print(f"idlemon {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
