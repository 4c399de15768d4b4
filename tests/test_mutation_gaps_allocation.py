"""Allocator behaviour that mutation testing showed no test pinned down.

* which solver path ran (the warm persistent DAQP model, not the cold fallback that gives the same x);
* a solver that reports failure by its status flag while handing back a finite answer;
* the residual safety net of :meth:`TensionAllocator.solve` (a wrong answer with a success flag);
* a primary solver's answer outside the bounds in one entry only;
* validity checks fed partly bad input next to all-bad input.

The solver is faked by wrapping ``daqp`` (and ``quadprog``) at module level, wherever the allocator's
backends live.
"""
import daqp
import numpy as np
import pytest
import quadprog

from rcdpr_ros.core.allocation import (AllocationProblem, AllocationSettings, TensionAllocator, allocate,
                                       allocation_problem)
from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.robot import load_robot

#: Six cables on two wrench rows with a reference that drives three of them to their upper bound:
#: the optimum has three active bounds, which a cold DAQP start needs several iterations to find.
J = np.array([[1.0, 1.0, 1.0, 1.0, 1.0, 1.0], [1.0, -1.0, 0.5, -0.5, 0.2, 0.1]])
SETTINGS = AllocationSettings(tension_reference=(3.0, 3.0, 3.0, 0.0, 0.0, 0.0))


def problem(wrench=(3.5, 0.3)):
    return AllocationProblem(matrix=J, wrench=list(wrench), lower=np.zeros(6), upper=np.ones(6), n_cables=6)


def reference_optimum(wrench=(3.5, 0.3)):
    """The same QP solved independently: KKT of the problem with the active set found by enumeration."""
    import itertools
    ref, b = np.array(SETTINGS.tension_reference), np.array(wrench)
    best = None
    for fixed in itertools.product((None, 0.0, 1.0), repeat=6):
        free = [i for i in range(6) if fixed[i] is None]
        x = np.array([0.0 if f is None else f for f in fixed])
        if len(free) < 2:
            continue
        a, rhs = J[:, free], b - J @ x
        # min |x_f - ref_f|^2 s.t. a x_f = rhs
        lam = np.linalg.lstsq(a @ a.T, a @ ref[free] - rhs, rcond=None)[0]
        x[free] = ref[free] - a.T @ lam
        if np.all(x >= -1e-12) and np.all(x <= 1 + 1e-12) and np.allclose(J @ x, b, atol=1e-12):
            cost = float(np.sum((x - ref) ** 2))
            if best is None or cost < best[0] - 1e-12:
                best = (cost, x)
    return best[1]


class FakeModel:
    """A real ``daqp.Model`` whose ``solve`` answers ``x_override(x)`` with status ``flag``."""

    real = daqp.Model
    flag = 1
    x_override = None
    solves = 0

    def __init__(self):
        self._model = FakeModel.real()

    @property
    def settings(self):
        return self._model.settings

    @settings.setter
    def settings(self, value):
        self._model.settings = value

    def setup(self, *args, **kwargs):
        return self._model.setup(*args, **kwargs)

    def update(self, *args, **kwargs):
        return self._model.update(*args, **kwargs)

    def solve(self):
        x, fval, flag, info = self._model.solve()
        FakeModel.solves += 1
        x = np.array(x, dtype=float)
        return (FakeModel.x_override(x) if FakeModel.x_override else x), fval, FakeModel.flag, info


@pytest.fixture
def fake_model(monkeypatch):
    monkeypatch.setattr(FakeModel, 'flag', 1)
    monkeypatch.setattr(FakeModel, 'x_override', None)
    monkeypatch.setattr(FakeModel, 'solves', 0)
    monkeypatch.setattr(daqp, 'Model', FakeModel)
    return FakeModel


# ------------------------------------------------------------------------------------------------
# which path ran
# ------------------------------------------------------------------------------------------------

def test_the_optimum_matches_an_independent_active_set_enumeration():
    x = TensionAllocator(settings=SETTINGS).solve(problem()).x
    np.testing.assert_allclose(x, reference_optimum(), atol=1e-9)
    np.testing.assert_allclose(x[:3], 1.0)     # three active upper bounds


