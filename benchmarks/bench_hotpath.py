#!/usr/bin/env python3
"""Benchmark of one allocator cycle from a pose: pose + sliders -> geometry -> wrench matrix -> allocation.

This is what the allocator node runs at every joint-state sample and command. Cases: the bundled
paper_4rpr (4 cables, sliders locked, 4 actuators), paper_4prpr and lab_4prpr (4 cables + 4 active
sliders, 8 actuators) and an 8-cable robot (paper_4prpr plus four fixed-anchor cables, 12 actuators),
each along a smooth path of 2000 poses with feasible wrenches. Timed in the same run, per call:

* ``hot``             (project) ``WrenchKernel.update`` + ``TensionAllocator.solve_kernel`` (what
  ``AllocationLoop``, the allocator node's cycle, runs);
* ``kernel``          (project) ``WrenchKernel.update`` alone (the wrench matrix and slider rows);
* ``kernel+solve_fast`` (baseline) the kernel + ``solve_fast`` on its arrays (the previous hot path);
* ``reference``       (baseline) ``wrench_jacobian`` + ``solve_fast`` (the reference path);
* ``wrench_jacobian`` (baseline) the reference Jacobian alone;
* ``daqp.solve``      (limit) one direct ``daqp.solve`` of the same QP on pre-built arrays (no
  geometry, no wrapper): what a hand-written loop around the solver could at best reach;
* ``daqp.Model``      (limit) the two calls of the persistent DAQP model that ``solve_kernel`` makes
  (``update(A, bupper, blower)`` + ``solve()``) on pre-built arrays: the floor of any wrapper around it;
* ``hot_cold``        (project) the first ``hot`` call after ``TensionAllocator.reset()`` (cold start).

Goals (planar robots, 4-8 cables): ``hot`` p50 <= 10 us and p99 <= 25 us, ``hot`` within 2.5x of
``daqp.solve`` (p50 ratio), ``kernel`` p50 <= 4 us. Absolute goals are for a quiet core; the ratios
hold under load because both sides of a ratio run in the same process, one after the other. The
``hot`` answers are compared with ``daqp.solve``'s (largest difference, ``max_abs_diff_vs_daqp``) and bound
violations are counted with a tolerance of 1e-9 N. ``--json`` prints one object (schema in README.md),
``--check`` exits 1 when a goal is missed, ``--quick`` times fewer calls.
"""
from __future__ import annotations

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests'))
import problems as P  # noqa: E402

from rcdpr_ros.core.allocation import TensionAllocator  # noqa: E402
from rcdpr_ros.core.qp_backends import DAQP_PRIMAL_TOL  # noqa: E402
from rcdpr_ros.core.robot import load_robot  # noqa: E402
from rcdpr_ros.core.wrench import WrenchKernel, effective_tension_bounds, wrench_jacobian  # noqa: E402

P50_GOAL_US, P99_GOAL_US, DAQP_RATIO_GOAL, KERNEL_GOAL_US = 10.0, 25.0, 2.5, 4.0
BOUND_TOL = 1e-9
PATH_POSES = 2000


def path(robot, count: int) -> tuple:
    """Poses along a smooth path and wrenches reachable there: tensions inside the effective bounds
    (slider equilibrium within the slider force limits), so every QP is feasible."""
    t = 0.01 * np.arange(count)
    half = 0.1 * min(robot.frame_size)
    poses = np.column_stack([half * np.sin(1.3 * t), 0.5 * half * np.sin(0.7 * t + 0.4), 0.1 * np.sin(0.9 * t)])
    wrenches = []
    for k, pose in enumerate(poses):
        jac = wrench_jacobian(robot, pose, None, frame='world')
        lo, hi = effective_tension_bounds(robot, jac.geometry)
        if np.any(lo > hi):
            lo = hi = np.zeros(robot.n_cables)
        u = 0.3 + 0.4 * (0.5 + 0.5 * np.sin(2.1 * t[k] + np.arange(robot.n_cables)))
        wrenches.append(jac.matrix[:, :robot.n_cables] @ (lo + u * (hi - lo)))
    return poses, wrenches


def direct_qps(robot, poses: np.ndarray, wrenches: list) -> list:
    """The same QPs as arrays for daqp.solve: H = 2 I, f = -2 ref (mid-range tensions, zero slider force)."""
    import daqp  # noqa: F401 - fail early if missing
    kernel = WrenchKernel(robot, 'world')
    n, m = robot.n_cables, kernel.m
    f = np.zeros(m)
    f[:n] = -(kernel.lower[:n] + kernel.upper[:n])
    H = np.diag(np.full(m, 2.0))
    r = len(kernel.equality_names)
    sense = np.concatenate([np.zeros(m, dtype=np.int32), np.full(3 + r, 5, dtype=np.int32)])
    out = []
    for pose, w in zip(poses, wrenches):
        A = kernel.update(pose).copy()
        b = np.concatenate([w, np.zeros(r)])
        out.append((H, f, A, np.concatenate([kernel.upper, b]), np.concatenate([kernel.lower, b]), sense))
    return out


