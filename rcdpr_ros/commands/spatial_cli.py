"""Spatial (6-DOF) robots on the command line: poses, wrenches and the ``jacobian | aws | allocate |
workspace | plan`` handlers for a :class:`~rcdpr_ros.core.spatial.SpatialRobot`.

A spatial pose is ``--pose X Y Z RX RY RZ`` (m; rotation vector, axis times angle, rad) or ``--pose X Y Z
--quaternion QX QY QZ QW``; a wrench ``--wrench FX FY FZ MX MY MZ`` (N, N m, world frame, moments about
the platform origin, unless ``--frame platform``). The JSON keys are those of the planar commands, with
6-row matrices (rows ``fx fy fz mx my mz``).
"""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Sequence

import numpy as np

from ..core.allocation import AllocationSettings, TensionAllocator
from ..core.errors import InputError
from ..core.se3 import as_pose, spatial_geometry
from ..core.spatial_statics import (ROWS6, check_formulation, gravity_wrench, spatial_allocation_problem,
                                    spatial_aws_summary, spatial_wrench_jacobian)
from ..core.spatial_workspace import plan_spatial_sliders, spatial_limit_problems, sweep_spatial_workspace

POSE_HELP = ('platform pose: X Y PHI (m, m, rad) for a planar robot; X Y Z RX RY RZ (m, rotation vector in rad) '
             'or X Y Z with --quaternion for a spatial one')


def add_pose_option(parser: argparse.ArgumentParser, *, required: bool = True, append: bool = False) -> None:
    """``--pose`` (3 or 6 numbers, or 3 with ``--quaternion``) and ``--quaternion QX QY QZ QW``."""
    parser.add_argument('--pose', nargs='+', type=float, required=required, metavar='V',
                        action='append' if append else 'store', help=POSE_HELP)
    parser.add_argument('--quaternion', nargs=4, type=float, metavar=('QX', 'QY', 'QZ', 'QW'),
                        help='spatial robots: orientation as a quaternion (with --pose X Y Z)')


def planar_values(values: Sequence[float] | None, option: str, count: int = 3, what: str = 'X Y PHI') -> Any:
    """Check a planar option's count (``None`` passes through)."""
    if values is not None and len(values) != count:
        raise InputError(f'{option}: a planar robot takes {count} numbers ({what}), got {len(values)}')
    return values


def planar_pose(args: argparse.Namespace) -> None:
    """Refuse spatial pose syntax for a planar robot (each ``--pose`` must be ``X Y PHI``)."""
    if getattr(args, 'quaternion', None) is not None:
        raise InputError('--quaternion: only for spatial robots; a planar pose is X Y PHI')
    poses = args.pose if args.pose and isinstance(args.pose[0], list) else [args.pose]
    for p in poses:
        planar_values(p, '--pose')


def spatial_pose(values: Sequence[float], quaternion: Sequence[float] | None = None) -> np.ndarray:
    """``(x, y, z, rx, ry, rz)`` from 6 numbers, or ``(x, y, z, qx, qy, qz, qw)`` from 3 plus a quaternion."""
    values = list(values)
    if quaternion is not None:
        if len(values) != 3:
            raise InputError(f'--pose: with --quaternion give X Y Z, got {len(values)} numbers')
        pose = np.array(values + list(quaternion), dtype=float)
    elif len(values) == 6:
        pose = np.array(values, dtype=float)
    else:
        raise InputError(f'--pose: a spatial robot takes X Y Z RX RY RZ, or X Y Z with --quaternion; got '
                         f'{len(values)} numbers')
    as_pose(pose, '--pose')
    return pose


def _sliders(robot, values) -> np.ndarray:
    if values is None:
        return robot.home_sliders()
    if len(values) != robot.n_sliders:
        raise InputError(f'--sliders: expected {robot.n_sliders} values (one per slider), got {len(values)}')
    return np.asarray(values, dtype=float)


def _limit_fields(command: str, robot, pose, sliders) -> dict:
    problems = spatial_limit_problems(robot, pose, sliders)
    for problem in problems:
        print(f'rcdpr {command}: warning: {problem}', file=sys.stderr)
    return {'within_limits': not problems, 'limit_problems': problems}


def _frame(args: argparse.Namespace) -> str:
    """Spatial wrenches default to the world frame; ``--frame platform`` rotates them into the platform frame."""
    return 'platform' if getattr(args, 'frame', None) == 'platform' else 'world'


def planar_frame(args: argparse.Namespace) -> None:
    """The planar commands' default frame: the platform frame."""
    if getattr(args, 'frame', None) is None:
        args.frame = 'platform'


def _common(robot, args, pose) -> dict:
    s = _sliders(robot, getattr(args, 'sliders', None))
    return {'robot': robot.name, 'dof': 6, 'pose': pose.tolist(), 'sliders': s.tolist()}


def _formulation(args: argparse.Namespace) -> None:
    check_formulation(getattr(args, 'formulation', 'statics') or 'statics')