def test_the_warm_daqp_model_answers_and_a_reset_starts_cold():
    alloc = TensionAllocator(settings=SETTINGS)
    cold = alloc.solve(problem())
    assert (cold.status, cold.solver, cold.message) == ('optimal', 'daqp', '')
    assert cold.active_bound_names == ('cable1:upper', 'cable2:upper', 'cable3:upper')
    assert cold.iterations >= 4                       # a cold start adds the active bounds one by one
    warm = alloc.solve(problem((3.45, 0.31)))
    assert (warm.status, warm.solver, warm.message) == ('optimal', 'daqp', '')
    assert warm.iterations <= 2                       # the previous active set is still right
    alloc.reset()
    again = alloc.solve(problem((3.45, 0.31)))
    assert again.iterations == cold.iterations        # same active-set path from scratch
    np.testing.assert_allclose(again.x, warm.x, atol=1e-12)
    np.testing.assert_allclose(warm.x, reference_optimum((3.45, 0.31)), atol=1e-9)


def test_solve_fast_reports_the_warm_daqp_path():
    alloc = TensionAllocator(settings=SETTINGS)
    args = (J, np.array([3.5, 0.3]), np.zeros(6), np.ones(6), 6)
    x, status = alloc.solve_fast(*args)
    assert (status, alloc.last_solver, alloc.last_message) == ('optimal', 'daqp', '')
    cold_iterations = alloc.last_iterations
    x2, status2 = alloc.solve_fast(J, np.array([3.45, 0.31]), np.zeros(6), np.ones(6), 6)
    assert status2 == 'optimal' and alloc.last_iterations < cold_iterations
    np.testing.assert_allclose(x2, reference_optimum((3.45, 0.31)), atol=1e-9)


def test_the_default_robot_path_is_the_warm_daqp_model(fake_model):
    robot = load_robot('lab_4prpr')
    alloc = TensionAllocator()
    for k in range(3):
        res = alloc.solve(allocation_problem(robot, [0.1, 0.0, 0.05], None, [5.0 + k, -2.0, 0.3]))
        assert (res.status, res.solver, res.message) == ('optimal', 'daqp', '')
    assert fake_model.solves == 3                     # one persistent model, one solve per cycle


# ------------------------------------------------------------------------------------------------
# solver failures reported by status flag, with a finite answer
# ------------------------------------------------------------------------------------------------

def test_a_failure_flag_with_a_finite_answer_is_not_used(fake_model):
    fake_model.flag = -6
    fake_model.x_override = lambda x: np.full_like(x, 0.25)
    res = TensionAllocator(settings=SETTINGS).solve(problem())
    assert res.status == 'optimal'
    assert res.solver == 'daqp' and 'daqp: failed (flag -6)' in res.message and 'fallback to daqp' in res.message
    np.testing.assert_allclose(res.x, reference_optimum(), atol=1e-9)


def test_an_infeasible_flag_on_a_feasible_problem_ends_in_the_exact_answer(fake_model):
    fake_model.flag = -1
    fake_model.x_override = lambda x: np.full_like(x, 0.25)
    res = TensionAllocator(settings=SETTINGS).solve(problem())
    assert res.status == 'optimal' and res.solver.startswith('two_stage:')
    assert 'daqp: infeasible' in res.message
    np.testing.assert_allclose(res.x, reference_optimum(), atol=1e-9)


def test_every_daqp_failure_falls_back_to_quadprog(fake_model, monkeypatch):
    fake_model.flag = -6
    real_solve = daqp.solve

    def bad_solve(*args, **kwargs):
        x, fval, flag, info = real_solve(*args, **kwargs)
        return np.full_like(np.asarray(x, dtype=float), 0.25), fval, -6, info

    monkeypatch.setattr(daqp, 'solve', bad_solve)
    res = TensionAllocator(settings=SETTINGS).solve(problem())
    assert (res.status, res.solver) == ('optimal', 'quadprog')
    assert 'fallback to quadprog' in res.message
    np.testing.assert_allclose(res.x, reference_optimum(), atol=1e-8)


# ------------------------------------------------------------------------------------------------
# the residual safety net of solve()
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize('error', [0.3, 0.9, 1e-6])
def test_a_success_flag_with_a_wrong_answer_is_caught_by_the_residual_check(fake_model, error):
    # the answer misses the requested wrench by `error` (N) along the first row: below 1 N, but far
    # above the feasibility tolerance 1e-9 * max(1, |b|)
    shift = np.array([0.0, 0.0, 0.0, error, 0.0, 0.0])
    fake_model.x_override = lambda x: x - shift
    res = TensionAllocator(settings=SETTINGS).solve(problem())
    assert res.status == 'optimal'
    assert res.residual.wrench < 1e-9
    np.testing.assert_allclose(res.x, reference_optimum(), atol=1e-9)
    assert res.solver == 'daqp' and 'fallback to daqp' in res.message


