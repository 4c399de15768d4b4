#!/usr/bin/env python3
"""Benchmark of the capacity margin: batched hyperplane shifting versus one qhull hull per pose.

Cases (generators per configuration ``m``):

* ``random-m4``, ``random-m5``, ``random-m8``: random 3 x m generator sets, bounds [0, 1];
* ``paper_4prpr-statics`` (m = 4, per-pose effective tension bounds from slider equilibrium) and
  ``paper_4prpr-paper`` (m = 8, cables and sliders): generators of the real robot at random poses
  and slider positions.

For each case, in the same run:

* ``batched``  ``aws.capacity_margin`` on the whole batch (generators precomputed);
* ``single``   one ``aws.capacity_margin`` call per pose (the per-call latency of a control loop);
* ``hull``     ``aws.polytope(...).capacity_margin()`` per pose: qhull on the 2^m images, then the facet
  distances (the baseline, on a subset of the poses);
* ``robot``    (robot cases) ``aws.robot_capacity_margin`` end to end, geometry included;
* ``numpy_reference`` (baseline) plain vectorised numpy hyperplane shifting over every generator pair on
  the whole batch (what a user would write instead; ``_common.numpy_hyperplane_margin``);
* ``pycapacity`` (baseline, when installed from ``requirements-bench.txt``) pycapacity's
  ``hyper_plane_shift_method`` per pose, then the zero wrench's margin ``min d_i / |H_i|``.

It reports poses/s (from the median time), the best rate (fastest sample: on a shared machine the
closest to the uncontended speed), p50 / p99 / max time per pose (us; for ``batched`` and ``robot``
over repeated batches), the ratio of poses/s to ``hull``, and the largest |margin - hull margin|
(exactness). Goal (on the median):
>= 1,000,000 poses/s batched for every case (m <= 8) on one core. BLAS is pinned to one thread and the
garbage collector is off inside timed loops. ``--json`` prints one JSON object, ``--check`` exits 1
when the goal is missed, ``--quick`` runs fewer repetitions. The whole run takes ~10 s on an idle
core; the per-pose loops have wall-time caps so a busy machine cannot stretch it past a minute.

The same run then measures the workspace sweep rate (poses/s) of the reference robots with fixed and
with optimally placed sliders, and the reconfiguration planner's time per pose, each against a per-pose
baseline of the same run (``bench_workspace.py``, whose table and JSON it includes; ``--no-workspace``
skips it, ~5 s).

Rows are produced by small functions (``*_row``) from a ``Case``; more row kinds can be added to
``ROW_KINDS`` / ``main`` without touching the others.
"""
from __future__ import annotations

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'

import argparse  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from typing import Callable  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

from rcdpr_ros.core import aws  # noqa: E402
from rcdpr_ros.core.robot import load_robot  # noqa: E402

BATCHED_GOAL = 1_000_000.0  # poses/s


@dataclass
class Case:
    """One benchmark case: generators and bounds of ``n`` configurations (and how they were made)."""

    name: str
    generators: np.ndarray          # (n, 3, m)
    lower: np.ndarray               # (m,) shared or (n, m)
    upper: np.ndarray
    robot: object = None            # Robot for the end-to-end row
    poses: np.ndarray | None = None  # (n, 3)
    sliders: np.ndarray | None = None  # (n, k)
    formulation: str = 'statics'
    extra: dict = field(default_factory=dict)

    @property
    def m(self) -> int:
        return int(self.generators.shape[-1])

    @property
    def n(self) -> int:
        return int(self.generators.shape[0])

    def bounds(self, k: int | slice) -> tuple:
        lo = self.lower if self.lower.ndim == 1 else self.lower[k]
        hi = self.upper if self.upper.ndim == 1 else self.upper[k]
        return lo, hi


def random_case(m: int, n: int, rng: np.random.Generator) -> Case:
    """Random generator sets with cable-like bounds [0, 1]."""
    return Case(f'random-m{m}', rng.normal(size=(n, 3, m)), np.zeros(m), np.ones(m))


def random_configurations(robot, n: int, rng: np.random.Generator) -> tuple:
    """Poses well inside the frame and slider coordinates anywhere on their rails."""
    half = robot.frame_half - np.array([robot.platform.width, robot.platform.height])
    poses = np.column_stack([rng.uniform(-0.6, 0.6, (n, 2)) * half, rng.uniform(-0.35, 0.35, n)])
    sliders = rng.uniform(robot.slider_travel_min, robot.slider_travel_max, (n, robot.n_sliders))
    return poses, sliders


