"""``rcdpr allocate``: cable tensions and slider forces for one pose and desired wrench.

Exit code 0 when the wrench is met (status ``optimal``), 1 when only the least-violation answer
exists (status ``infeasible_least_violation``), 2 for invalid input (one-line error). A configuration
outside the robot's limits (slider travel, frame, cable lengths) is still solved: the JSON says
``within_limits`` and lists ``limit_problems``, and a warning goes to stderr.
"""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ..core.allocation import SOLVERS, AllocationSettings, TensionAllocator, allocation_problem
from ..core.kinematics import limit_problems
from ..core.robot import Robot, load_robot
from ..core.spatial import is_spatial
from . import spatial_cli


def limit_fields(command: str, robot: Robot, pose: Any, sliders: Any) -> dict:
    """``within_limits`` and ``limit_problems`` of one configuration for the JSON output; prints one
    ``rcdpr <command>: warning: ...`` line per problem on stderr (shared by jacobian, aws, allocate)."""
    problems = limit_problems(robot, pose, sliders)
    for problem in problems:
        print(f'rcdpr {command}: warning: {problem}', file=sys.stderr)
    return {'within_limits': not problems, 'limit_problems': problems}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``allocate`` subcommand and its options."""
    parser = subparsers.add_parser(
        'allocate', help='tension distribution: cable tensions and slider forces for a wrench',
        description='Solve the tension-distribution QP at one configuration: x = [T; F] with J x = w, '
                    'slider equilibrium rows (statics) and actuator bounds. Exit code 0: wrench met; '
                    '1: infeasible, least-violation answer; 2: invalid input.')
    parser.add_argument('robot', metavar='ROBOT', help='robot name (e.g. paper_4prpr), YAML or .wcrfx path')
    spatial_cli.add_pose_option(parser)
    parser.add_argument('--wrench', nargs='+', type=float, metavar='W', required=True,
                        help='desired platform wrench in --frame: FX FY MZ (N, N, N m) for a planar robot, '
                             'FX FY FZ MX MY MZ (N, N m) for a spatial one')
    parser.add_argument('--sliders', nargs='+', type=float, metavar='S',
                        help='slider coordinates (m), one per slider; default: the robot home')
    parser.add_argument('--slider-accel', nargs='+', type=float, metavar='A',
                        help='desired slider accelerations (m/s^2), one per slider; default 0. Only active '
                             'sliders (statics) can be accelerated: a nonzero value for another is an error')
    parser.add_argument('--formulation', choices=('statics', 'paper'), default='statics',
                        help='wrench model (default: statics)')
    parser.add_argument('--frame', choices=('platform', 'world'),
                        help='frame of --wrench and of the achieved wrench (default: platform; world for a '
                             'spatial robot)')
    parser.add_argument('--solver', default='daqp',
                        help=f'one of {", ".join(SOLVERS)} or qpsolvers:<name> (default: daqp)')
    parser.add_argument('--tension-reference', type=float, metavar='T',
                        help='reference tension T_ref (N); default: middle of the tension range')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr allocate``: solve the tension distribution and print it; 1 when infeasible."""
    robot = load_robot(args.robot)
    if is_spatial(robot):
        return spatial_cli.run_allocate(args, robot)
    spatial_cli.planar_pose(args)
    spatial_cli.planar_frame(args)
    spatial_cli.planar_values(args.wrench, '--wrench', 3, 'FX FY MZ')
    settings = AllocationSettings(tension_reference=args.tension_reference)
    problem = allocation_problem(robot, args.pose, args.sliders, args.wrench, frame=args.frame,
                                 formulation=args.formulation, slider_accel=args.slider_accel)
    result = TensionAllocator(args.solver, settings).solve(problem)
    out = result.as_dict()
    out.update({'robot': robot.name, 'pose': list(args.pose), 'wrench': list(args.wrench),
                'frame': args.frame, 'formulation': args.formulation,
                **limit_fields('allocate', robot, args.pose, args.sliders)})
    if args.json:
        print(json.dumps(out))
    else:
        print(f'{robot.name}  pose {args.pose}  wrench {args.wrench} ({args.frame} frame, '
              f'{args.formulation})')
        print(f'status {result.status}  solver {result.solver}  solve time {result.solve_time * 1e6:.1f} us')
        for name, value in zip(result.columns, result.x):
            print(f'  {name:<12} {value: .6g} N')
        print(f'achieved wrench {[round(v, 9) for v in result.achieved_wrench.tolist()]}')
        print(f'residual: wrench {result.residual.wrench:.3g}, slider rows {result.residual.equality:.3g}')
        if result.active_bounds:
            print(f'at bounds: {", ".join(result.active_bound_names)}')
        if result.message:
            print(f'note: {result.message}')
    return 0 if result.ok else 1
