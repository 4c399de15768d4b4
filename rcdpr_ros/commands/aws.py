"""``rcdpr aws``: the available wrench set at one configuration.

Prints the capacity margin for a required wrench set (the zero wrench unless ``--required`` or
``--required-box`` is given), wrench closure, and the polytope numbers (images, hull vertices, internal
vertices, facets, volume). With ``--json`` one object; a non-finite margin (empty AWS) is ``null``.
A configuration outside the robot's limits is still evaluated: ``within_limits`` is false,
``limit_problems`` says why, and a warning goes to stderr.
"""
from __future__ import annotations

import argparse
import json
import math

import numpy as np

from ..core.aws import RequiredWrenchSet, available_wrench_set, aws_summary
from ..core.errors import InputError
from ..core.robot import load_robot
from ..core.spatial import is_spatial
from ..core.wrench import FRAMES
from . import spatial_cli
from .allocate import limit_fields
from .jacobian import add_configuration_options


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``aws`` subcommand and its options."""
    parser = subparsers.add_parser(
        'aws', help='available wrench set: capacity margin, closure and polytope at a pose',
        description='Available wrench set (zonotope of the actuator bounds) at one configuration: capacity '
                    'margin of a required wrench set (hyperplane shifting; >= 0 when it is available), wrench '
                    'closure, and the polytope counts (2^m images, hull and internal vertices, facets, volume).')
    parser.add_argument('robot', metavar='ROBOT', help='robot name (e.g. paper_4rpr), YAML or .wcrfx path')
    add_configuration_options(parser)
    parser.add_argument('--frame', choices=FRAMES,
                        help='frame of the wrench space and of the required set (default: platform; world for a '
                             'spatial robot)')
    parser.add_argument('--slider-accel', nargs='+', type=float, metavar='A',
                        help='desired slider accelerations (m/s^2), one per slider; default 0. Only active '
                             'sliders (statics) can be accelerated: a nonzero value for another is an error')
    req = parser.add_mutually_exclusive_group()
    req.add_argument('--required', nargs='+', type=float, metavar='W',
                     help='required wrench: FX FY MZ (N, N, N m), or FX FY FZ MX MY MZ for a spatial robot; '
                          'default: the zero wrench')
    req.add_argument('--required-box', nargs='+', type=float, metavar='W',
                     help='required wrench box, lower then upper corner (6 numbers, 12 for a spatial robot)')
    parser.add_argument('--vertices', action='store_true', help='also output the hull vertices and facets (A w <= b)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(func=run)


def required_set(args: argparse.Namespace) -> RequiredWrenchSet:
    """The required wrench set of the options (``--required-box`` or a single wrench)."""
    if args.required_box is not None:
        box = np.asarray(args.required_box, dtype=float).reshape(2, 3)
        if np.any(box[0] > box[1]):
            raise InputError(f'--required-box: lower corner {box[0].tolist()} exceeds upper corner {box[1].tolist()}')
        return RequiredWrenchSet.box(box[0], box[1])
    return RequiredWrenchSet.point(np.zeros(3) if args.required is None else args.required)


def finite_or_none(value: float):
    """JSON has no infinities: a non-finite number becomes ``null``."""
    return float(value) if math.isfinite(value) else None


def json_numbers(values) -> list:
    """A list of numbers for JSON, non-finite ones (e.g. the bounds of an empty interval) as ``null``."""
    return [finite_or_none(v) for v in np.asarray(values, dtype=float).ravel()]


def run(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr aws``: print capacity margin, closure and polytope counts at one configuration."""
    robot = load_robot(args.robot)
    if is_spatial(robot):
        return spatial_cli.run_aws(args, robot)
    spatial_cli.planar_pose(args)
    spatial_cli.planar_frame(args)
    spatial_cli.planar_values(args.required, '--required', 3, 'FX FY MZ')
    spatial_cli.planar_values(args.required_box, '--required-box', 6, 'FXLO FYLO MZLO FXHI FYHI MZHI')
    required = required_set(args)
    poly = available_wrench_set(robot, args.pose, args.sliders, args.formulation, args.frame, args.slider_accel)
    summary = aws_summary(robot, args.pose, args.sliders, args.formulation, required, args.frame,
                          args.slider_accel, polytope_result=poly)
    sliders = robot.home_sliders() if args.sliders is None else args.sliders
    out = summary.as_dict()
    out.update({'capacity_margin': finite_or_none(summary.capacity_margin), 'robot': robot.name,
                'pose': list(args.pose), 'sliders': [float(s) for s in sliders], 'frame': args.frame,
                'required': {'center': required.center.tolist(), 'half_widths': required.half_widths.tolist()},
                'actuators': list(poly.names), 'lower': json_numbers(poly.lower), 'upper': json_numbers(poly.upper),
                'centroid': None if poly.empty else poly.centroid().tolist(), 'degenerate': poly.degenerate,
                'empty': poly.empty,
                'internal_distinct_points': int(poly.internal_points.shape[0]),
                **limit_fields('aws', robot, args.pose, args.sliders)})
    if args.vertices:
        out.update({'vertices': poly.vertices.tolist(), 'facet_normals': poly.A.tolist(),
                    'facet_offsets': poly.b.tolist()})
    if args.json:
        print(json.dumps(out))
        return 0
    print(f'{robot.name}  pose {list(args.pose)}  sliders {out["sliders"]}  ({args.formulation}, {args.frame} frame)')
    what = (f'wrench {required.center.tolist()}' if not required.half_widths.any()
            else f'box {(required.center - required.half_widths).tolist()} .. '
                 f'{(required.center + required.half_widths).tolist()}')
    print(f'capacity margin {summary.capacity_margin:.6g}  for the required {what}: '
          f'{"available" if summary.feasible else "NOT available"}')
    print(f'wrench closure  {"yes" if summary.wrench_closure else "no"}')
    print(f'polytope        {summary.images} images, {summary.hull_vertices} hull vertices, '
          f'{summary.internal_vertices} internal, {summary.facets} facets, volume {summary.volume:.6g}'
          + (' (empty)' if poly.empty else ' (flat)' if poly.degenerate else ''))
    print('actuator bounds ' + ', '.join(f'{n} [{lo:.4g}, {hi:.4g}]'
                                         for n, lo, hi in zip(poly.names, poly.lower, poly.upper)))
    if args.vertices:
        for v in poly.vertices:
            print(f'  vertex {v[0]: .6f} {v[1]: .6f} {v[2]: .6f}')
    return 0