def run_jacobian(args: argparse.Namespace, robot) -> int:
    """``rcdpr jacobian`` for a spatial robot: print the 6-row wrench Jacobian."""
    _formulation(args)
    pose = spatial_pose(args.pose, args.quaternion)
    s = _sliders(robot, args.sliders)
    frame = _frame(args)
    jac = spatial_wrench_jacobian(robot, pose, s, frame=frame)
    g = spatial_geometry(robot, pose, s)
    out = jac.as_dict()
    out.update(_common(robot, args, pose))
    out.update({'lengths': g.lengths.tolist(), 'pulley_swivel': g.swivel.tolist(), 'pulley_wrap': g.wrap.tolist(),
                'gravity_wrench': gravity_wrench(robot, pose, frame).tolist(),
                **_limit_fields('jacobian', robot, pose, s)})
    if args.json:
        print(json.dumps(out))
        return 0
    from .jacobian import format_table

    print(f'{robot.name} (spatial)  pose {pose.tolist()}  sliders {out["sliders"]}')
    print(f'wrench Jacobian (statics, {frame} frame, moments about the platform origin)')
    for line in format_table(ROWS6, jac.columns, jac.matrix):
        print(line)
    if jac.equality_names:
        print('slider equilibrium rows (row . x = slider mass * acceleration):')
        for line in format_table(jac.equality_names, jac.columns, jac.equality_matrix):
            print(line)
    print('cable lengths (m): ' + ', '.join(f'{n} {v:.6g}' for n, v in zip(robot.cable_names, g.lengths)))
    return 0


def _required6(args: argparse.Namespace) -> Any:
    if getattr(args, 'required_box', None) is not None:
        box = np.asarray(args.required_box, dtype=float)
        if box.size != 12:
            raise InputError(f'--required-box: a spatial robot takes 12 numbers (lower then upper corner), '
                             f'got {box.size}')
        return box.reshape(2, 6)
    req = getattr(args, 'required', None)
    if req is None:
        return None
    arr = np.asarray(req, dtype=float)
    if arr.size == 6 and getattr(args, 'command', '') == 'aws':
        return arr
    if arr.size == 12:
        return arr.reshape(2, 6)
    raise InputError(f'--required: a spatial robot takes 6 numbers (a wrench, aws only) or 12 (a box, lower then '
                     f'upper corner), got {arr.size}')


def run_aws(args: argparse.Namespace, robot) -> int:
    """``rcdpr aws`` for a spatial robot: print the available wrench set summary."""
    _formulation(args)
    pose = spatial_pose(args.pose, args.quaternion)
    s = _sliders(robot, args.sliders)
    frame = _frame(args)
    required = _required6(args)
    summary = spatial_aws_summary(robot, pose, s, required, frame, args.slider_accel)
    margin = summary['capacity_margin']
    out = dict(summary)
    out.update(_common(robot, args, pose))
    out.update({'capacity_margin': margin if np.isfinite(margin) else None,
                'required': None if required is None else np.asarray(required).tolist(),
                'volume_note': 'no 6D hull volume is computed for a spatial robot (capacity margin by hyperplane '
                               'shifting only)',
                **_limit_fields('aws', robot, pose, s)})
    if args.json:
        print(json.dumps(out))
        return 0
    print(f'{robot.name} (spatial)  pose {pose.tolist()}  sliders {out["sliders"]}  (statics, {frame} frame)')
    print(f'capacity margin {margin:.6g}  for the required '
          f'{"zero wrench" if required is None else np.asarray(required).tolist()}: '
          f'{"available" if summary["feasible"] else "NOT available"}')
    print(f'wrench closure  {"yes" if summary["wrench_closure"] else "no"}')
    print('polytope        not computed: no 6D hull volume for a spatial robot (margin by hyperplane shifting)')
    return 0


def run_allocate(args: argparse.Namespace, robot) -> int:
    """``rcdpr allocate`` for a spatial robot: solve and print the tension distribution for a 6-D wrench."""
    _formulation(args)
    pose = spatial_pose(args.pose, args.quaternion)
    s = _sliders(robot, args.sliders)
    if len(args.wrench) != 6:
        raise InputError(f'--wrench: a spatial robot takes FX FY FZ MX MY MZ, got {len(args.wrench)} numbers')
    frame = _frame(args)
    problem = spatial_allocation_problem(robot, pose, s, args.wrench, frame=frame, slider_accel=args.slider_accel)
    settings = AllocationSettings(tension_reference=args.tension_reference)
    result = TensionAllocator(args.solver, settings).solve(problem)
    out = result.as_dict()
    out.update(_common(robot, args, pose))
    out.update({'wrench': list(args.wrench), 'frame': frame, 'formulation': 'statics',
                **_limit_fields('allocate', robot, pose, s)})
    if args.json:
        print(json.dumps(out))
    else:
        print(f'{robot.name} (spatial)  pose {pose.tolist()}  wrench {list(args.wrench)} ({frame} frame)')
        print(f'status {result.status}  solver {result.solver}  solve time {result.solve_time * 1e6:.1f} us')
        for name, value in zip(result.columns, result.x):
            print(f'  {name:<12} {value: .6g} N')
        print(f'achieved wrench {[round(v, 9) for v in result.achieved_wrench.tolist()]}')
    return 0 if result.ok else 1