def robot_case(name: str, formulation: str, n: int, rng: np.random.Generator) -> Case:
    """Generators of a bundled robot at random configurations (computed once, outside the timing)."""
    robot = load_robot(name)
    poses, sliders = random_configurations(robot, n, rng)
    gens, lo, hi, _ = aws.aws_generators(robot, poses, sliders, formulation)
    if formulation == 'paper':  # bounds are the same for every pose
        lo, hi = np.asarray(lo[0]), np.asarray(hi[0])
    return Case(f'{name}-{formulation}', np.ascontiguousarray(gens), np.array(lo), np.array(hi), robot, poses,
                sliders, formulation)


def percentiles_us(per_pose_seconds: list) -> dict:
    """p50 / p99 / max (us) and the best rate (poses/s of the fastest sample: on a shared machine
    the closest to the uncontended speed)."""
    return {**C.percentiles(per_pose_seconds, suffixed=True), 'best_poses_per_s': float(1.0 / min(per_pose_seconds))}


def timed(fn: Callable[[], object]) -> float:
    gc.disable()
    try:
        start = time.perf_counter()
        fn()
        return time.perf_counter() - start
    finally:
        gc.enable()


def batched_row(case: Case, repeats: int) -> dict:
    """Whole-batch throughput; the p50/p99/max are of the time per pose over ``repeats`` batches."""
    fn = lambda: aws.capacity_margin(case.generators, case.lower, case.upper)  # noqa: E731
    fn()  # warm-up (workspace allocation)
    per_pose = [timed(fn) / case.n for _ in range(repeats)]
    return {'case': case.name, 'method': 'batched', 'm': case.m, 'poses': case.n * repeats,
            'poses_per_s': 1.0 / float(np.median(per_pose)), **percentiles_us(per_pose)}


#: Wall-time caps (s) of the per-pose loops, so that a busy machine cannot stretch the run past a minute.
SINGLE_BUDGET_S = 2.0
HULL_BUDGET_S = 3.0


def single_row(case: Case, calls: int) -> dict:
    """One ``capacity_margin`` call per pose (3 x m matrix, bounds of that pose)."""
    per_pose = []
    stop = time.perf_counter() + SINGLE_BUDGET_S
    for k in range(calls):
        if k >= 100 and time.perf_counter() > stop:
            break
        w = case.generators[k % case.n]
        lo, hi = case.bounds(k % case.n)
        per_pose.append(timed(lambda: aws.capacity_margin(w, lo, hi)))
    return {'case': case.name, 'method': 'single', 'm': case.m, 'poses': len(per_pose),
            'poses_per_s': 1.0 / float(np.median(per_pose)), **percentiles_us(per_pose)}


def hull_row(case: Case, poses: int) -> tuple:
    """The baseline: qhull on the 2^m images of each pose, then the facet distances."""
    per_pose, margins = [], []
    stop = time.perf_counter() + HULL_BUDGET_S
    for k in range(poses):
        if k >= 20 and time.perf_counter() > stop:
            break
        lo, hi = case.bounds(k)
        out = []
        per_pose.append(timed(lambda: out.append(aws.polytope(case.generators[k], lo, hi).capacity_margin())))
        margins.append(out[0])
    row = {'case': case.name, 'method': 'hull', 'm': case.m, 'poses': len(per_pose),
           'poses_per_s': 1.0 / float(np.median(per_pose)), **percentiles_us(per_pose)}
    return row, np.array(margins)


def robot_row(case: Case, repeats: int) -> dict:
    """End to end: geometry, generators, effective bounds and margins for the whole batch."""
    fn = lambda: aws.robot_capacity_margin(case.robot, case.poses, case.sliders, case.formulation)  # noqa: E731
    fn()
    per_pose = [timed(fn) / case.n for _ in range(repeats)]
    return {'case': case.name, 'method': 'robot', 'm': case.m, 'poses': case.n * repeats,
            'poses_per_s': 1.0 / float(np.median(per_pose)), **percentiles_us(per_pose)}