def bench_case(name: str, robot, calls: int) -> tuple:
    poses, wrenches = path(robot, PATH_POSES)
    plist = poses.tolist()
    N = len(plist)
    kernel = WrenchKernel(robot, 'world')
    rhs = np.zeros(len(kernel.equality_names))
    n = robot.n_cables
    alloc = TensionAllocator()
    xs_hot = [None] * N
    status = {}

    def hot(i):
        i %= N
        kernel.update(plist[i])
        xs_hot[i], st = alloc.solve_kernel(kernel, wrenches[i], rhs)
        status[st] = status.get(st, 0) + 1

    prev_alloc = TensionAllocator()

    def previous(i):
        i %= N
        kernel.update(plist[i])
        prev_alloc.solve_fast(kernel.matrix, wrenches[i], kernel.lower, kernel.upper, n, kernel.equality_matrix, rhs)

    ref_alloc = TensionAllocator()

    def reference(i):
        i %= N
        jac = wrench_jacobian(robot, poses[i], None, frame='world')
        ref_alloc.solve_fast(jac.matrix, wrenches[i], jac.lower, jac.upper, n, jac.equality_matrix, rhs)

    import daqp
    qps = direct_qps(robot, poses, wrenches)
    xs_daqp = [None] * N

    def direct(i):
        i %= N
        xs_daqp[i] = daqp.solve(*qps[i], primal_tol=DAQP_PRIMAL_TOL)[0]

    model = daqp.Model()
    settings = model.settings
    settings['primal_tol'] = DAQP_PRIMAL_TOL
    model.settings = settings
    model.setup(*qps[0])

    def persistent(i):
        _, _, A, bu, bl, _ = qps[i % N]
        model.update(A=A, bupper=bu, blower=bl)
        model.solve()

    rows = []
    t_hot = C.time_calls(hot, calls)
    t_prev = C.time_calls(previous, calls)
    t_kernel = C.time_calls(lambda i: kernel.update(plist[i % N]), calls)
    t_ref = C.time_calls(reference, max(calls // 4, 200))
    t_jac = C.time_calls(lambda i: wrench_jacobian(robot, poses[i % N], None, frame='world'), max(calls // 4, 200))
    t_daqp = C.time_calls(direct, calls)
    t_model = C.time_calls(persistent, calls)
    cold_alloc = TensionAllocator()
    cold_kernel = WrenchKernel(robot, 'world')

    def cold(i):
        cold_alloc.reset()
        i %= N
        cold_kernel.update(plist[i])
        cold_alloc.solve_kernel(cold_kernel, wrenches[i], rhs)

    t_cold = C.time_calls(cold, max(calls // 10, 100), warmup=5)
    done = [i for i in range(N) if xs_hot[i] is not None and xs_daqp[i] is not None]
    diff = max(float(np.max(np.abs(xs_hot[i] - xs_daqp[i]))) for i in done)
    lo, hi = kernel.lower, kernel.upper
    violations = sum(int(np.sum((xs_hot[i] < lo - BOUND_TOL) | (xs_hot[i] > hi + BOUND_TOL))) for i in done)
    extra = {'cables': n, 'actuators': kernel.m}
    rows.append(C.latency_row(name, 'hot', 'project', t_hot, max_abs_diff_vs_daqp=diff,
                              bound_violations=violations, bound_tolerance_N=BOUND_TOL, statuses=status,
                              **extra))
    rows.append(C.latency_row(name, 'kernel', 'project', t_kernel, **extra))
    rows.append(C.latency_row(name, 'hot_cold', 'project', t_cold, **extra))
    rows.append(C.latency_row(name, 'kernel+solve_fast', 'baseline', t_prev, **extra))
    rows.append(C.latency_row(name, 'reference', 'baseline', t_ref, **extra))
    rows.append(C.latency_row(name, 'wrench_jacobian', 'baseline', t_jac, **extra))
    rows.append(C.latency_row(name, 'daqp.solve', 'limit', t_daqp, **extra))
    rows.append(C.latency_row(name, 'daqp.Model', 'limit', t_model, **extra))
    C.add_ratios(rows, 'hot', ['kernel+solve_fast', 'reference', 'daqp.solve', 'daqp.Model'])
    C.add_ratios(rows, 'kernel', ['wrench_jacobian'])
    return rows


def run(quick: bool) -> dict:
    out = C.header('bench_hotpath')
    calls = 2000 if quick else 20000
    cases = [('paper_4rpr', load_robot('paper_4rpr')), ('paper_4prpr', load_robot('paper_4prpr')),
             ('lab_4prpr', load_robot('lab_4prpr')), ('bench_8cable', P.eight_cable_robot())]
    for name, robot in cases:
        out['rows'].extend(bench_case(name, robot, calls))
    hot = [r for r in out['rows'] if r['method'] == 'hot']
    kern = [r for r in out['rows'] if r['method'] == 'kernel']
    out['goals'] = [
        C.goal('hot p50 (us, worst case)', max(r['p50'] for r in hot), P50_GOAL_US, at_most=True),
        C.goal('hot p99 (us, worst case)', max(r['p99'] for r in hot), P99_GOAL_US, at_most=True),
        C.goal('hot / daqp.solve p50 (worst case)', max(1.0 / r['ratio']['daqp.solve'] for r in hot),
               DAQP_RATIO_GOAL, at_most=True),
        C.goal('kernel p50 (us, worst case)', max(r['p50'] for r in kern), KERNEL_GOAL_US, at_most=True),
        C.goal('bound violations (tol 1e-9 N)', sum(r['bound_violations'] for r in hot), 0, at_most=True),
    ]
    out['load_after'] = C.load_info()
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--check', action='store_true', help='exit 1 when a goal is missed')
    parser.add_argument('--quick', action='store_true', help='time fewer calls')
    args = parser.parse_args(argv)
    out = run(args.quick)
    if args.json:
        print(json.dumps(out))
    else:
        print(f'load average {out["load"]["loadavg_1m"]:.2f} on {out["load"]["cpus"]} cores')
        C.print_rows(out['rows'])
        C.print_goals(out['goals'])
    return 1 if args.check and not all(g['met'] for g in out['goals']) else 0


if __name__ == '__main__':
    sys.exit(main())
