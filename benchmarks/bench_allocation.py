#!/usr/bin/env python3
"""Benchmark of the tension distribution: the default DAQP path versus qpsolvers + OSQP.

For 4, 5, 8 and 12 actuators (bundled robots along a smooth path, a random 8-cable/4-slider problem and a
6 x 12 spatial-sized random problem) it times, per solve and in the same run:

* ``fast``   ``TensionAllocator.solve_fast`` (the control-loop hot path, persistent DAQP model),
* ``full``   ``TensionAllocator.solve`` (same solver, plus the full ``AllocationResult``),
* ``osqp``   ``qpsolvers.solve_qp(..., solver="osqp")`` with its default settings (the baseline),
* ``osqp_tight`` the same with ``eps_abs = eps_rel = 1e-10`` and polishing (accuracy-matched baseline),
* for the solver choice: ``daqp_floor`` (the persistent DAQP model's ``update`` + ``solve`` alone on
  pre-stacked data: the binding's own cost), one-shot raw ``daqp.solve`` and ``quadprog.solve_qp`` on
  pre-built arrays (unit weights, mid-range reference), and the ``quadprog`` and ``osqp_persistent``
  solvers behind the same wrapper,

and reports p50 / p99 / max (us), the speed-up of ``fast`` over the baseline, the largest equality
residual ``|A x - b|_inf`` and the number of bound violations (no tolerance). Goals: p99 <= 25 us,
>= 15x faster than the baseline, residual <= 1e-9, zero violations.

Two fallback cases (no goals; ``fallback_cases`` in the JSON) time the paths a control loop takes
when the wrench cannot be met exactly: an infeasible wrench on paper_4prpr (the two-stage least
violation every solve) and a rate-limited lab_4prpr loop (``max_step`` and ``rate_weight`` on, a
wrench path with steps the limit cannot follow at once). They report the status counts, the largest
slider-equilibrium residual ``|E x - e|_inf`` (kept exact on every path), the median wrench error,
bound violations against the actuator limits and the largest step ``|x - x_prev|_inf``. Fixed
iteration counts keep the run well under a minute. BLAS is pinned to one thread; the garbage collector is off inside
timed loops (as a real-time loop would run). ``--json`` prints one JSON object; ``--check`` exits 1 when a
goal is missed.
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
import warnings  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'tests'))
import problems as P  # noqa: E402

from rcdpr_ros.core.allocation import (STATUS_INFEASIBLE, STATUS_OPTIMAL, AllocationSettings,  # noqa: E402
                                       TensionAllocator, allocation_problem)
from rcdpr_ros.core.robot import load_robot  # noqa: E402
from rcdpr_ros.core.wrench import wrench_jacobian  # noqa: E402

P99_GOAL_US = 25.0
SPEEDUP_GOAL = 15.0
RESIDUAL_GOAL = 1e-9


def robot_case(name: str, formulation: str, steps: int) -> list:
    """Feasible problems along a smooth path of a bundled robot (sliders moving around home)."""
    robot = load_robot(name)
    half = 0.1 * min(robot.frame_size)
    problems = []
    k = 0
    while len(problems) < steps:
        t = 0.01 * k
        k += 1
        pose = np.array([half * np.sin(1.3 * t), half * np.sin(0.7 * t + 0.4), 0.1 * np.sin(0.9 * t)])
        sliders = P.sliders_near_home(robot, 0.1 + 0.05 * np.sin(t))
        jac = wrench_jacobian(robot, pose, sliders, formulation=formulation)
        u = 0.5 + 0.35 * np.sin(2.1 * t + np.arange(jac.lower.size))
        x_f = P.feasible_actuation(robot, jac, lambda count: u[:count])
        if x_f is None:
            continue
        problems.append(allocation_problem(robot, pose, sliders, jac.matrix @ x_f, formulation=formulation))
    return problems


def random_case(m: int, n: int, d: int, r: int, steps: int, seed: int) -> list:
    """Random feasible problems along a smooth path (constraint matrix and wrench drift slowly)."""
    return P.smooth_problems(np.random.default_rng(seed), m, n, d, r, steps)


def cases(steps: int) -> list:
    return [
        ('paper_4rpr statics', 4, robot_case('paper_4rpr', 'statics', steps)),
        ('paper_3rpr_1prpr statics', 5, robot_case('paper_3rpr_1prpr', 'statics', steps)),
        ('paper_4prpr statics', 8, robot_case('paper_4prpr', 'statics', steps)),
        ('paper_4prpr paper', 8, robot_case('paper_4prpr', 'paper', steps)),
        ('lab_4prpr statics', 8, robot_case('lab_4prpr', 'statics', steps)),
        ('random 8 cables + 4 sliders', 12, random_case(12, 8, 3, 4, steps, 6)),
        ('random spatial 6 x 12', 12, random_case(12, 12, 6, 0, steps, 7)),
    ]


#: Rate limit of the rate-limited fallback case (N per solve) and its rate weight.
RATE_CASE_SETTINGS = AllocationSettings(max_step=2.0, rate_weight=0.1)


def infeasible_case(steps: int) -> list:
    """paper_4prpr statics along the feasible path, plus a 2 N force turning in the plane: every request
    is beyond what the 1 N cables and 0.1 N sliders can produce (least-violation path each solve)."""
    problems = []
    for k, p in enumerate(robot_case('paper_4prpr', 'statics', steps)):
        t = 0.01 * k
        problems.append(p.replace(wrench=p.wrench + 2.0 * np.array([np.cos(t), np.sin(t), 0.0])))
    return problems


def rate_limited_case(steps: int) -> list:
    """lab_4prpr statics along a smooth path with a wrench that steps by 40 N every 100 solves: with
    ``RATE_CASE_SETTINGS`` the tensions follow a step over several solves (rate-limited, least
    violation), then the loop is exact again."""
    robot = load_robot('lab_4prpr')
    problems = []
    for k in range(steps):
        t = 0.01 * k
        pose = np.array([0.1 * np.sin(1.3 * t), 0.05 * np.sin(0.7 * t + 0.4), 0.05 * np.sin(0.9 * t)])
        step = 40.0 if (k // 100) % 2 else 0.0
        wrench = np.array([3.0 * np.cos(2.0 * t) + step, 2.0 + 0.25 * step, 0.1 * np.sin(t)])
        problems.append(allocation_problem(robot, pose, None, wrench))
    return problems


def fallback_cases(steps: int) -> list:
    return [('paper_4prpr statics, infeasible wrench', 8, infeasible_case(steps), None),
            ('lab_4prpr statics, rate-limited', 8, rate_limited_case(steps), RATE_CASE_SETTINGS)]


def accuracy(problems: list, xs: list) -> dict:
    worst, violations, viol_max = 0.0, 0, 0.0
    for p, x in zip(problems, xs):
        x = np.asarray(x, dtype=float)
        worst = max(worst, float(np.max(np.abs(p.constraint_matrix() @ x - p.constraint_rhs()))))
        below, above = p.lower - x, x - p.upper
        violations += int(np.sum(below > 0.0) + np.sum(above > 0.0))
        viol_max = max(viol_max, float(np.max(below)), float(np.max(above)), 0.0)
    return {'equality_residual_max': worst, 'bound_violations': violations, 'bound_violation_max': viol_max}


def figures(times: list, problems: list, xs: list, optimal: int, **extra) -> dict:
    """One path's entry of a case: p50_us / p99_us / max_us, the accuracy of its answers (``accuracy``),
    the optimal and solve counts, and ``extra``."""
    return {**C.percentiles(times, suffixed=True), **accuracy(problems, xs), 'optimal': optimal,
            'solves': len(problems), **extra}


def fallback_accuracy(problems: list, xs: list, statuses: list, settings: AllocationSettings | None) -> dict:
    """Status counts, slider-row residual, wrench error, bound violations and the largest step."""
    eq, werr, violations, step = 0.0, [], 0, 0.0
    prev = None
    for p, x in zip(problems, xs):
        x = np.asarray(x, dtype=float)
        if p.equality_matrix.shape[0]:
            eq = max(eq, float(np.max(np.abs(p.equality_matrix @ x - p.equality_rhs))))
        werr.append(float(np.linalg.norm(p.matrix @ x - p.wrench)))
        violations += int(np.sum(x < p.lower) + np.sum(x > p.upper))
        if prev is not None:
            step = max(step, float(np.max(np.abs(x - prev))))
        prev = x
    out = {'optimal': statuses.count(STATUS_OPTIMAL), 'least_violation': statuses.count(STATUS_INFEASIBLE),
           'slider_residual_max': eq, 'wrench_error_p50': float(np.median(werr)),
           'wrench_error_max': float(np.max(werr)), 'bound_violations': violations, 'step_max': step}
    if settings is not None and settings.max_step is not None:
        out['max_step'] = settings.max_step
    return out


def _timed_passes(solve, inputs: list, passes: int, statuses: list | None = None) -> tuple:
    """Time ``solve(item)`` per item over ``passes`` passes of the whole sequence (state reset between
    passes by the caller's ``solve`` factory). Returns all times, per-pass p99, last pass answers; the
    last pass's statuses are appended to ``statuses`` when given."""
    clock = time.perf_counter
    times, pass_p99 = [], []
    xs, optimal = [], 0
    for _ in range(passes):
        step = solve()
        block, xs, optimal = [], [], 0
        if statuses is not None:
            statuses.clear()
        gc.collect()
        gc.disable()
        try:
            for item in inputs:
                t0 = clock()
                x, status = step(item)
                block.append(clock() - t0)
                xs.append(x)
                optimal += status == STATUS_OPTIMAL
                if statuses is not None:
                    statuses.append(status)
        finally:
            gc.enable()
        times += block
        pass_p99.append(C.percentiles(block)['p99'])
    return times, pass_p99, xs, optimal


def time_fast(problems: list, passes: int, settings: AllocationSettings | None = None,
              statuses: list | None = None) -> tuple:
    args = [(p.matrix, p.wrench, p.lower, p.upper, p.n_cables,
             p.equality_matrix if p.equality_matrix.shape[0] else None,
             p.equality_rhs if p.equality_matrix.shape[0] else None) for p in problems]

    def factory():
        allocator = TensionAllocator(settings=settings)
        for a in args[:200]:                   # warm-up: imports, workspace, branch caches
            allocator.solve_fast(*a)
        allocator.reset()
        return lambda a: allocator.solve_fast(*a)

    return _timed_passes(factory, args, passes, statuses)


def _solve_factory(problems: list, solver: str, settings: AllocationSettings | None, warmup: int):
    """A fresh ``TensionAllocator(solver, settings)``, warmed up on the first ``warmup`` problems and
    reset, behind ``step(problem) -> (x, status)`` (``solve``: the full result)."""
    def factory():
        allocator = TensionAllocator(solver, settings)
        for p in problems[:warmup]:
            allocator.solve(p)
        allocator.reset()

        def step(p):
            res = allocator.solve(p)
            return res.x, res.status
        return step
    return factory


def time_full(problems: list, passes: int, settings: AllocationSettings | None = None,
              statuses: list | None = None) -> tuple:
    return _timed_passes(_solve_factory(problems, 'daqp', settings, 200), problems, passes, statuses)


def time_allocator(problems: list, solver: str) -> tuple:
    """Another solver behind the same wrapper (one pass, cold start)."""
    return _timed_passes(_solve_factory(problems, solver, None, 20), problems, 1)


def time_daqp_floor(problems: list, passes: int) -> tuple:
    """The persistent DAQP model alone on pre-stacked data (``update`` + ``solve``): what the Python
    binding costs without any wrapper work (no copies, clip or checks)."""
    import daqp
    data = []
    for p in problems:
        A = np.ascontiguousarray(p.constraint_matrix())
        b = p.constraint_rhs()
        data.append((A, np.concatenate([p.upper, b]), np.concatenate([p.lower, b])))
    p0 = problems[0]
    m, rows = p0.n_actuators, data[0][0].shape[0]
    n = p0.n_cables
    w = np.ones(m)
    f = np.zeros(m)
    f[:n] = -(p0.lower[:n] + p0.upper[:n])
    sense = np.concatenate([np.zeros(m, dtype=np.int32), np.full(rows, 5, dtype=np.int32)])

    def factory():
        model = daqp.Model()
        settings = model.settings
        settings['primal_tol'] = 1e-12
        model.settings = settings
        A, bu, bl = data[0]
        model.setup(np.diag(2.0 * w), f, A, bu, bl, sense)

        def step(item):
            model.update(A=item[0], bupper=item[1], blower=item[2])
            x, _, flag, _ = model.solve()
            return x, STATUS_OPTIMAL if flag == 1 else 'failed'
        return step

    return _timed_passes(factory, data, passes)


def _raw_objective(p):
    n, m = p.n_cables, p.n_actuators
    f = np.zeros(m)
    f[:n] = -(p.lower[:n] + p.upper[:n])     # unit weights, T_ref at mid-range (the default)
    return np.diag(2.0 * np.ones(m)), f


def time_raw_one_shot(problems: list, solver: str) -> tuple:
    """One-shot raw solver calls on pre-built arrays (no wrapper, no persistence, no clip)."""
    import daqp
    import quadprog
    data = []
    for p in problems:
        H, f = _raw_objective(p)
        A, b = np.ascontiguousarray(p.constraint_matrix()), p.constraint_rhs()
        m, rows = p.n_actuators, A.shape[0]
        if solver == 'daqp':
            sense = np.concatenate([np.zeros(m, dtype=np.int32), np.full(rows, 5, dtype=np.int32)])
            data.append((H, f, A, np.concatenate([p.upper, b]), np.concatenate([p.lower, b]), sense))
        else:
            C = np.hstack([A.T, np.eye(m), -np.eye(m)])
            data.append((H, -f, C, np.concatenate([b, p.lower, -p.upper]), rows))

    def factory():
        if solver == 'daqp':
            def step(item):
                x, _, flag, _ = daqp.solve(*item, primal_tol=1e-12)
                return x, STATUS_OPTIMAL if flag == 1 else 'failed'
        else:
            def step(item):
                return quadprog.solve_qp(*item)[0], STATUS_OPTIMAL
        return step

    return _timed_passes(factory, data, 1)


def time_qpsolvers_osqp(problems: list, weights_from: TensionAllocator, **osqp_settings) -> tuple:
    """The textbook call: build P, q, A, b, lb, ub and call qpsolvers.solve_qp every cycle."""
    import qpsolvers
    settings = weights_from.settings
    times, xs, optimal = [], [], 0
    clock = time.perf_counter
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        for p in problems[:20]:
            qpsolvers.solve_qp(np.eye(p.n_actuators), np.zeros(p.n_actuators), A=p.constraint_matrix(),
                               b=p.constraint_rhs(), lb=p.lower, ub=p.upper, solver='osqp', **osqp_settings)
        gc.collect()
        gc.disable()
        try:
            for p in problems:
                t0 = clock()
                n, m = p.n_cables, p.n_actuators
                w, ref, _ = settings.vectors(n, m - n)
                target = np.zeros(m)
                target[:n] = 0.5 * (p.lower[:n] + p.upper[:n]) if ref is None else ref
                x = qpsolvers.solve_qp(np.diag(2.0 * w), -2.0 * w * target, A=p.constraint_matrix(),
                                       b=p.constraint_rhs(), lb=p.lower, ub=p.upper, solver='osqp',
                                       **osqp_settings)
                times.append(clock() - t0)
                ok = x is not None and np.all(np.isfinite(x))
                xs.append(x if ok else np.full(m, np.nan))
                optimal += bool(ok)
        finally:
            gc.enable()
    return times, xs, optimal


def run(iterations: int, baseline_iterations: int, passes: int) -> dict:
    started = time.perf_counter()
    out = {'benchmark': 'bench_allocation', 'schema': 1,
           'load': {'loadavg_1m': os.getloadavg()[0], 'cpus': os.cpu_count()} if hasattr(os, 'getloadavg') else None,
           'python': platform.python_version(), 'numpy': np.__version__, 'machine': platform.machine(),
           'load_average': list(os.getloadavg()) if hasattr(os, 'getloadavg') else None,
           'iterations': iterations, 'passes': passes, 'baseline_iterations': baseline_iterations,
           'goals': {'p99_us': P99_GOAL_US, 'speedup': SPEEDUP_GOAL, 'equality_residual': RESIDUAL_GOAL},
           'cases': []}
    reference = TensionAllocator()
    for name, m, problems in cases(iterations):
        row = {'case': name, 'n_actuators': m, 'rows': int(problems[0].constraint_matrix().shape[0])}
        for label, timer in (('fast', time_fast), ('full', time_full)):
            times, pass_p99, xs, optimal = timer(problems, passes)
            row[label] = figures(times, problems, xs, optimal, p99_us_quietest_pass=min(pass_p99), passes=passes)
        times, pass_p99, xs, optimal = time_daqp_floor(problems, passes)
        row['daqp_floor'] = figures(times, problems, xs, optimal, p99_us_quietest_pass=min(pass_p99))
        for label, solver in (('daqp_solve_raw', 'daqp'), ('quadprog_raw', 'quadprog')):
            times, _, xs, optimal = time_raw_one_shot(problems, solver)
            row[label] = figures(times, problems, xs, optimal)
        base = problems[:baseline_iterations]
        for label, solver in (('quadprog', 'quadprog'), ('osqp_persistent', 'osqp')):
            times, _, xs, optimal = time_allocator(base, solver)
            row[label] = figures(times, base, xs, optimal)
        times, xs, optimal = time_qpsolvers_osqp(base, reference)
        row['osqp'] = figures(times, base, xs, optimal)
        times, xs, optimal = time_qpsolvers_osqp(base, reference, eps_abs=1e-10, eps_rel=1e-10, polish=True)
        row['osqp_tight'] = figures(times, base, xs, optimal)
        row['speedup_p50'] = row['osqp']['p50_us'] / row['fast']['p50_us']
        row['speedup_p99'] = row['osqp']['p99_us'] / row['fast']['p99_us']
        # against the limit: a direct daqp.solve of the same QP (> 1 would mean faster than the bare call)
        row['ratio_to_daqp_solve_p50'] = row['daqp_solve_raw']['p50_us'] / row['fast']['p50_us']
        row['ratio_to_daqp_floor_p50'] = row['daqp_floor']['p50_us'] / row['fast']['p50_us']
        f = row['fast']
        row['goals_met'] = {'p99': f['p99_us'] <= P99_GOAL_US,
                            'p99_quietest_pass': f['p99_us_quietest_pass'] <= P99_GOAL_US,
                            'speedup': row['speedup_p50'] >= SPEEDUP_GOAL,
                            'residual': f['equality_residual_max'] <= RESIDUAL_GOAL,
                            'bounds': f['bound_violations'] == 0}
        out['cases'].append(row)
    out['fallback_cases'] = []
    for name, m, problems, settings in fallback_cases(iterations):
        row = {'case': name, 'n_actuators': m, 'rows': int(problems[0].constraint_matrix().shape[0])}
        for label, timer in (('fast', time_fast), ('full', time_full)):
            statuses = []
            times, pass_p99, xs, _ = timer(problems, passes, settings, statuses)
            row[label] = {**C.percentiles(times, suffixed=True), 'p99_us_quietest_pass': min(pass_p99),
                          **fallback_accuracy(problems, xs, statuses, settings), 'solves': len(problems),
                          'passes': passes}
        out['fallback_cases'].append(row)
    out['runtime_s'] = time.perf_counter() - started
    return out


def print_table(out: dict) -> None:
    print(f"tension distribution benchmark: python {out['python']}, numpy {out['numpy']}, "
          f"{out['iterations']} solves per case x {out['passes']} passes ({out['baseline_iterations']} for OSQP), "
          f"load average {out['load_average']}")
    head = (f"{'case':<28} {'m':>2} {'path':<15} {'p50 us':>8} {'p99 us':>8} {'p99q us':>8} {'max us':>9} "
            f"{'|Ax-b|max':>10} {'viol':>5} {'optimal':>9}")
    print(head)
    print('-' * len(head))
    for row in out['cases']:
        for label in ('fast', 'full', 'daqp_floor', 'daqp_solve_raw', 'quadprog_raw', 'quadprog',
                      'osqp_persistent', 'osqp', 'osqp_tight'):
            r = row[label]
            quiet = f"{r['p99_us_quietest_pass']:.1f}" if 'p99_us_quietest_pass' in r else '-'
            print(f"{row['case'] if label == 'fast' else '':<28} {row['n_actuators'] if label == 'fast' else '':>2} "
                  f"{label:<15} {r['p50_us']:8.1f} {r['p99_us']:8.1f} {quiet:>8} {r['max_us']:9.1f} "
                  f"{r['equality_residual_max']:10.1e} {r['bound_violations']:5d} "
                  f"{r['optimal']:>4}/{r['solves']:<4}")
        goals = ', '.join(f"{k} {'ok' if v else 'MISSED'}" for k, v in row['goals_met'].items())
        print(f"{'':<28}    speed-up fast vs osqp: p50 {row['speedup_p50']:.0f}x, p99 {row['speedup_p99']:.0f}x;"
              f" fast vs the limit (direct daqp.solve): {row['ratio_to_daqp_solve_p50']:.2f}x; goals: {goals}")
    print("p99q: p99 of the quietest of the passes over the sequence (the machine's other load shows up in "
          "p99 and max)")
    print()
    print('fallback paths (no goals): least violation and rate limit')
    head = (f"{'case':<40} {'path':<5} {'p50 us':>8} {'p99 us':>8} {'p99q us':>8} {'max us':>9} "
            f"{'|Ex-e|max':>10} {'|Jx-w| p50':>10} {'viol':>5} {'step max':>9} {'optimal':>8} {'least-viol':>10}")
    print(head)
    print('-' * len(head))
    for row in out['fallback_cases']:
        for label in ('fast', 'full'):
            r = row[label]
            print(f"{row['case'] if label == 'fast' else '':<40} {label:<5} {r['p50_us']:8.1f} {r['p99_us']:8.1f} "
                  f"{r['p99_us_quietest_pass']:8.1f} {r['max_us']:9.1f} {r['slider_residual_max']:10.1e} "
                  f"{r['wrench_error_p50']:10.3g} {r['bound_violations']:5d} {r['step_max']:9.3g} "
                  f"{r['optimal']:>8} {r['least_violation']:>10}")
    print(f"runtime {out['runtime_s']:.1f} s")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--iterations', type=int, default=3000, help='solves per case and path (default 3000)')
    parser.add_argument('--baseline-iterations', type=int, default=300,
                        help='solves per case for the OSQP baselines (default 300)')
    parser.add_argument('--passes', type=int, default=3,
                        help='passes over each sequence for the DAQP paths (default 3)')
    parser.add_argument('--check', action='store_true', help='exit 1 when a goal is missed')
    args = parser.parse_args(argv)
    if args.iterations < 250 or args.baseline_iterations < 30 or not 1 <= args.passes <= 10:
        parser.error('--iterations must be >= 250, --baseline-iterations >= 30, --passes in 1..10')
    with C.one_blas_thread():
        out = run(args.iterations, min(args.baseline_iterations, args.iterations), args.passes)
    if args.json:
        print(json.dumps(out))
    else:
        print_table(out)
    missed = [row['case'] for row in out['cases'] if not all(row['goals_met'].values())]
    return 1 if args.check and missed else 0


if __name__ == '__main__':
    sys.exit(main())
