"""``rcdpr plan``: slider positions for a platform pose (reconfiguration planner).

Exit code 0 when the plan reaches its goal (``min_travel``: the target margin; ``max_margin``: the
required wrench set is available, margin >= 0), 1 otherwise, 2 for invalid input.
"""
from __future__ import annotations

import argparse
import json
import time

from ..core.reconfiguration import DEFAULT_BUDGET, FAST_BUDGET, OBJECTIVES, plan_sliders
from ..core.robot import load_robot
from .workspace import add_planner_options, required_from_args


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        'plan', help='reconfiguration planner: slider positions that maximise the capacity margin at a pose',
        description='Choose slider coordinates within their rails (cable length limits respected, sliders on '
                    'one rail kept in order) that maximise the capacity margin at a pose, or reach a target '
                    'margin with the least total slider travel from the current positions.')
    parser.add_argument('robot', metavar='ROBOT', help='robot name (e.g. lab_4prpr) or YAML path')
    parser.add_argument('--pose', nargs=3, type=float, metavar=('X', 'Y', 'PHI'), required=True,
                        help='platform pose (m, m, rad)')
    parser.add_argument('--current', nargs='+', type=float, metavar='S',
                        help='current slider coordinates (m), one per slider; default: home')
    parser.add_argument('--objective', choices=OBJECTIVES, default='max_margin',
                        help='max_margin (default) or min_travel')
    parser.add_argument('--target-margin', type=float, metavar='M',
                        help='margin to reach with min_travel (default 0: the required set is available)')
    parser.add_argument('--required', nargs=6, type=float,
                        metavar=('FXLO', 'FYLO', 'MZLO', 'FXHI', 'FYHI', 'MZHI'),
                        help='required wrench box (N, N, N m, platform frame); default: the zero wrench')
    parser.add_argument('--formulation', choices=('statics', 'paper'), default='statics',
                        help='wrench model (default statics)')
    parser.add_argument('--fast', action='store_true',
                        help=f'cheaper search: --budget {FAST_BUDGET} (for control loops)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    add_planner_options(parser, DEFAULT_BUDGET)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = load_robot(args.robot)
    budget = FAST_BUDGET if args.fast else args.budget
    t0 = time.perf_counter()
    plan = plan_sliders(robot, args.pose, args.current, args.formulation, required_from_args(args.required),
                        args.objective, args.target_margin, budget=budget,
                        min_gap=None if args.allow_crossing else args.min_gap, movable=args.movable, seed=args.seed)
    elapsed = time.perf_counter() - t0
    out = plan.as_dict()
    out.update({'robot': robot.name, 'pose': list(args.pose), 'formulation': args.formulation, 'budget': budget,
                'time_ms': 1e3 * elapsed})
    if args.json:
        print(json.dumps(out))
    else:
        print(f'{robot.name} pose {args.pose} ({args.formulation}), objective {plan.objective}'
              + (f', target margin {plan.target_margin:g}' if plan.target_margin is not None else ''))
        cur = args.current if args.current is not None else robot.home_sliders().tolist()
        for name, before, after in zip(robot.slider_names, cur, plan.sliders):
            tag = '' if name in plan.movable else '  (not movable)'
            print(f'  {name:<10} {before: .4f} -> {after: .4f} m{tag}')

        def num(v: float) -> str:
            return f'{v:.6g}'
        print(f'margin {num(plan.margin_before)} -> {num(plan.margin)} (gain {num(plan.gain)}), travel '
              f'{plan.travel:.4f} m, {plan.evaluations} evaluations, {1e3 * elapsed:.1f} ms, '
              f'{"reached" if plan.reached else "NOT reached"}')
    return 0 if plan.reached else 1