def _orientations(args: argparse.Namespace) -> np.ndarray | None:
    values = getattr(args, 'rotations', None)
    if values is None:
        return None
    arr = np.asarray(values, dtype=float)
    if arr.size % 3:
        raise InputError(f'--rotations: expected rotation vectors RX RY RZ (a multiple of 3 numbers), got {arr.size}')
    return arr.reshape(-1, 3)


def run_workspace(args: argparse.Namespace, robot) -> int:
    """``rcdpr workspace`` for a spatial robot: sweep the 3-D pose grid, save the maps in ``--out``, print a summary."""
    _formulation(args)
    grid = args.grid3 if args.grid3 is not None else (9, 7, 5)
    required = _required6(args)
    orient = _orientations(args)
    maps = [sweep_spatial_workspace(robot, grid, orient, required, 'fixed')]
    if args.sliders == 'optimal':
        from .workspace import ProgressBar

        bar = None if args.quiet else ProgressBar(f'{robot.name} optimal')
        maps.append(sweep_spatial_workspace(robot, grid, orient, required, 'optimal', budget=args.budget,
                                            seed=args.seed, progress=bar))
    from pathlib import Path

    outdir = Path(args.out)
    outdir.mkdir(parents=True, exist_ok=True)
    files = []
    for m in maps:
        path = outdir / f'workspace_{m["slider_mode"]}.npz'
        np.savez(path, poses=m['grid_poses'], margins=m['margins'], feasible=m['feasible'], sliders=m['sliders'])
        files.append(str(path))
    summary = {m['slider_mode']: {k: v for k, v in m.items() if not isinstance(v, np.ndarray)} for m in maps}
    out = {'robot': robot.name, 'dof': 6, 'maps': summary, 'files': files}
    if len(maps) == 2:
        a, b = summary['fixed']['union_volume_m3'], summary['optimal']['union_volume_m3']
        out['comparison'] = {'union_volume_m3': {'fixed': a, 'optimal': b, 'gain': b - a,
                                                 'ratio': (b / a) if a > 0 else None}}
    if args.json:
        print(json.dumps(out))
        return 0
    for mode, s in summary.items():
        print(f'{robot.name} (spatial) {mode} sliders: grid {s["grid"]} x {s["orientations"]} orientations, '
              f'{s["feasible_poses"]} of {s["poses"]} poses feasible, feasible volume {s["union_volume_m3"]:.4f} m^3 '
              f'of {s["frame_volume_m3"]:.4f} m^3')
    if 'comparison' in out:
        c = out['comparison']['union_volume_m3']
        print(f'optimal vs fixed: {c["fixed"]:.4f} -> {c["optimal"]:.4f} m^3 (gain {c["gain"]:+.4f} m^3)')
    print('wrote ' + ', '.join(files))
    return 0


def run_plan(args: argparse.Namespace, robot) -> int:
    """``rcdpr plan`` for a spatial robot: plan the sliders for each ``--pose`` and report the plans."""
    _formulation(args)
    if args.poses is not None:
        raise InputError('--poses: CSV pose lists are planar only; give --pose X Y Z RX RY RZ (repeatable)')
    if not args.pose:
        raise InputError('--pose: give at least one pose')
    if args.objective != 'max_margin' or args.target_margin is not None:
        raise InputError('--objective/--target-margin: the spatial planner maximises the margin only')
    required = _required6(args)
    current = None if args.current is None else _sliders(robot, args.current)
    plans = []
    for values in args.pose:
        pose = spatial_pose(values, args.quaternion)
        plan = plan_spatial_sliders(robot, pose, current, required, budget=max(8, args.budget),
                                    movable=args.movable, seed=args.seed)
        d = plan.as_dict()
        d.update({'pose': pose.tolist(), 'reached': plan.feasible, 'slider_names': list(robot.slider_names)})
        plans.append(d)
    out = plans[0] if len(plans) == 1 else {'robot': robot.name, 'plans': plans}
    if len(plans) == 1:
        out['robot'] = robot.name
    if args.json:
        print(json.dumps(out))
    else:
        for d in plans:
            print(f'{robot.name} (spatial)  pose {d["pose"]}: margin {d["start_margin"]} -> {d["capacity_margin"]} '
                  f'({"reached" if d["reached"] else "NOT reached"}, {d["evaluations"]} evaluations)')
            print('  sliders ' + ', '.join(f'{n} {v:.4f}' for n, v in zip(d['slider_names'], d['sliders'])))
    return 0 if all(d['reached'] for d in plans) else 1
