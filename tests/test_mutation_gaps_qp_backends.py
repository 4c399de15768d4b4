"""QP backends (``core.qp_backends``) on answers no real solver hands back in the other tests: an
equality residual just inside and just outside its scaled tolerance, and an OSQP answer whose status
is not "solved". The solvers are faked at module level (``daqp.solve``, ``osqp.OSQP``)."""
import types

import daqp
import numpy as np
import osqp
import pytest

from rcdpr_ros.core.allocation import AllocationProblem, TensionAllocator
from rcdpr_ros.core.qp_backends import least_squares_with_equalities
from test_mutation_gaps_allocation import FakeModel


@pytest.mark.parametrize('residual, accepted', [(7e-9, True), (9e-9, False)])
def test_the_equality_residual_tolerance_scales_with_the_rows_and_the_answer(monkeypatch, residual, accepted):
    # E = [1, 3], e = 4, x ~ (1, 1): the tolerance is 1e-9 * (1 + |e| + max|E| * max|x|) = 8e-9
    J, w = np.array([[1.0, -1.0]]), np.array([0.0])
    E, e = np.array([[1.0, 3.0]]), np.array([4.0])
    lo, hi = np.zeros(2), np.full(2, 2.0)
    answer = np.array([1.0 + residual, 1.0])

    def fake_solve(*args, **kwargs):
        return answer.copy(), 0.0, 1, {'iterations': 1}

    monkeypatch.setattr(daqp, 'solve', fake_solve)
    x = least_squares_with_equalities(J, w, E, e, lo, hi)
    if accepted:
        np.testing.assert_array_equal(x, answer)
    else:
        assert x is None


class _InaccurateOsqp:
    """``osqp.OSQP`` whose answers are real but say "solved inaccurate" (status 2)."""

    real = osqp.OSQP

    def __init__(self, *args, **kwargs):
        self._solver = self.real(*args, **kwargs)

    def setup(self, *args, **kwargs):
        return self._solver.setup(*args, **kwargs)

    def update(self, *args, **kwargs):
        return self._solver.update(*args, **kwargs)

    def solve(self, *args, **kwargs):
        res = self._solver.solve(*args, **kwargs)
        return types.SimpleNamespace(x=np.array(res.x, dtype=float),
                                     info=types.SimpleNamespace(status_val=2, iter=res.info.iter))


def test_an_osqp_answer_that_is_not_solved_is_not_used(monkeypatch):
    J = np.array([[1.0, 1.0, 1.0, 1.0], [1.0, -1.0, 0.5, -0.5]])
    prob = AllocationProblem(matrix=J, wrench=[2.0, 0.1], lower=np.zeros(4), upper=np.ones(4), n_cables=4)
    good = TensionAllocator('osqp').solve(prob)
    assert good.solver == 'osqp' and good.status == 'optimal'
    monkeypatch.setattr(osqp, 'OSQP', _InaccurateOsqp)
    res = TensionAllocator('osqp').solve(prob)
    assert res.status == 'optimal' and res.solver != 'osqp'
    assert 'osqp: failed' in res.message
    np.testing.assert_allclose(J @ res.x, [2.0, 0.1], atol=1e-8)


@pytest.mark.parametrize('offset, found', [(-5e-10, True), (-2e-9, False)])
def test_the_null_space_method_takes_a_fixed_entry_within_its_bound_tolerance(offset, found):
    # x_0 has no null-space freedom (h_0 = 0) and must equal b_0 = offset, just below its lower bound 0;
    # the tolerance of that bound is 1e-12 * (1 + max(|lower|, |upper|)) = 1e-12 * 1001 ~ 1e-9
    from rcdpr_ros.core.qp_backends import nullspace_solution
    A = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    x = nullspace_solution(A, [offset, 1.0], [0.0, 0.0, 0.0], [1000.0, 1.0, 1.0], np.ones(3), [0.0, 0.5, 0.5])
    if found:
        np.testing.assert_allclose(x, [0.0, 0.5, 0.5], atol=1e-15)      # clipped onto the bound
    else:
        assert x is None


def test_the_null_space_method_takes_a_fixed_entry_exactly_at_its_upper_tolerance():
    # x_0 = b_0 = 1 + 2e-12, the upper bound 1 plus its tolerance 1e-12 * (1 + 1) to the last bit
    from rcdpr_ros.core.qp_backends import nullspace_solution
    A = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    edge = 1.0 + 1e-12 * (1.0 + 1.0)
    x = nullspace_solution(A, [edge, 1.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], np.ones(3), [0.0, 0.5, 0.5])
    np.testing.assert_allclose(x, [1.0, 0.5, 0.5], atol=1e-15)        # clipped onto the bound
    assert nullspace_solution(A, [np.nextafter(edge, 2.0), 1.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], np.ones(3),
                              [0.0, 0.5, 0.5]) is None