# ------------------------------------------------------------------------------------------------
# a primary solver's answer outside the bounds in one entry only
# ------------------------------------------------------------------------------------------------

def quadprog_answers(monkeypatch, x):
    """Make ``quadprog.solve_qp`` solve as usual but answer ``x``."""
    real = quadprog.solve_qp

    def answer(*args, **kwargs):
        res = list(real(*args, **kwargs))
        res[0] = x.copy()
        return tuple(res)

    monkeypatch.setattr(quadprog, 'solve_qp', answer)


def test_an_answer_out_of_bounds_in_one_entry_is_rejected(monkeypatch):
    x_opt = reference_optimum()
    null = np.linalg.svd(J)[2][-1]            # moving along it keeps J x = w
    k = int(np.argmax(np.abs(null[3:]))) + 3  # a free entry (0 < x_k < 1)
    bad = x_opt - (x_opt[k] + 0.2) / null[k] * null   # x_k = -0.2, the wrench still met exactly
    assert bad[k] == pytest.approx(-0.2) and np.allclose(J @ bad, [3.5, 0.3])
    quadprog_answers(monkeypatch, bad)
    res = TensionAllocator('quadprog', settings=SETTINGS).solve(problem())
    assert res.status == 'optimal' and res.solver == 'daqp'
    assert 'quadprog: answer rejected' in res.message
    np.testing.assert_allclose(res.x, x_opt, atol=1e-9)


@pytest.mark.parametrize('past, kept', [(5e-9, True), (9e-9, False)])
def test_an_answer_within_the_bound_tolerance_band_is_kept_and_clipped(monkeypatch, past, kept):
    # the acceptance band of a bound is tol * (1 + |bound|) = 2 * 3.5e-9 N here (tol = 1e-9 * |b|_inf);
    # an answer 5e-9 N past an upper bound (wrench still met) is the primary solver's, clipped; 9e-9 N
    # past it is a failure of the primary solver, and DAQP answers
    x_opt = reference_optimum()
    null = np.linalg.svd(J)[2][-1]
    null = null if null[:3].max() > 0 else -null
    near = x_opt + past / null[:3].max() * null
    assert np.max(near - 1.0) == pytest.approx(past, rel=1e-6) and np.allclose(J @ near, [3.5, 0.3], atol=1e-15)
    quadprog_answers(monkeypatch, near)
    res = TensionAllocator('quadprog', settings=SETTINGS).solve(problem())
    if kept:
        assert (res.status, res.solver, res.message) == ('optimal', 'quadprog', '')
    else:
        assert res.status == 'optimal' and res.solver == 'daqp' and 'quadprog: answer rejected' in res.message
    assert np.all(res.x <= 1.0) and np.all(res.x >= 0.0)
    np.testing.assert_allclose(res.x, x_opt, atol=1e-8)


# ------------------------------------------------------------------------------------------------
# partly bad input, next to all-bad input
# ------------------------------------------------------------------------------------------------

GOOD = dict(matrix=J, wrench=np.array([3.5, 0.3]), lower=np.zeros(6), upper=np.ones(6), n_cables=6,
            x_prev=np.full(6, 0.5))


def spoiled(field, index, value):
    fields = {k: (np.array(v, dtype=float) if isinstance(v, np.ndarray) else v) for k, v in GOOD.items()}
    arr = fields[field]
    if index == 'all':
        arr[...] = value
    else:
        arr[index] = value
    return fields


@pytest.mark.parametrize('field,index', [('matrix', (1, 4)), ('matrix', 'all'), ('wrench', 1), ('wrench', 'all'),
                                         ('lower', 5), ('upper', 0), ('upper', 'all'), ('x_prev', 2)])
@pytest.mark.parametrize('value', [np.nan, np.inf])
def test_one_non_finite_entry_is_refused_naming_the_field(field, index, value):
    with pytest.raises(InputError, match=f'AllocationProblem.{field}: contains non-finite'):
        AllocationProblem(**spoiled(field, index, value))
    res = TensionAllocator().solve_safe(**spoiled(field, index, value))
    assert res.status == 'invalid_input' and field in res.message


def test_an_empty_equality_rhs_of_any_shape_means_no_rows():
    prob = AllocationProblem(matrix=J, wrench=[3.5, 0.3], lower=np.zeros(6), upper=np.ones(6), n_cables=6,
                             equality_rhs=np.zeros((1, 0)))
    assert prob.equality_rhs.shape == (0,) and prob.equality_matrix.shape == (0, 6)


