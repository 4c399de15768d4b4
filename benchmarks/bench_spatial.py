#!/usr/bin/env python3
"""Benchmark and reference numbers of the spatial (6-DOF) core.

1. **Numbers** of the IPAnema-class robot (``ipanema_8``, tensions 7.2 .. 720 N: f_min = 1 % of f_max) at its
   home pose and two other poses: cable lengths, capacity margin and feasibility for the zero wrench, and for
   holding the platform against gravity.
2. **6D capacity margin**: single-pose time (p50 / p99 / max) and batched rate (poses/s) of
   :func:`~rcdpr_ros.core.spatial_statics.capacity_margin6` on random IPAnema poses, against
   ``pycapacity.algorithms.hyper_plane_shift_method`` (Gouttefarde-Krut hyperplane shifting, one SVD per
   5-subset) when it is installed, else against a plain numpy reference (SVD null vector per subset), both
   timed in the same run; the largest difference of the margins is reported (accuracy).
3. **Allocation** 6 x 8 (ipanema_8) and 6 x 16 (spatial_8prpr: 8 cables + 8 active sliders, 8 slider rows):
   ``TensionAllocator.solve_fast`` and ``solve`` p50 / p99 / max (us) along a smooth path holding gravity,
   the largest wrench and equality residuals and the bound violations.

BLAS is pinned to one thread. ``--json`` prints one JSON object; ``--quick`` shortens every section.
"""
from __future__ import annotations

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'

import argparse  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from itertools import combinations  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'tests'))
import problems as P  # noqa: E402

from rcdpr_ros.core.allocation import TensionAllocator  # noqa: E402
from rcdpr_ros.core.robot import load_robot  # noqa: E402
from rcdpr_ros.core.se3 import spatial_geometry  # noqa: E402
from rcdpr_ros.core.spatial_statics import (capacity_margin6, gravity_wrench,  # noqa: E402
                                            spatial_allocation_problem, spatial_aws_generators,
                                            spatial_aws_summary, spatial_feasible, spatial_wrench_jacobian)

