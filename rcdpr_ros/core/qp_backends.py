r"""QP backends of the allocator: ``min 0.5 x'Hx + f'x  s.t.  A x = b, lo <= x <= hi`` on preallocated data.

:class:`QpBuffers` holds one problem shape (``d`` wrench rows, ``r`` slider rows, ``m`` actuators,
``n`` cables) in preallocated arrays that :class:`~rcdpr_ros.core.allocation.TensionAllocator` fills
per solve. Every backend reads it and a constraint target ``b`` (p,) and returns
``(x or None, code, iterations or None, note)`` with ``code`` one of :data:`OK`, :data:`INFEASIBLE`,
:data:`FAILED` (never raises). :data:`BACKENDS` maps the solver names of the allocator to them (as
``qpsolvers.solvers`` does); ``'qpsolvers:<name>'`` reaches any solver of qpsolvers
(:func:`backend`); :func:`solver_problem` is the one check of a solver name.

The persistent DAQP model (:func:`daqp_persistent`) is the hot path of the control loop; the other
functions are the fallbacks and the two reference methods (exact null space, Pott's closed form)
plus the bounded least squares of the least-violation answer.
"""
from __future__ import annotations

import functools
import math
import warnings
from typing import Any, Callable

import daqp  # the default solver, imported with the module so no control cycle pays for it
import numpy as np
import scipy.linalg
import scipy.optimize  # least-violation fallback (lsq_linear), imported for the same reason

from .errors import ConfigError, InputError

#: DAQP primal feasibility tolerance: bound violations of the raw solution stay below it (the final
#: clip then removes them); tested down to the lab robot's 100 N scale without cycling.
DAQP_PRIMAL_TOL = 1e-12
#: OSQP absolute and relative tolerances of the persistent solver (polishing on).
OSQP_EPS = 1e-10
#: OSQP iterations between step-size (rho) updates (deterministic, instead of OSQP's timing-based default).
OSQP_RHO_INTERVAL = 25
DAQP_OK = (1, 2)
DAQP_INFEASIBLE = -1
_EQUALITY_SENSE = 5
#: Result codes of a backend.
OK, INFEASIBLE, FAILED = 0, 1, 2
#: Change mask of :meth:`QpBuffers.load`: the Hessian (rate term switched) / the linear term changed.
H_CHANGED, F_CHANGED = 1, 2
#: Prefix of the solver names that go through qpsolvers.
QPSOLVERS_PREFIX = 'qpsolvers:'


def nullspace_solution(A: Any, b: Any, lower: Any, upper: Any, weights: Any, target: Any,
                       rank_tol: float = 1e-10) -> np.ndarray | None:
    r"""Exact minimiser with a single redundant direction (the 1-DOF null-space method).

    Minimises ``sum(weights * (x - target)**2)`` s.t. ``A x = b`` and ``lower <= x <= upper`` when
    ``A`` (p, m) has rank ``m - 1``: ``x = x_p + lam h`` with ``x_p`` the minimum-norm solution and ``h``
    the null vector; the bounds give an interval for ``lam``; the unconstrained optimum
    ``lam* = -sum(w h (x_p - t)) / sum(w h^2)`` clipped into the interval is exact (1-D convex problem).

    Returns
    -------
    ndarray (m,) or None
        ``None`` when ``b`` is outside the range of ``A`` or the interval is empty (infeasible).

    Raises
    ------
    InputError
        ``A`` does not have exactly one redundant direction.
    """
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    w, t = np.asarray(weights, dtype=float), np.asarray(target, dtype=float)
    p, m = A.shape
    u, s, vt = np.linalg.svd(A)
    rank = int(np.sum(s > rank_tol * max(s[0], 1e-300))) if s.size else 0
    if rank != m - 1:
        raise InputError(f'A: the null-space method needs rank m - 1 = {m - 1}, got rank {rank}')
    h = vt[-1]
    xp = vt[:rank].T @ ((u[:, :rank].T @ b) / s[:rank])
    scale = max(1.0, float(np.max(np.abs(b)))) if b.size else 1.0
    if not np.linalg.norm(A @ xp - b) <= 1e-9 * scale:     # (NaN-safe)
        return None
    tol = 1e-12 * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
    moving = np.abs(h) > 1e-14
    if np.any((xp[~moving] < lo[~moving] - tol[~moving]) | (xp[~moving] > hi[~moving] + tol[~moving])):
        return None
    hm = h[moving]
    a1, a2 = (lo[moving] - xp[moving]) / hm, (hi[moving] - xp[moving]) / hm
    lam_lo, lam_hi = float(np.max(np.minimum(a1, a2))), float(np.min(np.maximum(a1, a2)))
    if lam_lo > lam_hi + 1e-12 * (1.0 + abs(lam_lo) + abs(lam_hi)):
        return None
    lam_star = -float(np.sum(w * h * (xp - t))) / float(np.sum(w * h * h))
    lam = min(max(lam_star, lam_lo), lam_hi) if lam_lo <= lam_hi else 0.5 * (lam_lo + lam_hi)
    return np.minimum(np.maximum(xp + lam * h, lo), hi)


