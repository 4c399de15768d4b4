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
