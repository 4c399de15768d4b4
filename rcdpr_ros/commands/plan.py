"""``rcdpr plan``: slider positions for one platform pose or a list of poses (reconfiguration planner).

Poses come from ``--pose X Y PHI`` (repeatable) and/or ``--poses FILE`` (CSV rows ``x,y,phi``, m, m,
rad; an optional header row and ``#`` comments are skipped); all of them are planned in one
:func:`~rcdpr_ros.core.reconfiguration.plan_sliders_batch` call from the same current sliders.

Goal of a plan (``reached``): ``--target-margin`` when given; otherwise wrench feasibility
(:func:`~rcdpr_ros.core.reconfiguration.feasibility_threshold`): with a ``--required`` box the box lies
in the AWS (margin ``>= -tol``), with the default zero wrench the cables have wrench closure
(margin ``>= +tol``, strictly positive: with ``T_min = 0`` the zero wrench is always available, so a
margin of 0 means no closure).

JSON (``--json``): a single ``--pose`` gives one plan object; several poses (``--pose`` repeated or
``--poses``) give ``{"robot", ..., "plans": [one plan object per pose, in input order]}``.

Exit code 0 when every plan reaches its goal, 1 otherwise, 2 for invalid input.
"""
from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from ..core.errors import InputError
from ..core.reconfiguration import (DEFAULT_BUDGET, FAST_BUDGET, OBJECTIVES, plan_sliders_batch,
                                    robot_feasibility_threshold)
from ..core.robot import load_robot
from ..core.spatial import is_spatial
from . import spatial_cli
from .workspace import REQUIRED_HELP, add_planner_options, required_from_args


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``plan`` subcommand and its options."""
    parser = subparsers.add_parser(
        'plan', help='reconfiguration planner: slider positions that maximise the capacity margin at a pose '
                     '(or a list of poses)',
        description='Choose slider coordinates within their rails (cable length limits respected, sliders on '
                    'one rail kept in order) that maximise the capacity margin at a pose, or reach a target '
                    'margin with the least total slider travel from the current positions. Several poses '
                    '(--pose repeated, --poses FILE) are planned in one batch. A plan is "reached" when its '
                    'configuration is wrench-feasible: with --required, the box lies in the AWS (margin >= '
                    '-tol); with the default zero wrench, the cables have wrench closure (margin > 0, above a '
                    'tolerance of 1e-9 x the largest cable tension); --target-margin replaces this goal.')
    parser.add_argument('robot', metavar='ROBOT', help='robot name (e.g. lab_4prpr), YAML or .wcrfx path')
    spatial_cli.add_pose_option(parser, required=False, append=True)
    parser.add_argument('--poses', metavar='FILE',
                        help='CSV file of poses, one "x,y,phi" row each (m, m, rad); an optional header row and '
                             '# comments are skipped')
    parser.add_argument('--current', nargs='+', type=float, metavar='S',
                        help='current slider coordinates (m), one per slider, shared by every pose; default: home')
    parser.add_argument('--objective', choices=OBJECTIVES, default='max_margin',
                        help='max_margin (default) or min_travel')
    parser.add_argument('--target-margin', type=float, metavar='M',
                        help='margin to reach with min_travel, and the margin "reached" is judged by (default: '
                             'wrench-feasible, see above)')
    parser.add_argument('--required', nargs='+', type=float, metavar='W',
                        help=REQUIRED_HELP + '. FXLO FYLO MZLO FXHI FYHI MZHI; 12 numbers for a spatial robot')
    parser.add_argument('--formulation', choices=('statics', 'paper'), default='statics',
                        help='wrench model (default statics)')
    parser.add_argument('--fast', action='store_true',
                        help=f'cheaper search: --budget {FAST_BUDGET} (for control loops)')
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object (with a "plans" list when several poses are given)')
    add_planner_options(parser, DEFAULT_BUDGET)
    parser.set_defaults(func=run)


def read_poses(path: str | Path) -> np.ndarray:
    """Poses of a CSV file, shape ``(P, 3)``: rows ``x, y, phi`` (m, m, rad).

    Blank lines and lines starting with ``#`` are skipped, and so is a first row that is not numeric
    (a header).

    Raises
    ------
    InputError
        The file cannot be read, a row does not have 3 numbers, or there is no pose.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise InputError(f'--poses: cannot read {str(p)!r} ({exc.strerror or exc})') from exc
    rows = []
    first = True
    for n, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row]
        if not any(cells) or cells[0].startswith('#'):
            continue
        try:
            values = [float(c) for c in cells if c != '']
        except ValueError:
            if first:
                first = False
                continue
            raise InputError(f'--poses: {p.name} line {n}: expected 3 numbers x,y,phi, got {",".join(row)!r}') \
                from None
        first = False
        if len(values) != 3 or not np.all(np.isfinite(values)):
            raise InputError(f'--poses: {p.name} line {n}: expected 3 finite numbers x,y,phi, got {",".join(row)!r}')
        rows.append(values)
    if not rows:
        raise InputError(f'--poses: {p.name} holds no pose')
    return np.array(rows, dtype=float)


