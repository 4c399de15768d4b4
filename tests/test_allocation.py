"""Tension distribution core on random matrices: optimality, infeasibility, validation, rate limit,
persistence and the fallback chain."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from rcdpr_ros.core import allocation as alloc_mod
from rcdpr_ros.core.allocation import (STATUS_INFEASIBLE, STATUS_INVALID, STATUS_OPTIMAL, AllocationProblem,
                                       AllocationSettings, TensionAllocator, allocate, bounded_least_squares)
from rcdpr_ros.core.qp_backends import closed_form_solution, nullspace_solution
from rcdpr_ros.core.errors import ConfigError, InputError

from problems import random_problem, smooth_problems

# (m actuators, n cables, d wrench rows, r slider rows)
SHAPES = [(4, 4, 3, 0), (5, 4, 3, 1), (8, 4, 3, 4), (8, 8, 3, 0), (12, 8, 3, 4), (12, 12, 6, 0)]
ONE_DOF = [s for s in SHAPES if s[0] - (s[2] + s[3]) == 1]
EXACT_SOLVERS = ['daqp', 'quadprog', 'osqp', 'qpsolvers:quadprog', 'qpsolvers:daqp']


def random_settings(rng, m, n, rate=False):
    """Reference outside the bounds now and then, so that bounds become active."""
    return AllocationSettings(tension_reference=tuple(rng.uniform(-2.0, 4.0, n)),
                              tension_weight=tuple(rng.uniform(0.2, 5.0, n)),
                              slider_force_weight=tuple(rng.uniform(0.2, 5.0, m - n)) if m > n else 1.0,
                              rate_weight=float(rng.uniform(0.1, 2.0)) if rate else 0.0)


def objective_terms(problem, settings, x_prev=None):
    """Diagonal weights and unconstrained target of the objective (reference implementation)."""
    n, m = problem.n_cables, problem.n_actuators
    w, ref, _ = settings.vectors(n, m - n)
    t = np.zeros(m)
    t[:n] = 0.5 * (problem.lower[:n] + problem.upper[:n]) if ref is None else ref
    if x_prev is not None and settings.rate_weight > 0:
        wr = settings.rate_weight
        return w + wr, (w * t + wr * x_prev) / (w + wr)
    return w, t


def kkt_violation(problem, x, weights, target, lower=None, upper=None):
    """Largest violation of the KKT conditions of min sum w (x - t)^2, A x = b, bounds (independent of
    any solver): stationarity with sign-constrained bound multipliers, found by least squares."""
    A, b = problem.constraint_matrix(), problem.constraint_rhs()
    lo = problem.lower if lower is None else lower
    hi = problem.upper if upper is None else upper
    g = 2.0 * weights * (x - target)
    tol = 1e-8 * (1.0 + np.abs(lo))
    at_lo, at_hi = x <= lo + tol, x >= hi - 1e-8 * (1.0 + np.abs(hi))
    cols = [A.T] + [np.eye(len(x))[:, [i]] for i in np.flatnonzero(at_lo | at_hi)]
    M = np.hstack(cols)
    mult = np.linalg.lstsq(M, g, rcond=None)[0]
    stationarity = np.max(np.abs(M @ mult - g)) / (1.0 + np.max(np.abs(g)))
    # g = A^T y + z: z >= 0 on lower bounds, z <= 0 on upper bounds (minimisation)
    z = mult[A.shape[0]:]
    active = np.flatnonzero(at_lo | at_hi)
    sign = max([0.0] + [(-z[j] if at_lo[i] and not at_hi[i] else (z[j] if at_hi[i] and not at_lo[i] else 0.0))
                        for j, i in enumerate(active)])
    primal = max(np.max(np.abs(A @ x - b)), np.max(lo - x), np.max(x - hi), 0.0)
    return max(stationarity, sign / (1.0 + np.max(np.abs(g))), primal)


def bound_violation(x, lower, upper):
    return max(float(np.max(lower - x)), float(np.max(x - upper)), 0.0)


# -- feasible problems ------------------------------------------------------------------------------

@pytest.mark.parametrize('shape', SHAPES, ids=lambda s: f'm{s[0]}_n{s[1]}_d{s[2]}_r{s[3]}')
def test_random_feasible_problems_are_solved_to_kkt_accuracy(shape):
    m, n, d, r = shape
    rng = np.random.default_rng(100 + m * 10 + r)
    for _ in range(15):
        problem, _ = random_problem(rng, m, n, d, r)
        settings = random_settings(rng, m, n)
        res = TensionAllocator('daqp', settings).solve(problem)
        assert res.status == STATUS_OPTIMAL
        assert res.solver == 'daqp'
        assert res.residual.wrench <= 1e-9 and res.residual.equality <= 1e-9
        assert bound_violation(res.x, problem.lower, problem.upper) == 0.0
        w, t = objective_terms(problem, settings)
        assert kkt_violation(problem, res.x, w, t) <= 1e-8
        np.testing.assert_allclose(res.achieved_wrench, problem.matrix @ res.x, atol=1e-15)
        np.testing.assert_array_equal(res.tensions, res.x[:n])
        np.testing.assert_array_equal(res.slider_forces, res.x[n:])


@pytest.mark.parametrize('shape', SHAPES, ids=lambda s: f'm{s[0]}_r{s[3]}_d{s[2]}')
def test_every_exact_solver_finds_the_same_optimum(shape):
    m, n, d, r = shape
    rng = np.random.default_rng(200 + m + r)
    for _ in range(4):
        problem, _ = random_problem(rng, m, n, d, r)
        settings = random_settings(rng, m, n)
        ref = TensionAllocator('quadprog', settings).solve(problem)
        assert ref.status == STATUS_OPTIMAL
        for solver in EXACT_SOLVERS:
            res = TensionAllocator(solver, settings).solve(problem)
            assert res.status == STATUS_OPTIMAL, solver
            assert bound_violation(res.x, problem.lower, problem.upper) == 0.0, solver
            tol = 1e-7 if 'osqp' in solver else 1e-8
            np.testing.assert_allclose(res.x, ref.x, atol=tol, err_msg=solver)
            assert abs(res.objective - ref.objective) <= tol * (1 + abs(ref.objective)), solver


@pytest.mark.parametrize('shape', ONE_DOF, ids=lambda s: f'm{s[0]}_r{s[3]}')
def test_nullspace_method_is_exact_on_one_dof_problems(shape):
    m, n, d, r = shape
    rng = np.random.default_rng(300 + m)
    for _ in range(20):
        problem, _ = random_problem(rng, m, n, d, r)
        settings = random_settings(rng, m, n)
        qp = TensionAllocator('daqp', settings).solve(problem)
        w, t = objective_terms(problem, settings)
        x = nullspace_solution(problem.constraint_matrix(), problem.constraint_rhs(), problem.lower,
                               problem.upper, w, t)
        assert x is not None
        np.testing.assert_allclose(x, qp.x, atol=1e-8)
        via_allocator = TensionAllocator('nullspace', settings).solve(problem)
        assert via_allocator.solver == 'nullspace' and via_allocator.status == STATUS_OPTIMAL
        np.testing.assert_allclose(via_allocator.x, qp.x, atol=1e-8)


def test_nullspace_method_rejects_problems_without_exactly_one_redundant_direction():
    rng = np.random.default_rng(1)
    with pytest.raises(InputError, match='rank'):
        nullspace_solution(rng.normal(size=(3, 6)), np.zeros(3), -np.ones(6), np.ones(6), np.ones(6), np.zeros(6))
    problem, _ = random_problem(rng, 8, 8, 3, 0)
    res = TensionAllocator('nullspace').solve(problem)
    assert res.status == STATUS_OPTIMAL and res.solver == 'daqp'
    assert 'nullspace' in res.message


def test_nullspace_method_reports_infeasible_wrench():
    rng = np.random.default_rng(2)
    problem, _ = random_problem(rng, 4, 4, 3, 0)
    A, b = problem.constraint_matrix(), problem.constraint_rhs() + 50.0
    assert nullspace_solution(A, b, problem.lower, problem.upper, np.ones(4), np.zeros(4)) is None


@pytest.mark.parametrize('shape', SHAPES, ids=lambda s: f'm{s[0]}_r{s[3]}_d{s[2]}')
def test_improved_closed_form_is_feasible_and_never_beats_the_qp(shape):
    m, n, d, r = shape
    rng = np.random.default_rng(400 + m + r)
    found = 0
    for _ in range(20):
        problem, _ = random_problem(rng, m, n, d, r, margin=0.3)
        settings = AllocationSettings()   # Pott: T_m reference, unit weights
        qp = TensionAllocator('daqp', settings).solve(problem)
        w, t = objective_terms(problem, settings)
        A, b = problem.constraint_matrix(), problem.constraint_rhs()
        x = closed_form_solution(A, b, problem.lower, problem.upper, w, t, improved=True)
        plain = closed_form_solution(A, b, problem.lower, problem.upper, w, t, improved=False)
        if plain is not None:    # the plain closed form, when feasible, is the unconstrained optimum
            np.testing.assert_allclose(plain, qp.x, atol=1e-8)
        if x is None:
            continue
        found += 1
        assert bound_violation(x, problem.lower, problem.upper) == 0.0
        assert np.linalg.norm(A @ x - b) <= 1e-9
        assert np.sum(w * (x - t) ** 2) >= qp.objective - 1e-9
    assert found >= 10


def test_closed_form_solver_falls_back_to_the_qp_when_it_finds_no_point():
    # a feasible problem (2 redundant cables, reference far outside) on which fixing the most violating
    # tension first leads the improved closed form into a dead end
    rng = np.random.default_rng(5)
    problem, _ = random_problem(rng, 5, 5, 3, 0, margin=0.02)
    settings = AllocationSettings(tension_reference=tuple(rng.uniform(-5.0, 5.0, 5)))
    w, t = objective_terms(problem, settings)
    assert closed_form_solution(problem.constraint_matrix(), problem.constraint_rhs(), problem.lower,
                                problem.upper, w, t) is None
    res = TensionAllocator('closed_form', settings).solve(problem)
    ref = TensionAllocator('quadprog', settings).solve(problem)
    assert res.status == ref.status == STATUS_OPTIMAL
    assert res.solver == 'daqp' and 'closed_form: no feasible point' in res.message
    np.testing.assert_allclose(res.x, ref.x, atol=1e-9)


# -- infeasible wrenches ----------------------------------------------------------------------------

@pytest.mark.parametrize('solver', ['daqp', 'quadprog', 'osqp', 'nullspace'])
@pytest.mark.parametrize('shape', [(4, 4, 3, 0), (8, 4, 3, 4), (12, 8, 3, 4)], ids=lambda s: f'm{s[0]}_r{s[3]}')
def test_infeasible_wrench_gives_the_bounded_least_squares_minimum(shape, solver):
    m, n, d, r = shape
    rng = np.random.default_rng(500 + m)
    for _ in range(5):
        problem, _ = random_problem(rng, m, n, d, r)
        problem = problem.replace(wrench=problem.wrench + rng.normal(scale=20.0, size=d))
        res = TensionAllocator(solver).solve(problem)
        A, b = problem.constraint_matrix(), problem.constraint_rhs()
        assert res.status == STATUS_INFEASIBLE
        assert np.all(res.x >= problem.lower) and np.all(res.x <= problem.upper)
        if r == 0:
            ref = lsq_linear(A, b, bounds=(problem.lower, problem.upper), method='bvls', tol=1e-14)
            assert res.residual.wrench == pytest.approx(np.linalg.norm(ref.fun), rel=1e-8, abs=1e-10)
        else:
            # Lexicographic: slider-equilibrium rows (after the d wrench rows) exact, then the least
            # wrench error; reference by quadprog with the rows as equality constraints.
            import quadprog
            J, w = A[:d], b[:d]
            H = J.T @ J + 1e-10 * np.eye(m)
            C = np.hstack([A[d:].T, np.eye(m), -np.eye(m)])
            rhs = np.concatenate([b[d:], problem.lower, -problem.upper])
            xref = quadprog.solve_qp(H, J.T @ w, C, rhs, r)[0]
            assert res.residual.equality <= 1e-8
            assert res.residual.wrench == pytest.approx(np.linalg.norm(J @ xref - w), rel=1e-6, abs=1e-9)
        assert np.all(np.isfinite(res.x))
        # stage 2: among the least-violation minimisers, the objective is minimal
        wt, t = objective_terms(problem, AllocationSettings())
        other = ref.x if r == 0 else xref
        assert res.objective <= np.sum(wt * (other - t) ** 2) + 1e-8


def test_bounded_least_squares_matches_scipy_and_handles_fixed_entries():
    rng = np.random.default_rng(6)
    A = rng.normal(size=(5, 8))
    b = rng.normal(scale=10.0, size=5)
    lo, hi = np.zeros(8), np.ones(8)
    lo[2] = hi[2] = 0.25          # a fixed entry (rate limit collapsed the interval)
    x, method = bounded_least_squares(A, b, lo, hi)
    assert method == 'daqp_prox' and x[2] == 0.25
    free = np.arange(8) != 2
    ref = lsq_linear(A[:, free], b - A[:, 2] * 0.25, bounds=(lo[free], hi[free]), method='bvls', tol=1e-14)
    assert np.linalg.norm(A @ x - b) == pytest.approx(np.linalg.norm(ref.fun), rel=1e-10)


def test_marginally_feasible_wrench_at_a_vertex_is_optimal():
    rng = np.random.default_rng(7)
    problem, _ = random_problem(rng, 5, 5, 3, 0)
    vertex = np.where(rng.uniform(size=5) < 0.5, problem.lower, problem.upper)
    problem = problem.replace(wrench=problem.matrix @ vertex)
    res = TensionAllocator().solve(problem)
    assert res.status == STATUS_OPTIMAL
    assert res.residual.wrench <= 1e-9
    assert bound_violation(res.x, problem.lower, problem.upper) == 0.0


# -- validation -------------------------------------------------------------------------------------

def _fields(**changes):
    base = dict(matrix=np.ones((3, 4)), wrench=np.zeros(3), lower=np.zeros(4), upper=np.ones(4), n_cables=4)
    base.update(changes)
    return base


@pytest.mark.parametrize('field, value, match', [
    ('wrench', [0.0, np.nan, 0.0], 'wrench.*nan'),
    ('wrench', np.zeros(2), 'wrench.*shape'),
    ('matrix', np.ones((3, 4, 1)), 'matrix.*2-D'),
    ('matrix', [[1.0, np.inf, 0.0, 0.0]] * 3, 'matrix.*inf'),
    ('lower', np.zeros(3), 'lower.*shape'),
    ('upper', [1.0, 1.0, np.nan, 1.0], 'upper.*nan'),
    ('upper', -np.ones(4), 'lower/upper'),
    ('n_cables', 5, 'n_cables'),
    ('n_cables', 2.0, 'n_cables'),
    ('equality_matrix', np.ones((2, 3)), 'equality_matrix'),
    ('equality_rhs', np.ones(2), 'equality_rhs'),
    ('x_prev', np.zeros(5), 'x_prev'),
    ('columns', ('a', 'b'), 'columns'),
    ('wrench', ['a', 'b', 'c'], 'wrench.*not numeric'),
])
def test_invalid_problem_fields_are_named(field, value, match):
    with pytest.raises(InputError, match=match):
        AllocationProblem(**_fields(**{field: value}))


def test_problem_arrays_are_read_only_copies():
    w = np.zeros(3)
    problem = AllocationProblem(**_fields(wrench=w))
    w[0] = 5.0
    assert problem.wrench[0] == 0.0
    with pytest.raises(ValueError):
        problem.wrench[0] = 1.0


@pytest.mark.parametrize('kwargs, match', [
    ({'tension_weight': -1.0}, 'tension_weight'),
    ({'tension_weight': 0.0}, 'tension_weight'),
    ({'slider_force_weight': (1.0, float('nan'))}, 'slider_force_weight'),
    ({'tension_reference': float('inf')}, 'tension_reference'),
    ({'tension_reference': 'abc'}, 'tension_reference'),
    ({'rate_weight': -0.1}, 'rate_weight'),
    ({'rate_weight': (1.0, 2.0)}, 'rate_weight'),
    ({'max_step': 0.0}, 'max_step'),
    ({'feasibility_tolerance': 0.0}, 'feasibility_tolerance'),
    ({'tension_weight': True}, 'tension_weight'),
])
def test_invalid_settings_are_named(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        AllocationSettings(**kwargs)


def test_per_column_setting_of_the_wrong_length_is_named_at_solve():
    allocator = TensionAllocator(settings=AllocationSettings(tension_weight=(1.0, 2.0)))
    with pytest.raises(ConfigError, match='tension_weight.*2 entries.*4'):
        allocator.solve(AllocationProblem(**_fields()))


def test_per_column_setting_of_the_wrong_length_is_named_by_solve_fast():
    allocator = TensionAllocator(settings=AllocationSettings(max_step=(1.0, 2.0, 3.0)))
    f = _fields()
    with pytest.raises(ConfigError, match='max_step.*3 entries.*4'):
        allocator.solve_fast(f['matrix'], f['wrench'], f['lower'], f['upper'], 4)


def test_unknown_solver_is_a_config_error():
    with pytest.raises(ConfigError, match='solver'):
        TensionAllocator('simplex')
    with pytest.raises(ConfigError, match='no_such_solver'):
        TensionAllocator('qpsolvers:no_such_solver')


def test_solve_fast_validates_lazily_and_names_the_field():
    rng = np.random.default_rng(8)
    problem, _ = random_problem(rng, 8, 4, 3, 4)
    allocator = TensionAllocator()
    args = (problem.matrix, problem.wrench, problem.lower, problem.upper, 4, problem.equality_matrix,
            problem.equality_rhs)
    x, status = allocator.solve_fast(*args)
    assert status == STATUS_OPTIMAL
    np.testing.assert_allclose(x, TensionAllocator().solve(problem).x, atol=1e-12)
    bad = problem.wrench.copy()
    bad[1] = np.nan
    with pytest.raises(InputError, match='wrench'):
        allocator.solve_fast(args[0], bad, *args[2:])
    lower = problem.lower.copy()
    lower[0] = problem.upper[0] + 1.0
    with pytest.raises(InputError, match='lower'):
        allocator.solve_fast(args[0], args[1], lower, *args[3:])
    with pytest.raises(InputError, match='equality_rhs'):
        allocator.solve_fast(*args[:6], np.zeros(3))
    # plain lists are accepted (converted on the slow path)
    x2, status2 = allocator.solve_fast(problem.matrix.tolist(), problem.wrench.tolist(), problem.lower.tolist(),
                                       problem.upper.tolist(), 4, problem.equality_matrix.tolist(),
                                       problem.equality_rhs.tolist())
    assert status2 == STATUS_OPTIMAL
    np.testing.assert_allclose(x2, x, atol=1e-12)


def test_solve_safe_returns_invalid_input_and_holds_the_previous_command():
    rng = np.random.default_rng(9)
    problem, _ = random_problem(rng, 8, 4, 3, 4)
    allocator = TensionAllocator()
    empty = allocator.solve_safe(**_fields(wrench=[np.nan, 0.0, 0.0]))
    assert empty.status == STATUS_INVALID and empty.x.size == 0 and 'wrench' in empty.message
    good = allocator.solve_safe(problem)
    assert good.status == STATUS_OPTIMAL
    fields = {name: getattr(problem, name) for name in ('matrix', 'lower', 'upper', 'n_cables',
                                                        'equality_matrix', 'equality_rhs', 'columns')}
    held = allocator.solve_safe(wrench=[0.0, np.inf, 0.0], **fields)
    assert held.status == STATUS_INVALID and 'wrench' in held.message
    np.testing.assert_array_equal(held.x, good.x)
    assert held.columns == problem.columns
    typo = allocator.solve_safe(wrench_des=[0.0, 0.0, 0.0], **fields)
    assert typo.status == STATUS_INVALID and 'wrench' in typo.message
    np.testing.assert_array_equal(allocator.x_prev, good.x)


# -- rate limit, rate term, persistence -------------------------------------------------------------

def test_rate_limit_is_respected_and_the_target_is_reached_in_steps():
    rng = np.random.default_rng(10)
    problem, _ = random_problem(rng, 8, 4, 3, 4)
    step = 0.02
    allocator = TensionAllocator(settings=AllocationSettings(max_step=step))
    start = problem.lower + 0.5 * (problem.upper - problem.lower)
    # start away from the optimum: first solve with an explicit previous command
    res = allocator.solve(problem.replace(x_prev=start))
    prev, statuses = res.x, [res.status]
    assert np.max(np.abs(res.x - start)) <= step + 1e-15
    for _ in range(300):
        res = allocator.solve(problem)
        assert np.max(np.abs(res.x - prev)) <= step + 1e-15
        assert bound_violation(res.x, problem.lower, problem.upper) == 0.0
        prev = res.x
        statuses.append(res.status)
        if res.status == STATUS_OPTIMAL:
            break
    assert statuses[0] == STATUS_INFEASIBLE      # one step cannot reach the wrench from the mid point
    assert statuses[-1] == STATUS_OPTIMAL
    unlimited = TensionAllocator().solve(problem)
    # once the limit no longer binds, the rate-limited answer is the unlimited optimum
    final = allocator.solve(problem)
    for _ in range(200):
        if np.allclose(final.x, unlimited.x, atol=1e-9):
            break
        final = allocator.solve(problem)
    np.testing.assert_allclose(final.x, unlimited.x, atol=1e-9)


def test_rate_window_outside_the_actuator_interval_keeps_the_actuator_bound():
    problem = AllocationProblem(matrix=np.zeros((1, 3)), wrench=[0.0], lower=np.zeros(3), upper=np.ones(3),
                                n_cables=3, x_prev=[3.0, -2.0, 0.5])
    res = TensionAllocator(settings=AllocationSettings(max_step=0.1, tension_reference=0.5)).solve(problem)
    # x_prev[0] is 2 N above the upper bound: the entry sits on the upper bound (closest allowed)
    np.testing.assert_allclose(res.x, [1.0, 0.0, 0.5], atol=0.0)


@pytest.mark.parametrize('solver', ['daqp', 'quadprog', 'osqp', 'nullspace'])
def test_rate_term_matches_the_reference_objective(solver):
    rng = np.random.default_rng(11)
    problem, _ = random_problem(rng, 5, 4, 3, 1)
    settings = random_settings(rng, 5, 4, rate=True)
    x_prev = problem.lower + rng.uniform(0.2, 0.8, 5) * (problem.upper - problem.lower)
    res = TensionAllocator(solver, settings).solve(problem.replace(x_prev=x_prev))
    w, t = objective_terms(problem, settings, x_prev)
    assert res.status == STATUS_OPTIMAL
    assert kkt_violation(problem, res.x, w, t) <= 1e-8
    no_rate = TensionAllocator(solver, dataclasses.replace(settings, rate_weight=0.0)).solve(problem)
    assert np.linalg.norm(res.x - x_prev) <= np.linalg.norm(no_rate.x - x_prev) + 1e-12


def _trajectory(rng, m, n, d, r, steps):
    """Smoothly varying feasible problems (a control loop following a path)."""
    return smooth_problems(rng, m, n, d, r, steps, upper=2.0, drift=0.05, turn=0.07)


@pytest.mark.parametrize('solver', ['daqp', 'osqp'])
@pytest.mark.parametrize('shape', [(5, 4, 3, 1), (12, 8, 3, 4)], ids=lambda s: f'm{s[0]}')
def test_persistent_warm_started_solves_match_cold_solves(shape, solver):
    rng = np.random.default_rng(12)
    settings = AllocationSettings(tension_reference=1.9)   # pushes tensions onto the upper bound
    persistent = TensionAllocator(solver, settings)
    active_seen = set()
    for problem in _trajectory(rng, *shape, steps=120):
        warm = persistent.solve(problem)
        cold = allocate(problem, 'quadprog', settings)
        assert warm.status == cold.status == STATUS_OPTIMAL
        np.testing.assert_allclose(warm.x, cold.x, atol=1e-9 if solver == 'daqp' else 1e-7)
        active_seen.add(warm.active_bounds)
    assert len(active_seen) > 1      # the active set changed along the way


@pytest.mark.parametrize('shape', [(5, 4, 3, 1), (12, 8, 3, 4)], ids=lambda s: f'm{s[0]}')
def test_warm_model_kept_through_infeasible_cycles_matches_cold_allocators(shape):
    """The persistent DAQP model survives an infeasible cycle (it also runs the least-violation stage 2):
    mixing feasible and infeasible wrenches, every answer equals a fresh allocator's."""
    rng = np.random.default_rng(15)
    persistent = TensionAllocator()
    statuses = set()
    for k, problem in enumerate(_trajectory(rng, *shape, steps=90)):
        if k % 3:    # two of three requests far outside the available set
            problem = problem.replace(wrench=problem.wrench + 40.0 * rng.normal(size=problem.wrench.shape))
        warm = persistent.solve(problem)
        cold = allocate(problem)
        assert warm.status == cold.status
        np.testing.assert_allclose(warm.x, cold.x, atol=1e-9)
        statuses.add(warm.status)
        if warm.status == STATUS_INFEASIBLE:
            assert warm.solver.startswith('two_stage:') and warm.solver.endswith('+daqp'), warm.solver
            assert warm.residual.equality <= 1e-9
    assert statuses == {STATUS_OPTIMAL, STATUS_INFEASIBLE}