def test_the_message_names_the_first_non_finite_value():
    fields = dict(GOOD, wrench=np.array([np.nan, np.inf]))
    with pytest.raises(InputError, match='AllocationProblem.wrench: contains non-finite value nan$'):
        AllocationProblem(**fields)
    fields = dict(GOOD, wrench=np.array([-np.inf, np.nan]))
    with pytest.raises(InputError, match='AllocationProblem.wrench: contains non-finite value -inf$'):
        AllocationProblem(**fields)


@pytest.mark.parametrize('index', [3, 'all'])
def test_one_inverted_bound_is_refused(index):
    fields = spoiled('lower', index, 2.0)
    with pytest.raises(InputError, match=r'lower/upper: lower\[\d\] = 2.0 > upper'):
        AllocationProblem(**fields)
    alloc = TensionAllocator()
    with pytest.raises(InputError, match='lower'):
        alloc.solve_fast(J, np.array([3.5, 0.3]), fields['lower'], np.ones(6), 6)


@pytest.mark.parametrize('which', ['upper', 'lower'])
@pytest.mark.parametrize('index', [2, 'all'])
def test_solve_fast_refuses_one_non_finite_bound_after_a_good_cycle(index, which):
    alloc = TensionAllocator()
    x, status = alloc.solve_fast(J, np.array([3.5, 0.3]), np.zeros(6), np.ones(6), 6)
    assert status == 'optimal'
    bounds = {'lower': np.zeros(6), 'upper': np.ones(6)}
    bad = np.nan if which == 'upper' else -np.inf
    if index == 'all':
        bounds[which][:] = bad
    else:
        bounds[which][index] = bad
    with pytest.raises(InputError, match=which):
        alloc.solve_fast(J, np.array([3.5, 0.3]), bounds['lower'], bounds['upper'], 6)
    np.testing.assert_array_equal(alloc.x_prev, x)      # the refused cycle changed nothing


def test_solve_fast_refuses_one_infinite_lower_bound_even_when_daqp_would_answer(fake_model):
    # a warm model answers whatever its bounds (here: a finite answer with a success flag), so the bounds
    # are checked before it is asked: one lower bound of -inf among finite ones is refused
    alloc = TensionAllocator()
    x, status = alloc.solve_fast(J, np.array([3.5, 0.3]), np.zeros(6), np.ones(6), 6)
    assert status == 'optimal'
    fake_model.x_override = lambda x: np.full(6, 0.5)
    lower = np.zeros(6)
    lower[4] = -np.inf
    with pytest.raises(InputError, match='lower'):
        alloc.solve_fast(J, np.array([3.5, 0.3]), lower, np.ones(6), 6)
    np.testing.assert_array_equal(alloc.x_prev, x)


def test_one_zero_width_bound_among_free_ones_is_solved_exactly():
    # one fixed entry (lower == upper) next to free ones: still an exact optimum
    lo, hi = np.zeros(6), np.ones(6)
    lo[4] = hi[4] = 0.5
    res = allocate(AllocationProblem(matrix=J, wrench=[3.5, 0.3], lower=lo, upper=hi, n_cables=6), settings=SETTINGS)
    assert res.status == 'optimal' and res.x[4] == 0.5
    np.testing.assert_allclose(J @ res.x, [3.5, 0.3], atol=1e-9)


@pytest.mark.parametrize('rows', [2, 1])
def test_fixed_entries_are_substituted_when_every_full_qp_solver_fails(fake_model, monkeypatch, rows):
    # DAQP (warm and fresh) and quadprog refuse the full QP; with a zero-width bound the allocator
    # substitutes the fixed entry and solves the reduced QP (5 free entries, 1 or 2 rows) with DAQP
    lo, hi = np.zeros(6), np.ones(6)
    lo[4] = hi[4] = 0.5
    prob = AllocationProblem(matrix=J[:rows], wrench=[3.5, 0.3][:rows], lower=lo, upper=hi, n_cables=6)
    expected = allocate(prob, settings=SETTINGS).x
    fake_model.flag = -6
    real_solve = daqp.solve

    def full_qp_fails(H, f, A, bu, bl, sense, **kwargs):
        if len(sense) == 6 + rows:
            return np.full(6, 0.25), 0.0, -6, {'iterations': 0}
        return real_solve(H, f, A, bu, bl, sense, **kwargs)

    def quadprog_fails(*args, **kwargs):
        raise ValueError('matrix G is not positive definite')

    monkeypatch.setattr(daqp, 'solve', full_qp_fails)
    monkeypatch.setattr(quadprog, 'solve_qp', quadprog_fails)
    res = TensionAllocator(settings=SETTINGS).solve(prob)
    assert (res.status, res.solver) == ('optimal', 'daqp_reduced')
    assert 'fixed entries substituted' in res.message
    np.testing.assert_allclose(res.x, expected, atol=1e-9)


