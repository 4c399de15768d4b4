"""``rcdpr``: command-line front end of rcdpr_ros.

Every module in :mod:`rcdpr_ros.commands` that defines ``register(subparsers)`` adds one subcommand;
the subcommand's handler is stored as ``func`` on its parser and returns the process exit code.
Errors of the core (:class:`~rcdpr_ros.core.errors.RcdprError`) are printed as one line on stderr with
exit code 2, so scripts can tell bad input from a crash.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import Sequence

from . import commands
from .core.errors import RcdprError


def build_parser() -> argparse.ArgumentParser:
    """The ``rcdpr`` argument parser, with one subcommand per ``rcdpr_ros.commands`` module that has ``register``."""
    parser = argparse.ArgumentParser(prog='rcdpr', description='Command-line front end of rcdpr_ros: '
                                     'kinematics, wrench sets, allocation, analysis and the simulated suite.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f'{commands.__name__}.{info.name}')
        if hasattr(module, 'register'):
            module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``rcdpr`` with ``argv``; returns the exit code (2 on an ``RcdprError``, 130 on Ctrl-C)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RcdprError as exc:
        print(f'rcdpr {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