def test_solve_fast_and_solve_share_state_and_agree():
    rng = np.random.default_rng(13)
    settings = AllocationSettings(max_step=0.05, rate_weight=0.5)
    a, b = TensionAllocator(settings=settings), TensionAllocator(settings=settings)
    for problem in _trajectory(rng, 8, 4, 3, 4, steps=60):
        res = a.solve(problem)
        x, status = b.solve_fast(problem.matrix, problem.wrench, problem.lower, problem.upper, 4,
                                 problem.equality_matrix, problem.equality_rhs)
        assert status == res.status
        np.testing.assert_allclose(x, res.x, atol=1e-12)
    np.testing.assert_allclose(a.x_prev, b.x_prev, atol=1e-12)


def test_changing_problem_shape_drops_the_previous_command():
    rng = np.random.default_rng(14)
    allocator = TensionAllocator(settings=AllocationSettings(max_step=1e-3))
    p8, _ = random_problem(rng, 8, 4, 3, 4)
    p5, _ = random_problem(rng, 5, 4, 3, 1)
    allocator.solve(p8)
    res = allocator.solve(p5)      # no x_prev of size 5: no rate limit on this first solve
    assert res.status == STATUS_OPTIMAL
    assert allocator.x_prev.shape == (5,)
    allocator.reset()
    assert allocator.x_prev is None