def numpy_reference_row(case: Case, repeats: int, poses: int) -> tuple:
    """Plain vectorised numpy hyperplane shifting (``_common.numpy_hyperplane_margin``) on the first
    ``poses`` configurations, in blocks of 20,000 (its (P, pairs, m) temporaries would not fit otherwise)."""
    block = 20000
    count = min(poses, case.n)

    def fn():
        return np.concatenate([C.numpy_hyperplane_margin(case.generators[a:min(a + block, count)],
                                                         *case.bounds(slice(a, min(a + block, count))))
                               for a in range(0, count, block)])
    margins = fn()
    per_pose = [timed(fn) / count for _ in range(max(1, repeats // 2))]
    row = {'case': case.name, 'method': 'numpy_reference', 'role': 'baseline', 'm': case.m,
           'poses': count * len(per_pose), 'poses_per_s': 1.0 / float(np.median(per_pose)), **percentiles_us(per_pose)}
    return row, margins


#: Wall-time cap (s) of the pycapacity loop.
PYCAPACITY_BUDGET_S = 3.0


def pycapacity_row(case: Case, poses: int, budget_s: float = PYCAPACITY_BUDGET_S) -> tuple:
    """pycapacity's ``hyper_plane_shift_method`` per pose (its half-spaces ``H w <= d``), then the margin of
    the zero wrench ``min_i d_i / |H_i|``. ``None`` when pycapacity is not installed (requirements-bench.txt)."""
    try:
        from pycapacity.algorithms import hyper_plane_shift_method
    except ImportError:
        return None, None
    per_pose, margins = [], []
    stop = time.perf_counter() + budget_s

    def one(k):
        lo, hi = case.bounds(k)
        if np.any(lo > hi):
            return -np.inf
        H, d = hyper_plane_shift_method(case.generators[k], lo, hi)
        H, d = np.asarray(H, dtype=float), np.asarray(d, dtype=float).ravel()
        if H.size == 0:
            return -np.inf
        return float(np.min(d / np.linalg.norm(H, axis=1)))

    for k in range(poses):
        if k >= 10 and time.perf_counter() > stop:
            break
        out = []
        per_pose.append(timed(lambda: out.append(one(k))))
        margins.append(out[0])
    row = {'case': case.name, 'method': 'pycapacity', 'role': 'baseline', 'm': case.m, 'poses': len(per_pose),
           'poses_per_s': 1.0 / float(np.median(per_pose)), **percentiles_us(per_pose)}
    return row, np.array(margins)


def _max_diff(a: np.ndarray, b: np.ndarray) -> float:
    both_inf = np.isinf(a) & np.isinf(b) & (np.sign(a) == np.sign(b))
    diff = np.where(both_inf, 0.0, np.abs(a - b))
    return float(np.max(diff)) if diff.size else 0.0


def exactness(case: Case, hull_margins: np.ndarray) -> float:
    """Largest |batched - hull| over the hull poses (both -inf for empty sets counts as 0)."""
    k = len(hull_margins)
    lo, hi = case.bounds(slice(0, k))
    batched = aws.capacity_margin(case.generators[:k], lo, hi)
    both_inf = np.isinf(batched) & np.isinf(hull_margins) & (np.sign(batched) == np.sign(hull_margins))
    diff = np.where(both_inf, 0.0, np.abs(batched - hull_margins))
    return float(np.max(diff)) if diff.size else 0.0


def case_rows(case: Case, repeats: int, single_calls: int, hull_poses: int, quick: bool = False) -> list:
    hull, hull_margins = hull_row(case, min(hull_poses, case.n))
    batched = batched_row(case, repeats)
    rows = [batched, single_row(case, single_calls), hull]
    if case.robot is not None:
        rows.append(robot_row(case, max(2, repeats // 2)))
    error = exactness(case, hull_margins)
    for row in rows:
        row['role'] = 'baseline' if row['method'] == 'hull' else 'project'
        row['max_abs_error_vs_hull'] = error
    ours = aws.capacity_margin(case.generators, case.lower, case.upper)
    ref, ref_margins = numpy_reference_row(case, repeats, 4000 if quick else 50000)
    ref['max_abs_error_vs_hull'] = _max_diff(ref_margins[:len(hull_margins)], hull_margins[:len(ref_margins)])
    ref['max_abs_diff_vs_batched'] = _max_diff(ref_margins, ours[:len(ref_margins)])
    rows.append(ref)
    pyc, pyc_margins = pycapacity_row(case, min(hull_poses, case.n), 0.5 if quick else PYCAPACITY_BUDGET_S)
    if pyc is not None:
        pyc['max_abs_diff_vs_batched'] = _max_diff(pyc_margins, ours[:len(pyc_margins)])
        pyc['max_abs_error_vs_hull'] = _max_diff(pyc_margins[:len(hull_margins)], hull_margins[:len(pyc_margins)])
        rows.append(pyc)
    for row in rows:
        row['ratio_to_hull'] = row['poses_per_s'] / hull['poses_per_s']
        row['ratio_to_numpy_reference'] = row['poses_per_s'] / ref['poses_per_s']
        if pyc is not None:
            row['ratio_to_pycapacity'] = row['poses_per_s'] / pyc['poses_per_s']
    return rows


ROW_KINDS = ('batched', 'single', 'hull', 'robot', 'numpy_reference', 'pycapacity')


def build_cases(n: int, seed: int) -> list:
    rng = np.random.default_rng(seed)
    cases = [random_case(m, n, rng) for m in (4, 5, 8)]
    cases.append(robot_case('paper_4prpr', 'statics', n, rng))
    cases.append(robot_case('paper_4prpr', 'paper', n, rng))
    return cases


def print_table(rows: list) -> None:
    head = (f'{"case":<22}{"method":<16}{"m":>3}{"poses":>9}{"poses/s":>13}{"best/s":>13}{"p50 us":>10}'
            f'{"p99 us":>10}{"max us":>10}{"x hull":>10}{"x numpy":>9}{"x pycap":>9}{"|err|":>10}')
    print(head)
    print('-' * len(head))
    for r in rows:
        pyc = r.get('ratio_to_pycapacity')
        print(f'{r["case"]:<22}{r["method"]:<16}{r["m"]:>3}{r["poses"]:>9}{r["poses_per_s"]:>13,.0f}'
              f'{r["best_poses_per_s"]:>13,.0f}{r["p50_us"]:>10.3f}{r["p99_us"]:>10.3f}{r["max_us"]:>10.2f}'
              f'{r["ratio_to_hull"]:>10.1f}{r["ratio_to_numpy_reference"]:>9.2f}'
              f'{"" if pyc is None else f"{pyc:.1f}":>9}{r["max_abs_error_vs_hull"]:>10.1e}')


def goal_summary(rows: list) -> dict:
    batched = {r['case']: r['poses_per_s'] for r in rows if r['method'] == 'batched'}
    project = [r for r in rows if r['role'] == 'project']
    return {'batched_goal_poses_per_s': BATCHED_GOAL, 'batched_min_poses_per_s': min(batched.values()),
            'batched_goal_met': all(v >= BATCHED_GOAL for v in batched.values()),
            'max_abs_error_vs_hull': max(r['max_abs_error_vs_hull'] for r in project),
            'batched_min_ratio_to_numpy_reference': min(r['ratio_to_numpy_reference'] for r in rows
                                                        if r['method'] == 'batched'),
            'robot_min_ratio_to_numpy_reference': min((r['ratio_to_numpy_reference'] for r in rows
                                                       if r['method'] == 'robot'), default=None),
            'single_min_ratio_to_pycapacity': min((r['ratio_to_pycapacity'] for r in rows
                                                   if r['method'] == 'single' and 'ratio_to_pycapacity' in r),
                                                  default=None)}


def measure(args: argparse.Namespace) -> tuple:
    """Every case's rows, the goal summary and (unless ``--no-workspace``) the workspace section."""
    started = time.perf_counter()
    rows = []
    for case in build_cases(args.poses, args.seed):
        rows += case_rows(case, args.repeats, args.single_calls, args.hull_poses, args.quick)
    summary = goal_summary(rows)
    summary['wall_s'] = time.perf_counter() - started
    workspace = None
    if args.workspace:
        import bench_workspace
        workspace = bench_workspace.run(args.quick)
        summary['workspace_goals_met'] = all(g['met'] for g in workspace['goals'].values())
    return rows, summary, workspace


def main(argv: list | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--poses', type=int, default=200_000, help='configurations per case (default 200000)')
    parser.add_argument('--repeats', type=int, default=7, help='timed batches per case (default 7)')
    parser.add_argument('--single-calls', type=int, default=2000, help='single-pose calls per case (default 2000)')
    parser.add_argument('--hull-poses', type=int, default=150, help='qhull poses per case (default 150)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--quick', action='store_true', help='fewer poses and repetitions')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--check', action='store_true', help='exit 1 when a goal is missed')
    parser.add_argument('--no-workspace', dest='workspace', action='store_false',
                        help='skip the workspace sweep and planner section')
    args = parser.parse_args(argv)
    if args.quick:
        args.poses, args.repeats, args.single_calls, args.hull_poses = 50_000, 3, 300, 40
    with C.one_blas_thread():
        rows, summary, workspace = measure(args)
    if args.json:
        print(json.dumps({**C.header('bench_aws'), 'machine': platform.machine(), 'rows': rows,
                          'summary': summary, 'workspace': workspace}))
    else:
        print_table(rows)
        print(f'\nbatched goal >= {BATCHED_GOAL:,.0f} poses/s: '
              f'{"met" if summary["batched_goal_met"] else "MISSED"} (slowest case '
              f'{summary["batched_min_poses_per_s"]:,.0f} poses/s); largest |margin - hull| '
              f'{summary["max_abs_error_vs_hull"]:.1e}; wall {summary["wall_s"]:.1f} s')
        if workspace is not None:
            import bench_workspace
            print()
            bench_workspace.print_table(workspace)
    met = summary['batched_goal_met'] and summary.get('workspace_goals_met', True)
    return 1 if args.check and not met else 0


if __name__ == '__main__':
    sys.exit(main())
