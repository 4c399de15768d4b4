#!/usr/bin/env python3
"""Benchmark of the workspace sweeps and the reconfiguration planner.

Measured in one run, each against a baseline of the same run:

* ``sweep with geometry`` (the headline, ``rows``) rate (poses/s, every grid pose, geometry included) of
  :func:`sweep_workspace` with home sliders on a 61 x 61 x 5 grid against ``numpy_reference`` (plain
  vectorised numpy of the same computation: frame test, cable geometry, length limits, wrench matrices,
  hyperplane shifting over every generator pair; the slider-equilibrium bounds from the core) and
  ``previous_path`` (the sweep's former inner loop, which computed the geometry three times per pose),
  with the largest margin difference to the reference;
* ``sweep fixed``   rate (poses/s) of :func:`sweep_workspace` with fixed (home) sliders on a 41 x 41 x 5
  grid, against a per-pose loop of ``aws.robot_capacity_margin`` (one call per pose) on a subset;
* ``sweep optimal`` rate of the sweep with sliders planned per pose (vectorised planner, default sweep
  budget) on a 15 x 15 x 3 grid, against a per-pose loop of ``plan_sliders`` with the same budget;
* ``planner``       time per pose of ``plan_sliders`` (p50 / p99 / max, ms) at the default and the fast
  budget, and the capacity margin it reaches, against SciPy's Nelder-Mead on the same scalar margin
  (one evaluation per call, started at home, clipped to the rails, 400 evaluations).

Robots: ``paper_4rpr`` (reference, sliders relocated between tasks), ``paper_4prpr`` and ``lab_4prpr``
(statics), and for the sweep rows an 8-cable robot. Goals: sweep with geometry >= 2x the numpy
reference, planner p99 <= 50 ms per pose on ``lab_4prpr`` at the default budget (the
``pose_controller`` budget) and batched fixed-slider sweeps >= 20x the per-pose loop. Bounded
(well under a minute); ``--json`` prints one JSON object, ``--check`` exits 1 when a goal is missed.
BLAS is pinned to one thread.
"""
from __future__ import annotations

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests'))
import problems as P  # noqa: E402

from rcdpr_ros.core.aws import robot_capacity_margin  # noqa: E402
from rcdpr_ros.core.reconfiguration import (DEFAULT_BUDGET, FAST_BUDGET, cable_lengths_ok,  # noqa: E402
                                            configuration_margin, plan_sliders)
from rcdpr_ros.core.robot import load_robot  # noqa: E402
from rcdpr_ros.core.workspace import (SWEEP_PLAN_BUDGET, platform_inside_frame, sweep_workspace,  # noqa: E402
                                      workspace_grid)
from rcdpr_ros.core.wrench import effective_tension_bounds  # noqa: E402

PLANNER_P99_GOAL_MS = 50.0
SWEEP_SPEEDUP_GOAL = 20.0
SWEEP_REFERENCE_GOAL = 2.0
ROBOTS = ('paper_4rpr', 'paper_4prpr', 'lab_4prpr')


class _Projection:
    """The one field of a cable geometry that ``effective_tension_bounds`` reads."""

    def __init__(self, rail_projection: np.ndarray) -> None:
        self.rail_projection = rail_projection


def numpy_reference_sweep(robot, poses, sliders):
    """Plain vectorised numpy: inside-frame test, cable geometry, length limits, wrench matrices and
    hyperplane shifting over every generator pair (zero required wrench)."""
    P = poses.shape[0]
    x, y, phi = poses[:, 0], poses[:, 1], poses[:, 2]
    c, s = np.cos(phi), np.sin(phi)
    hw, hh = 0.5 * robot.platform.width, 0.5 * robot.platform.height
    fw, fh = 0.5 * robot.frame_size[0], 0.5 * robot.frame_size[1]
    inside = (np.abs(x) + np.abs(c) * hw + np.abs(s) * hh <= fw + 1e-12) & \
             (np.abs(y) + np.abs(s) * hw + np.abs(c) * hh <= fh + 1e-12)
    coord = np.zeros((P, robot.n_cables))
    coord[:, list(robot.slider_chains)] = sliders
    a = robot.rail_origins[None] + coord[:, None, :] * robot.rail_directions[None]      # (P, 2, n)
    b = robot.attachments
    arm = np.stack([c[:, None] * b[0] - s[:, None] * b[1], s[:, None] * b[0] + c[:, None] * b[1]], 1)
    v = a - poses[:, :2, None] - arm
    length = np.sqrt((v ** 2).sum(1))
    ok = inside & np.all((length >= np.maximum(robot.length_min, 1e-6)) & (length <= robot.length_max), 1)
    u = v / length[:, None, :]
    mz = arm[:, 0] * u[:, 1] - arm[:, 1] * u[:, 0]
    fx = c[:, None] * u[:, 0] + s[:, None] * u[:, 1]
    fy = -s[:, None] * u[:, 0] + c[:, None] * u[:, 1]
    W = np.stack([fx, fy, mz], 1)                      # (P, 3, n) generators
    lo, hi = effective_tension_bounds(robot, _Projection((u * robot.rail_directions[None]).sum(1)))
    marg = C.numpy_hyperplane_margin(W[ok], lo[ok], hi[ok])
    out = np.full(P, -np.inf)
    out[ok] = marg
    return out, ok


