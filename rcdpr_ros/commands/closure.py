"""``rcdpr closure``: platform orientations with wrench closure at a fixed position.

``--json`` prints ``{"intervals": [[phi_lo, phi_hi], ...], ...}`` (rad, increasing; an interval touching
the scanned range ends at it).
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from ..core.aws import closure_intervals
from ..core.robot import load_robot
from ..core.wrench import FORMULATIONS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``closure`` subcommand and its options."""
    parser = subparsers.add_parser(
        'closure', help='orientation intervals with wrench closure at a platform position',
        description='Scan the platform orientation at a fixed position and report the intervals where the '
                    'actuators can balance any wrench (wrench closure, magnitudes ignored); boundaries are '
                    'refined by bisection.')
    parser.add_argument('robot', metavar='ROBOT', help='robot name (e.g. paper_4rpr) or YAML path')
    parser.add_argument('--position', nargs=2, type=float, metavar=('X', 'Y'), required=True,
                        help='platform position (m)')
    parser.add_argument('--sliders', nargs='+', type=float, metavar='S',
                        help='slider coordinates (m), one per slider; default: the robot home')
    parser.add_argument('--formulation', choices=FORMULATIONS, default='statics',
                        help='wrench model (default: statics)')
    parser.add_argument('--phi-range', nargs=2, type=float, default=(-np.pi / 2, np.pi / 2), metavar=('LO', 'HI'),
                        help='orientations scanned (rad, default -pi/2 pi/2)')
    parser.add_argument('--samples', type=int, default=721, help='scan samples before refinement (default 721)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr closure``: print the orientation intervals with wrench closure (text or JSON)."""
    lo, hi = args.phi_range
    robot = load_robot(args.robot)
    # (the core validates the position, sliders, phi_range and samples, naming the field)
    intervals = closure_intervals(robot, args.position, args.sliders, args.formulation, phi_range=(lo, hi),
                                  samples=args.samples)
    sliders = robot.home_sliders() if args.sliders is None else args.sliders
    out = {'robot': robot.name, 'position': list(args.position), 'sliders': [float(s) for s in sliders],
           'formulation': args.formulation, 'phi_range': [lo, hi], 'intervals': intervals}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f'{robot.name}  position {list(args.position)}  sliders {out["sliders"]}  ({args.formulation})')
    if not intervals:
        print(f'no wrench closure for phi in [{lo:.6g}, {hi:.6g}] rad')
    for a, b in intervals:
        print(f'closure for phi in [{a:.6f}, {b:.6f}] rad  ([{np.degrees(a):.3f}, {np.degrees(b):.3f}] deg)')
    return 0