# ------------------------------------------------------------------------------------------------
# more answers of a solver that the allocator must not pass on, and paths it must not take
# ------------------------------------------------------------------------------------------------

def test_an_answer_above_an_upper_bound_in_one_entry_is_rejected(monkeypatch):
    # x_0 = 1.02 (upper bound 1), the free entries 3 and 5 make up for it so that J x = w still holds
    # and every other entry stays inside its bounds: only the upper-bound check can refuse it
    x_opt = reference_optimum()
    bad = x_opt.copy()
    bad[0] += 0.02
    bad[[3, 5]] += np.linalg.solve(J[:, [3, 5]], -0.02 * J[:, 0])
    assert np.allclose(J @ bad, [3.5, 0.3], atol=1e-14) and bad[0] == pytest.approx(1.02)
    assert np.all(bad[1:] >= 0.0) and np.all(bad[1:] <= 1.0)
    quadprog_answers(monkeypatch, bad)
    res = TensionAllocator('quadprog', settings=SETTINGS).solve(problem())
    assert res.status == 'optimal' and res.solver == 'daqp'
    assert 'quadprog: answer rejected' in res.message
    np.testing.assert_allclose(res.x, reference_optimum(), atol=1e-9)


def test_an_answer_of_the_wrong_length_is_rejected(monkeypatch):
    quadprog_answers(monkeypatch, reference_optimum()[:5])
    res = TensionAllocator('quadprog', settings=SETTINGS).solve(problem())
    assert res.status == 'optimal' and res.solver == 'daqp' and 'quadprog: answer rejected' in res.message
    np.testing.assert_allclose(res.x, reference_optimum(), atol=1e-9)


def test_a_hot_answer_within_the_scaled_tolerance_is_kept_on_the_hot_path(fake_model):
    # residual 2.2e-9 N: above the absolute tolerance 1e-9, below 1e-9 * |b|_inf = 3.5e-9: accepted as is
    shift = np.array([0.0, 0.0, 0.0, 2e-9, 0.0, 0.0])
    fake_model.x_override = lambda x: x - shift
    res = TensionAllocator(settings=SETTINGS).solve(problem())
    assert (res.status, res.solver, res.message) == ('optimal', 'daqp', '')
    assert 1e-9 < res.residual.wrench < 3.5e-9


def test_a_wrench_beyond_reach_but_not_absurd_is_met_as_closely_as_the_bounds_allow():
    # 3 kN off each edge of the AWS polygon (reach ~7 N): far outside, yet below the 1e3 * reach at
    # which a wrench is scaled down to its direction. The achieved wrench is the point of the AWS
    # nearest to the request (bounded least squares, scipy's BVLS), on the edge, not at a vertex.
    from scipy.optimize import lsq_linear
    for j in (0, 3, 5):
        g = J[:, j]
        n = np.array([g[1], -g[0]]) / np.linalg.norm(g)
        up = (J.T @ n) > 0
        mid = J[:, up].sum(axis=1) - (g if up[j] else 0.0) + 0.5 * g      # middle of the edge along g
        w = mid + 3000.0 * n
        nearest = J @ lsq_linear(J, w, bounds=(0.0, 1.0), method='bvls', tol=1e-12).x
        np.testing.assert_allclose(nearest, mid, atol=1e-9)
        res = allocate(problem(tuple(w)), settings=SETTINGS)
        assert res.status == 'infeasible_least_violation'
        np.testing.assert_allclose(J @ res.x, nearest, atol=1e-8)


def test_a_zero_width_bound_solved_by_the_chosen_solver_stays_its_answer():
    # the reduced problem is the way out only when the full QP fails
    lo, hi = np.zeros(6), np.ones(6)
    lo[4] = hi[4] = 0.5
    res = TensionAllocator('quadprog', settings=SETTINGS).solve(
        AllocationProblem(matrix=J, wrench=[3.5, 0.3], lower=lo, upper=hi, n_cables=6))
    assert (res.status, res.solver) == ('optimal', 'quadprog') and 'fixed entries' not in res.message
    assert res.x[4] == 0.5


