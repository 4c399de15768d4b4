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
  field: at :class:`AllocationProblem` construction, or in :meth:`TensionAllocator.solve_fast` /
  :meth:`TensionAllocator.solve_kernel`.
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
``'closed_form'`` finds no feasible point, the DAQP path is used and ``result.solver`` says so. The
backends and their name registry live in :mod:`rcdpr_ros.core.qp_backends`; :func:`solver_problem`
checks a solver name (the node's parameter validator uses it).
"""
from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .argcheck import as_matrix, as_number, as_number_or_tuple
from .errors import ConfigError, InputError, RcdprError
from .qp_backends import (BACKENDS, DAQP_INFEASIBLE, FAILED, FALLBACKS, INFEASIBLE, OK, SOLVERS, QpBuffers,
                          backend, bounded_least_squares, check_solver, daqp_fresh, daqp_persistent, daqp_warm,
                          least_squares_with_equalities, quadprog_solve, reduced_solve, solver_problem)
from .wrench import WrenchKernel, check_drivable_slider_accel, wrench_jacobian

__all__ = ['STATUS_OPTIMAL', 'STATUS_INFEASIBLE', 'STATUS_INVALID', 'SOLVERS', 'solver_problem', 'AllocationSettings',
           'AllocationProblem', 'allocation_problem', 'Residual', 'AllocationResult', 'TensionAllocator', 'allocate',
           'bounded_least_squares']

STATUS_OPTIMAL = 'optimal'
STATUS_INFEASIBLE = 'infeasible_least_violation'
#: Requested wrenches beyond this multiple of the largest producible wrench norm are scaled down (kept in
#: direction) before the least-violation stage.
ABSURD_WRENCH_RATIO = 1e3
#: Weight of the slider-equilibrium rows relative to the wrench rows in the least-violation stage.
EQUALITY_ROW_PRIORITY = 1e3
STATUS_INVALID = 'invalid_input'


# --------------------------------------------------------------------------------------------------
# settings
# --------------------------------------------------------------------------------------------------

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
                               as_number_or_tuple(self.tension_reference, 'AllocationSettings.tension_reference'))
        object.__setattr__(self, 'tension_weight',
                           as_number_or_tuple(self.tension_weight, 'AllocationSettings.tension_weight', positive=True))
        object.__setattr__(self, 'slider_force_weight',
                           as_number_or_tuple(self.slider_force_weight, 'AllocationSettings.slider_force_weight',
                                              positive=True))
        object.__setattr__(self, 'rate_weight',
                           as_number(self.rate_weight, 'AllocationSettings.rate_weight', nonnegative=True))
        if self.max_step is not None:
            object.__setattr__(self, 'max_step',
                               as_number_or_tuple(self.max_step, 'AllocationSettings.max_step', positive=True))
        object.__setattr__(self, 'feasibility_tolerance',
                           as_number(self.feasibility_tolerance, 'AllocationSettings.feasibility_tolerance',
                                     positive=True))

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
        mat = as_matrix(self.matrix, p + 'matrix')
        d, m = mat.shape
        if d < 1 or m < 1:
            raise InputError(f'{p}matrix: expected a non-empty (d, m) matrix, got shape {mat.shape}')
        w = as_matrix(self.wrench, p + 'wrench', (d,))
        lo = as_matrix(self.lower, p + 'lower', (m,))
        hi = as_matrix(self.upper, p + 'upper', (m,))
        if np.any(lo > hi):
            i = int(np.argmax(lo > hi))
            raise InputError(f'{p}lower/upper: lower[{i}] = {lo[i]} > upper[{i}] = {hi[i]}')
        if isinstance(self.n_cables, (bool, np.bool_)) or not isinstance(self.n_cables, (int, np.integer)) \
                or not 0 <= self.n_cables <= m:
            raise InputError(f'{p}n_cables: expected an int in [0, {m}], got {self.n_cables!r}')
        if self.equality_matrix is None:
            eq = np.zeros((0, m))
        else:
            eq = as_matrix(self.equality_matrix, p + 'equality_matrix')
            if eq.size == 0:
                eq = eq.reshape(0, m)
            if eq.shape[1] != m:
                raise InputError(f'{p}equality_matrix: expected shape (r, {m}), got {eq.shape}')
        r = eq.shape[0]
        if self.equality_rhs is None:
            rhs = np.zeros(r)
        else:
            rhs = as_matrix(np.ravel(self.equality_rhs) if np.size(self.equality_rhs) == 0
                            else self.equality_rhs, p + 'equality_rhs', (r,))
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
            xp = as_matrix(self.x_prev, p + 'x_prev', (m,))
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
            (``rhs = equality_mass * (a - g . d)``, the carriage weight along an inclined rail
            included: :func:`~rcdpr_ros.core.wrench.carriage_gravity`). Only an active slider of the
            ``statics`` formulation can be accelerated: a nonzero entry for a locked or passive slider,
            or any nonzero entry with the ``paper`` formulation, raises
            :class:`~rcdpr_ros.core.errors.InputError`.
        x_prev : array_like, (m,), optional
        """
        rhs = None
        if slider_accel is not None:
            acc = as_matrix(slider_accel, 'slider_accel', (None,))
            rows = tuple(jacobian.equality_sliders)
            if rows:
                need = int(np.max(jacobian.equality_sliders)) + 1
                if acc.shape[0] < need:
                    raise InputError(f'slider_accel: expected one value per slider (at least {need}), '
                                     f'got shape {acc.shape}')
            # slider j's status from its equilibrium row (equality_status); a slider without a row is locked
            status = ['locked'] * acc.shape[0]
            for j, row_status in zip(rows, jacobian.equality_status):
                status[int(j)] = row_status
            check_drivable_slider_accel(acc, jacobian.formulation, status)
            if rows:
                rhs = jacobian.equality_rhs(acc)
        elif jacobian.equality_sliders.size and _any_nonzero(getattr(jacobian, 'carriage_gravity', None)):
            rhs = jacobian.equality_rhs()       # carriage weights along inclined rails
        n_cables = _count_cables(jacobian)
        return cls(matrix=jacobian.matrix, wrench=wrench, lower=jacobian.lower, upper=jacobian.upper,
                   n_cables=n_cables, equality_matrix=jacobian.equality_matrix, equality_rhs=rhs,
                   columns=tuple(jacobian.columns), equality_names=tuple(jacobian.equality_names),
                   x_prev=x_prev, formulation=jacobian.formulation, frame=jacobian.frame)


def _any_nonzero(values: np.ndarray | None) -> bool:
    """Whether an optional array has a nonzero entry."""
    return values is not None and bool(np.any(values))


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
    jac = wrench_jacobian(robot, pose, sliders, formulation=formulation, frame=frame)
    if slider_accel is not None:
        as_matrix(slider_accel, 'slider_accel', (robot.n_sliders,))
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
    :meth:`solve_kernel` is the control cycle's path (the QP of a
    :class:`~rcdpr_ros.core.wrench.WrenchKernel`, set up once); :meth:`solve_safe` never raises for
    invalid input. All of them share the workspaces and ``x_prev``. Not thread-safe.
    """

    def __init__(self, solver: str = 'daqp', settings: AllocationSettings | None = None):
        check_solver(solver)
        if settings is None:
            settings = AllocationSettings()
        if not isinstance(settings, AllocationSettings):
            raise ConfigError(f'settings: expected AllocationSettings, got {type(settings).__name__}')
        self._solver = solver
        self._settings = settings
        # the chain of _solve_general: the chosen solver (the hot path's verdict for DAQP), then the
        # exact fallbacks it is not already (DAQP is retried cold)
        first = self._hot_result if solver == 'daqp' else backend(solver)
        self._stages = ((solver, first),) + tuple((alt, BACKENDS[alt]) for alt in FALLBACKS
                                                  if alt != solver or solver == 'daqp')
        self._workspaces: dict = {}
        self._ws: QpBuffers | None = None
        self.last_status: str | None = None
        self.last_iterations: int | None = None
        self.last_solver: str | None = None
        self.last_message: str = ''
        self._daqp_flag: int | None = None
        self._kernel_hot: _KernelHot | None = None     # solve_kernel's set-up (None: set up again)

    # -- state --------------------------------------------------------------------------------------
    @property
    def solver(self) -> str:
        """Name of the QP solver."""
        return self._solver

    @property
    def settings(self) -> AllocationSettings:
        """The allocation settings in use."""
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
        self._kernel_hot = None

    def _workspace(self, d: int, r: int, m: int, n: int) -> QpBuffers:
        ws = self._ws
        key = (d, r, m, n)
        if ws is not None and ws.key == key:
            return ws
        ws = self._workspaces.get(key)
        if ws is None:
            ws = QpBuffers(d, r, m, n, self._settings)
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
        self._kernel_hot = None     # the persistent model gets another matrix: solve_kernel sets up again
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

    def solve_kernel(self, kernel: WrenchKernel, wrench: Any, equality_rhs: Any = None) -> tuple:
        """The control cycle's allocation: the QP of a wrench kernel's last update, ``(x, status)``.

        Gives the answer of ``solve_fast(kernel.matrix, wrench, kernel.lower, kernel.upper, kernel.n,
        kernel.equality_matrix, equality_rhs)`` (tested to round-off, statuses and fallbacks included)
        without its per-call work. The kernel's bounds are checked once, when the allocator first sees
        the kernel (they are constant for its robot); then every call writes the wrench and the slider
        rows' targets into the bound vectors of the persistent DAQP model with one ``pack_into``, hands
        the model the kernel's stacked matrix itself (no copy) and clips the answer on Python floats. A
        DAQP answer that is not a clean optimum takes the fallback chain of :meth:`solve_fast` on the same
        data. The answers are those of :meth:`solve_fast` bit for bit (tested).

        This lean path serves the default settings (solver ``'daqp'``, no ``rate_weight``, no
        ``max_step``); with other settings every call is :meth:`solve_fast`. It is one function on
        purpose (about 50 lines of code under this docstring): it runs once per control cycle, and each
        helper call it would make costs a measurable share of the cycle (``benchmarks/bench_hotpath.py``).

        Parameters
        ----------
        kernel : WrenchKernel
            Updated at the configuration to allocate for (its frame is the wrench's frame).
        wrench : sequence of 3 floats
            Desired platform wrench (N, N, N m).
        equality_rhs : sequence of r floats, optional
            Targets of the slider rows, ``equality_mass * a`` (zeros by default).

        Returns
        -------
        x : ndarray, (m,)
            New array, finite and within the bounds.
        status : str
            ``'optimal'`` or ``'infeasible_least_violation'``.

        Raises
        ------
        InputError
            ``kernel`` is not a :class:`~rcdpr_ros.core.wrench.WrenchKernel` (or was never updated), or
            ``wrench`` / ``equality_rhs`` is malformed or not finite (naming the field).
        """
        hot = self._kernel_hot
        if hot is None or hot.kernel is not kernel or self._ws is not hot.ws:
            return self._kernel_set_up(kernel, wrench, equality_rhs)
        ws = hot.ws
        model = ws.daqp_model
        try:
            w = wrench.tolist() if type(wrench) is np.ndarray else list(wrench)
            if equality_rhs is None:
                e = hot.zeros
            else:
                e = equality_rhs.tolist() if type(equality_rhs) is np.ndarray else list(equality_rhs)
            b = w + e
            total = sum(b)
            ok = model is not None and len(w) == 3 and len(e) == hot.r and total - total == 0.0
        except TypeError:
            ok = False
        if not ok:      # a dropped model, or input to check in full (InputError naming the field)
            return self._kernel_set_up(kernel, wrench, equality_rhs)
        hot.pack(ws.buf, hot.offset, *hot.hi, *b, *hot.lo, *b)     # ws.bu = [hi; b], ws.bl = [lo; b]
        ws.x_prev_used = ws.x_prev
        flag = None
        try:
            # the matrix every time, even when the kernel was not updated: DAQP then refactors as it does
            # for solve_fast, so both give the same bits (reusing its factorisation moves the answer by
            # round-off, and an ill-posed least-violation answer by much more)
            model.update(A=kernel.stacked, bupper=ws.bu, blower=ws.bl)
            x, _, flag, info = model.solve()
        except Exception:  # noqa: BLE001 - numerical trouble goes to the fallbacks, as in daqp_persistent
            ws.daqp_model = None
        else:
            if flag == 1 or flag == 2:      # DAQP_OK
                # clip into [lo, hi] (lo <= hi: min(max(v, l), h)) on floats: for 4-12 entries cheaper than
                # the two ufuncs, a NaN check and a copy; a NaN passes both tests and fails the sum's
                xl = [lo if v < lo else (hi if v > hi else v) for v, lo, hi in zip(x.tolist(), hot.lo, hot.hi)]
                s = sum(xl)
                if s - s == 0.0:
                    ws.x_prev = np.array(xl)
                    self.last_iterations = info['iterations']
                    self.last_solver = 'daqp'
                    self.last_message = ''
                    self.last_status = STATUS_OPTIMAL
                    return np.array(xl), STATUS_OPTIMAL
                ws.daqp_model, flag = None, None       # NaN or inf
            elif flag != DAQP_INFEASIBLE:
                ws.daqp_model = None
        # the fallback chain of solve_fast, on the same data
        self._daqp_flag = flag
        changed = ws.load(kernel.matrix, np.array(w), kernel.lower, kernel.upper, kernel.equality_matrix,
                          np.array(e, dtype=float), ws.x_prev)
        x, status = self._solve_general(ws, changed)
        ws.x_prev = x
        self.last_status = status
        return x.copy(), status

    def _kernel_set_up(self, kernel: WrenchKernel, wrench: Any, equality_rhs: Any) -> tuple:
        """First call of :meth:`solve_kernel` for a kernel (or after another path used the model): checks
        the input in full, solves by :meth:`solve_fast` and keeps what the lean path needs."""
        if not isinstance(kernel, WrenchKernel):
            raise InputError(f'kernel: expected a WrenchKernel, got {type(kernel).__name__}')
        if kernel.pose is None:
            raise InputError('kernel: no configuration yet (call WrenchKernel.update first)')
        r = kernel.equality_matrix.shape[0]
        w = as_matrix(wrench, 'wrench', (3,))
        e = np.zeros(r) if equality_rhs is None else as_matrix(equality_rhs, 'equality_rhs', (r,))
        x, status = self.solve_fast(kernel.matrix, w, kernel.lower, kernel.upper, kernel.n, kernel.equality_matrix, e)
        ws = self._ws
        if self._solver == 'daqp' and ws.max_step is None and ws.rate_weight == 0.0 \
                and ws.daqp_model is not None and ws.bounds_consistent:
            self._kernel_hot = _KernelHot(kernel, ws)
        return x, status

    def _solve_arrays_checked(self, problem: AllocationProblem) -> tuple:
        result = self.solve(problem)
        return np.array(result.x), result.status

    def _daqp_hot(self, ws: QpBuffers, changed: int) -> np.ndarray | None:
        """Persistent DAQP model: update + warm-started solve; ``None`` on any trouble."""
        x, flag, iterations = daqp_persistent(ws, changed)
        if x is None:
            self._daqp_flag = flag
            return None
        self.last_iterations = iterations
        self.last_solver = 'daqp'
        self.last_message = ''
        return x

    # -- general path -------------------------------------------------------------------------------
    def _hot_result(self, ws: QpBuffers, b: np.ndarray, changed: int) -> tuple:
        """The DAQP hot path as the first stage of the chain: it already ran, its flag says how it failed
        (a warm model that failed is retried cold by the fallbacks)."""
        flag, self._daqp_flag = self._daqp_flag, None
        if flag == DAQP_INFEASIBLE:
            return None, INFEASIBLE, None, 'daqp: infeasible'
        return None, FAILED, None, f'daqp: failed (flag {flag})'

    def _solve_general(self, ws: QpBuffers, changed: int) -> tuple:
        """Every solver but the DAQP hot path, and the fallback chain. Never raises.

        In order: the chosen solver, the exact fallbacks (:data:`~rcdpr_ros.core.qp_backends.FALLBACKS`;
        the first that does not fail decides, an infeasible answer included), the reduced problem for
        degenerate bounds, the least-violation answer, and a final clip with a finiteness check.
        """
        b = ws.b.copy()
        notes = []
        x, code, it, name = None, FAILED, None, self._solver
        for i, (stage, solve) in enumerate(self._stages):
            x, code, it, note = solve(ws, b, changed)
            if code == OK and not self._acceptable(ws, x, b):
                x, code, note = None, FAILED, f'{stage}: answer rejected (residual or bounds)'
            if i == 0:      # the chosen solver says why it was not used; a fallback only that it was
                notes.append(note or ('' if code == OK else
                                      f'{stage}: {"infeasible" if code == INFEASIBLE else "failed"}'))
            if code != FAILED:
                name = stage
                if code == OK and i:
                    notes.append(f'fallback to {stage}')
                break
        if code != OK and np.any(ws.hi <= ws.lo):
            # zero-width bounds make the equality rows dependent and the full QP degenerate: DAQP and
            # quadprog may call a feasible problem infeasible; solve it with the fixed entries substituted
            xr, code_r, it_r = reduced_solve(ws, b)
            if code_r == OK and self._acceptable(ws, xr, b):
                x, code, it, name = xr, OK, it_r, 'daqp_reduced'
                notes.append('fixed entries substituted (degenerate bounds)')
        if code == OK:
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

    def _acceptable(self, ws: QpBuffers, x: np.ndarray | None, b: np.ndarray) -> bool:
        if x is None or x.shape != (ws.m,) or not np.all(np.isfinite(x)):
            return False
        tol = self._tolerance(b)
        if not np.linalg.norm(ws.A @ x - b) <= tol:     # NaN-safe: a NaN residual is not accepted
            return False
        band = tol * (1.0 + np.maximum(np.abs(ws.lo), np.abs(ws.hi)))
        return bool(np.all(x >= ws.lo - band) and np.all(x <= ws.hi + band))

    def _least_violation(self, ws: QpBuffers, b: np.ndarray) -> tuple:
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
            x1 = least_squares_with_equalities(ws.A[:ws.d], b[:ws.d], ws.A[ws.d:], b[ws.d:], ws.lo, ws.hi)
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
        for stage2 in (daqp_warm, daqp_fresh, quadprog_solve, reduced_solve):
            x2, code, it = stage2(ws, b2)
            if code != OK:
                continue
            x2 = np.minimum(np.maximum(x2, ws.lo), ws.hi)
            res = ws.A @ x2 - b
            if math.sqrt(float(np.dot(res, res))) <= r1 + tol:      # (False for NaN)
                status = STATUS_OPTIMAL if r1 <= tol else STATUS_INFEASIBLE
                name = {quadprog_solve: 'quadprog', reduced_solve: 'daqp_reduced'}.get(stage2, 'daqp')
                return x2, status, f'two_stage:{method}+{name}', it, f'least violation {r1:.3g}'
        return x1, STATUS_INFEASIBLE, f'least_squares:{method}', None, \
            f'least violation {r1:.3g}; stage 2 failed, stage-1 answer'

    def _hold(self, ws: QpBuffers) -> np.ndarray:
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
        self._kernel_hot = None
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

    def _result(self, ws: QpBuffers, problem: AllocationProblem, x: np.ndarray, residual: np.ndarray,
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


class _KernelHot:
    """What :meth:`TensionAllocator.solve_kernel` keeps between calls for one kernel and workspace.

    ``pack`` writes ``[hi; b; lo; b]`` (the bound vectors ``ws.bu`` and ``ws.bl``, adjacent in
    ``ws.buf``) from Python floats.
    """

    __slots__ = ('kernel', 'ws', 'hi', 'lo', 'zeros', 'r', 'pack', 'offset')

    def __init__(self, kernel: WrenchKernel, ws: QpBuffers):
        self.kernel, self.ws = kernel, ws
        self.hi, self.lo = ws.hi.tolist(), ws.lo.tolist()
        self.r = ws.r
        self.zeros = [0.0] * ws.r
        self.pack = struct.Struct(f'={2 * (ws.m + ws.p)}d').pack_into
        self.offset = ws.bu.__array_interface__['data'][0] - ws.buf.__array_interface__['data'][0]


def allocate(problem: AllocationProblem, solver: str = 'daqp',
             settings: AllocationSettings | None = None) -> AllocationResult:
    """One-shot allocation (a fresh :class:`TensionAllocator`: cold start, no previous command)."""
    return TensionAllocator(solver, settings).solve(problem)
