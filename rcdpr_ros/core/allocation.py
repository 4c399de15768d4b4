r"""Tension distribution of an r-CDPR: a small real-time QP across cable tensions and slider forces.

Problem
-------
Variables ``x = [T (n cables); F (k active sliders)]`` (N), ``m = n + k``, in the column order of
:attr:`~rcdpr_ros.core.wrench.WrenchJacobian.columns`.

.. math::

    \min_x\; \|T - T_{ref}\|^2_{W_t} + \|F\|^2_{W_f} + w_{rate}\,\|x - x_{prev}\|^2

    \text{s.t.}\quad J x = w_{des}, \qquad E x = \mu \odot a_{des}, \qquad
    \underline{x} \le x \le \overline{x}

* ``J`` (d, m) maps actuator forces to the platform wrench (d = 3 rows ``f_x, f_y, m_z`` for the planar
  robot, in the platform or world frame chosen when the Jacobian was built). In the ``statics``
  formulation the slider columns of ``J`` are zero and the rows ``E`` (one per active or passive slider)
  hold each carriage in equilibrium, ``F_j - c_i T_i = m_j a_j`` (``a_j`` the desired slider
  acceleration: this is how the allocator holds the platform while it repositions a slider). The
  ``paper`` formulation has nonzero slider columns and no ``E`` rows.
* Bounds are the actuator limits intersected with the rate limit ``|x - x_prev| <= max_step``. Where
  the two do not overlap (the previous command lies more than ``max_step`` outside the actuator
  interval) the actuator bound wins and the entry moves as far towards ``x_prev`` as the actuator
  interval allows: the window is clipped into the actuator interval,
  ``lo = clip(x_prev - max_step, lower, upper)``, ``hi = clip(x_prev + max_step, lower, upper)``.
* ``T_ref`` defaults to the middle of the tension interval (Pott's ``T_m``), the slider-force reference
  is 0; the rate term only applies once a previous command exists.

Failure semantics (the contract)
--------------------------------
* Invalid input (NaN/inf, wrong shapes, ``lower > upper``, bad settings) raises
  :class:`~rcdpr_ros.core.errors.InputError` / :class:`~rcdpr_ros.core.errors.ConfigError` naming the
  field: at :class:`AllocationProblem` construction, or in :meth:`TensionAllocator.solve_fast`.
  :meth:`TensionAllocator.solve_safe` never raises those: it returns ``status='invalid_input'`` with the
  previous command held (empty arrays when there is none of the right size).
* Numerical trouble never raises. The returned ``x`` is always finite and inside its (rate-limited)
  bounds: a final clip plus a finiteness check guard every path.
* An infeasible ``w_des`` gives the least-violation answer (``status='infeasible_least_violation'``),
  lexicographically: stage 1 is the bounded least-squares problem
  ``min ||J x - w||^2 s.t. E x = e, bounds`` (slider equilibrium kept exact: an unbalanced carriage
  would move; only if those rows cannot be met within the bounds, ``min ||D (A x - b)||^2`` with
  ``A = [J; E]`` and the rows weighted ``EQUALITY_ROW_PRIORITY`` times), stage 2 is the original objective with ``b``
  replaced by ``A x*``; if stage 2 fails, the stage-1 ``x*`` is returned.
* Fallback order: the chosen solver -> the other exact active-set solvers (DAQP, quadprog, cold) ->
  two-stage least violation (stage 1 by DAQP with proximal regularisation, then
  ``scipy.optimize.lsq_linear`` BVLS, then TRF; stage 2 by the cycle's persistent DAQP model with
  only the targets replaced, then a fresh DAQP, then quadprog) -> hold the previous command clipped
  to the bounds (or the reference when there is none). An infeasible cycle keeps the persistent DAQP
  model warm (its answers equal a fresh model's).
* ``status`` is ``'optimal'`` when an exact solver met ``A x = b`` (within
  ``feasibility_tolerance * max(1, |b|_inf)``) and minimised the objective;
  ``'infeasible_least_violation'`` otherwise.

Solvers
-------
``'daqp'`` (default, persistent :class:`daqp.Model`, warm-started active set), ``'quadprog'``,
``'osqp'`` (persistent :class:`osqp.OSQP` object updated in place, warm start, ``eps_abs = eps_rel =
1e-10``, polishing), ``'qpsolvers:<name>'`` (any solver through :func:`qpsolvers.solve_problem`),
and two exact/closed-form references: ``'nullspace'`` (exact when the constraint matrix has a single
redundant direction, e.g. 4 cables on 3 DOF with every slider row) and ``'closed_form'`` (Pott's improved
closed form, a feasible but in general sub-optimal heuristic). When ``'nullspace'`` does not apply or
``'closed_form'`` finds no feasible point, the DAQP path is used and ``result.solver`` says so.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import Any, NamedTuple

import daqp  # the default solver, imported with the module so no control cycle pays for it
import numpy as np
import scipy.optimize  # least-violation fallback (lsq_linear), imported for the same reason

from .errors import ConfigError, InputError, RcdprError

STATUS_OPTIMAL = 'optimal'
STATUS_INFEASIBLE = 'infeasible_least_violation'
#: Requested wrenches beyond this multiple of the largest producible wrench norm are scaled down (kept in
#: direction) before the least-violation stage.
ABSURD_WRENCH_RATIO = 1e3
#: Weight of the slider-equilibrium rows relative to the wrench rows in the least-violation stage.
EQUALITY_ROW_PRIORITY = 1e3
STATUS_INVALID = 'invalid_input'
STATUSES = (STATUS_OPTIMAL, STATUS_INFEASIBLE, STATUS_INVALID)

#: Solver names accepted by :class:`TensionAllocator` (plus ``'qpsolvers:<name>'``).
SOLVERS = ('daqp', 'quadprog', 'osqp', 'nullspace', 'closed_form')
#: DAQP primal feasibility tolerance: bound violations of the raw solution stay below it (the final
#: clip then removes them); tested down to the lab robot's 100 N scale without cycling.
DAQP_PRIMAL_TOL = 1e-12
#: OSQP absolute and relative tolerances of the persistent solver (polishing on).
OSQP_EPS = 1e-10
#: OSQP iterations between step-size (rho) updates (deterministic, instead of OSQP's timing-based default).
OSQP_RHO_INTERVAL = 25
_DAQP_OK = (1, 2)
_DAQP_INFEASIBLE = -1
_EQUALITY_SENSE = 5


# --------------------------------------------------------------------------------------------------
# settings
# --------------------------------------------------------------------------------------------------

def _float_or_tuple(value: Any, name: str, *, positive: bool = False, nonnegative: bool = False):
    """A finite float or a tuple of finite floats; raises ConfigError naming ``name``."""
    if isinstance(value, (bool, np.bool_)):
        raise ConfigError(f'AllocationSettings.{name}: expected a number or a sequence, got {value!r}')
    if isinstance(value, (int, float, np.integer, np.floating)):
        values, out = (float(value),), float(value)
    else:
        try:
            values = tuple(float(v) for v in value)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f'AllocationSettings.{name}: expected a number or a sequence of numbers, '
                              f'got {value!r}') from exc
        if not values:
            raise ConfigError(f'AllocationSettings.{name}: empty sequence')
        out = values
    for v in values:
        if not math.isfinite(v):
            raise ConfigError(f'AllocationSettings.{name}: must be finite, got {value!r}')
        if positive and v <= 0.0:
            raise ConfigError(f'AllocationSettings.{name}: must be > 0, got {value!r}')
        if nonnegative and v < 0.0:
            raise ConfigError(f'AllocationSettings.{name}: must be >= 0, got {value!r}')
    return out


@dataclass(frozen=True)
class AllocationSettings:
    """Objective and limits of the allocator; validated on construction (ConfigError names the field).

    Attributes
    ----------
    tension_reference : float, sequence of n floats or None
        ``T_ref`` (N). ``None`` (default): the middle of each cable's tension interval.
    tension_weight : float or sequence of n floats
        ``W_t`` diagonal (1/N^2 scale), > 0.
    slider_force_weight : float or sequence of k floats
        ``W_f`` diagonal, > 0.
    rate_weight : float
        ``w_rate`` >= 0 of ``||x - x_prev||^2``; only active once a previous command exists.
    max_step : float, sequence of m floats or None
        Largest change of each actuator force per solve (N), > 0; ``None`` disables the rate limit.
    feasibility_tolerance : float
        Residual ``||A x - b||`` (relative to ``max(1, |b|_inf)``) below which the wrench and slider rows
        count as met, > 0.
    """

    tension_reference: float | tuple | None = None
    tension_weight: float | tuple = 1.0
    slider_force_weight: float | tuple = 1.0
    rate_weight: float = 0.0
    max_step: float | tuple | None = None
    feasibility_tolerance: float = 1e-9

    def __post_init__(self) -> None:
        if self.tension_reference is not None:
            object.__setattr__(self, 'tension_reference',
                               _float_or_tuple(self.tension_reference, 'tension_reference'))
        object.__setattr__(self, 'tension_weight',
                           _float_or_tuple(self.tension_weight, 'tension_weight', positive=True))
        object.__setattr__(self, 'slider_force_weight',
                           _float_or_tuple(self.slider_force_weight, 'slider_force_weight', positive=True))
        rate = _float_or_tuple(self.rate_weight, 'rate_weight', nonnegative=True)
        if isinstance(rate, tuple):
            raise ConfigError(f'AllocationSettings.rate_weight: expected one number, got {self.rate_weight!r}')
        object.__setattr__(self, 'rate_weight', rate)
        if self.max_step is not None:
            object.__setattr__(self, 'max_step', _float_or_tuple(self.max_step, 'max_step', positive=True))
        tol = _float_or_tuple(self.feasibility_tolerance, 'feasibility_tolerance', positive=True)
        if isinstance(tol, tuple):
            raise ConfigError('AllocationSettings.feasibility_tolerance: expected one number, '
                              f'got {self.feasibility_tolerance!r}')
        object.__setattr__(self, 'feasibility_tolerance', tol)

    def vectors(self, n_cables: int, n_sliders: int) -> tuple:
        """Per-column weights, tension reference and step limits for ``n`` cables and ``k`` sliders.

        Returns
        -------
        weights : ndarray, (m,)
        tension_reference : ndarray (n,) or None
            ``None`` means the middle of the tension bounds.
        max_step : ndarray (m,) or None

        Raises
        ------
        ConfigError
            A sequence setting whose length does not match the problem.
        """
        def expand(value, size, name):
            if isinstance(value, tuple):
                if len(value) != size:
                    raise ConfigError(f'AllocationSettings.{name}: has {len(value)} entries, the problem '
                                      f'needs {size}')
                return np.array(value, dtype=float)
            return np.full(size, float(value))

        weights = np.concatenate([expand(self.tension_weight, n_cables, 'tension_weight'),
                                  expand(self.slider_force_weight, n_sliders, 'slider_force_weight')])
        ref = None if self.tension_reference is None else \
            expand(self.tension_reference, n_cables, 'tension_reference')
        step = None if self.max_step is None else expand(self.max_step, n_cables + n_sliders, 'max_step')
        return weights, ref, step


# --------------------------------------------------------------------------------------------------
# problem
# --------------------------------------------------------------------------------------------------

def _as_float_array(value: Any, name: str, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f'{name}: not numeric ({value!r})') from exc
    if arr.ndim != ndim:
        raise InputError(f'{name}: expected a {ndim}-D array, got shape {arr.shape}')
    if not np.all(np.isfinite(arr)):
        bad = arr[~np.isfinite(arr)].ravel()[0]
        raise InputError(f'{name}: contains non-finite value {bad}')
    return arr


def _check_shape(arr: np.ndarray, shape: tuple, name: str) -> None:
    if arr.shape != shape:
        raise InputError(f'{name}: expected shape {shape}, got {arr.shape}')


@dataclass(frozen=True, eq=False)
class AllocationProblem:
    r"""One allocation problem, validated on construction (InputError names the field).

    Attributes
    ----------
    matrix : ndarray, (d, m)
        Platform wrench per unit actuator force (``J``; d = 3 for the planar robot).
    wrench : ndarray, (d,)
        Desired platform wrench ``w_des`` (N, N, N m), same frame as ``matrix``.
    lower, upper : ndarray, (m,)
        Actuator bounds (N), finite, ``lower <= upper``.
    n_cables : int
        Number of tension columns (the first ``n_cables`` of ``x``).
    equality_matrix : ndarray, (r, m)
        Slider-equilibrium rows ``E`` (empty by default).
    equality_rhs : ndarray, (r,)
        ``E x`` target, ``equality_mass * a_des`` (zeros by default).
    columns : tuple of str
        Actuator names (default ``cable1.., slider_force1..``).
    equality_names : tuple of str
        Names of the ``E`` rows.
    x_prev : ndarray (m,) or None
        Previous command for the rate limit/term; ``None`` lets :class:`TensionAllocator` use its own.
    formulation, frame : str
        Provenance of ``matrix`` (reported, not used).

    Arrays are copied and made read-only.
    """

    matrix: np.ndarray
    wrench: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    n_cables: int
    equality_matrix: np.ndarray | None = None
    equality_rhs: np.ndarray | None = None
    columns: tuple | None = None
    equality_names: tuple | None = None
    x_prev: np.ndarray | None = None
    formulation: str = 'statics'
    frame: str = 'platform'

    def __post_init__(self) -> None:
        p = 'AllocationProblem.'
        mat = _as_float_array(self.matrix, p + 'matrix', 2)
        d, m = mat.shape
        if d < 1 or m < 1:
            raise InputError(f'{p}matrix: expected a non-empty (d, m) matrix, got shape {mat.shape}')
        w = _as_float_array(self.wrench, p + 'wrench', 1)
        _check_shape(w, (d,), p + 'wrench')
        lo = _as_float_array(self.lower, p + 'lower', 1)
        _check_shape(lo, (m,), p + 'lower')
        hi = _as_float_array(self.upper, p + 'upper', 1)
        _check_shape(hi, (m,), p + 'upper')
        if np.any(lo > hi):
            i = int(np.argmax(lo > hi))
            raise InputError(f'{p}lower/upper: lower[{i}] = {lo[i]} > upper[{i}] = {hi[i]}')
        if isinstance(self.n_cables, (bool, np.bool_)) or not isinstance(self.n_cables, (int, np.integer)) \
                or not 0 <= self.n_cables <= m:
            raise InputError(f'{p}n_cables: expected an int in [0, {m}], got {self.n_cables!r}')
        if self.equality_matrix is None:
            eq = np.zeros((0, m))
        else:
            eq = _as_float_array(self.equality_matrix, p + 'equality_matrix', 2)
            if eq.size == 0:
                eq = eq.reshape(0, m)
            if eq.shape[1] != m:
                raise InputError(f'{p}equality_matrix: expected shape (r, {m}), got {eq.shape}')
        r = eq.shape[0]
        if self.equality_rhs is None:
            rhs = np.zeros(r)
        else:
            rhs = _as_float_array(np.ravel(self.equality_rhs) if np.size(self.equality_rhs) == 0
                                  else self.equality_rhs, p + 'equality_rhs', 1)
            _check_shape(rhs, (r,), p + 'equality_rhs')
        n = int(self.n_cables)
        if self.columns is None:
            cols = tuple(f'cable{i + 1}' for i in range(n)) + tuple(f'slider_force{j + 1}' for j in range(m - n))
        else:
            cols = tuple(str(c) for c in self.columns)
            if len(cols) != m:
                raise InputError(f'{p}columns: expected {m} names, got {len(cols)}')
        if self.equality_names is None:
            enames = tuple(f'equality{i + 1}' for i in range(r))
        else:
            enames = tuple(str(c) for c in self.equality_names)
            if len(enames) != r:
                raise InputError(f'{p}equality_names: expected {r} names, got {len(enames)}')
        xp = None
        if self.x_prev is not None:
            xp = _as_float_array(self.x_prev, p + 'x_prev', 1)
            _check_shape(xp, (m,), p + 'x_prev')
        for arr in (mat, w, lo, hi, eq, rhs) + ((xp,) if xp is not None else ()):
            arr.setflags(write=False)
        for name, value in (('matrix', mat), ('wrench', w), ('lower', lo), ('upper', hi), ('n_cables', n),
                            ('equality_matrix', eq), ('equality_rhs', rhs), ('columns', cols),
                            ('equality_names', enames), ('x_prev', xp),
                            ('formulation', str(self.formulation)), ('frame', str(self.frame))):
            object.__setattr__(self, name, value)

    @property
    def n_actuators(self) -> int:
        """``m``: number of variables."""
        return self.matrix.shape[1]

    @property
    def n_sliders(self) -> int:
        """``k``: number of slider-force variables."""
        return self.matrix.shape[1] - self.n_cables

    def constraint_matrix(self) -> np.ndarray:
        """``A = [J; E]``, shape (d + r, m)."""
        return np.vstack([self.matrix, self.equality_matrix])

    def constraint_rhs(self) -> np.ndarray:
        """``b = [w_des; equality_rhs]``, shape (d + r,)."""
        return np.concatenate([self.wrench, self.equality_rhs])

    def replace(self, **changes: Any) -> 'AllocationProblem':
        """A copy with some fields changed (validated again)."""
        fields = {name: getattr(self, name) for name in self.__dataclass_fields__}
        fields.update(changes)
        return AllocationProblem(**fields)

    @classmethod
    def from_jacobian(cls, jacobian: Any, wrench: Any, slider_accel: Any = None,
                      x_prev: Any = None) -> 'AllocationProblem':
        """Problem from a :class:`~rcdpr_ros.core.wrench.WrenchJacobian`.

        Parameters
        ----------
        jacobian : WrenchJacobian
        wrench : array_like, (3,)
            Desired wrench in ``jacobian.frame`` (N, N, N m).
        slider_accel : array_like, (n_sliders,), optional
            Desired acceleration of every slider of the robot (m/s^2), zero by default
            (``rhs = equality_mass * a``). Only an active slider of the ``statics`` formulation can be
            accelerated: a nonzero entry for a locked or passive slider, or any nonzero entry with the
            ``paper`` formulation, raises :class:`~rcdpr_ros.core.errors.InputError`.
        x_prev : array_like, (m,), optional
        """
        from .wrench import check_drivable_slider_accel

        rhs = None
        if slider_accel is not None:
            acc = _as_float_array(slider_accel, 'slider_accel', 1)
            rows = tuple(jacobian.equality_sliders)
            if rows:
                need = int(np.max(jacobian.equality_sliders)) + 1
                if acc.shape[0] < need:
                    raise InputError(f'slider_accel: expected one value per slider (at least {need}), '
                                     f'got shape {acc.shape}')
            # slider j's status from its equilibrium row ('active:<name>' / 'passive:<name>'); a slider
            # without a row is locked
            status = ['locked'] * acc.shape[0]
            for j, name in zip(rows, jacobian.equality_names):
                status[int(j)] = str(name).split(':', 1)[0]
            check_drivable_slider_accel(acc, jacobian.formulation, status)
            if rows:
                rhs = jacobian.equality_rhs(acc)
        n_cables = _count_cables(jacobian)
        return cls(matrix=jacobian.matrix, wrench=wrench, lower=jacobian.lower, upper=jacobian.upper,
                   n_cables=n_cables, equality_matrix=jacobian.equality_matrix, equality_rhs=rhs,
                   columns=tuple(jacobian.columns), equality_names=tuple(jacobian.equality_names),
                   x_prev=x_prev, formulation=jacobian.formulation, frame=jacobian.frame)


def _count_cables(jacobian: Any) -> int:
    """Number of tension columns of a WrenchJacobian (its geometry has one entry per cable)."""
    return int(np.shape(jacobian.geometry.lengths)[-1])


def allocation_problem(robot: Any, pose: Any, sliders: Any, wrench: Any, frame: str = 'platform',
                       formulation: str = 'statics', slider_accel: Any = None,
                       x_prev: Any = None) -> AllocationProblem:
    """Allocation problem of a robot at one configuration.

    Parameters
    ----------
    robot : Robot
    pose : array_like, (3,)
        ``(x, y, phi)`` (m, m, rad).
    sliders : array_like (k,) or None
        Slider coordinates (m); ``None``: the robot's home.
    wrench : array_like, (3,)
        Desired platform wrench ``(f_x, f_y, m_z)`` (N, N, N m) in ``frame``.
    frame : {'platform', 'world'}
    formulation : {'statics', 'paper'}
    slider_accel : array_like (k,), optional
        Desired slider accelerations (m/s^2), one per slider of the robot; zero by default. Nonzero
        entries are allowed only for active sliders in the ``statics`` formulation (InputError
        otherwise, see :meth:`AllocationProblem.from_jacobian`).
    x_prev : array_like (m,), optional
    """
    from .wrench import wrench_jacobian  # wrench imports kinematics; keep this module importable alone

    jac = wrench_jacobian(robot, pose, sliders, formulation=formulation, frame=frame)
    if slider_accel is not None:
        acc = _as_float_array(slider_accel, 'slider_accel', 1)
        _check_shape(acc, (robot.n_sliders,), 'slider_accel')
    return AllocationProblem.from_jacobian(jac, wrench, slider_accel=slider_accel, x_prev=x_prev)


# --------------------------------------------------------------------------------------------------
# result
# --------------------------------------------------------------------------------------------------

class Residual(NamedTuple):
    """Constraint errors of a solution (Euclidean norms)."""

    wrench: float
    """``||J x - w_des||`` (N, N m mixed)."""
    equality: float
    """``||E x - equality_rhs||`` (N)."""


@dataclass(eq=False)
class AllocationResult:
    """Answer of one allocation (a plain dataclass: building a frozen one costs ~5 us per solve).

    Attributes
    ----------
    x : ndarray, (m,)
        Actuator forces in ``columns`` order (N); always finite and within the bounds used.
    tensions : ndarray, (n,)
    slider_forces : ndarray, (k,)
    columns : tuple of str
    achieved_wrench : ndarray, (d,)
        ``J x`` (same frame as the problem).
    residual : Residual
        Wrench error norm and equality residual norm.
    active_lower, active_upper : tuple of int
        Indices of ``x`` at their lower / upper bound (rate-limited bounds when a limit applied).
    status : str
        ``'optimal'``, ``'infeasible_least_violation'`` or ``'invalid_input'``.
    solver : str
        Method that produced ``x`` (``'daqp'``, ``'two_stage:daqp'``, ``'hold'``, ...).
    solve_time : float
        Wall time of the solve (s, ``time.perf_counter``).
    iterations : int or None
        Solver iterations where the solver reports them.
    objective : float
        Objective value of ``x`` (rate term included when it applied); NaN for ``'invalid_input'``.
    message : str
        Why a fallback was taken (empty on the normal path).
    """

    x: np.ndarray
    tensions: np.ndarray
    slider_forces: np.ndarray
    columns: tuple
    achieved_wrench: np.ndarray
    residual: Residual
    active_lower: tuple
    active_upper: tuple
    status: str
    solver: str
    solve_time: float
    iterations: int | None = None
    objective: float = float('nan')
    message: str = ''

    @property
    def active_bounds(self) -> tuple:
        """Sorted indices of every entry at a bound."""
        return tuple(sorted(self.active_lower + self.active_upper))

    @property
    def active_bound_names(self) -> tuple:
        """``'<column>:lower'`` / ``'<column>:upper'`` per active bound, in column order."""
        names = [(i, f'{self.columns[i]}:lower') for i in self.active_lower]
        names += [(i, f'{self.columns[i]}:upper') for i in self.active_upper]
        return tuple(n for _, n in sorted(names))

    @property
    def ok(self) -> bool:
        """True for ``'optimal'``."""
        return self.status == STATUS_OPTIMAL

    def as_dict(self) -> dict:
        """JSON-ready dictionary."""
        return {'status': self.status, 'solver': self.solver, 'columns': list(self.columns),
                'x': self.x.tolist(), 'tensions': self.tensions.tolist(),
                'slider_forces': self.slider_forces.tolist(),
                'achieved_wrench': self.achieved_wrench.tolist(),
                'residual': {'wrench': self.residual.wrench, 'equality': self.residual.equality},
                'active_bounds': list(self.active_bound_names), 'solve_time': self.solve_time,
                'iterations': self.iterations,
                'objective': None if math.isnan(self.objective) else self.objective,
                'message': self.message}


# --------------------------------------------------------------------------------------------------
# reference methods (exact null space, Pott's closed form) and bounded least squares
# --------------------------------------------------------------------------------------------------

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
    if flag not in _DAQP_OK or not np.all(np.isfinite(x)):
        return None
    return np.asarray(x, dtype=float)


def _least_squares_with_equalities(J: np.ndarray, w: np.ndarray, E: np.ndarray, e: np.ndarray,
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
    if flag not in _DAQP_OK:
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


# --------------------------------------------------------------------------------------------------
# QP backends: each solves  min 0.5 x'Hx + f'x  s.t.  A x = b, lo <= x <= hi  on the workspace data
# --------------------------------------------------------------------------------------------------

_OK, _INFEASIBLE, _FAILED = 0, 1, 2
H_CHANGED, F_CHANGED = 1, 2


class _Workspace:
    """Preallocated data of one problem shape: ``d`` wrench rows, ``r`` slider rows, ``m`` actuators,
    ``n`` cables. ``A``, ``bu`` and ``bl`` are views of one flat buffer (one sum checks them all)."""

    def __init__(self, d: int, r: int, m: int, n: int, settings: AllocationSettings):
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


def _daqp_fresh(ws: _Workspace, b: np.ndarray) -> tuple:
    bu = np.concatenate([ws.hi, b])
    bl = np.concatenate([ws.lo, b])
    try:
        x, _, flag, info = daqp.solve(ws.H, ws.f, np.ascontiguousarray(ws.A), bu, bl, ws.sense,
                                      primal_tol=DAQP_PRIMAL_TOL)
    except Exception:  # noqa: BLE001
        return None, _FAILED, None
    if flag in _DAQP_OK:
        return x, _OK, int(info['iterations'])
    return None, (_INFEASIBLE if flag == _DAQP_INFEASIBLE else _FAILED), int(info['iterations'])


def _daqp_warm(ws: _Workspace, b: np.ndarray) -> tuple:
    """The persistent DAQP model with only the constraint targets replaced by ``b`` (least-violation
    stage 2: same ``H``, ``f``, ``A`` and bounds as the cycle's QP, warm active set). Drops the model on
    any failure; ``(None, _FAILED, None)`` when there is none."""
    model = ws.daqp_model
    if model is None:
        return None, _FAILED, None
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
        return None, _FAILED, None
    if flag in _DAQP_OK:
        return x, _OK, int(info['iterations'])
    ws.daqp_model = None
    return None, _FAILED, None


def _quadprog_solve(ws: _Workspace, b: np.ndarray) -> tuple:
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
        return None, (_INFEASIBLE if 'inconsistent' in str(exc) else _FAILED), None
    except Exception:  # noqa: BLE001
        return None, _FAILED, None
    return np.asarray(res[0], dtype=float), _OK, int(res[3][0])


def _reduced_solve(ws: _Workspace, b: np.ndarray) -> tuple:
    """Stage 2 of a degenerate problem: the QP with fixed entries (``lo == hi``) substituted and linearly
    dependent equality rows dropped (rank-revealing QR), solved by DAQP.

    Zero-width bounds make the equality rows of the full QP dependent (e.g. a passive slider with zero
    force limits and a cable fixed at 0 N); DAQP and quadprog can then refuse a problem whose target
    ``b`` (``A x1`` of stage 1) is consistent by construction. ``(x, code, iterations)`` like the others.
    """
    import scipy.linalg
    free = ws.hi > ws.lo
    x = ws.lo.copy()
    if not np.any(free):
        return x, _OK, 0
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
        return None, _FAILED, None
    if flag not in _DAQP_OK:
        return None, _FAILED, int(info['iterations'])
    x[free] = xf
    return x, _OK, int(info['iterations'])


def _osqp_solve(ws: _Workspace, b: np.ndarray, changed: int) -> tuple:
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
        return None, _FAILED, None
    status = int(res.info.status_val)
    it = int(res.info.iter)
    if status == 1 and res.x is not None and np.all(np.isfinite(res.x)):
        return np.array(res.x, dtype=float), _OK, it
    ws.osqp = None  # start clean next time
    return None, (_INFEASIBLE if status in (3, 4) else _FAILED), it


def _qpsolvers_solve(ws: _Workspace, b: np.ndarray, name: str, initvals) -> tuple:
    import qpsolvers
    try:
        prob = qpsolvers.Problem(ws.H.copy(), ws.f.copy(), A=ws.A.copy(), b=b.copy(), lb=ws.lo.copy(),
                                 ub=ws.hi.copy())
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            sol = qpsolvers.solve_problem(prob, solver=name, initvals=initvals)
    except Exception:  # noqa: BLE001
        return None, _FAILED, None
    if sol.x is None or not sol.found or not np.all(np.isfinite(sol.x)):
        return None, _FAILED, None
    return np.asarray(sol.x, dtype=float), _OK, None


# --------------------------------------------------------------------------------------------------
# the allocator
# --------------------------------------------------------------------------------------------------

class TensionAllocator:
    """Stateful allocator for a control loop: keeps ``x_prev`` and warm solver workspaces.

    Parameters
    ----------
    solver : str
        ``'daqp'`` (default), ``'quadprog'``, ``'osqp'``, ``'nullspace'``, ``'closed_form'`` or
        ``'qpsolvers:<name>'``.
    settings : AllocationSettings, optional

    Notes
    -----
    :meth:`solve` takes a validated :class:`AllocationProblem` and returns a full
    :class:`AllocationResult`; :meth:`solve_fast` is the lean hot path (arrays in, ``(x, status)`` out);
    :meth:`solve_safe` never raises for invalid input. All three share the workspaces and ``x_prev``.
    Not thread-safe.
    """

    def __init__(self, solver: str = 'daqp', settings: AllocationSettings | None = None):
        if not isinstance(solver, str) or not (solver in SOLVERS or (solver.startswith('qpsolvers:')
                                                                     and len(solver) > len('qpsolvers:'))):
            raise ConfigError(f'solver: {solver!r} is not one of {SOLVERS} or "qpsolvers:<name>"')
        if solver.startswith('qpsolvers:'):
            import qpsolvers
            name = solver.split(':', 1)[1]
            if name not in qpsolvers.available_solvers:
                raise ConfigError(f'solver: {solver!r}: qpsolvers has no solver {name!r} installed '
                                  f'(available: {qpsolvers.available_solvers})')
        if settings is None:
            settings = AllocationSettings()
        if not isinstance(settings, AllocationSettings):
            raise ConfigError(f'settings: expected AllocationSettings, got {type(settings).__name__}')
        self._solver = solver
        self._settings = settings
        self._workspaces: dict = {}
        self._ws: _Workspace | None = None
        self.last_status: str | None = None
        self.last_iterations: int | None = None
        self.last_solver: str | None = None
        self.last_message: str = ''
        self._daqp_flag: int | None = None

    # -- state --------------------------------------------------------------------------------------
    @property
    def solver(self) -> str:
        return self._solver

    @property
    def settings(self) -> AllocationSettings:
        return self._settings

    @property
    def x_prev(self) -> np.ndarray | None:
        """Last command (copy), or ``None`` before the first solve / after :meth:`reset`."""
        ws = self._ws
        return None if ws is None or ws.x_prev is None else ws.x_prev.copy()

    def reset(self) -> None:
        """Forget the previous command and drop every solver workspace (next solve is cold)."""
        self._workspaces.clear()
        self._ws = None

    def _workspace(self, d: int, r: int, m: int, n: int) -> _Workspace:
        ws = self._ws
        key = (d, r, m, n)
        if ws is not None and ws.key == key:
            return ws
        ws = self._workspaces.get(key)
        if ws is None:
            ws = _Workspace(d, r, m, n, self._settings)
            if len(self._workspaces) >= 8:
                self._workspaces.pop(next(iter(self._workspaces)))
            self._workspaces[key] = ws
        # a previous command of another shape does not carry over
        ws.x_prev = None if ws is not self._ws else ws.x_prev
        self._ws = ws
        return ws

    # -- hot path -----------------------------------------------------------------------------------
    def solve_fast(self, matrix: np.ndarray, wrench: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                   n_cables: int, equality_matrix: np.ndarray | None = None,
                   equality_rhs: np.ndarray | None = None) -> tuple:
        """Lean solve for a control loop: float64 arrays in, ``(x, status)`` out.

        Parameters are those of :class:`AllocationProblem` (``matrix`` (d, m), ``wrench`` (d,), ``lower``
        and ``upper`` (m,), ``equality_matrix`` (r, m), ``equality_rhs`` (r,)); the previous command is
        the allocator's own; ``equality_rhs=None`` means zeros. Inputs are checked cheaply: shapes by
        the buffer copies, the bounds (finite, ``lower <= upper``) whenever their values change (a byte
        comparison otherwise), other NaN/inf lazily (only when the solver does not return a clean
        optimum are they validated in full). Invalid input raises InputError like
        :class:`AllocationProblem`, naming the field.

        Returns
        -------
        x : ndarray, (m,)
            New array, finite and within the (rate-limited) bounds.
        status : str
            ``'optimal'`` or ``'infeasible_least_violation'``; solver name, iterations and fallback
            notes are in ``last_solver``, ``last_iterations`` and ``last_message``.
        """
        try:
            d, m = matrix.shape
            r = 0 if equality_matrix is None else equality_matrix.shape[0]
            ws = self._ws
            if ws is None or ws.key != (d, r, m, n_cables):
                ws = self._workspace(d, r, m, n_cables)
            changed = ws.load(matrix, wrench, lower, upper, equality_matrix, equality_rhs, ws.x_prev)
            if not ws.bounds_consistent:   # a warm DAQP model would still answer: refuse
                raise ValueError('bounds not finite or lower > upper')
        except RcdprError:      # e.g. ConfigError: a per-column setting does not fit this problem
            raise
        except (ValueError, TypeError, AttributeError, IndexError) as exc:
            problem = AllocationProblem(matrix=matrix, wrench=wrench, lower=lower, upper=upper,
                                        n_cables=n_cables, equality_matrix=equality_matrix,
                                        equality_rhs=equality_rhs)   # raises InputError naming the field
            if isinstance(exc, AttributeError):   # lists or tuples: valid, just not arrays
                return self._solve_arrays_checked(problem)
            raise InputError(f'solve_fast: {exc}') from exc
        ws.x_prev_used = ws.x_prev
        x = self._daqp_hot(ws, changed) if self._solver == 'daqp' else None
        if x is None:
            s = float(ws.buf.sum())
            if s - s != 0.0 or np.any(ws.lo > ws.hi):
                AllocationProblem(matrix=matrix, wrench=wrench, lower=lower, upper=upper, n_cables=n_cables,
                                  equality_matrix=equality_matrix, equality_rhs=equality_rhs)
            x, status = self._solve_general(ws, changed)
        else:
            status = STATUS_OPTIMAL
        ws.x_prev = x
        self.last_status = status
        return x.copy(), status

    def _solve_arrays_checked(self, problem: AllocationProblem) -> tuple:
        result = self.solve(problem)
        return np.array(result.x), result.status

    def _daqp_hot(self, ws: _Workspace, changed: int) -> np.ndarray | None:
        """Persistent DAQP model: update + warm-started solve; ``None`` on any trouble."""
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
                    self._daqp_flag = flag
                    return None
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
            self._daqp_flag = None
            return None
        if flag not in _DAQP_OK:
            # An infeasible problem leaves the model usable (same answers as a fresh model, tested):
            # keep it warm for the least-violation stage 2 and the next cycle. Any other failure
            # starts the next solve from a clean workspace.
            if flag != _DAQP_INFEASIBLE:
                ws.daqp_model = None
            self._daqp_flag = flag
            return None
        np.maximum(x, ws.lo, out=x)
        np.minimum(x, ws.hi, out=x)
        s = float(np.dot(x, x))
        if s - s != 0.0:           # NaN survives the clip
            ws.daqp_model = None
            self._daqp_flag = None
            return None
        self.last_iterations = info['iterations']
        self.last_solver = 'daqp'
        self.last_message = ''
        return x

    # -- general path -------------------------------------------------------------------------------
    def _solve_general(self, ws: _Workspace, changed: int) -> tuple:
        """Every solver but the DAQP hot path, and the fallback chain. Never raises."""
        b = ws.b.copy()
        notes = []
        primary = self._solver
        tried = []
        x, code, it, name = None, _FAILED, None, primary
        if primary == 'daqp':
            flag = getattr(self, '_daqp_flag', None)
            self._daqp_flag = None
            code = _INFEASIBLE if flag == _DAQP_INFEASIBLE else _FAILED
            # a warm model that failed is retried cold once (the fallback loop below)
            notes.append('daqp: infeasible' if code == _INFEASIBLE else f'daqp: failed (flag {flag})')
        elif primary == 'quadprog':
            x, code, it = _quadprog_solve(ws, b)
            tried.append('quadprog')
        elif primary == 'osqp':
            x, code, it = _osqp_solve(ws, b, changed)
            tried.append('osqp')
        elif primary.startswith('qpsolvers:'):
            x, code, it = _qpsolvers_solve(ws, b, primary.split(':', 1)[1], ws.x_prev)
        elif primary == 'nullspace':
            try:
                x = nullspace_solution(ws.A, b, ws.lo, ws.hi, ws.hdiag, ws.target())
                code = _OK if x is not None else _INFEASIBLE
            except InputError:
                notes.append('nullspace: not one redundant direction')
                code = _FAILED
            except Exception:  # noqa: BLE001
                code = _FAILED
        elif primary == 'closed_form':
            try:
                x = closed_form_solution(ws.A, b, ws.lo, ws.hi, ws.hdiag, ws.target())
            except Exception:  # noqa: BLE001
                x = None
            code = _OK if x is not None else _FAILED
            if x is None:
                notes.append('closed_form: no feasible point found')
        if code == _OK and not self._acceptable(ws, x, b):
            notes.append(f'{primary}: answer rejected (residual or bounds)')
            x, code = None, _FAILED
        elif code == _INFEASIBLE and primary != 'daqp':
            notes.append(f'{primary}: infeasible')
        elif code == _FAILED and primary not in ('daqp', 'nullspace', 'closed_form'):
            notes.append(f'{primary}: failed')
        if code == _FAILED:
            for alt in ('daqp', 'quadprog'):
                if alt in tried:
                    continue
                tried.append(alt)
                x, code, it = (_daqp_fresh if alt == 'daqp' else _quadprog_solve)(ws, b)
                if code == _OK and not self._acceptable(ws, x, b):
                    x, code = None, _FAILED
                if code != _FAILED:
                    name = alt
                    if code == _OK:
                        notes.append(f'fallback to {alt}')
                    break
        if code != _OK and np.any(ws.hi <= ws.lo):
            # zero-width bounds make the equality rows dependent and the full QP degenerate: DAQP and
            # quadprog may call a feasible problem infeasible; solve it with the fixed entries substituted
            xr, code_r, it_r = _reduced_solve(ws, b)
            if code_r == _OK and self._acceptable(ws, xr, b):
                x, code, it, name = xr, _OK, it_r, 'daqp_reduced'
                notes.append('fixed entries substituted (degenerate bounds)')
        if code == _OK:
            status = STATUS_OPTIMAL
        else:
            x, status, name, it, note = self._least_violation(ws, b)
            notes.append(note)
        x = np.array(x, dtype=float)
        np.maximum(x, ws.lo, out=x)
        np.minimum(x, ws.hi, out=x)
        if not np.isfinite(x).all():
            x, status, name = self._hold(ws), STATUS_INFEASIBLE, 'hold'
            notes.append('non-finite answer: previous command held')
        self.last_iterations = it
        self.last_solver = name
        self.last_message = '; '.join(n for n in notes if n)
        return x, status

    def _tolerance(self, b: np.ndarray) -> float:
        scale = max(1.0, float(np.abs(b).max())) if b.size else 1.0
        return self._settings.feasibility_tolerance * scale

    def _acceptable(self, ws: _Workspace, x: np.ndarray | None, b: np.ndarray) -> bool:
        if x is None or x.shape != (ws.m,) or not np.all(np.isfinite(x)):
            return False
        tol = self._tolerance(b)
        if not np.linalg.norm(ws.A @ x - b) <= tol:     # NaN-safe: a NaN residual is not accepted
            return False
        band = tol * (1.0 + np.maximum(np.abs(ws.lo), np.abs(ws.hi)))
        return bool(np.all(x >= ws.lo - band) and np.all(x <= ws.hi + band))

    def _least_violation(self, ws: _Workspace, b: np.ndarray) -> tuple:
        """Two-stage lexicographic answer; returns (x, status, solver, iterations, note)."""
        # Slider equilibrium is physics, not a wish: keep its rows exact and give up platform wrench
        # first (an unbalanced carriage would move). Only when the rows alone cannot be met within the
        # bounds (e.g. a slider acceleration beyond its force limit) are they weighted instead.
        x1, method = None, 'failed'
        # A wrench far beyond anything the actuators can produce is solved in its direction only:
        # scaled to ABSURD_WRENCH_RATIO times the largest producible wrench norm (actuator bounds), so
        # the solvers keep their accuracy (an absurd 1e20 N request must not break the slider rows).
        d = ws.d
        b = b.copy()
        J = ws.A[:d]
        reach = float(np.dot(np.sqrt(np.einsum('ij,ij->j', J, J)), ws.bound_mag))
        wnorm = math.sqrt(float(np.dot(b[:d], b[:d])))
        if wnorm > ABSURD_WRENCH_RATIO * max(reach, 1e-300):
            b[:d] *= ABSURD_WRENCH_RATIO * reach / wnorm
        if ws.r:
            x1 = _least_squares_with_equalities(ws.A[:ws.d], b[:ws.d], ws.A[ws.d:], b[ws.d:], ws.lo, ws.hi)
            method = 'daqp_eq'
        if x1 is None:
            weights = np.ones(ws.A.shape[0])
            weights[ws.d:] = EQUALITY_ROW_PRIORITY
            try:
                x1, method = bounded_least_squares(ws.A * weights[:, None], b * weights, ws.lo, ws.hi)
            except Exception:  # noqa: BLE001
                x1, method = None, 'failed'
        if x1 is None:
            return self._hold(ws), STATUS_INFEASIBLE, 'hold', None, 'least squares failed: previous command held'
        b2 = ws.A @ x1
        res = b2 - b
        r1 = math.sqrt(float(np.dot(res, res)))
        tol = self._tolerance(b)
        # stage 2: the warm DAQP model of this cycle first (only the targets change), then cold solvers
        for stage2 in (_daqp_warm, _daqp_fresh, _quadprog_solve, _reduced_solve):
            x2, code, it = stage2(ws, b2)
            if code != _OK:
                continue
            x2 = np.minimum(np.maximum(x2, ws.lo), ws.hi)
            res = ws.A @ x2 - b
            if math.sqrt(float(np.dot(res, res))) <= r1 + tol:      # (False for NaN)
                status = STATUS_OPTIMAL if r1 <= tol else STATUS_INFEASIBLE
                name = {_quadprog_solve: 'quadprog', _reduced_solve: 'daqp_reduced'}.get(stage2, 'daqp')
                return x2, status, f'two_stage:{method}+{name}', it, f'least violation {r1:.3g}'
        return x1, STATUS_INFEASIBLE, f'least_squares:{method}', None, \
            f'least violation {r1:.3g}; stage 2 failed, stage-1 answer'

    def _hold(self, ws: _Workspace) -> np.ndarray:
        base = ws.x_prev if ws.x_prev is not None and np.all(np.isfinite(ws.x_prev)) else 0.5 * (ws.lo + ws.hi)
        if not np.all(np.isfinite(base)):
            base = np.zeros(ws.m)
        return np.minimum(np.maximum(np.array(base, dtype=float), ws.lo), ws.hi)

    # -- full path ----------------------------------------------------------------------------------
    def solve(self, problem: AllocationProblem) -> AllocationResult:
        """Allocate one problem; see the module docstring for the contract.

        Uses ``problem.x_prev`` when given, else the allocator's previous command (rate limit and rate
        term), and stores the answer as the next previous command.

        Raises
        ------
        InputError
            ``problem`` is not an :class:`AllocationProblem`.
        ConfigError
            A per-column setting does not match the problem size.
        """
        if not isinstance(problem, AllocationProblem):
            raise InputError(f'problem: expected AllocationProblem, got {type(problem).__name__}')
        t0 = time.perf_counter()
        d, m = problem.matrix.shape
        ws = self._ws
        key = (d, problem.equality_matrix.shape[0], m, problem.n_cables)
        if ws is None or ws.key != key:
            ws = self._workspace(*key)
        x_prev = problem.x_prev if problem.x_prev is not None else ws.x_prev
        changed = ws.load(problem.matrix, problem.wrench, problem.lower, problem.upper,
                          problem.equality_matrix, problem.equality_rhs, x_prev)
        ws.x_prev_used = x_prev
        x = self._daqp_hot(ws, changed) if self._solver == 'daqp' else None
        if x is None:
            x, status = self._solve_general(ws, changed)
            residual = ws.A @ x - ws.b
        else:
            status = STATUS_OPTIMAL
            residual = ws.A @ x - ws.b
            r2 = float(np.dot(residual, residual))
            tol = self._settings.feasibility_tolerance
            if not (r2 <= tol * tol or math.sqrt(r2) <= self._tolerance(ws.b)):   # safety net (NaN-safe)
                self._daqp_flag = None
                x, status = self._solve_general(ws, changed)
                residual = ws.A @ x - ws.b
        ws.x_prev = x
        elapsed = time.perf_counter() - t0
        self.last_status = status
        return self._result(ws, problem, x, residual, status, elapsed)

    def _result(self, ws: _Workspace, problem: AllocationProblem, x: np.ndarray, residual: np.ndarray,
                status: str, elapsed: float) -> AllocationResult:
        d, n = ws.d, ws.n
        x = x.copy()
        achieved = residual[:d] + problem.wrench
        rw = residual[:d]
        res_w = math.sqrt(float(np.dot(rw, rw)))
        if ws.r:
            re = residual[d:]
            res_e = math.sqrt(float(np.dot(re, re)))
        else:
            res_e = 0.0
        low = x <= ws.lo + ws.active_tol
        high = x >= ws.hi - ws.active_tol
        high &= ~low
        at_lo = tuple(low.nonzero()[0].tolist())
        at_hi = tuple(high.nonzero()[0].tolist())
        x.setflags(write=False)
        achieved.setflags(write=False)
        it = self.last_iterations
        return AllocationResult(x=x, tensions=x[:n], slider_forces=x[n:], columns=problem.columns,
                                achieved_wrench=achieved, residual=Residual(res_w, res_e),
                                active_lower=at_lo, active_upper=at_hi, status=status,
                                solver=self.last_solver or self._solver, solve_time=elapsed,
                                iterations=None if it is None else int(it),
                                objective=ws.objective(x), message=self.last_message)

    def solve_safe(self, problem: AllocationProblem | None = None, **fields: Any) -> AllocationResult:
        """Like :meth:`solve` but never raises an :class:`RcdprError`.

        Pass a problem, or the :class:`AllocationProblem` fields as keywords (validated here). Invalid
        input gives ``status='invalid_input'``: ``x`` holds the previous command when its size matches
        the request (empty arrays otherwise), ``message`` carries the error, and ``x_prev`` is unchanged.
        """
        t0 = time.perf_counter()
        try:
            if problem is None:
                problem = AllocationProblem(**fields)
            elif fields:
                raise InputError(f'solve_safe: pass a problem or fields, not both ({sorted(fields)})')
            return self.solve(problem)
        except RcdprError as exc:
            return self._invalid(problem, fields, str(exc), time.perf_counter() - t0)
        except TypeError as exc:   # unknown / missing keyword fields
            return self._invalid(problem, fields, f'AllocationProblem: {exc}', time.perf_counter() - t0)

    def _invalid(self, problem, fields, message: str, elapsed: float) -> AllocationResult:
        ws = self._ws
        held = ws.x_prev if ws is not None else None
        n = ws.n if ws is not None else 0
        columns = tuple(problem.columns) if isinstance(problem, AllocationProblem) else \
            tuple(fields.get('columns') or ())
        if held is None or (columns and len(columns) != held.shape[0]):
            held, n = np.zeros(0), 0
        if not columns or len(columns) != held.shape[0]:
            columns = tuple(f'x{i}' for i in range(held.shape[0]))
        x = np.array(held, dtype=float)
        x.setflags(write=False)
        empty = np.zeros(0)
        self.last_status = STATUS_INVALID
        return AllocationResult(x=x, tensions=x[:n], slider_forces=x[n:], columns=columns,
                                achieved_wrench=empty, residual=Residual(float('nan'), float('nan')),
                                active_lower=(), active_upper=(), status=STATUS_INVALID, solver='none',
                                solve_time=elapsed, iterations=None, message=message)


def allocate(problem: AllocationProblem, solver: str = 'daqp',
             settings: AllocationSettings | None = None) -> AllocationResult:
    """One-shot allocation (a fresh :class:`TensionAllocator`: cold start, no previous command)."""
    return TensionAllocator(solver, settings).solve(problem)