# -- fallbacks --------------------------------------------------------------------------------------

class _BrokenModel:
    """Stands in for daqp.Model: returns NaN with an 'optimal' flag."""

    def __init__(self):
        self.settings = {}

    def setup(self, *args, **kwargs):
        return 1, 0.0

    def update(self, **kwargs):
        pass

    def solve(self):
        return np.full(8, np.nan), 0.0, 1, {'iterations': 1}


def test_nan_from_the_persistent_solver_falls_back_to_a_cold_solve(monkeypatch):
    import daqp
    rng = np.random.default_rng(15)
    problem, _ = random_problem(rng, 8, 4, 3, 4)
    expected = allocate(problem)
    monkeypatch.setattr(daqp, 'Model', _BrokenModel)
    res = TensionAllocator().solve(problem)
    assert res.status == STATUS_OPTIMAL
    assert res.solver == 'daqp' and 'fallback' in res.message
    np.testing.assert_allclose(res.x, expected.x, atol=1e-10)


def test_every_qp_failing_still_returns_a_bounded_finite_answer(monkeypatch):
    import daqp
    import quadprog
    rng = np.random.default_rng(16)
    problem, _ = random_problem(rng, 8, 4, 3, 4)
    monkeypatch.setattr(daqp, 'Model', _BrokenModel)

    def broken_solve(*args, **kwargs):
        raise RuntimeError('solver crashed')

    monkeypatch.setattr(daqp, 'solve', broken_solve)
    monkeypatch.setattr(quadprog, 'solve_qp', broken_solve)
    res = TensionAllocator().solve(problem)      # stage 1 falls back to scipy, stage 2 has no solver
    assert res.solver.startswith('least_squares:lsq_linear')
    assert np.all(np.isfinite(res.x))
    assert bound_violation(res.x, problem.lower, problem.upper) == 0.0
    assert res.residual.wrench <= 1e-6           # feasible problem: least squares meets the wrench
    monkeypatch.setattr(alloc_mod, 'bounded_least_squares', broken_solve)
    held = TensionAllocator().solve(problem)
    assert held.solver == 'hold' and held.status == STATUS_INFEASIBLE
    np.testing.assert_allclose(held.x, 0.5 * (problem.lower + problem.upper))


