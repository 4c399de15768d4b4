"""``rcdpr convert FILE.wcrfx``: a WireX robot design as a spatial rcdpr_ros YAML description.

Writes ``--out FILE.yaml`` (default: the input's name with ``.yaml``, in the current folder) or, with
``--out -``, prints it. A design the importer cannot map is refused with exit code 2 and a reason that names
the unsupported feature.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ..core.errors import InputError
from ..core.wirex import wcrfx_to_yaml


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``convert`` subcommand and its options."""
    parser = subparsers.add_parser(
        'convert', help='convert a WireX .wcrfx robot file to a spatial YAML description',
        description='Import a WireX .wcrfx design (fixed exit points, pulleys, tension limits, platform mass and '
                    'centre of gravity) and write the equivalent rcdpr_ros YAML (dof: 6). Every command taking '
                    'a ROBOT also takes the .wcrfx path directly.')
    parser.add_argument('file', metavar='FILE.wcrfx', help='WireX robot file')
    parser.add_argument('--out', metavar='PATH', help="output YAML path ('-' for stdout; default ./<name>.yaml)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr convert``: convert a WireX .wcrfx file to YAML, write it to ``--out`` or stdout."""
    src = Path(args.file)
    if src.suffix != '.wcrfx':
        raise InputError(f'FILE: expected a WireX .wcrfx file, got {str(src)!r}')
    text = wcrfx_to_yaml(src)
    if args.out == '-':
        print(text, end='')
        return 0
    out = Path(args.out) if args.out else Path(src.stem + '.yaml')
    out.write_text(text)
    print(f'wrote {out}')
    return 0