def previous_sweep(robot, poses: np.ndarray, sliders: np.ndarray) -> np.ndarray:
    """The sweep's previous inner loop: the cable geometry computed three times per pose (length check,
    margin, length check again to label the excluded poses)."""
    inside = platform_inside_frame(robot, poses)
    idx = np.flatnonzero(inside)
    ok = cable_lengths_ok(robot, poses[idx], sliders[idx])
    out = np.full(poses.shape[0], -np.inf)
    sel = idx[ok]
    out[sel] = robot_capacity_margin(robot, poses[sel], sliders[sel])
    cable_lengths_ok(robot, poses[idx], sliders[idx])
    return out


def bench_sweep_geometry(name: str, robot, repeats: int, n: int) -> list:
    """Rows of the fixed-slider sweep with geometry included: sweep_workspace, the plain numpy
    reference and the previous inner loop, on the same n x n x 5 grid (poses/s over every grid pose)."""
    grid = workspace_grid(robot, n, n, np.linspace(-0.3, 0.3, 5))
    poses = grid.poses().reshape(-1, 3)
    sl = np.broadcast_to(robot.home_sliders(), (poses.shape[0], robot.n_sliders))
    wmap = sweep_workspace(robot, grid)
    ref, _ = numpy_reference_sweep(robot, poses, sl)
    mine = wmap.margin.reshape(-1)
    finite = np.isfinite(mine) & np.isfinite(ref)
    diff = float(np.abs(mine[finite] - ref[finite]).max()) if finite.any() else 0.0
    mismatch = int((np.isfinite(mine) != np.isfinite(ref)).sum())
    times = {'sweep_workspace': [], 'numpy_reference': [], 'previous_path': []}
    for _ in range(repeats):    # interleaved, so a load change hits all three alike
        for method, fn in (('sweep_workspace', lambda: sweep_workspace(robot, grid)),
                           ('numpy_reference', lambda: numpy_reference_sweep(robot, poses, sl)),
                           ('previous_path', lambda: previous_sweep(robot, poses, sl))):
            t0 = time.perf_counter()
            fn()
            times[method].append(time.perf_counter() - t0)
    total = poses.shape[0]
    rows = [C.rate_row(name, 'sweep_workspace', 'project', total, times['sweep_workspace'],
                       grid_poses=total, evaluated=int(wmap.evaluated.sum()),
                       max_abs_diff_vs_numpy_reference=diff, finite_mismatch_vs_numpy_reference=mismatch),
            C.rate_row(name, 'numpy_reference', 'baseline', total, times['numpy_reference'], grid_poses=total),
            C.rate_row(name, 'previous_path', 'baseline', total, times['previous_path'], grid_poses=total)]
    C.add_ratios(rows, 'sweep_workspace', ['numpy_reference', 'previous_path'])
    return rows


def bench_fixed(robot, repeats: int, loop_poses: int) -> dict:
    grid = workspace_grid(robot, 41, 41, np.linspace(-0.3, 0.3, 5))
    sweep_workspace(robot, grid)  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        wmap = sweep_workspace(robot, grid)
        times.append(time.perf_counter() - t0)
    best = min(times)
    n_total = wmap.status.size
    n_eval = int(wmap.evaluated.sum())
    poses = grid.poses()[wmap.evaluated][:loop_poses]
    home = robot.home_sliders()
    t0 = time.perf_counter()
    for p in poses:
        robot_capacity_margin(robot, p, home)
    loop = time.perf_counter() - t0
    loop_rate = len(poses) / loop
    return {'grid_poses': n_total, 'evaluated': n_eval, 'sweep_s': best,
            'rate_grid_poses_per_s': n_total / best, 'rate_evaluated_per_s': n_eval / best,
            'loop_rate_per_s': loop_rate, 'speedup': (n_eval / best) / loop_rate}