def closed_form_solution(A: Any, b: Any, lower: Any, upper: Any, weights: Any = None,
                         target: Any = None, improved: bool = True,
                         tol: float = 1e-9) -> np.ndarray | None:
    r"""Pott's closed-form force distribution, optionally the improved variant.

    Closed form: ``x = t + W^{-1/2} (A W^{-1/2})^+ (b - A t)``, the minimiser of
    ``sum(w (x - t)^2)`` s.t. ``A x = b`` without bounds (Pott's ``T = T_m + W^+ (w - W T_m)`` for unit
    weights and ``t = T_m = (T_min + T_max)/2``). Improved: while some entry violates its bounds, fix the
    most violating one (relative to its range) at that bound and solve the reduced system again; give
    up when fewer free entries than constraint rows remain.

    Returns
    -------
    ndarray (m,) or None
        A feasible point (objective >= the QP optimum), or ``None`` when the method finds none.
    """
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    p, m = A.shape
    w = np.ones(m) if weights is None else np.asarray(weights, dtype=float)
    t = 0.5 * (lo + hi) if target is None else np.asarray(target, dtype=float)
    x = t.copy()
    free = np.ones(m, dtype=bool)
    span = np.where(hi > lo, hi - lo, 1.0)
    scale = max(1.0, float(np.max(np.abs(b)))) if b.size else 1.0
    bound_tol = 1e-12 * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
    while True:
        af = A[:, free]
        rhs = b - A[:, ~free] @ x[~free] - af @ t[free]
        sq = 1.0 / np.sqrt(w[free])
        z = np.linalg.lstsq(af * sq, rhs, rcond=None)[0]
        x[free] = t[free] + sq * z
        if not np.linalg.norm(A @ x - b) <= tol * scale:     # (NaN-safe)
            return None
        viol = np.maximum(lo - x, x - hi)
        viol = np.where(free & (viol > bound_tol), viol / span, 0.0)
        if not np.any(viol > 0.0):
            return np.minimum(np.maximum(x, lo), hi)
        if not improved or int(free.sum()) - 1 < p:
            return None
        i = int(np.argmax(viol))
        x[i] = lo[i] if x[i] < lo[i] else hi[i]
        free[i] = False


def bounded_least_squares(A: Any, b: Any, lower: Any, upper: Any) -> tuple:
    """``argmin ||A x - b||^2`` s.t. ``lower <= x <= upper`` (stage 1 of the least-violation answer).

    DAQP on the normal equations with proximal regularisation (exact for the singular Hessian), then
    ``scipy.optimize.lsq_linear`` (BVLS, then TRF) as fallbacks. Fixed entries (``lower == upper``) are
    eliminated first.

    Returns
    -------
    x : ndarray (m,) or None
        ``None`` only when every method failed.
    method : str
    """
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    fixed = lo >= hi
    x = np.where(fixed, lo, 0.0)
    free = ~fixed
    if not np.any(free):
        return x, 'fixed'
    af = np.ascontiguousarray(A[:, free])
    bf = b - A[:, fixed] @ lo[fixed]
    lof, hif = lo[free], hi[free]
    xf, method = _bounded_lsq_daqp(af, bf, lof, hif), 'daqp_prox'
    if xf is None:
        xf, method = _bounded_lsq_scipy(af, bf, lof, hif)
    if xf is None:
        return None, 'failed'
    x[free] = xf
    return np.minimum(np.maximum(x, lo), hi), method


