"""``rcdpr jacobian``: the wrench Jacobian (and slider-equilibrium rows) at one configuration.

``--json`` prints ``{"rows": ["fx", "fy", "mz"], "columns": [actuator names], "matrix": [[...]], ...}``
with the statics equality rows, the actuator bounds, the formulation and the frame; otherwise a table.
"""
from __future__ import annotations

import argparse
import json
from typing import Sequence

from ..core.robot import load_robot
from ..core.spatial import is_spatial
from ..core.wrench import FORMULATIONS, FRAMES, wrench_jacobian
from . import spatial_cli
from .allocate import limit_fields


def add_configuration_options(parser: argparse.ArgumentParser) -> None:
    """``--pose X Y PHI`` (or a spatial pose, with ``--quaternion``), ``--sliders S ..`` and ``--formulation``
    (shared with ``rcdpr aws``)."""
    spatial_cli.add_pose_option(parser)
    parser.add_argument('--sliders', nargs='+', type=float, metavar='S',
                        help='slider coordinates (m), one per slider; default: the robot home')
    parser.add_argument('--formulation', choices=FORMULATIONS, default='statics',
                        help='wrench model (default: statics)')


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``jacobian`` subcommand and its options."""
    parser = subparsers.add_parser(
        'jacobian', help='wrench Jacobian: platform wrench per unit actuator force at a pose',
        description='Wrench Jacobian at one configuration: columns are the actuators (cables, then active '
                    'sliders), rows the platform wrench (f_x, f_y, m_z) per unit tension or slider force. '
                    'The statics model adds one slider-equilibrium row per active or passive slider.')
    parser.add_argument('robot', metavar='ROBOT', help='robot name (e.g. paper_4prpr), YAML or .wcrfx path')
    add_configuration_options(parser)
    parser.add_argument('--frame', choices=FRAMES,
                        help='frame of the wrench rows (default: platform; world for a spatial robot)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(func=run)


def format_table(row_names: Sequence[str], columns: Sequence[str], matrix, width: int = 11) -> list:
    """Lines of a fixed-width table with a header of column names."""
    lines = [' ' * 16 + ''.join(f'{c:>{width}}' for c in columns)]
    for name, row in zip(row_names, matrix):
        lines.append(f'{name:<16}' + ''.join(f'{v:>{width}.5f}' for v in row))
    return lines


def run(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr jacobian``: print the wrench Jacobian at one configuration (table or JSON)."""
    robot = load_robot(args.robot)
    if is_spatial(robot):
        return spatial_cli.run_jacobian(args, robot)
    spatial_cli.planar_pose(args)
    spatial_cli.planar_frame(args)
    jac = wrench_jacobian(robot, args.pose, args.sliders, formulation=args.formulation, frame=args.frame)
    sliders = robot.home_sliders() if args.sliders is None else args.sliders
    out = jac.as_dict()
    out.update({'robot': robot.name, 'pose': list(args.pose), 'sliders': [float(s) for s in sliders],
                **limit_fields('jacobian', robot, args.pose, args.sliders)})
    if args.json:
        print(json.dumps(out))
        return 0
    print(f'{robot.name}  pose {list(args.pose)}  sliders {out["sliders"]}')
    print(f'wrench Jacobian ({jac.formulation}, {jac.frame} frame): wrench per unit actuator force')
    for line in format_table(jac.rows, jac.columns, jac.matrix):
        print(line)
    if jac.equality_names:
        print('slider equilibrium rows (row . x = slider mass * acceleration):')
        for line in format_table(jac.equality_names, jac.columns, jac.equality_matrix):
            print(line)
    print('bounds (N):')
    for line in format_table(('lower', 'upper'), jac.columns, [jac.lower, jac.upper]):
        print(line)
    return 0