def test_a_partly_non_finite_least_violation_answer_is_not_sent(monkeypatch):
    alloc = TensionAllocator(settings=SETTINGS)
    first = alloc.solve(problem())

    def one_nan(self, ws, b):
        x = np.full(ws.m, 0.5)
        x[2] = np.nan
        return x, 'infeasible_least_violation', 'fake', None, ''

    monkeypatch.setattr(TensionAllocator, '_least_violation', one_nan)
    res = alloc.solve(problem((50.0, 0.3)))                      # infeasible: least violation
    assert res.solver == 'hold' and 'non-finite answer' in res.message
    assert np.all(np.isfinite(res.x))
    np.testing.assert_allclose(res.x, first.x, atol=1e-12)


def test_an_invalid_request_reports_a_sane_solve_time():
    alloc = TensionAllocator(settings=SETTINGS)
    for kwargs in ({'matrix': J, 'wrench': [np.nan, 0.3], 'lower': np.zeros(6), 'upper': np.ones(6),
                    'n_cables': 6},
                   {'matrix': J, 'wrench': [3.5, 0.3], 'lower': np.zeros(6), 'upper': np.ones(6), 'n_cables': 6,
                    'no_such_field': 1}):
        res = alloc.solve_safe(**kwargs)
        assert res.status == 'invalid_input'
        assert 0.0 <= res.solve_time < 5.0


def test_a_stage_two_answer_that_gives_up_wrench_is_not_taken(fake_model):
    # an infeasible request: stage 1 finds the nearest achievable wrench, stage 2 must keep it. The
    # warm DAQP model answers half of its solution with a success flag; that loses wrench against
    # stage 1, so the next stage-2 solver (a fresh DAQP) gives the answer
    from scipy.optimize import lsq_linear
    fake_model.x_override = lambda x: 0.5 * x
    w = np.array([50.0, 0.3])
    res = TensionAllocator(settings=SETTINGS).solve(problem(tuple(w)))
    nearest = J @ lsq_linear(J, w, bounds=(0.0, 1.0), method='bvls', tol=1e-12).x
    assert res.status == 'infeasible_least_violation' and res.solver.startswith('two_stage:')
    np.testing.assert_allclose(J @ res.x, nearest, atol=1e-8)


def test_coming_back_to_a_problem_shape_drops_its_rate_term():
    # the rate term pulls toward the previous command of the same shape; after a problem of another
    # shape there is none, so the answer is the rate-free optimum (that of a fresh allocator)
    settings = AllocationSettings(tension_reference=SETTINGS.tension_reference, rate_weight=5.0)
    alloc = TensionAllocator(settings=settings)
    alloc.solve(problem((3.5, 0.3)))
    moved = alloc.solve(problem((2.5, -0.2)))                                # rate term active
    fresh = TensionAllocator(settings=settings).solve(problem((2.5, -0.2)))
    assert np.abs(moved.x - fresh.x).max() > 1e-3
    alloc.solve(AllocationProblem(matrix=J[:1], wrench=[3.0], lower=np.zeros(6), upper=np.ones(6), n_cables=6))
    back = alloc.solve(problem((2.5, -0.2)))
    assert back.status == 'optimal'
    np.testing.assert_allclose(back.x, fresh.x, atol=1e-9)


# ------------------------------------------------------------------------------------------------
# results, validation edges and the lean kernel path
# ------------------------------------------------------------------------------------------------

def test_every_array_of_a_result_is_read_only():
    res = TensionAllocator(settings=SETTINGS).solve(problem())
    for name in ('x', 'tensions', 'slider_forces', 'achieved_wrench'):
        arr = getattr(res, name)
        assert not arr.flags.writeable, name
        with pytest.raises(ValueError):
            arr[0] = 7.0


def test_an_invalid_request_with_fewer_columns_than_the_held_command_holds_nothing():
    # the previous command has 6 entries; a refused request names 2 columns: neither size fits the
    # other, so nothing is held (empty arrays), whichever of the two is the longer
    alloc = TensionAllocator(settings=SETTINGS)
    alloc.solve(problem())
    res = alloc.solve_safe(matrix=J[:, :2], wrench=[1.0, 0.0], lower=[1.0, 0.0], upper=[0.0, 1.0], n_cables=2,
                           columns=('a', 'b'))
    assert res.status == 'invalid_input' and 'lower[0]' in res.message
    assert res.x.shape == (0,) and res.tensions.shape == (0,) and res.columns == ()
    same = alloc.solve_safe(matrix=J, wrench=[3.5, np.nan], lower=np.zeros(6), upper=np.ones(6), n_cables=6,
                            columns=tuple('abcdef'))
    assert same.columns == tuple('abcdef') and same.x.shape == (6,)


