"""Subcommands that cost nothing until chosen, and that a missing optional dependency disables one by one.

- ``LazyParser``: an argparse parser whose arguments are added only when it parses, i.e. when its subcommand was
  chosen (``idlemon --help`` and ``idlemon bench --help`` import no benchmark module).
- ``ErrorSubparser``: what stands for a command whose module could not be imported (cantools does the same): the
  command is still listed, and running it says which module is missing, with exit code 2. Every other command
  keeps working.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable

from idlemon.errors import ConfigError


class LazyParser(argparse.ArgumentParser):
    """``loader(parser)`` runs once, just before this parser parses (it adds the arguments and the defaults)."""

    def __init__(self, *args, loader: Callable[[argparse.ArgumentParser], None] | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self._loader = loader

    def parse_known_args(self, args=None, namespace=None):
        if self._loader is not None:
            load, self._loader = self._loader, None
            load(self)
        return super().parse_known_args(args, namespace)


class ErrorSubparser:
    """A command whose module raised ImportError: listed as unavailable, and a clear error when run."""

    def __init__(self, name: str, exc: ImportError):
        self.name = name
        self.missing = getattr(exc, "name", None) or str(exc)
        self.exc = exc

    def add_subparser(self, subparsers) -> argparse.ArgumentParser:
        p = subparsers.add_parser(self.name, help=f"(unavailable: needs the Python module {self.missing})")
        self.add_arguments(p)
        return p

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("args", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        parser.set_defaults(func=self.run)

    def run(self, args) -> int:
        raise ConfigError(self.name, f"unavailable: the Python module {self.missing!r} is not installed ({self.exc})")


def module_loader(path: str, name: str) -> Callable[[argparse.ArgumentParser], None]:
    """A LazyParser loader for a module with add_arguments(parser) and run(args); ImportError -> ErrorSubparser."""

    def load(parser: argparse.ArgumentParser) -> None:
        try:
            mod = importlib.import_module(path)
        except ImportError as exc:
            ErrorSubparser(name, exc).add_arguments(parser)
            return
        mod.add_arguments(parser)
        parser.set_defaults(func=mod.run)

    return load