def _gather_poses(single: Sequence[Sequence[float]] | None, file: str | None) -> np.ndarray:
    poses = [np.asarray(single, dtype=float).reshape(-1, 3)] if single else []
    if file is not None:
        poses.append(read_poses(file))
    if not poses:
        raise InputError('--pose: give at least one --pose X Y PHI or --poses FILE')
    return np.vstack(poses)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr plan``: plan the sliders for each pose and print the plans (text or JSON)."""
    robot = load_robot(args.robot)
    if is_spatial(robot):
        return spatial_cli.run_plan(args, robot)
    if args.pose:
        spatial_cli.planar_pose(args)
    elif args.quaternion is not None:
        raise InputError('--quaternion: only for spatial robots; a planar pose is X Y PHI')
    spatial_cli.planar_values(args.required, '--required', 6, 'FXLO FYLO MZLO FXHI FYHI MZHI')
    budget = FAST_BUDGET if args.fast else args.budget
    poses = _gather_poses(args.pose, args.poses)
    required = required_from_args(args.required)
    t0 = time.perf_counter()
    batch = plan_sliders_batch(robot, poses, args.current, args.formulation, required, args.objective,
                               args.target_margin, budget=budget,
                               min_gap=None if args.allow_crossing else args.min_gap, movable=args.movable,
                               seed=args.seed)
    elapsed = time.perf_counter() - t0
    threshold = robot_feasibility_threshold(robot, required)
    goal = ('target margin' if args.target_margin is not None
            else ('wrench closure' if threshold > 0 else 'required set available'))
    plans = []
    for p in range(len(batch)):
        d = batch.plan(p).as_dict()
        d.update({'pose': poses[p].tolist(), 'goal': goal})
        plans.append(d)
    many = len(plans) > 1 or args.poses is not None
    common = {'robot': robot.name, 'formulation': args.formulation, 'budget': budget, 'time_ms': 1e3 * elapsed}
    all_reached = bool(np.all(batch.reached))
    if args.json:
        if many:
            out = dict(common, objective=args.objective, goal=goal, poses=len(plans),
                       reached=int(batch.reached.sum()), plans=plans)
        else:
            out = dict(plans[0], **common)
        print(json.dumps(out))
        return 0 if all_reached else 1
    cur = args.current if args.current is not None else robot.home_sliders().tolist()
    if batch.target_margin is not None and args.target_margin is not None:
        aim = f', target margin {batch.target_margin:g}'
    else:
        aim = f', goal: {goal} (margin >= {threshold:.3g})'
    print(f'{robot.name} ({args.formulation}), objective {batch.objective}{aim}, {len(plans)} pose'
          f'{"s" if len(plans) > 1 else ""}, {1e3 * elapsed:.1f} ms')

    def num(v: float) -> str:
        return f'{v:.6g}'
    for p in range(len(batch)):
        plan = batch.plan(p)
        print(f'pose {poses[p].tolist()}')
        for name, before, after in zip(robot.slider_names, cur, plan.sliders):
            tag = '' if name in plan.movable else '  (not movable)'
            print(f'  {name:<10} {before: .4f} -> {after: .4f} m{tag}')
        print(f'  margin {num(plan.margin_before)} -> {num(plan.margin)} (gain {num(plan.gain)}), travel '
              f'{plan.travel:.4f} m, {plan.evaluations} evaluations, {"reached" if plan.reached else "NOT reached"}')
    if len(plans) > 1:
        print(f'{int(batch.reached.sum())}/{len(plans)} poses reached')
    return 0 if all_reached else 1