def test_the_equality_least_squares_gives_daqp_a_proximal_term_scaled_by_the_hessian(monkeypatch):
    # H = 2 J^T J has the largest diagonal entry 2 * 2^2 = 8: the proximal weight is 1e-3 * 8, with
    # 5000 iterations (five times DAQP's default) and the allocator's primal tolerance
    from rcdpr_ros.core.qp_backends import DAQP_PRIMAL_TOL
    seen = {}
    real = daqp.solve

    def recording(*args, **kwargs):
        seen.update(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(daqp, 'solve', recording)
    J, w = np.array([[2.0, 0.0, 1.0], [0.0, 1.0, 1.0]]), np.array([3.0, 1.0])
    E, e = np.array([[1.0, -1.0, 0.0]]), np.array([0.5])
    x = least_squares_with_equalities(J, w, E, e, np.zeros(3), np.full(3, 5.0))
    assert seen == {'eps_prox': 1e-3 * 8.0, 'primal_tol': DAQP_PRIMAL_TOL, 'iter_limit': 5000}
    np.testing.assert_allclose(E @ x, e, atol=1e-9)
    np.testing.assert_allclose(J @ x, w, atol=1e-7)             # feasible here: the wrench is met


class _SetupSays(FakeModel):
    """The allocator tests' ``daqp.Model`` wrapper, whose ``setup`` reports the exit flag ``flag``."""

    setup_flag = -1

    def setup(self, *args, **kwargs):
        super().setup(*args, **kwargs)
        return _SetupSays.setup_flag


@pytest.mark.parametrize('flag', [-1, -3])
def test_a_persistent_model_whose_setup_reports_failure_is_not_used(monkeypatch, flag):
    J = np.array([[1.0, 1.0, 1.0, 1.0], [1.0, -1.0, 0.5, -0.5]])
    prob = AllocationProblem(matrix=J, wrench=[2.0, 0.1], lower=np.zeros(4), upper=np.ones(4), n_cables=4)
    good = TensionAllocator().solve(prob)
    assert (good.solver, good.status) == ('daqp', 'optimal')
    monkeypatch.setattr(_SetupSays, 'setup_flag', flag)
    monkeypatch.setattr(daqp, 'Model', _SetupSays)
    res = TensionAllocator().solve(prob)
    assert res.message.startswith('daqp: ')          # the hot path says why it was not used
    np.testing.assert_allclose(res.x, good.x, atol=1e-8)


class _RecordingOsqp:
    """``osqp.OSQP`` that records the keywords of every ``update``."""

    real = osqp.OSQP
    updates: list = []

    def __init__(self, *args, **kwargs):
        self._solver = self.real(*args, **kwargs)

    def setup(self, *args, **kwargs):
        return self._solver.setup(*args, **kwargs)

    def update(self, **kwargs):
        _RecordingOsqp.updates.append(sorted(kwargs))
        return self._solver.update(**kwargs)

    def solve(self, *args, **kwargs):
        return self._solver.solve(*args, **kwargs)


def test_osqp_gets_a_new_hessian_only_when_it_changed(monkeypatch):
    from rcdpr_ros.core.allocation import AllocationSettings
    monkeypatch.setattr(_RecordingOsqp, 'updates', [])
    monkeypatch.setattr(osqp, 'OSQP', _RecordingOsqp)
    J = np.array([[1.0, 1.0, 1.0, 1.0], [1.0, -1.0, 0.5, -0.5]])
    alloc = TensionAllocator('osqp', AllocationSettings(rate_weight=0.5))
    for k in range(3):     # no rate term at first (no previous command), then the same Hessian twice
        res = alloc.solve(AllocationProblem(matrix=J, wrench=[2.0 + 0.1 * k, 0.1], lower=np.zeros(4),
                                            upper=np.ones(4), n_cables=4))
        assert (res.solver, res.status) == ('osqp', 'optimal')
    assert _RecordingOsqp.updates == [['Ax', 'Px', 'l', 'q', 'u'], ['Ax', 'l', 'q', 'u']]


def test_a_singular_value_exactly_at_the_rank_tolerance_does_not_count():
    # singular values 1 and 1e-10 = rank_tol * s_max to the last bit: rank 1, not the m - 1 = 2 the
    # null-space method needs; one ulp above the tolerance it counts
    from rcdpr_ros.core.errors import InputError
    from rcdpr_ros.core.qp_backends import nullspace_solution
    for small, rank in ((1e-10, 1), (np.nextafter(1e-10, 1.0), 2)):
        A = np.array([[1.0, 0.0, 0.0], [0.0, small, 0.0]])
        assert np.linalg.svd(A, compute_uv=False)[1] == small
        args = (A, [0.5, 0.0], np.zeros(3), np.ones(3), np.ones(3), np.full(3, 0.5))
        if rank == 1:
            with pytest.raises(InputError, match='got rank 1'):
                nullspace_solution(*args)
        else:
            np.testing.assert_allclose(nullspace_solution(*args), [0.5, 0.0, 0.5], atol=1e-12)