def bench_optimal(robot, loop_poses: int) -> dict:
    grid = workspace_grid(robot, 15, 15, (-0.3, 0.0, 0.3))
    t0 = time.perf_counter()
    wmap = sweep_workspace(robot, grid, sliders='optimal')
    sweep = time.perf_counter() - t0
    n_eval = int(wmap.evaluated.sum())
    poses = grid.poses()[wmap.evaluated][:loop_poses]
    t0 = time.perf_counter()
    for p in poses:
        plan_sliders(robot, p, budget=SWEEP_PLAN_BUDGET)
    loop = time.perf_counter() - t0
    rate = n_eval / sweep
    return {'grid_poses': int(wmap.status.size), 'evaluated': n_eval, 'sweep_s': sweep, 'rate_evaluated_per_s': rate,
            'loop_rate_per_s': len(poses) / loop, 'speedup': rate / (len(poses) / loop),
            'budget': SWEEP_PLAN_BUDGET, 'evaluations_per_pose': wmap.evaluations / max(n_eval, 1)}


def nelder_mead(robot, pose: np.ndarray, maxfev: int) -> tuple:
    from scipy.optimize import minimize
    lo, hi = robot.slider_travel_min, robot.slider_travel_max

    def f(s):
        m = float(configuration_margin(robot, pose, np.clip(s, lo, hi)))
        return -m if np.isfinite(m) else 1e6
    res = minimize(f, robot.home_sliders(), method='Nelder-Mead',
                   options={'maxfev': maxfev, 'xatol': 1e-4, 'fatol': 1e-9, 'initial_simplex': None})
    return float(-res.fun), int(res.nfev)


def bench_planner(robot, n_poses: int, nm_poses: int, nm_fev: int) -> dict:
    poses = P.random_planar_poses(robot, n_poses, seed=11)
    plan_sliders(robot, poses[0])  # warm-up (candidate grid cache)
    plan_sliders(robot, poses[0], budget=FAST_BUDGET)
    out = {}
    for label, budget in (('default', DEFAULT_BUDGET), ('fast', FAST_BUDGET)):
        times, margins, before, evals = [], [], [], []
        for p in poses:
            t0 = time.perf_counter()
            plan = plan_sliders(robot, p, budget=budget)
            times.append(time.perf_counter() - t0)
            margins.append(plan.margin)
            before.append(plan.margin_before)
            evals.append(plan.evaluations)
        out[label] = {'budget': budget, **C.percentiles(times, unit='ms'), 'mean_margin': float(np.mean(margins)),
                      'mean_margin_home': float(np.mean(before)), 'mean_evaluations': float(np.mean(evals)),
                      'margins': margins}
    times, margins = [], []
    for p in poses[:nm_poses]:
        t0 = time.perf_counter()
        m, _ = nelder_mead(robot, p, nm_fev)
        times.append(time.perf_counter() - t0)
        margins.append(m)
    ours = np.asarray(out['default']['margins'][:nm_poses])
    out['nelder_mead'] = {'evaluations': nm_fev, **C.percentiles(times, unit='ms'),
                          'mean_margin': float(np.mean(margins)), 'poses': nm_poses,
                          'planner_mean_margin_same_poses': float(ours.mean()),
                          'planner_better_or_equal': int(np.sum(ours >= np.asarray(margins) - 1e-12))}
    for label in ('default', 'fast'):
        del out[label]['margins']
    return out


