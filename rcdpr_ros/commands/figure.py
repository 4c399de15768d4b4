"""``rcdpr figure``: the paper's AWS figures and the closure-vs-slider plot.

``rcdpr figure paper`` regenerates Figures 3 and 4 (both formulations; ``--figures 4`` for one of
them, ``--actuator slider1`` to colour Figure 4 by the slider force); ``rcdpr figure closure
ROBOT --slider NAME`` plots the orientation interval with wrench closure against one slider's
coordinate. Images go to ``--out`` with a data file of the plotted arrays next to them.
"""
from __future__ import annotations

import argparse
import json

from ..analysis.figures import DEFAULT_ACTUATOR, PAPER_DPI, PAPER_FIGURE_NUMBERS, ROW_LIMIT_MODES
from ..core.errors import InputError
from .output_paths import check_output_dir


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``figure`` subcommand with its ``paper`` and ``closure`` figures."""
    parser = subparsers.add_parser('figure', help="figures: the paper's AWS polytopes, closure vs slider position",
                                   description="The paper's AWS figures (rcdpr figure paper) and the closure-vs-slider "
                                               'plot (rcdpr figure closure ROBOT --slider NAME).')
    sub = parser.add_subparsers(dest='figure', metavar='FIGURE')
    sub.required = True

    paper = sub.add_parser('paper', help="the paper's Figures 3 (paper_4rpr) and 4 (paper_3rpr_1prpr)",
                           description='AWS polytopes in (f_x, f_y, m_z) at the frame centre, one row per '
                                       'formulation (paper, statics), with the sub-polytopes of one actuator at its '
                                       'maximum (red) and minimum (green), and a legend. The rows share axis limits '
                                       'unless one would be squashed (--row-limits).')
    paper.add_argument('--out', default='.', metavar='DIR', help='output folder (default: current folder)')
    paper.add_argument('--formats', nargs='+', choices=('png', 'svg'), default=['png', 'svg'],
                       help='image formats (default png svg)')
    paper.add_argument('--figures', nargs='+', type=int, default=sorted(PAPER_FIGURE_NUMBERS), metavar='N',
                       help='figure numbers to draw, from ' + ', '.join(map(str, sorted(PAPER_FIGURE_NUMBERS)))
                            + ' (default all)')
    paper.add_argument('--actuator', default=DEFAULT_ACTUATOR,
                       help=f'actuator of the red/green sub-polytopes (default {DEFAULT_ACTUATOR}); e.g. slider1 '
                            'with --figures 4 (the paper\'s Figure 4 text); a row in which it is no generator '
                            '(statics for a slider) is drawn without them and its titles say why. Files of '
                            'another actuator are named <stem>_<actuator>')
    paper.add_argument('--position', nargs=2, type=float, default=(0.0, 0.0), metavar=('X', 'Y'),
                       help='platform position (m, default the frame centre)')
    paper.add_argument('--dpi', type=int, default=PAPER_DPI, help=f'PNG resolution (default {PAPER_DPI})')
    paper.add_argument('--row-limits', choices=ROW_LIMIT_MODES, default='auto',
                       help='axis limits: auto (shared, except a row spanning under half the range on some axis '
                            'gets its own), shared, or per_row (default auto)')
    paper.add_argument('--json', action='store_true', help='print the written files as JSON')
    paper.set_defaults(func=run_paper)

    closure = sub.add_parser('closure', help='orientation interval with wrench closure vs one slider coordinate',
                             description='Sweep one slider along its rail (others at home) and plot the bounds of '
                                         'the orientation intervals with wrench closure at a platform position.')
    closure.add_argument('robot', metavar='ROBOT', help='robot name or YAML path')
    closure.add_argument('--slider', required=True, help='slider to sweep (e.g. slider1)')
    closure.add_argument('--position', nargs=2, type=float, default=(0.0, 0.0), metavar=('X', 'Y'),
                         help='platform position (m, default the frame centre)')
    closure.add_argument('--samples', type=int, default=41, help='slider coordinates swept (default 41, plus home)')
    closure.add_argument('--formulation', choices=('statics', 'paper', 'both'), default='both',
                         help='wrench model(s) (default both)')
    closure.add_argument('--out', default='.', metavar='DIR', help='output folder (default: current folder)')
    closure.add_argument('--formats', nargs='+', choices=('png', 'svg'), default=['png'],
                         help='image formats (default png)')
    closure.add_argument('--json', action='store_true', help='print the curve(s) and files as JSON')
    closure.set_defaults(func=run_closure)


def run_paper(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr figure paper``: render the paper's AWS figures into ``--out``."""
    from ..analysis.figures import paper_figures
    check_output_dir(args.out)
    if not 10 <= args.dpi <= 1200:
        raise InputError(f'--dpi: must be in [10, 1200], got {args.dpi}')
    out = paper_figures(args.out, formats=args.formats, actuator=args.actuator, position=args.position, dpi=args.dpi,
                        row_limits=args.row_limits, figures=args.figures)
    files = {stem: [str(p) for p in paths] for stem, paths in out.items()}
    if args.json:
        print(json.dumps(files))
    else:
        for stem, paths in files.items():
            print(f'{stem}: ' + ', '.join(paths))
    return 0


def run_closure(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr figure closure``: render the closure-vs-slider plot into ``--out``."""
    from ..analysis.figures import closure_curve, render_closure_figure
    from ..core.robot import load_robot
    check_output_dir(args.out)
    robot = load_robot(args.robot)
    forms = ('statics', 'paper') if args.formulation == 'both' else (args.formulation,)
    curves = [closure_curve(robot, args.slider, args.position, args.samples, f) for f in forms]
    paths = render_closure_figure(curves, args.out, f'closure_{robot.name}_{args.slider}', formats=args.formats)
    if args.json:
        print(json.dumps({'robot': robot.name, 'slider': args.slider, 'position': list(args.position),
                          'curves': [{'formulation': c.formulation, 'coordinates': c.coordinates.tolist(),
                                      'intervals': c.intervals, 'home': c.home} for c in curves],
                          'files': [str(p) for p in paths]}))
    else:
        for c in curves:
            w = c.widths()
            k = int(w.argmax())
            print(f'{robot.name} {c.formulation}: closure width {w[list(c.coordinates).index(c.home)]:.4f} rad at '
                  f'home ({c.home:g} m), widest {w[k]:.4f} rad at {args.slider} = {c.coordinates[k]:.4f} m')
        print('wrote ' + ', '.join(str(p) for p in paths))
    return 0