def test_equality_names_must_match_the_rows_in_number_both_ways():
    base = dict(matrix=J, wrench=[3.5, 0.3], lower=np.zeros(6), upper=np.ones(6), n_cables=6,
                equality_matrix=np.ones((1, 6)), equality_rhs=[3.0])
    assert AllocationProblem(**base, equality_names=('row',)).equality_names == ('row',)
    for names in ((), ('a', 'b')):
        with pytest.raises(InputError, match=r'equality_names: expected 1 names, got %d' % len(names)):
            AllocationProblem(**base, equality_names=names)


def test_a_problem_of_slider_forces_only_has_zero_cables():
    prob = AllocationProblem(matrix=J[:, :2], wrench=[1.0, 0.0], lower=np.zeros(2), upper=np.ones(2), n_cables=0)
    assert prob.n_cables == 0 and prob.n_sliders == 2
    assert prob.columns == ('slider_force1', 'slider_force2')
    res = allocate(prob)
    assert res.status == 'optimal' and res.tensions.shape == (0,)
    np.testing.assert_allclose(res.slider_forces, [0.5, 0.5], atol=1e-12)   # x1 + x2 = 1, x1 - x2 = 0
    for bad in (-1, 3):
        with pytest.raises(InputError, match=r'n_cables: expected an int in \[0, 2\]'):
            AllocationProblem(matrix=J[:, :2], wrench=[1.0, 0.0], lower=np.zeros(2), upper=np.ones(2),
                              n_cables=bad)


def test_an_absurd_wrench_on_strong_actuators_ends_at_the_vertex_of_its_direction():
    # bounds of 1 kN: the largest producible wrench norm is ~7 kN, so 1e20 N is absurd and is solved in its
    # direction. Far out in a direction u the nearest point of the wrench polygon is the vertex maximising
    # u . (J x): x_i at its upper bound where (J^T u)_i > 0, at its lower bound otherwise
    u = np.array([0.8, 0.6])
    res = TensionAllocator(settings=SETTINGS).solve(
        AllocationProblem(matrix=J, wrench=1e20 * u, lower=np.zeros(6), upper=np.full(6, 1000.0), n_cables=6))
    assert res.status == 'infeasible_least_violation'
    np.testing.assert_allclose(res.x, np.where(J.T @ u > 0, 1000.0, 0.0), atol=1e-6)


def test_the_kernel_path_sets_up_once_and_then_skips_the_general_solve(monkeypatch):
    from rcdpr_ros.core.wrench import WrenchKernel
    robot = load_robot('lab_4prpr')
    kernel = WrenchKernel(robot, 'world')
    alloc = TensionAllocator()
    calls = []
    real = alloc.solve_fast

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(alloc, 'solve_fast', counting)
    rhs = np.zeros(kernel.equality_matrix.shape[0])
    for k, pose in enumerate(([0.0, 0.0, 0.0], [0.01, 0.0, 0.02], [0.02, -0.01, 0.0])):
        kernel.update(pose)
        for e in (None, rhs, list(rhs)):
            x, st = alloc.solve_kernel(kernel, [5.0 + k, 1.0, 0.1], e)
            assert st == 'optimal' and alloc.last_solver == 'daqp'
            np.testing.assert_allclose(kernel.matrix @ x, [5.0 + k, 1.0, 0.1], atol=1e-8)
    assert len(calls) == 1          # the first call sets up; the other eight take the lean path


def test_ok_is_a_flag_of_the_status():
    good = allocate(problem(), settings=SETTINGS)
    bad = allocate(problem((50.0, 0.3)), settings=SETTINGS)
    assert good.ok is True and bad.ok is False
    assert (good.status, bad.status) == ('optimal', 'infeasible_least_violation')


def test_a_residual_equal_to_the_tolerance_is_accepted(monkeypatch):
    # one cable, one row, no wrench: x = 1e-9 leaves a residual of exactly 1e-9 = feasibility_tolerance * 1
    prob = AllocationProblem(matrix=[[1.0]], wrench=[0.0], lower=[0.0], upper=[1.0], n_cables=1)
    x = np.array([1e-9])
    assert np.linalg.norm(prob.matrix @ x - prob.wrench) == 1e-9
    quadprog_answers(monkeypatch, x)
    res = TensionAllocator('quadprog').solve(prob)
    assert (res.status, res.solver, res.message) == ('optimal', 'quadprog', '')
    assert res.x[0] == 1e-9