REPORT_POSES = {'home': [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
                'offset': [0.8, -0.5, 1.3, 0.0, 0.0, 0.0],
                'tilted': [-0.5, 0.4, 0.8, 0.1, -0.1, 0.05]}


def percentiles(times: list) -> dict:
    """p50 / p99 / max (us, keys ``p50_us`` ...) and the number of samples."""
    return {**C.percentiles(times, suffixed=True), 'samples': len(times)}


def numpy_reference_margin(w: np.ndarray, lo: np.ndarray, hi: np.ndarray, wrench: np.ndarray) -> float:
    """Plain hyperplane shifting: an SVD null vector per 5-subset, the support of the zonotope along it."""
    best = np.inf
    for sub in combinations(range(w.shape[1]), 5):
        u, s, vt = np.linalg.svd(w[:, list(sub)].T)
        if s[-1] < 1e-10 * s[0]:
            continue
        c = vt[-1]
        proj = c @ w
        top = np.sum(np.where(proj > 0, proj * hi, proj * lo))
        bottom = np.sum(np.where(proj > 0, proj * lo, proj * hi))
        best = min(best, top - c @ wrench, c @ wrench - bottom)
    return float(best)


def pycapacity_margin(w: np.ndarray, lo: np.ndarray, hi: np.ndarray, wrench: np.ndarray) -> float:
    from pycapacity.algorithms import hyper_plane_shift_method

    h, d = hyper_plane_shift_method(w, lo, hi)
    h, d = np.asarray(h), np.asarray(d).ravel()
    return float(np.min((d - h @ wrench) / np.linalg.norm(h, axis=1)))


def section_numbers() -> dict:
    robot = load_robot('ipanema_8')
    out = {'robot': robot.name, 'tension_range_N': [float(robot.tension_min[0]), float(robot.tension_max[0])],
           'platform_mass_kg': robot.platform.mass, 'poses': {}}
    for name, pose in REPORT_POSES.items():
        g = spatial_geometry(robot, pose)
        zero = spatial_aws_summary(robot, pose)
        hold = -gravity_wrench(robot, pose)
        out['poses'][name] = {
            'pose': pose, 'lengths_m': [round(float(v), 6) for v in g.lengths],
            'capacity_margin_zero_wrench': zero['capacity_margin'], 'feasible_zero_wrench': zero['feasible'],
            'wrench_closure': zero['wrench_closure'],
            'capacity_margin_gravity': float(capacity_margin6(*spatial_aws_generators(robot, pose)[:3], hold)),
            'feasible_gravity': bool(spatial_feasible(robot, pose, required=hold))}
    return out


def section_margin(count: int, singles: int, ref_count: int, seed: int = 0) -> dict:
    robot = load_robot('ipanema_8')
    rng = np.random.default_rng(seed)
    poses = P.random_spatial_poses(rng, count, spread=(1.5, 1.1, 0.7), angle=0.15)
    w, lo, hi, _ = spatial_aws_generators(robot, poses)
    zero = np.zeros(6)
    capacity_margin6(w[:4], lo[:4], hi[:4])  # warm caches
    t0 = time.perf_counter()
    batch = capacity_margin6(w, lo, hi)
    batch_s = time.perf_counter() - t0
    gc.disable()
    times = []
    for k in range(singles):
        t0 = time.perf_counter()
        capacity_margin6(w[k], lo[k], hi[k])
        times.append(time.perf_counter() - t0)
    gc.enable()
    try:
        import pycapacity  # noqa: F401
        ref_name, ref = 'pycapacity.hyper_plane_shift_method', pycapacity_margin
    except ImportError:
        ref_name, ref = 'numpy SVD reference', numpy_reference_margin
    ref_times, errors = [], []
    for k in range(ref_count):
        t0 = time.perf_counter()
        m_ref = ref(w[k], lo[k], hi[k], zero)
        ref_times.append(time.perf_counter() - t0)
        errors.append(abs(m_ref - batch[k]))
    single = percentiles(times)
    reference = percentiles(ref_times)
    return {'poses': count, 'generators': int(w.shape[-1]), 'batched_s': batch_s,
            'batched_rate_poses_per_s': count / batch_s, 'single': single,
            'single_rate_poses_per_s': 1e6 / single['p50_us'],
            'reference': ref_name, 'reference_single': reference,
            'speedup_single_p50': reference['p50_us'] / single['p50_us'],
            'speedup_batched_per_pose': reference['p50_us'] / (1e6 * batch_s / count),
            'max_abs_error_vs_reference': float(max(errors)), 'feasible_fraction': float(np.mean(batch > 0))}


def section_allocation(robot_name: str, iterations: int) -> dict:
    robot = load_robot(robot_name)
    t = np.linspace(0, 2 * np.pi, iterations)
    path = np.stack([0.6 * np.cos(t), 0.4 * np.sin(t), 1.0 + 0.2 * np.sin(2 * t),
                     0.03 * np.sin(t), 0.03 * np.cos(t), 0.02 * np.sin(3 * t)], 1)
    jacs = [spatial_wrench_jacobian(robot, p) for p in path]
    wrenches = [-gravity_wrench(robot, p) for p in path]
    probs = [spatial_allocation_problem(robot, p, None, w) for p, w in zip(path, wrenches)]
    out = {'robot': robot_name, 'shape': f'6 x {jacs[0].matrix.shape[1]}',
           'equality_rows': int(jacs[0].equality_matrix.shape[0])}
    for label in ('fast', 'full'):
        alloc = TensionAllocator()
        times, werr, eqerr, viol, optimal = [], [], [], 0, 0
        gc.disable()
        for j, w, prob in zip(jacs, wrenches, probs):
            t0 = time.perf_counter()
            if label == 'fast':
                x, status = alloc.solve_fast(j.matrix, w, j.lower, j.upper, robot.n_cables, j.equality_matrix,
                                             prob.equality_rhs)
            else:
                res = alloc.solve(prob)
                x, status = np.asarray(res.x), res.status
            times.append(time.perf_counter() - t0)
            optimal += status == 'optimal'
            werr.append(float(np.max(np.abs(j.matrix @ x - w))))
            eqerr.append(float(np.max(np.abs(j.equality_matrix @ x - prob.equality_rhs)))
                         if j.equality_matrix.size else 0.0)
            viol += int(np.sum((x < j.lower) | (x > j.upper)))
        gc.enable()
        out[label] = {**percentiles(times[1:]), 'optimal': int(optimal), 'solves': len(times),
                      'wrench_residual_max': max(werr), 'equality_residual_max': max(eqerr), 'bound_violations': viol}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='short run')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args()
    count, singles, ref_count, iters = (200, 50, 5, 100) if args.quick else (5000, 500, 40, 2000)
    data = {'numbers': section_numbers(), 'margin': section_margin(count, singles, ref_count),
            'allocation': [section_allocation('ipanema_8', iters), section_allocation('spatial_8prpr', iters)]}
    if args.json:
        print(json.dumps(data))
        return 0
    num = data['numbers']
    print(f"{num['robot']}: tensions {num['tension_range_N']} N, platform {num['platform_mass_kg']} kg")
    for name, p in num['poses'].items():
        print(f"  {name:<7} pose {p['pose']}: lengths {p['lengths_m']} m")
        print(f"          margin (zero wrench) {p['capacity_margin_zero_wrench']:.4f}, feasible "
              f"{p['feasible_zero_wrench']}; margin (hold gravity) {p['capacity_margin_gravity']:.4f}, feasible "
              f"{p['feasible_gravity']}")
    m = data['margin']
    print(f"6D capacity margin, {m['generators']} generators: single p50 {m['single']['p50_us']:.1f} us, p99 "
          f"{m['single']['p99_us']:.1f} us, max {m['single']['max_us']:.1f} us; "
          f"batched {m['batched_rate_poses_per_s']:.0f} "
          f"poses/s ({m['poses']} poses)")
    print(f"  reference {m['reference']}: p50 {m['reference_single']['p50_us']:.1f} us -> speed-up single "
          f"{m['speedup_single_p50']:.1f}x, batched {m['speedup_batched_per_pose']:.1f}x; max |error| "
          f"{m['max_abs_error_vs_reference']:.2e}")
    for a in data['allocation']:
        for label in ('fast', 'full'):
            r = a[label]
            print(f"allocation {a['robot']} {a['shape']} {label:<4}: p50 {r['p50_us']:.1f} us, "
                  f"p99 {r['p99_us']:.1f} us, max {r['max_us']:.1f} us; {r['optimal']}/{r['solves']} optimal, "
                  f"residual {r['wrench_residual_max']:.1e}, "
                  f"equality {r['equality_residual_max']:.1e}, {r['bound_violations']} bound violations")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