def _bounded_lsq_daqp(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    m = A.shape[1]
    H = 2.0 * (A.T @ A)
    f = -2.0 * (A.T @ b)
    eps = 1e-3 * max(float(np.max(np.diag(H))), 1e-12)
    try:
        x, _, flag, _ = daqp.solve(H, f, np.zeros((0, m)), hi.copy(), lo.copy(), np.zeros(m, dtype=np.int32),
                                   eps_prox=eps, primal_tol=DAQP_PRIMAL_TOL, iter_limit=5000)
    except Exception:  # noqa: BLE001 - any solver failure falls back to scipy
        return None
    if flag not in DAQP_OK or not np.all(np.isfinite(x)):
        return None
    return np.asarray(x, dtype=float)


def least_squares_with_equalities(J: np.ndarray, w: np.ndarray, E: np.ndarray, e: np.ndarray,
                                  lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """``argmin ||J x - w||^2`` s.t. ``E x = e``, ``lo <= x <= hi`` (DAQP, proximal); ``None`` if infeasible.

    Runs every least-violation cycle, so the numpy calls are kept few (methods and dot products instead
    of ``np.linalg.norm`` / ``np.all(np.isfinite(...))``, which cost microseconds each at this size).
    """
    m, r = J.shape[1], E.shape[0]
    H = J.T @ J
    H *= 2.0
    f = J.T @ w
    f *= -2.0
    eps = 1e-3 * max(float(H.diagonal().max()), 1e-12)
    sense = np.full(m + r, _EQUALITY_SENSE, dtype=np.int32)
    sense[:m] = 0
    try:
        x, _, flag, _ = daqp.solve(H, f, np.ascontiguousarray(E), np.concatenate([hi, e]),
                                   np.concatenate([lo, e]), sense, eps_prox=eps, primal_tol=DAQP_PRIMAL_TOL,
                                   iter_limit=5000)
    except Exception:  # noqa: BLE001 - fall back to the weighted problem
        return None
    if flag not in DAQP_OK:
        return None
    x = np.array(x, dtype=float)
    if not np.isfinite(x).all():
        return None
    np.maximum(x, lo, out=x)
    np.minimum(x, hi, out=x)
    res = E @ x - e
    scale = 1.0 + math.sqrt(float(np.dot(e, e))) + max(float(E.max()), -float(E.min())) * float(np.abs(x).max())
    if not math.sqrt(float(np.dot(res, res))) <= 1e-9 * scale:     # (NaN-safe)
        return None
    return x


def _bounded_lsq_scipy(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple:
    for method in ('bvls', 'trf'):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter('ignore')
                res = scipy.optimize.lsq_linear(A, b, bounds=(lo, hi), method=method, tol=1e-13, lsq_solver='exact')
        except Exception:  # noqa: BLE001 - try the next method
            continue
        if np.all(np.isfinite(res.x)):
            return np.asarray(res.x, dtype=float), f'lsq_linear_{method}'
    return None, 'failed'


class QpBuffers:
    """Preallocated data of one problem shape: ``d`` wrench rows, ``r`` slider rows, ``m`` actuators,
    ``n`` cables. ``A``, ``bu`` and ``bl`` are views of one flat buffer (one sum checks them all).

    ``settings`` is an :class:`~rcdpr_ros.core.allocation.AllocationSettings` (its ``vectors(n, k)``
    and ``rate_weight``). The buffers also keep the persistent solver objects of this shape.
    """

    def __init__(self, d: int, r: int, m: int, n: int, settings: Any):
        self.key = (d, r, m, n)
        self.d, self.r, self.m, self.n = d, r, m, n
        p = self.p = d + r
        self.buf = np.zeros(p * m + 2 * (m + p))
        self.A = self.buf[:p * m].reshape(p, m)
        self.bu = self.buf[p * m:p * m + m + p]
        self.bl = self.buf[p * m + m + p:]
        self.hi, self.lo = self.bu[:m], self.bl[:m]
        self.b = self.bu[m:]
        self.weights, ref, self.max_step = settings.vectors(n, m - n)
        self.rate_weight = settings.rate_weight
        self.ref_from_bounds = ref is None
        self.ref = np.zeros(m)
        if ref is not None:
            self.ref[:n] = ref
        self.lower, self.upper = np.zeros(m), np.zeros(m)   # actuator bounds (not rate-limited)
        self._lower_bytes = self._upper_bytes = b''
        self.bounds_consistent = True       # finite and lower <= upper (see load)
        self._actuator_bounds_loaded = False
        self.active_tol = np.zeros(m)
        self.bound_mag = np.zeros(m)            # max(|lower|, |upper|) of the actuator bounds
        self.stage2_bu, self.stage2_bl = np.zeros(m + p), np.zeros(m + p)   # least-violation stage 2
        self.hdiag = self.weights.copy()        # effective weights w (+ w_rate)
        self.H = np.diag(2.0 * self.hdiag)
        self.f = -2.0 * self.weights * self.ref
        self.rate_loaded = False
        self.sense = np.concatenate([np.zeros(m, dtype=np.int32),
                                     np.full(p, _EQUALITY_SENSE, dtype=np.int32)])
        self.x_prev: np.ndarray | None = None      # last command of this shape
        self.x_prev_used: np.ndarray | None = None  # previous command the current solve used
        self.daqp_model = None
        self.osqp = None

    def load(self, matrix, wrench, lower, upper, eq_matrix, eq_rhs, x_prev) -> int:
        """Copy one problem into the buffers.

        Returns a change mask: ``H_CHANGED`` (rate term switched on or off) and ``F_CHANGED``.
        Bound-derived data (midpoint reference, active-bound tolerance) is recomputed only when the
        bound values change (byte comparison, well under a microsecond).
        """
        d, m = self.d, self.m
        A, bu = self.A, self.bu
        A[:d] = matrix
        bu[m:m + d] = wrench
        if self.r:
            A[d:] = eq_matrix
            if eq_rhs is None:     # like AllocationProblem: no right-hand side means zeros (not NaN)
                bu[m + d:] = 0.0
            else:
                bu[m + d:] = eq_rhs
        self.bl[m:] = bu[m:]
        changed = 0
        lb, ub = lower.tobytes(), upper.tobytes()
        bounds_changed = lb != self._lower_bytes or ub != self._upper_bytes
        if bounds_changed:
            self.lower[:] = lower
            self.upper[:] = upper
            self._lower_bytes, self._upper_bytes = self.lower.tobytes(), self.upper.tobytes()
            # finite and lower <= upper (NaN fails both); checked only when the bound values change
            self.bounds_consistent = bool(np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))
                                          and np.all(self.lower <= self.upper))
            self.bound_mag = np.maximum(np.abs(self.lower), np.abs(self.upper))
            self.active_tol = 1e-9 * (1.0 + self.bound_mag)
            if self.ref_from_bounds:
                n = self.n
                self.ref[:n] = 0.5 * (self.lower[:n] + self.upper[:n])
                changed |= F_CHANGED
        lo, hi = self.lo, self.hi
        if x_prev is not None and self.max_step is not None:
            step = self.max_step
            np.subtract(x_prev, step, out=lo)
            np.maximum(lo, self.lower, out=lo)
            np.minimum(lo, self.upper, out=lo)
            np.add(x_prev, step, out=hi)
            np.minimum(hi, self.upper, out=hi)
            np.maximum(hi, self.lower, out=hi)
            self._actuator_bounds_loaded = False
        elif bounds_changed or not self._actuator_bounds_loaded:
            lo[:] = self.lower
            hi[:] = self.upper
            self._actuator_bounds_loaded = True
        rate = x_prev is not None and self.rate_weight > 0.0
        if rate != self.rate_loaded:
            self.hdiag = self.weights + self.rate_weight if rate else self.weights.copy()
            self.H = np.diag(2.0 * self.hdiag)
            self.rate_loaded = rate
            changed |= H_CHANGED | F_CHANGED
        if rate or changed:
            # f = -2 (w ref + w_rate x_prev)
            np.multiply(self.weights, self.ref, out=self.f)
            if rate:
                self.f += self.rate_weight * x_prev
            self.f *= -2.0
            changed |= F_CHANGED
        return changed

    def target(self) -> np.ndarray:
        """Minimiser of the objective without constraints: ``-f / H_ii``."""
        return -self.f / (2.0 * self.hdiag)

    def objective(self, x: np.ndarray) -> float:
        """Objective ``sum(w (x - ref)^2)`` plus ``w_rate |x - x_prev|^2`` when the rate term applied."""
        dx = x - self.ref
        value = float(np.dot(self.weights * dx, dx))
        if self.rate_loaded and self.x_prev_used is not None:
            dx = x - self.x_prev_used
            value += self.rate_weight * float(np.dot(dx, dx))
        return value


def daqp_fresh(ws: QpBuffers, b: np.ndarray) -> tuple:
    """Solve the QP of ``ws`` with equality rhs ``b`` by a fresh (non-persistent) DAQP call; ``(x, flag,
    iterations)``."""
    bu = np.concatenate([ws.hi, b])
    bl = np.concatenate([ws.lo, b])
    try:
        x, _, flag, info = daqp.solve(ws.H, ws.f, np.ascontiguousarray(ws.A), bu, bl, ws.sense,
                                      primal_tol=DAQP_PRIMAL_TOL)
    except Exception:  # noqa: BLE001
        return None, FAILED, None
    if flag in DAQP_OK:
        return x, OK, int(info['iterations'])
    return None, (INFEASIBLE if flag == DAQP_INFEASIBLE else FAILED), int(info['iterations'])


def daqp_warm(ws: QpBuffers, b: np.ndarray) -> tuple:
    """The persistent DAQP model with only the constraint targets replaced by ``b`` (least-violation
    stage 2: same ``H``, ``f``, ``A`` and bounds as the cycle's QP, warm active set). Drops the model on
    any failure; ``(None, FAILED, None)`` when there is none."""
    model = ws.daqp_model
    if model is None:
        return None, FAILED, None
    m = ws.m
    bu, bl = ws.stage2_bu, ws.stage2_bl     # workspace-owned, like the buffers of the hot path
    bu[:m] = ws.hi
    bu[m:] = b
    bl[:m] = ws.lo
    bl[m:] = b
    try:
        model.update(bupper=bu, blower=bl)
        x, _, flag, info = model.solve()
    except Exception:  # noqa: BLE001
        ws.daqp_model = None
        return None, FAILED, None
    if flag in DAQP_OK:
        return x, OK, int(info['iterations'])
    ws.daqp_model = None
    return None, FAILED, None


def quadprog_solve(ws: QpBuffers, b: np.ndarray) -> tuple:
    """Solve the QP of ``ws`` with equality rhs ``b`` with quadprog; ``(x, flag, iterations)``."""
    import quadprog
    m, p = ws.m, ws.p
    C = np.empty((m, p + 2 * m))
    C[:, :p] = ws.A.T
    C[:, p:p + m] = np.eye(m)
    C[:, p + m:] = -np.eye(m)
    rhs = np.concatenate([b, ws.lo, -ws.hi])
    try:
        res = quadprog.solve_qp(ws.H, -ws.f, C, rhs, p)
    except ValueError as exc:
        return None, (INFEASIBLE if 'inconsistent' in str(exc) else FAILED), None
    except Exception:  # noqa: BLE001
        return None, FAILED, None
    return np.asarray(res[0], dtype=float), OK, int(res[3][0])


def reduced_solve(ws: QpBuffers, b: np.ndarray) -> tuple:
    """Stage 2 of a degenerate problem: the QP with fixed entries (``lo == hi``) substituted and linearly
    dependent equality rows dropped (rank-revealing QR), solved by DAQP.

    Zero-width bounds make the equality rows of the full QP dependent (e.g. a passive slider with zero
    force limits and a cable fixed at 0 N); DAQP and quadprog can then refuse a problem whose target
    ``b`` (``A x1`` of stage 1) is consistent by construction. ``(x, code, iterations)`` like the others.
    """
    free = ws.hi > ws.lo
    x = ws.lo.copy()
    if not np.any(free):
        return x, OK, 0
    a_free = ws.A[:, free]
    rhs = b - ws.A[:, ~free] @ ws.lo[~free]
    keep = np.zeros(0, dtype=int)
    if a_free.shape[0]:
        _, r, piv = scipy.linalg.qr(a_free.T, mode='economic', pivoting=True)
        diag = np.abs(np.diag(r))
        rank = int(np.sum(diag > 1e-12 * max(1.0, float(diag.max(initial=0.0)))))
        keep = np.sort(piv[:rank])
    k = int(np.sum(free))
    sense = np.zeros(k + keep.size, dtype=np.int32)
    sense[k:] = _EQUALITY_SENSE
    try:   # (DAQP: the first k bounds are simple bounds, then the rows of A)
        xf, _, flag, info = daqp.solve(ws.H[np.ix_(free, free)], ws.f[free], np.ascontiguousarray(a_free[keep]),
                                       np.concatenate([ws.hi[free], rhs[keep]]),
                                       np.concatenate([ws.lo[free], rhs[keep]]), sense,
                                       primal_tol=DAQP_PRIMAL_TOL)
    except Exception:  # noqa: BLE001
        return None, FAILED, None
    if flag not in DAQP_OK:
        return None, FAILED, int(info['iterations'])
    x[free] = xf
    return x, OK, int(info['iterations'])


def osqp_solve(ws: QpBuffers, b: np.ndarray, changed: int) -> tuple:
    """Solve the QP of ``ws`` with equality rhs ``b`` with OSQP; ``(x, flag, iterations)``."""
    import osqp
    import scipy.sparse as sp
    m, p = ws.m, ws.p
    data = np.empty((p + 1, m))
    data[:p] = ws.A
    data[p] = 1.0
    ax = data.ravel(order='F')
    lo = np.concatenate([b, ws.lo])
    hi = np.concatenate([b, ws.hi])
    try:
        if ws.osqp is None:
            indices = np.concatenate([np.r_[np.arange(p), p + j] for j in range(m)]).astype(np.int64)
            indptr = np.arange(0, (p + 1) * (m + 1), p + 1, dtype=np.int64)
            a_mat = sp.csc_matrix((ax, indices, indptr), shape=(p + m, m))
            P = sp.csc_matrix(sp.diags(2.0 * ws.hdiag))
            solver = osqp.OSQP()
            # adaptive_rho_interval: a fixed step-size update cadence. The default (0) times the
            # updates by the setup time, which here left some 8-variable robot problems stalled at
            # max_iter (primal residual 6e-2) and made the iterations machine-dependent.
            solver.setup(P, ws.f.copy(), a_mat, lo, hi, eps_abs=OSQP_EPS, eps_rel=OSQP_EPS,
                         eps_prim_inf=1e-9, eps_dual_inf=1e-9, polishing=True, polish_refine_iter=10,
                         max_iter=50000, adaptive_rho_interval=OSQP_RHO_INTERVAL, warm_starting=True,
                         verbose=False)
            ws.osqp = solver
        else:
            kwargs = {'q': ws.f.copy(), 'l': lo, 'u': hi, 'Ax': ax}
            if changed & H_CHANGED:
                kwargs['Px'] = 2.0 * ws.hdiag
            ws.osqp.update(**kwargs)
        res = ws.osqp.solve(raise_error=False)
    except Exception:  # noqa: BLE001
        ws.osqp = None
        return None, FAILED, None
    status = int(res.info.status_val)
    it = int(res.info.iter)
    if status == 1 and res.x is not None and np.all(np.isfinite(res.x)):
        return np.array(res.x, dtype=float), OK, it
    ws.osqp = None  # start clean next time
    return None, (INFEASIBLE if status in (3, 4) else FAILED), it


def qpsolvers_solve(ws: QpBuffers, b: np.ndarray, name: str, initvals) -> tuple:
    """Solve the QP of ``ws`` with equality rhs ``b`` through qpsolvers solver ``name``; ``(x, flag, None)``."""
    import qpsolvers
    try:
        prob = qpsolvers.Problem(ws.H.copy(), ws.f.copy(), A=ws.A.copy(), b=b.copy(), lb=ws.lo.copy(),
                                 ub=ws.hi.copy())
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            sol = qpsolvers.solve_problem(prob, solver=name, initvals=initvals)
    except Exception:  # noqa: BLE001
        return None, FAILED, None
    if sol.x is None or not sol.found or not np.all(np.isfinite(sol.x)):
        return None, FAILED, None
    return np.asarray(sol.x, dtype=float), OK, None


def daqp_persistent(ws: QpBuffers, changed: int) -> tuple:
    """The hot path: the persistent DAQP model of ``ws`` updated in place and solved warm.

    Returns ``(x, flag, iterations)``: ``x`` (m,) clipped into ``[lo, hi]``, or ``None`` on any trouble
    (then ``flag`` is DAQP's exit flag, or ``None`` when it raised or gave NaN). An infeasible problem
    leaves the model usable (same answers as a fresh model, tested): it is kept warm for the
    least-violation stage 2 and the next cycle; any other failure drops it.
    """
    model = ws.daqp_model
    try:
        if model is None:
            model = daqp.Model()
            settings = model.settings
            settings['primal_tol'] = DAQP_PRIMAL_TOL
            model.settings = settings
            flag = model.setup(ws.H, ws.f, ws.A, ws.bu, ws.bl, ws.sense)
            flag = flag[0] if isinstance(flag, tuple) else flag
            if flag < 0:
                return None, flag, None
            ws.daqp_model = model
        elif changed & H_CHANGED:
            model.update(H=ws.H, f=ws.f, A=ws.A, bupper=ws.bu, blower=ws.bl)
        elif changed:
            model.update(f=ws.f, A=ws.A, bupper=ws.bu, blower=ws.bl)
        else:
            model.update(A=ws.A, bupper=ws.bu, blower=ws.bl)
        x, _, flag, info = model.solve()
    except Exception:  # noqa: BLE001 - numerical trouble goes to the general path
        ws.daqp_model = None
        return None, None, None
    if flag not in DAQP_OK:
        if flag != DAQP_INFEASIBLE:
            ws.daqp_model = None
        return None, flag, None
    np.maximum(x, ws.lo, out=x)
    np.minimum(x, ws.hi, out=x)
    s = float(np.dot(x, x))
    if s - s != 0.0:           # NaN survives the clip
        ws.daqp_model = None
        return None, None, None
    return x, flag, info['iterations']


def _nullspace(ws: QpBuffers, b: np.ndarray, changed: int) -> tuple:
    try:
        x = nullspace_solution(ws.A, b, ws.lo, ws.hi, ws.hdiag, ws.target())
    except InputError:
        return None, FAILED, None, 'nullspace: not one redundant direction'
    except Exception:  # noqa: BLE001
        return None, FAILED, None, ''
    return x, (OK if x is not None else INFEASIBLE), None, ''


def _closed_form(ws: QpBuffers, b: np.ndarray, changed: int) -> tuple:
    try:
        x = closed_form_solution(ws.A, b, ws.lo, ws.hi, ws.hdiag, ws.target())
    except Exception:  # noqa: BLE001
        x = None
    if x is None:
        return None, FAILED, None, 'closed_form: no feasible point found'
    return x, OK, None, ''


def _noted(solve: Callable, with_changes: bool = False) -> Callable:
    """``solve`` with the backend signature ``(ws, b, changed) -> (x, code, iterations, note)``."""
    @functools.wraps(solve)
    def run(ws: QpBuffers, b: np.ndarray, changed: int) -> tuple:
        return (*(solve(ws, b, changed) if with_changes else solve(ws, b)), '')
    return run


#: Solver name -> backend ``(ws, b, changed) -> (x or None, code, iterations or None, note)``.
BACKENDS: dict = {
    'daqp': _noted(daqp_fresh),
    'quadprog': _noted(quadprog_solve),
    'osqp': _noted(osqp_solve, with_changes=True),
    'nullspace': _nullspace,
    'closed_form': _closed_form,
}
#: Solver names accepted by the allocator (plus ``'qpsolvers:<name>'``).
SOLVERS = tuple(BACKENDS)
#: Exact solvers tried, in this order, when the chosen one fails (each at most once).
FALLBACKS = ('daqp', 'quadprog')


def solver_problem(name: Any) -> str | None:
    """Why ``name`` is not a solver name of the allocator, or ``None`` (no import of qpsolvers)."""
    if isinstance(name, str) and (name in BACKENDS or (name.startswith(QPSOLVERS_PREFIX)
                                                       and len(name) > len(QPSOLVERS_PREFIX))):
        return None
    return f'{name!r} is not one of {list(SOLVERS)} or "{QPSOLVERS_PREFIX}<name>"'


def check_solver(name: Any) -> str:
    """``name`` when it is a solver name whose solver is installed; raises :class:`ConfigError` otherwise."""
    problem = solver_problem(name)
    if problem is not None:
        raise ConfigError(f'solver: {problem}')
    if name.startswith(QPSOLVERS_PREFIX):
        import qpsolvers
        sub = name[len(QPSOLVERS_PREFIX):]
        if sub not in qpsolvers.available_solvers:
            raise ConfigError(f'solver: {name!r}: qpsolvers has no solver {sub!r} installed '
                              f'(available: {qpsolvers.available_solvers})')
    return name


def backend(name: str) -> Callable:
    """The backend of a (checked) solver name; ``'qpsolvers:<name>'`` warm-starts from ``ws.x_prev``."""
    if name.startswith(QPSOLVERS_PREFIX):
        sub = name[len(QPSOLVERS_PREFIX):]

        def run(ws: QpBuffers, b: np.ndarray, changed: int) -> tuple:
            return (*qpsolvers_solve(ws, b, sub, ws.x_prev), '')
        return run
    return BACKENDS[name]
