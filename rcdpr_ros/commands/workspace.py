"""``rcdpr workspace``: wrench-feasible workspace maps over an (x, y, phi) grid.

Writes ``workspace_<mode>.npz`` / ``.csv`` and a heatmap PNG per run into ``--out``; with
``--sliders optimal`` the fixed-slider map is computed on the same grid too and the gain is reported.

``--engine dask`` runs the sweep's chunks on Dask distributed (:func:`dask_runner`): on the cluster
whose scheduler ``--scheduler ADDRESS`` names, or on a LocalCluster of ``--workers`` processes bound to
127.0.0.1. The chunks and so the map are those of the local run (see docs/performance.md).
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import uuid
from typing import Any, Callable, Sequence, TextIO

import numpy as np

from ..analysis.figures import MAX_SLICES
from ..core.errors import InputError, RcdprError
from ..core.robot import load_robot
from ..core.spatial import is_spatial
from ..core.workspace import (SWEEP_PLAN_BUDGET, compare_workspaces, orientation_range, sweep_workspace,
                              workspace_grid)
from .output_paths import check_output_dir


class ProgressBar:
    """A one-line text progress bar on a stream (stderr), redrawn at most every ``interval`` seconds."""

    def __init__(self, label: str, stream: TextIO | None = None, interval: float = 0.25, width: int = 30):
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.interval = interval
        self.width = width
        self.start = time.perf_counter()
        self.last = -1e9

    def __call__(self, done: int, total: int) -> None:
        """Redraw the bar for ``done`` of ``total`` (throttled to ``interval``; always at the end)."""
        now = time.perf_counter()
        if done < total and now - self.last < self.interval:
            return
        self.last = now
        frac = done / total if total else 1.0
        bar = '#' * int(round(frac * self.width))
        elapsed = now - self.start
        eta = elapsed / frac - elapsed if frac > 0 else float('nan')
        self.stream.write(f'\r{self.label} [{bar:<{self.width}}] {100 * frac:5.1f}% {done}/{total} poses '
                          f'{elapsed:6.1f} s' + (f' (eta {eta:.0f} s)' if done < total else '') + ' ' * 4)
        if done >= total:
            self.stream.write('\n')
        self.stream.flush()


#: Chunks kept in flight per Dask worker thread (bounds the memory the cluster holds for one sweep).
DASK_CHUNKS_IN_FLIGHT = 4


def dask_runner(scheduler: str | None = None, workers: int = 1, *, connect_timeout: float = 30.0,
                in_flight: int | None = None) -> Callable:
    """A ``runner`` for :func:`~rcdpr_ros.core.workspace.sweep_workspace` on Dask distributed.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``, started with ``dask scheduler``). Default: a
        LocalCluster of ``workers`` single-threaded processes bound to 127.0.0.1, closed after the sweep.
    workers : int
        Processes of the LocalCluster (ignored with ``scheduler``).
    connect_timeout : float
        Seconds to wait for the scheduler.
    in_flight : int, optional
        Chunks submitted and not yet delivered at any time; default :data:`DASK_CHUNKS_IN_FLIGHT` per
        worker thread (at least 2). Each result is copied into the map and released as soon as it
        arrives, so the cluster never holds more than this many results.

    Notes
    -----
    A worker that dies mid-sweep loses its running chunks; the scheduler gives them to the remaining
    workers (Dask's ``allowed-failures``, 3 by default, bounds how often one chunk may take a worker
    down with it). Each chunk is a pure function of the job and its poses, so a recomputed chunk gives
    the same numbers and the map equals the local one.
    """
    if scheduler is None and (not isinstance(workers, int) or workers < 1):
        raise InputError(f'workers: must be an integer >= 1, got {workers!r}')

    def run(evaluate: Callable, job: Any, chunks: list, deliver: Callable) -> None:
        try:
            from distributed import Client, LocalCluster, as_completed
        except ImportError as exc:  # pragma: no cover - a pinned dependency
            raise RcdprError('--engine dask: the packages dask and distributed are not installed') from exc
        cluster = None
        try:
            if scheduler is None:
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host='127.0.0.1',
                                       dashboard_address=None, silence_logs=logging.ERROR)
                client = Client(cluster, timeout=connect_timeout)
            else:
                client = Client(scheduler, timeout=connect_timeout)
        except (OSError, TimeoutError) as exc:
            if cluster is not None:
                cluster.close()
            raise RcdprError(f'--scheduler: cannot reach the Dask scheduler {scheduler!r} ({exc})') from exc
        try:
            threads = max(1, sum(client.nthreads().values()))
            window = in_flight if in_flight is not None else max(2, DASK_CHUNKS_IN_FLIGHT * threads)
            token = uuid.uuid4().hex[:12]
            todo = iter(chunks)
            pending = as_completed()
            where = {}

            def submit_next() -> bool:
                item = next(todo, None)
                if item is None:
                    return False
                a, b, poses = item
                fut = client.submit(evaluate, job, poses, key=f'rcdpr-sweep-{token}-{a}', pure=False)
                where[fut.key] = (a, b)
                pending.add(fut)
                return True

            for _ in range(window):
                if not submit_next():
                    break
            for fut in pending:
                a, b = where.pop(fut.key)
                deliver(a, b, fut.result())
                fut.release()
                submit_next()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    return run


#: Help of ``--required`` (workspace, plan): what the default means for feasibility.
REQUIRED_HELP = ('required wrench box (N, N, N m, platform frame); a pose is feasible when the box lies in the AWS '
                 '(margin >= -tol). Default: the zero wrench, and feasible then means wrench closure (margin > 0 '
                 'above a tolerance of 1e-9 x the largest cable tension: with T_min = 0 the zero wrench is always '
                 'available, so margin >= 0 would hold everywhere)')


def required_from_args(values: Sequence[float] | None) -> Any:
    """``--required FXLO FYLO MZLO FXHI FYHI MZHI`` -> a (2, 3) box, or ``None`` (the zero wrench)."""
    if values is None:
        return None
    arr = np.asarray(values, dtype=float).reshape(2, 3)
    if np.any(arr[0] > arr[1]):
        raise InputError(f'--required: lower corner {arr[0].tolist()} exceeds upper corner {arr[1].tolist()}')
    return arr


def add_planner_options(parser: argparse.ArgumentParser, budget: int) -> None:
    """Add the slider planner options (``--budget``, ``--min-gap``, ``--allow-crossing``, ...) to ``parser``."""
    parser.add_argument('--budget', type=int, default=budget,
                        help=f'planner margin evaluations per pose (default {budget})')
    parser.add_argument('--min-gap', type=float, default=0.0, metavar='M',
                        help='least gap between sliders sharing a rail (m, default 0: they may meet, not cross)')
    parser.add_argument('--allow-crossing', action='store_true', help='sliders on one rail may cross')
    parser.add_argument('--movable', nargs='+', metavar='SLIDER',
                        help='sliders the planner may move (default: every non-passive slider)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the planner multi-start (default 0)')


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``workspace`` subcommand and its options."""
    parser = subparsers.add_parser(
        'workspace', help='wrench-feasible workspace: capacity margin over an (x, y, phi) grid',
        description='Capacity margin of the AWS over a cell-centred (x, y, phi) grid inside the frame. Poses '
                    'where the platform leaves the frame or a cable is outside its length limits are excluded '
                    'and counted. A pose is feasible when the --required box lies in the AWS (margin >= -tol) '
                    'or, with the default zero wrench, when the cables have wrench closure (margin > 0 above '
                    'tol = 1e-9 x the largest cable tension). --sliders optimal places the sliders per pose '
                    'with the planner and compares with fixed (home) sliders on the same grid.')
    parser.add_argument('robot', metavar='ROBOT', help='robot name (e.g. paper_4rpr), YAML or .wcrfx path')
    parser.add_argument('--grid', nargs=2, type=int, default=(41, 41), metavar=('NX', 'NY'),
                        help='cells along x and y (default 41 41)')
    parser.add_argument('--grid3', nargs=3, type=int, metavar=('NX', 'NY', 'NZ'),
                        help='spatial robots: cells along x, y and z of the frame box (default 9 7 5)')
    parser.add_argument('--rotations', nargs='+', type=float, metavar='R',
                        help='spatial robots: platform orientations as rotation vectors RX RY RZ ... (rad); '
                             'default the identity')
    phi = parser.add_mutually_exclusive_group()
    phi.add_argument('--orientations', nargs='+', type=float, metavar='PHI',
                     help='platform orientations (rad); default 0')
    phi.add_argument('--phi-range', nargs=3, type=float, metavar=('LO', 'HI', 'N'),
                     help='N orientations from LO to HI (rad)')
    parser.add_argument('--required', nargs='+', type=float, metavar='W',
                        help=REQUIRED_HELP + '. FXLO FYLO MZLO FXHI FYHI MZHI; 12 numbers (lower then upper '
                                             'corner of fx fy fz mx my mz, world frame) for a spatial robot')
    parser.add_argument('--sliders', choices=('fixed', 'optimal'), default='fixed',
                        help='fixed (home) sliders, or optimal per pose compared with fixed (default fixed)')
    parser.add_argument('--formulation', choices=('statics', 'paper'), default='statics',
                        help='wrench model (default statics)')
    parser.add_argument('--workers', type=int, default=1,
                        help='processes for the sweep (default 1); with --engine dask and no --scheduler, the '
                             'processes of the local Dask cluster')
    parser.add_argument('--engine', choices=('local', 'dask'), default='local',
                        help='local: this process or --workers processes (default); dask: the chunks run on Dask '
                             'distributed, results identical to the local run')
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='with --engine dask: address of a running Dask scheduler (e.g. tcp://10.0.0.5:8786); '
                             'default a LocalCluster on 127.0.0.1')
    parser.add_argument('--out', default='rcdpr_workspace', metavar='DIR',
                        help='output folder (default ./rcdpr_workspace)')
    parser.add_argument('--formats', nargs='+', choices=('png', 'svg'), default=['png'],
                        help='heatmap formats (default png)')
    parser.add_argument('--no-plots', action='store_true', help='write the NPZ/CSV data only')
    parser.add_argument('--max-slices', type=int, default=MAX_SLICES, metavar='N',
                        help=f'orientation panels drawn per heatmap row, evenly spaced (default {MAX_SLICES}; the '
                             'union panel always uses every orientation)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    add_planner_options(parser, SWEEP_PLAN_BUDGET)
    parser.set_defaults(func=run)


def _print_summary(s: dict, stream: TextIO) -> None:
    c = s['status_counts']
    stream.write(f'{s["sliders"]} sliders: {s["poses"]} poses, {c["evaluated"]} evaluated, {c["outside_frame"]} '
                 f'outside the frame, {c["cable_length"]} with a cable out of its length limits\n')
    for sl in s['slices']:
        stream.write(f'  phi {sl["phi"]:+.3f} rad: feasible area {sl["feasible_area_m2"]:.4f} m^2 '
                     f'({100 * sl["feasible_fraction"]:.1f} % of the frame)\n')
    mean = s['mean_margin']
    stream.write(f'  union over phi: {s["union_area_m2"]:.4f} m^2 ({100 * s["union_fraction"]:.1f} %); feasible poses '
                 f'{s["feasible_poses"]} ({100 * s["feasible_fraction"]:.1f} % of the grid, '
                 f'{100 * s["feasible_fraction_of_evaluated"]:.1f} % of the evaluated); mean margin '
                 f'{"n/a" if mean is None else f"{mean:.6g}"}; {s["evaluations"]} evaluations in '
                 f'{s["elapsed_s"]:.2f} s\n')


def run(args: argparse.Namespace) -> int:
    """Entry point of ``rcdpr workspace``: sweep the grid, save the maps (and figures) in ``--out``, print a summary."""
    check_output_dir(args.out)
    robot = load_robot(args.robot)
    if is_spatial(robot):
        from . import spatial_cli
        return spatial_cli.run_workspace(args, robot)
    if args.required is not None and len(args.required) != 6:
        raise InputError(f'--required: a planar robot takes 6 numbers (FXLO FYLO MZLO FXHI FYHI MZHI), got '
                         f'{len(args.required)}')
    if args.phi_range is not None:
        lo, hi, n = args.phi_range
        if n != int(n):
            raise InputError(f'--phi-range: N must be an integer, got {n}')
        phis = orientation_range(lo, hi, int(n))
    else:
        phis = np.asarray(args.orientations if args.orientations is not None else [0.0], dtype=float)
    if args.max_slices < 1:
        raise InputError(f'--max-slices: must be an integer >= 1, got {args.max_slices}')
    grid = workspace_grid(robot, args.grid[0], args.grid[1], phis)
    required = required_from_args(args.required)
    opts = dict(budget=args.budget, min_gap=None if args.allow_crossing else args.min_gap, movable=args.movable,
                seed=args.seed, workers=args.workers)
    if args.scheduler is not None and args.engine != 'dask':
        raise InputError('--scheduler: only with --engine dask')
    if args.engine == 'dask':
        opts['runner'] = dask_runner(args.scheduler, args.workers)
    show = not args.quiet

    def bar(label: str) -> ProgressBar | None:
        return ProgressBar(f'{robot.name} {label}') if show else None

    maps = [sweep_workspace(robot, grid, args.formulation, required, 'fixed', progress=bar('fixed'), **opts)]
    if args.sliders == 'optimal':
        maps.append(sweep_workspace(robot, grid, args.formulation, required, 'optimal', progress=bar('optimal'),
                                    **opts))
    files = []
    for m in maps:
        files += list(m.save(args.out, f'workspace_{m.slider_mode}').values())
    if not args.no_plots:
        from ..analysis.figures import render_workspace_maps  # matplotlib only when drawing
        files += [str(p) for p in render_workspace_maps(maps, args.out, f'workspace_{robot.name}_{args.sliders}',
                                                        formats=args.formats, max_slices=args.max_slices)]
    out = {'robot': robot.name, 'maps': {m.slider_mode: m.summary() for m in maps}, 'files': files}
    if len(maps) == 2:
        out['comparison'] = compare_workspaces(maps[0], maps[1])
    if args.json:
        print(json.dumps(out))
        return 0
    crit = out['maps']['fixed']
    print(f'{robot.name} ({args.formulation}), grid {args.grid[0]} x {args.grid[1]} x {len(phis)} orientations, '
          f'required {"zero wrench" if required is None else required.tolist()}; feasible: '
          + ('wrench closure' if crit['criterion'] == 'wrench_closure' else 'required box in the AWS')
          + f' (margin >= {crit["feasibility_threshold"]:.3g})')
    for m in maps:
        _print_summary(out['maps'][m.slider_mode], sys.stdout)
    if 'comparison' in out:
        c = out['comparison']
        a, mm = c['union_area_m2'], c['mean_margin']
        ratio = 'n/a' if a['ratio'] is None else f'{a["ratio"]:.3f} x'
        margins = 'n/a' if mm['fixed'] is None else f'{mm["fixed"]:.6g} -> {mm["optimal"]:.6g}'
        print(f'optimal vs fixed: feasible area {a["fixed"]:.4f} -> {a["optimal"]:.4f} m^2 (gain {a["gain"]:+.4f} m^2, '
              f'{ratio}); feasible poses {c["feasible_poses"]["fixed"]} -> {c["feasible_poses"]["optimal"]}; mean '
              f'margin {margins}; smallest per-pose gain {c["min_pose_gain"]:.3g}, {c["improved_poses"]} poses '
              f'improved')
    print('wrote ' + ', '.join(files))
    return 0