def test_result_as_dict_is_json_ready_and_names_active_bounds():
    problem = AllocationProblem(matrix=[[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]], wrench=[1.5, 0.2], lower=np.zeros(3),
                                upper=np.ones(3), n_cables=2, columns=('cable1', 'cable2', 'slider1'))
    res = TensionAllocator(settings=AllocationSettings(tension_reference=(2.0, 0.0))).solve(problem)
    np.testing.assert_allclose(res.x, [1.0, 0.5, 0.2], atol=1e-12)
    assert res.active_upper == (0,) and res.active_lower == ()
    assert res.active_bound_names == ('cable1:upper',)
    out = json.loads(json.dumps(res.as_dict()))
    assert out['status'] == 'optimal' and out['tensions'] == pytest.approx([1.0, 0.5])
    assert out['slider_forces'] == pytest.approx([0.2]) and out['active_bounds'] == ['cable1:upper']
    assert res.solve_time > 0.0 and res.iterations is not None


def test_rate_limited_loop_agrees_with_quadprog_step_by_step():
    """The persistent DAQP model (H switches when the rate term turns on, bounds move with x_prev)
    against cold quadprog solves of the same sequence."""
    rng = np.random.default_rng(17)
    settings = AllocationSettings(tension_reference=1.8, rate_weight=0.7, max_step=0.05)
    daqp_loop, quadprog_loop = TensionAllocator('daqp', settings), TensionAllocator('quadprog', settings)
    statuses = set()
    for problem in _trajectory(rng, 8, 4, 3, 4, steps=150):
        a, b = daqp_loop.solve(problem), quadprog_loop.solve(problem)
        assert a.status == b.status
        statuses.add(a.status)
        np.testing.assert_allclose(a.x, b.x, atol=1e-8)
    assert STATUS_OPTIMAL in statuses