def run(quick: bool) -> dict:
    repeats, loop_poses = (2, 150) if quick else (3, 400)
    out = {**C.header('bench_workspace'), 'python': platform.python_version(), 'numpy': np.__version__,
           'robots': {}}
    for name, robot in [(n, load_robot(n)) for n in ROBOTS] + [('bench_8cable', P.eight_cable_robot())]:
        out['rows'].extend(bench_sweep_geometry(name, robot, 2 if quick else 5, 21 if quick else 61))
    for name in ROBOTS:
        robot = load_robot(name)
        out['robots'][name] = {
            'sweep_fixed': bench_fixed(robot, repeats, loop_poses),
            'sweep_optimal': bench_optimal(robot, 10 if quick else 20),
            'planner': bench_planner(robot, 15 if quick else 40, 4 if quick else 8, 400),
        }
    lab = out['robots']['lab_4prpr']
    ratio = min(r['ratio']['numpy_reference'] for r in out['rows'] if r['method'] == 'sweep_workspace')
    out['goals'] = {
        'sweep_with_geometry_vs_numpy_reference_min': {'value': ratio, 'goal': SWEEP_REFERENCE_GOAL,
                                                       'met': ratio >= SWEEP_REFERENCE_GOAL},
        'planner_p99_ms_lab_default': {'value': lab['planner']['default']['p99'], 'goal': PLANNER_P99_GOAL_MS,
                                       'met': lab['planner']['default']['p99'] <= PLANNER_P99_GOAL_MS},
        'sweep_fixed_speedup_min': {'value': min(r['sweep_fixed']['speedup'] for r in out['robots'].values()),
                                    'goal': SWEEP_SPEEDUP_GOAL,
                                    'met': min(r['sweep_fixed']['speedup'] for r in out['robots'].values())
                                    >= SWEEP_SPEEDUP_GOAL},
    }
    return out


def print_table(out: dict) -> None:
    print(f'python {out["python"]}, numpy {out["numpy"]}, load average {out["load"]["loadavg_1m"]:.2f} '
          f'on {out["load"]["cpus"]} cores')
    print('\nfixed-slider sweeps with geometry included (poses/s over every grid pose; baselines of the same run)')
    C.print_rows(out['rows'])
    print('\nworkspace sweeps (poses/s over evaluated poses; baseline: per-pose loop in the same run)')
    print(f'{"robot":<12} {"mode":<8} {"poses":>7} {"sweep s":>8} {"rate":>10} {"loop rate":>10} {"speed-up":>9}')
    for name, r in out['robots'].items():
        for mode in ('sweep_fixed', 'sweep_optimal'):
            s = r[mode]
            print(f'{name:<12} {mode[6:]:<8} {s["evaluated"]:>7} {s["sweep_s"]:>8.3f} '
                  f'{s["rate_evaluated_per_s"]:>10.0f} {s["loop_rate_per_s"]:>10.0f} {s["speedup"]:>8.1f}x')
    print('\nplanner per pose (ms) and mean capacity margin reached (home margin in brackets)')
    print(f'{"robot":<12} {"method":<12} {"evals":>6} {"p50":>7} {"p99":>7} {"max":>7} {"mean margin":>22}')
    for name, r in out['robots'].items():
        p = r['planner']
        for label in ('default', 'fast'):
            q = p[label]
            print(f'{name:<12} {label:<12} {q["mean_evaluations"]:>6.0f} {q["p50"]:>7.1f} {q["p99"]:>7.1f} '
                  f'{q["max"]:>7.1f} {q["mean_margin"]:>11.4g} ({q["mean_margin_home"]:.4g})')
        q = p['nelder_mead']
        print(f'{name:<12} {"nelder-mead":<12} {q["evaluations"]:>6} {q["p50"]:>7.1f} {q["p99"]:>7.1f} '
              f'{q["max"]:>7.1f} {q["mean_margin"]:>11.4g} (planner {q["planner_mean_margin_same_poses"]:.4g} on '
              f'the same {q["poses"]} poses, >= NM on {q["planner_better_or_equal"]})')
    print('\ngoals')
    for key, g in out['goals'].items():
        print(f'  {key}: {g["value"]:.3g} (goal {g["goal"]:g}) {"met" if g["met"] else "MISSED"}')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--quick', action='store_true', help='fewer poses and repeats')
    parser.add_argument('--check', action='store_true', help='exit 1 when a goal is missed')
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    out = run(args.quick)
    out['elapsed_s'] = time.perf_counter() - t0
    if args.json:
        print(json.dumps(out))
    else:
        print_table(out)
        print(f'\nelapsed {out["elapsed_s"]:.1f} s')
    return 1 if args.check and not all(g['met'] for g in out['goals'].values()) else 0


if __name__ == '__main__':
    sys.exit(main())