def test_one_equality_row_of_one_entry_is_kept_and_an_empty_one_means_none():
    one = AllocationProblem(matrix=[[1.0, 1.0]], wrench=[2.0], lower=[0.0, -5.0], upper=[5.0, 5.0], n_cables=1,
                            equality_matrix=[[1.0, -1.0]], equality_rhs=[1.0])
    assert one.equality_matrix.shape == (1, 2)
    np.testing.assert_allclose(allocate(one).x, [1.5, 0.5], atol=1e-12)          # T + F = 2, T - F = 1
    single = AllocationProblem(matrix=[[1.0]], wrench=[0.5], lower=[0.0], upper=[1.0], n_cables=1,
                               equality_matrix=[[2.0]], equality_rhs=[1.0])
    assert single.equality_matrix.shape == (1, 1) and single.equality_rhs.shape == (1,)
    for empty in (np.zeros((0, 6)), np.zeros((6, 0)), np.zeros((0, 0))):
        prob = AllocationProblem(matrix=J, wrench=[3.5, 0.3], lower=np.zeros(6), upper=np.ones(6), n_cables=6,
                                 equality_matrix=empty)
        assert prob.equality_matrix.shape == (0, 6) and prob.equality_rhs.shape == (0,)


def test_the_default_slider_force_weight_equals_the_tension_weight():
    # min T^2 + w_f F^2 subject to T + F = 2 (T_ref = 0): T = 2 w_f / (1 + w_f), so T = F = 1 for w_f = 1
    prob = AllocationProblem(matrix=[[1.0, 1.0]], wrench=[2.0], lower=[0.0, -5.0], upper=[5.0, 5.0], n_cables=1)
    res = allocate(prob, settings=AllocationSettings(tension_reference=0.0))
    np.testing.assert_allclose(res.x, [1.0, 1.0], atol=1e-12)
    assert res.objective == pytest.approx(2.0, rel=1e-12)
    heavy = allocate(prob, settings=AllocationSettings(tension_reference=0.0, slider_force_weight=3.0))
    np.testing.assert_allclose(heavy.x, [1.5, 0.5], atol=1e-12)


@pytest.mark.parametrize('side', ['upper', 'lower'])
def test_an_entry_exactly_at_the_edge_of_the_active_band_is_active(monkeypatch, side):
    # bounds [0, 1]: the active band is 1e-9 * (1 + 1) = 2e-9 N wide; an answer exactly that far inside a
    # bound still counts as at the bound, one ulp further inside does not
    band = 1e-9 * (1.0 + 1.0)
    edge = 1.0 - band if side == 'upper' else 0.0 + band
    inside = np.nextafter(edge, 0.5)
    for x, active in ((edge, True), (inside, False)):
        prob = AllocationProblem(matrix=[[1.0]], wrench=[x], lower=[0.0], upper=[1.0], n_cables=1)
        quadprog_answers(monkeypatch, np.array([x]))
        res = TensionAllocator('quadprog').solve(prob)
        assert (res.solver, res.x[0]) == ('quadprog', x)
        assert (res.active_upper if side == 'upper' else res.active_lower) == ((0,) if active else ())


def test_a_hot_answer_with_a_residual_exactly_at_the_scaled_tolerance_is_kept(fake_model):
    # |b|_inf = 2 and feasibility_tolerance 2^-30: the scaled tolerance is 2^-29, above the absolute one.
    # The warm model answers 2 + 2^-29 (residual exactly 2^-29): kept, on the hot path; one ulp more is not
    settings = AllocationSettings(feasibility_tolerance=2.0 ** -30)
    prob = AllocationProblem(matrix=[[1.0]], wrench=[2.0], lower=[0.0], upper=[5.0], n_cables=1)
    fake_model.x_override = lambda x: np.array([2.0 + 2.0 ** -29])
    res = TensionAllocator(settings=settings).solve(prob)
    assert (res.status, res.solver, res.message) == ('optimal', 'daqp', '')
    assert res.x[0] == 2.0 + 2.0 ** -29 and res.residual.wrench == 2.0 ** -29
    fake_model.x_override = lambda x: np.array([np.nextafter(2.0 + 2.0 ** -29, 3.0)])
    res = TensionAllocator(settings=settings).solve(prob)
    assert res.status == 'optimal' and res.message != '' and res.x[0] == pytest.approx(2.0, abs=1e-12)
