r"""Wrench Jacobians of a planar r-CDPR: the physically consistent ``statics`` model and the ``paper`` one.

Both map actuator forces ``x = [T (n cables); F (active sliders)]`` to the platform wrench
``w = (f_x, f_y, m_z)`` (N, N, N m), expressed in the platform frame ``{O}`` (default, as in the
paper) or the world frame, moments about the platform centre.

``statics`` (default): derivation from equilibrium
--------------------------------------------------
Cable ``i`` is the prismatic joint between two *passive* revolutes (pivot at the exit point ``a_i``,
contact at the attachment ``c_i``). A massless link between two frictionless pins is a two-force
member: zero moment about both pins forces its load onto the line ``a_i c_i``, and unilateral
contact makes it a pull. So the platform receives ``T_i u_i`` at ``c_i`` (``u_i`` the unit vector
from ``c_i`` to ``a_i``), and its wrench column is ``(u_i, (R b_i) x u_i)`` in the world frame
(rotate the force by ``R^T`` for ``{O}``; the planar moment is frame-invariant).

The carriage of slider ``j`` (on chain ``i``, rail direction ``d_i``, mass ``m_j``) feels the
opposite cable force ``-T_i u_i``, the rail's normal reaction (unbounded, does no work along the
rail), its weight ``m_j g`` and the actuator force ``F_j`` along ``d_i``. Along the rail:

.. math:: m_j \ddot s_j = F_j - T_i\,(u_i \cdot d_i) + m_j\, g \cdot d_i
          \quad\Longrightarrow\quad F_j = c_i T_i + m_j (a_j - g \cdot d_i),\qquad c_i = u_i\cdot d_i .

The weight enters as the acceleration ``-g . d_i`` (:func:`carriage_gravity`; zero on horizontal
rails, so for every bundled planar robot).

Hence a slider force adds **no** wrench at the platform (its columns in ``matrix`` are zero); it
must balance the rail component of its cable's pull, which, with ``F_min <= F_j <= F_max``, caps the
tension that cable can hold. Joint status semantics: *locked*: brake reaction unbounded, no motion,
no constraint; *active*: ``F_j`` within its limits (one equality row ``F_j - c_i T_i = m_j (a_j - g . d_i)``);
*passive*: ``F_j = 0`` so ``c_i T_i = 0`` (the cable can only pull when it is perpendicular to the
rail; one row ``c_i T_i = 0``).

Virtual work check: with ``l(pose)`` the cable lengths, ``W_world = -(dl/dpose)^T`` (tested).

``paper``: selectively non-reciprocal wrenches, as printed
----------------------------------------------------------
For reproduction, the assembly of Raman, Schmid & Krovi (section 3.2), with their angles ``theta2``
(pivot) and ``gamma`` (contact), contact point ``(x_oc, y_oc)`` in ``{O}`` and cable length ``l3``:

* locked slider (Case 2) or fixed exit point: ``(-cos g, sin g, x sin g + y cos g)`` — identical to
  ``statics``;
* active slider chain (Case 3), slider column ``w_l1 = (-sin g, -cos g, l3 - x cos g + y sin g)`` and
  cable column ``w_l3 = (-sin(g+t2), -cos(g+t2), l3 cos t2 - x cos(g+t2) + y sin(g+t2))``;
* Case 4 (some sliders active, others locked) is assembled chain by chain: the locked (RPR) chains
  keep the Case-2 column (their selectively non-reciprocal wrench is the first column ``(1, 0, 0)``
  of ``W_l3`` in ``{F}``, "a form similar to Case 2") and "the SNRWs for the remaining chain are
  described in Case 3": the active chain contributes ``w_l1`` and the Case-3 ``w_l3``. So the column
  of a chain depends only on its own slider status, whatever the other chains do.

The paper breaks each chain after its first three joints and so ignores reciprocity to the contact
revolute: ``w_l1`` and ``w_l3`` both pass through the pivot, ``w_l3`` is perpendicular to the rail and
``w_l1`` to the cable, so neither is along the cable line. A cable cannot transmit such forces; the
extra wrench the paper's polytopes show for Cases 3 and 4 is not available on a real rig. The paper
orients its columns so that they "always provide positive tensions at the cables"; we apply that
rule (the cable column's force has a non-negative component along ``u_i``). A passive slider in the
paper model keeps the Case-3 cable column without a slider column (our extension; the paper does
not treat it). The paper's model has no slider-equilibrium rows.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import GeometryError, InputError
from .kinematics import CableGeometry, as_array, cable_geometry
from .robot import ACTIVE, LOCKED, MIN_LENGTH, PASSIVE, Robot

FORMULATIONS = ('statics', 'paper')
FRAMES = ('platform', 'world')
ROWS = ('fx', 'fy', 'mz')


def _check_choice(value: str, allowed: tuple, name: str) -> str:
    if value not in allowed:
        raise InputError(f'{name}: {value!r} is not one of {allowed}')
    return value


def rotate_wrench_rows(matrices: Any, phi: Any, to: str) -> np.ndarray:
    r"""Wrench matrices ``(..., 3, m)`` with their force rows in the other frame; the moment row is kept.

    ``to='world'``: ``R(phi) f`` (platform -> world); ``to='platform'``: ``R(phi)^T f``. ``phi`` (rad)
    has the batch shape ``(...)`` of ``matrices``.
    """
    phi = np.asarray(phi, dtype=float)[..., None]
    c, s = np.cos(phi), np.sin(phi)
    if to == 'platform':
        s = -s
    fx, fy = matrices[..., 0, :], matrices[..., 1, :]
    return np.stack([c * fx - s * fy, s * fx + c * fy, matrices[..., 2, :]], -2)


def wrench_matrix(robot: Robot, pose: Any, sliders: Any = None, frame: str = 'platform',
                  geometry: CableGeometry | None = None) -> np.ndarray:
    r"""Cable wrench matrix (statics), shape ``(..., 3, n)``.

    Column ``i`` is the wrench ``(f_x, f_y, m_z)`` exerted on the platform by a unit tension in cable
    ``i`` (N per N, m): ``(u_i, (R b_i) x u_i)`` in the world frame, force rotated by ``R(phi)^T`` in
    the platform frame.
    """
    _check_choice(frame, FRAMES, 'frame')
    g = cable_geometry(robot, pose, sliders) if geometry is None else geometry
    mat = np.stack([g.directions[..., 0, :], g.directions[..., 1, :], g.moments], -2)
    if frame == 'platform':
        return rotate_wrench_rows(mat, as_array(pose, 'pose', (3,))[..., 2], 'platform')
    return mat


def effective_tension_bounds(robot: Robot, geometry: CableGeometry, slider_accel: Any = None,
                             tol: float = 1e-12) -> tuple:
    r"""Cable tension intervals that keep every slider in equilibrium within its force limits.

    For an active slider ``j`` on chain ``i``: ``F_min <= c_i T_i + m_j a_j <= F_max``, with ``a_j`` the
    acceleration to allow for (pass ``a - carriage_gravity(robot)`` for the carriage weight on inclined
    rails, as :func:`~rcdpr_ros.core.aws.aws_generators` does); for a passive
    one ``c_i T_i = 0`` (so ``T_i = 0`` unless the cable is perpendicular to the rail); locked sliders
    and fixed exit points leave ``[T_min, T_max]``.

    Parameters
    ----------
    geometry : CableGeometry
        From :func:`~rcdpr_ros.core.kinematics.cable_geometry` (batch shape ``...``).
    slider_accel : array_like, (..., k), optional
        Desired slider accelerations (m/s^2); zero by default. Entries of non-active sliders are ignored.

    Returns
    -------
    lower, upper : ndarray, (..., n)
        Effective bounds (N). Where ``lower > upper`` no tension satisfies the slider limits: the
        available wrench set is empty.
    """
    c = geometry.rail_projection
    shape = c.shape
    lo = np.broadcast_to(robot.tension_min, shape).copy()
    hi = np.broadcast_to(robot.tension_max, shape).copy()
    acc = np.zeros(shape[:-1] + (robot.n_sliders,)) if slider_accel is None else \
        slider_accelerations(robot, slider_accel, shape[:-1])
    for j, (i, status) in enumerate(zip(robot.slider_chains, robot.slider_status)):
        ci = c[..., i]
        if status == ACTIVE:
            fmin = robot.slider_force_min[j] - robot.slider_mass[j] * acc[..., j]
            fmax = robot.slider_force_max[j] - robot.slider_mass[j] * acc[..., j]
            with np.errstate(divide='ignore', invalid='ignore'):
                a = np.where(ci > 0, fmin / ci, np.where(ci < 0, fmax / ci, -np.inf))
                b = np.where(ci > 0, fmax / ci, np.where(ci < 0, fmin / ci, np.inf))
            # |c| ~ 0: the slider needs F = m a only, feasible iff within its limits.
            zero = np.abs(ci) <= tol
            ok = (fmin <= 0) & (fmax >= 0)
            a = np.where(zero, np.where(ok, -np.inf, np.inf), a)
            b = np.where(zero, np.where(ok, np.inf, -np.inf), b)
            lo[..., i] = np.maximum(lo[..., i], a)
            hi[..., i] = np.minimum(hi[..., i], b)
        elif status == PASSIVE:
            perp = np.abs(ci) <= 1e-9
            lo[..., i] = np.where(perp, lo[..., i], np.maximum(lo[..., i], 0.0))
            hi[..., i] = np.where(perp, hi[..., i], np.minimum(hi[..., i], 0.0))
    return lo, hi


def carriage_gravity(robot: Any) -> np.ndarray:
    """Gravity along each slider's rail, ``g . d_j`` (m/s^2), shape (k,); planar and spatial robots.

    A carriage of mass ``m_j`` feels its weight ``m_j (g . d_j)`` along its rail, so an active slider's
    equilibrium reads ``F_j - c_i T_i = m_j (a_j - g . d_j)``: the weight enters every formula of the
    statics model as the acceleration ``-g . d_j`` (:func:`effective_tension_bounds` takes
    ``a - carriage_gravity(robot)``, :meth:`WrenchJacobian.equality_rhs` adds it). Zero for horizontal
    rails or in-plane gravity zero (every bundled planar robot). A passive carriage's row stays
    ``c_i T_i = 0``: on an inclined rail it is only in equilibrium at its end stop.
    """
    g = np.asarray(robot.gravity, dtype=float)
    return np.array([g @ robot.rail_directions[:, i] for i in robot.slider_chains], dtype=float)


def carriage_weight(robot: Any, sliders: Any = None) -> np.ndarray:
    """Carriage weight along each rail, ``m_j (g . d_j)`` (N), of the sliders ``sliders`` (indices; all
    by default): the term an active slider's force carries besides its cable's pull."""
    index = list(range(robot.n_sliders)) if sliders is None else list(sliders)
    if not index:
        return np.zeros(0)
    return robot.slider_mass[index] * carriage_gravity(robot)[index]


def slider_accelerations(robot: Robot, slider_accel: Any, batch_shape: tuple = ()) -> np.ndarray:
    """Validated slider accelerations (m/s^2) broadcast to ``batch_shape + (k,)``.

    Raises
    ------
    InputError
        Not numeric, non-finite, or not one value per slider (naming ``slider_accel``).
    """
    k = robot.n_sliders
    acc = as_array(slider_accel, 'slider_accel', (k,))
    try:
        return np.broadcast_to(acc, tuple(batch_shape) + (k,))
    except ValueError as exc:
        raise InputError(f'slider_accel: shape {acc.shape} does not match the batch {tuple(batch_shape)}') from exc


def check_drivable_slider_accel(slider_accel: np.ndarray, formulation: str, slider_status: Any) -> None:
    """Refuse a nonzero acceleration asked of a slider the model cannot accelerate.

    Only an active slider in the ``statics`` formulation has an equilibrium row that carries its
    acceleration (``F_j - c_i T_i = m_j a_j``). A locked slider is braked, a passive one has no actuator
    force, and the ``paper`` formulation has no slider rows at all: a nonzero request there used to be
    ignored silently.

    Parameters
    ----------
    slider_accel : ndarray, (..., k)
        Validated slider accelerations (m/s^2), any batch shape.
    formulation : {'statics', 'paper'}
    slider_status : sequence of str, (k,)
        Status of each slider (``'active'``, ``'passive'``, ``'locked'``).

    Raises
    ------
    InputError
        Naming ``slider_accel[j]``, its value and why it cannot be honoured.
    """
    acc = np.asarray(slider_accel, dtype=float)
    for j, status in enumerate(slider_status):
        if formulation == 'statics' and status == ACTIVE:
            continue
        nonzero = acc[..., j][acc[..., j] != 0.0]
        if nonzero.size:
            why = ("the 'paper' formulation has no slider-equilibrium rows, so no slider acceleration is "
                   "modelled (use formulation 'statics')" if formulation == 'paper' else
                   'that slider is locked (braked): it cannot move' if status == LOCKED else
                   'that slider is passive (no actuator force): it cannot be driven')
            raise InputError(f'slider_accel[{j}] = {float(nonzero.ravel()[0])} m/s^2: {why}')


def paper_case(robot: Robot) -> str:
    """Which of the paper's assemblies applies: ``'case2'`` (no active slider), ``'case3'`` (all active)
    or ``'case4'`` (mixed)."""
    st = robot.slider_status
    if ACTIVE not in st:
        return 'case2'
    return 'case3' if all(s == ACTIVE for s in st) else 'case4'


def paper_wrench_matrix(robot: Robot, pose: Any, sliders: Any = None,
                        geometry: CableGeometry | None = None) -> np.ndarray:
    r"""The paper's wrench Jacobian in the platform frame, shape ``(..., 3, n + k_active)``.

    Columns: every cable, then every active slider (see the module docstring for each column).
    """
    pose = as_array(pose, 'pose', (3,))
    g = cable_geometry(robot, pose, sliders) if geometry is None else geometry
    phi = pose[..., 2, None]
    cph, sph = np.cos(phi), np.sin(phi)
    ux, uy = g.directions[..., 0, :], g.directions[..., 1, :]
    bx, by = robot.attachments[0], robot.attachments[1]
    # Direction attachment -> exit point in {O} is (-cos g, sin g).
    dbx, dby = cph * ux + sph * uy, -sph * ux + cph * uy
    cg, sg = -dbx, dby
    l3 = g.lengths
    # Rail direction in {O} is (cos(g + t2), -sin(g + t2)).
    rx, ry = robot.rail_directions
    rbx, rby = cph * rx + sph * ry, -sph * rx + cph * ry
    cgt, sgt = rbx, -rby
    cos_t2 = cgt * cg + sgt * sg  # cos((g + t2) - g)
    case2 = np.stack([-cg, sg, bx * sg + by * cg], -2)
    case3_cable = np.stack([-sgt, -cgt, l3 * cos_t2 - bx * cgt + by * sgt], -2)
    # "Positive tensions at the cables": orient the cable column along u.
    sign = np.where(case3_cable[..., 0, :] * dbx + case3_cable[..., 1, :] * dby < 0, -1.0, 1.0)
    case3_cable = case3_cable * sign[..., None, :]
    slider_col = np.stack([-sg, -cg, l3 - bx * cg + by * sg], -2)
    cables = case2.copy()
    for i, status in zip(robot.slider_chains, robot.slider_status):
        if status in (PASSIVE, ACTIVE):
            cables[..., :, i] = case3_cable[..., :, i]
    cols = [cables] + [slider_col[..., :, [robot.slider_chains[j]]] for j in robot.active_sliders]
    return np.concatenate(cols, axis=-1)


def slider_equality_rows(robot: Any, rail_projection: np.ndarray) -> tuple:
    r"""Slider-equilibrium rows of the statics model at one configuration (planar or spatial robot).

    Parameters
    ----------
    robot : Robot or SpatialRobot
    rail_projection : ndarray, (n,)
        ``c_i = u_i . d_i`` per cable.

    Returns
    -------
    matrix : ndarray, (r, n + k_active)
        One row per active slider (``F_j - c_i T_i``) or passive slider (``c_i T_i``); locked ones have none.
    names : list of str
        ``'active:<slider>'`` or ``'passive:<slider>'``.
    sliders : list of int
        Slider index of each row.
    mass : list of float
        Carriage mass of an active row, 0 for a passive one (kg).
    """
    n = robot.n_cables
    act = robot.active_sliders
    m = n + len(act)
    rows, names, sl, mass = [], [], [], []
    col_of = {j: n + a for a, j in enumerate(act)}
    for j, (i, status) in enumerate(zip(robot.slider_chains, robot.slider_status)):
        if status == LOCKED:
            continue
        row = np.zeros(m)
        if status == ACTIVE:
            row[col_of[j]] = 1.0
            row[i] = -rail_projection[i]
            mass.append(robot.slider_mass[j])
        else:
            row[i] = rail_projection[i]
            mass.append(0.0)
        rows.append(row)
        names.append(f'{status}:{robot.slider_names[j]}')
        sl.append(j)
    return np.array(rows).reshape(len(rows), m), names, sl, mass


def _equality_rhs(mass: np.ndarray, sliders: np.ndarray, gravity: np.ndarray | None, slider_accel: Any,
                  k: int, exact: bool) -> np.ndarray:
    """``mass * (a - gravity)[sliders]``: the slider rows' right-hand side (see :func:`carriage_gravity`).

    ``slider_accel`` (k,) (m/s^2), ``None`` for zero; ``exact``: exactly ``k`` values, else at least ``k``.
    A robot without gravity along its rails gives ``mass * a`` bit for bit.
    """
    weight = gravity is not None and bool(np.any(gravity))
    if slider_accel is None:
        return mass * -gravity[sliders] if weight else np.zeros(len(mass))
    a = np.asarray(slider_accel, dtype=float) if not isinstance(slider_accel, str) else None
    if a is None or a.ndim != 1 or (a.shape[0] != k if exact else a.shape[0] < k) or not np.all(np.isfinite(a)):
        raise InputError(f'slider_accel: expected one finite acceleration per slider, got {slider_accel!r}')
    return mass * (a - gravity)[sliders] if weight else mass * a[sliders]


@dataclass(frozen=True)
class WrenchJacobian:
    r"""Wrench Jacobian of one configuration, with everything an allocator needs.

    Attributes
    ----------
    formulation : str
        ``'statics'`` or ``'paper'``.
    frame : str
        ``'platform'`` or ``'world'`` (frame of the wrench rows).
    rows : tuple
        ``('fx', 'fy', 'mz')``.
    columns : tuple
        Actuator names: every cable, then every active slider.
    matrix : ndarray, (3, m)
        Platform wrench per unit actuator force (statics: slider columns are zero).
    equality_matrix : ndarray, (r, m)
        Slider-equilibrium rows (statics; none for the paper model): ``equality_matrix @ x =
        equality_mass * a`` with ``a`` the desired slider accelerations of ``equality_sliders``.
    equality_names : tuple
        ``'active:<slider>'`` or ``'passive:<slider>'`` per row (for display).
    equality_status : tuple
        ``'active'`` or ``'passive'`` per row: the status of the row's slider.
    equality_sliders : ndarray of int, (r,)
        Slider index (into ``robot.slider_names``) of each row.
    equality_mass : ndarray, (r,)
        Carriage mass for active rows, 0 for passive rows (kg).
    lower, upper : ndarray, (m,)
        Actuator bounds: tensions ``[T_min, T_max]``, slider forces ``[F_min, F_max]`` (N).
    geometry : CableGeometry
        The cable geometry it was computed from.
    carriage_gravity : ndarray, (k,), optional
        Gravity along each slider's rail (m/s^2, :func:`carriage_gravity`); ``None``: zero. The slider
        rows' right-hand side is ``equality_mass * (a - carriage_gravity)``.
    """

    formulation: str
    frame: str
    rows: tuple
    columns: tuple
    matrix: np.ndarray
    equality_matrix: np.ndarray
    equality_names: tuple
    equality_status: tuple
    equality_sliders: np.ndarray
    equality_mass: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    geometry: CableGeometry
    carriage_gravity: np.ndarray | None = None

    def equality_rhs(self, slider_accel: Any = None) -> np.ndarray:
        """Right-hand side ``equality_mass * (a - g . d)`` of the slider rows (N) for desired slider
        accelerations ``a`` (k,) (m/s^2; zero by default), carriage weights included."""
        return _equality_rhs(self.equality_mass, self.equality_sliders, self.carriage_gravity, slider_accel,
                             int(self.equality_sliders.max()) + 1 if self.equality_sliders.size else 0, exact=False)

    def as_dict(self) -> dict:
        """JSON-ready description (rows, columns, matrix, equality rows, bounds)."""
        return {'formulation': self.formulation, 'frame': self.frame, 'rows': list(self.rows),
                'columns': list(self.columns), 'matrix': self.matrix.tolist(),
                'equality_rows': list(self.equality_names), 'equality_matrix': self.equality_matrix.tolist(),
                'lower': self.lower.tolist(), 'upper': self.upper.tolist()}


def wrench_jacobian(robot: Robot, pose: Any, sliders: Any = None, formulation: str = 'statics',
                    frame: str = 'platform') -> WrenchJacobian:
    """Wrench Jacobian and slider-equilibrium rows at a single configuration.

    Parameters
    ----------
    pose : array_like, (3,)
        ``(x, y, phi)`` (m, m, rad).
    sliders : array_like, (k,), optional
        Slider coordinates (m), home by default.
    formulation : {'statics', 'paper'}
    frame : {'platform', 'world'}
        Frame of the wrench rows. The paper model is derived in ``{O}``; its world version rotates the
        force rows.
    """
    _check_choice(formulation, FORMULATIONS, 'formulation')
    _check_choice(frame, FRAMES, 'frame')
    g = cable_geometry(robot, pose, sliders)
    if np.ndim(g.lengths) != 1:
        raise InputError(f'pose: wrench_jacobian takes one pose, got shape {np.shape(pose)}')
    n = robot.n_cables
    act = robot.active_sliders
    m = n + len(act)
    if formulation == 'statics':
        mat = np.zeros((3, m))
        mat[:, :n] = wrench_matrix(robot, pose, sliders, frame, geometry=g)
        eq, names, sl, mass = slider_equality_rows(robot, g.rail_projection)
    else:
        mat = paper_wrench_matrix(robot, pose, sliders, geometry=g)
        if frame == 'world':
            mat = rotate_wrench_rows(mat, pose[2], 'world')
        eq, names, sl, mass = np.zeros((0, m)), [], [], []
    lower = np.concatenate([robot.tension_min, robot.slider_force_min[list(act)]])
    upper = np.concatenate([robot.tension_max, robot.slider_force_max[list(act)]])
    return WrenchJacobian(formulation=formulation, frame=frame, rows=ROWS, columns=robot.actuator_names,
                          matrix=mat, equality_matrix=eq, equality_names=tuple(names),
                          equality_status=tuple(robot.slider_status[j] for j in sl),
                          equality_sliders=np.array(sl, dtype=int), equality_mass=np.array(mass, dtype=float),
                          lower=lower, upper=upper, geometry=g,
                          carriage_gravity=carriage_gravity(robot) if formulation == 'statics' else None)


def _float_literal(value: float) -> str:
    """Exact source text of a float (``repr`` round-trips), parenthesised for negative values."""
    return f'({float(value)!r})'


def _kernel_source(robot: Robot, platform: bool) -> tuple:
    r"""Source of :class:`WrenchKernel`'s update function for one robot, and the struct format it writes.

    The function ``fill(pose, s, kernel)`` runs the formulas of :func:`cable_geometry` and
    :func:`wrench_matrix` (same operations in the same order) for one configuration, with every
    robot constant (attachments, rail origins and directions) written into the code as an exact float
    literal and every loop unrolled: no indexing, no list, one local per value. It writes the
    stacked matrix ``[W; E]`` with one ``pack_into`` (``PACK`` in its namespace) whose format
    (returned) covers the entries that change with the pose and the constant ones of the slider
    columns; the zeros in between are pad bytes. It also sets ``kernel.lengths`` and
    ``kernel.rail_projection``. Non-finite or missing values raise ``ValueError``/``TypeError``
    (the caller names the field); a (near) zero-length cable calls ``ZERO_LENGTH(i)``.
    """
    n = robot.n_cables
    act = robot.active_sliders
    m = n + len(act)
    k = robot.n_sliders
    slider_of = {i: j for j, i in enumerate(robot.slider_chains)}
    col_of = {j: n + a for a, j in enumerate(act)}
    lit = _float_literal
    names = [f's{j}' for j in range(k)]
    lines = ['def fill(pose, s, kernel):', '    x, y, phi = pose']
    if k == 0:
        lines.append('    if len(s):\n        raise ValueError("no sliders")')
    else:
        lines.append(f'    {", ".join(names)}, = s')
    lines += [f'    total = x + y + phi{"".join(" + " + v for v in names)}',
              '    if total - total != 0.0:     # NaN or inf somewhere',
              '        raise ValueError("non-finite")',
              '    c = cos(phi)', '    sn = sin(phi)']
    cells = {}
    for i in range(n):
        bx, by = lit(robot.attachments[0, i]), lit(robot.attachments[1, i])
        ox, oy = lit(robot.rail_origins[0, i]), lit(robot.rail_origins[1, i])
        dx, dy = lit(robot.rail_directions[0, i]), lit(robot.rail_directions[1, i])
        if i in slider_of:
            sj = names[slider_of[i]]
            ax, ay = f'({ox} + {dx} * {sj})', f'({oy} + {dy} * {sj})'
        else:
            ax, ay = ox, oy
        lines += [f'    rx = c * {bx} - sn * {by}', f'    ry = sn * {bx} + c * {by}',
                  f'    vx = {ax} - x - rx', f'    vy = {ay} - y - ry',
                  f'    l{i} = sqrt(vx * vx + vy * vy)',
                  f'    if l{i} < {MIN_LENGTH!r}:', f'        ZERO_LENGTH({i})',
                  f'    ux = vx / l{i}', f'    uy = vy / l{i}',
                  f'    p{i} = ux * {dx} + uy * {dy}',
                  f'    m{i} = rx * uy - ry * ux']
        if platform:        # force rows in {O}: rotate by R(phi)^T
            lines += [f'    fx{i} = c * ux + sn * uy', f'    fy{i} = c * uy - sn * ux']
        else:
            lines += [f'    fx{i} = ux', f'    fy{i} = uy']
        cells[i], cells[m + i], cells[2 * m + i] = f'fx{i}', f'fy{i}', f'm{i}'
    row = 3
    for j, (i, status) in enumerate(zip(robot.slider_chains, robot.slider_status)):
        if status == LOCKED:
            continue
        if status == ACTIVE:
            cells[row * m + col_of[j]] = '1.0'
            cells[row * m + i] = f'-p{i}'
        else:
            cells[row * m + i] = f'p{i}'
        row += 1
    fmt, args, pad = '=', [], 0
    for index in range(row * m):
        if index in cells:
            if pad:
                fmt += f'{8 * pad}x'
                pad = 0
            fmt += 'd'
            args.append(cells[index])
        else:
            pad += 1
    if pad:
        fmt += f'{8 * pad}x'
    lines += [f'    PACK(BUFFER, 0, {", ".join(args)})',
              f'    kernel.lengths = [{", ".join(f"l{i}" for i in range(n))}]',
              f'    kernel.rail_projection = [{", ".join(f"p{i}" for i in range(n))}]']
    return '\n'.join(lines) + '\n', fmt


class WrenchKernel:
    r"""Single-pose statics wrench Jacobian into preallocated buffers: the control-loop hot path.

    :func:`wrench_jacobian` is the reference: it validates, broadcasts over batches and returns a fresh
    :class:`WrenchJacobian`. A control loop asks for one configuration of one robot at every cycle, and
    for 4-8 cables a numpy call costs more than the arithmetic it does (about 40 calls of 0.3-1 us each).
    This kernel runs the same formulas on Python floats in code specialised to the robot at
    construction (:func:`_kernel_source`: the robot's constants as exact literals, loops unrolled, one
    ``math.cos``/``math.sin`` per pose and one ``math.sqrt`` per cable) and writes the stacked matrix
    with one ``struct.pack_into``; a generic loop over per-cable tuples took 1.6-2x its time. Tests
    compare it with :func:`wrench_jacobian` to round-off for every bundled robot, frame and slider status.

    Parameters
    ----------
    robot : Robot
    frame : {'platform', 'world'}
        Frame of the wrench rows (the moment is about the platform centre in both).

    Attributes
    ----------
    matrix : ndarray, (3, m)
        Wrench per unit actuator force, columns as :attr:`WrenchJacobian.matrix` (slider columns zero).
        A view into :attr:`stacked`; overwritten by every :meth:`update`.
    equality_matrix : ndarray, (r, m)
        Slider-equilibrium rows, as :attr:`WrenchJacobian.equality_matrix` (view into :attr:`stacked`).
    stacked : ndarray, (3 + r, m)
        ``matrix`` above ``equality_matrix`` (C-contiguous): the QP constraint matrix.
    lower, upper : ndarray, (m,)
        Actuator bounds (N), constant for the robot (read-only).
    equality_names, equality_status, equality_sliders, equality_mass, columns
        As :class:`WrenchJacobian`.
    lengths : list of float, (n,)
        Cable lengths of the last update (m).
    rail_projection : list of float, (n,)
        ``u_i . d_i`` of the last update (world frame; 0 for fixed exit points).

    Notes
    -----
    The ``statics`` formulation only; the ``paper`` model goes through :func:`wrench_jacobian`.
    Not thread-safe (one kernel per thread).
    """

    def __init__(self, robot: Robot, frame: str = 'platform') -> None:
        self.robot = robot
        self.frame = _check_choice(frame, FRAMES, 'frame')
        n = robot.n_cables
        act = robot.active_sliders
        self.n, self.m = n, n + len(act)
        _, names, sl, mass = slider_equality_rows(robot, np.zeros(n))
        self.equality_names = tuple(names)
        self.equality_status = tuple(robot.slider_status[j] for j in sl)
        self.equality_sliders = np.array(sl, dtype=int)
        self.equality_mass = np.array(mass, dtype=float)
        self.carriage_gravity = carriage_gravity(robot)
        self.stacked = np.zeros((3 + len(names), self.m))
        self.matrix = self.stacked[:3]
        self.equality_matrix = self.stacked[3:]
        self.columns = robot.actuator_names
        self.lower = np.concatenate([robot.tension_min, robot.slider_force_min[list(act)]])
        self.upper = np.concatenate([robot.tension_max, robot.slider_force_max[list(act)]])
        self.lower.setflags(write=False)
        self.upper.setflags(write=False)
        self.lengths = [0.0] * n
        self.rail_projection = [0.0] * n
        self._home = [float(v) for v in robot.slider_home]
        source, fmt = _kernel_source(robot, self.frame == 'platform')
        namespace = {'cos': math.cos, 'sin': math.sin, 'sqrt': math.sqrt, 'BUFFER': self.stacked.reshape(-1),
                     'PACK': struct.Struct(fmt).pack_into, 'ZERO_LENGTH': self._zero_length}
        exec(compile(source, f'<WrenchKernel {robot.name}>', 'exec'), namespace)  # noqa: S102 - our own source
        self._fill = namespace['fill']
        self.source = source
        self.pose: Any = None         # the last update's inputs (as given, arrays as lists)
        self.sliders: Any = None

    def _zero_length(self, i: int) -> None:
        raise GeometryError(f'cable {self.robot.cable_names[i]}: zero length at this pose (exit point '
                            f'on the attachment); its direction is undefined')

    def update(self, pose: Any, sliders: Any = None) -> np.ndarray:
        """Recompute every buffer at one configuration; returns :attr:`stacked` (no copy).

        Parameters
        ----------
        pose : sequence of 3 floats
            ``(x, y, phi)`` (m, m, rad, world frame).
        sliders : sequence of k floats, optional
            Slider coordinates (m); home by default.

        Raises
        ------
        InputError
            Wrong number of values or a non-finite one (naming ``pose`` or ``sliders``); the buffers
            keep the previous configuration.
        GeometryError
            A cable of (near) zero length, as :func:`~rcdpr_ros.core.kinematics.cable_geometry`.
        """
        if type(pose) is np.ndarray:
            pose = pose.tolist()
        s = self._home if sliders is None else (sliders.tolist() if type(sliders) is np.ndarray else sliders)
        try:
            self._fill(pose, s, self)
        except (TypeError, ValueError) as exc:
            raise self._input_error(pose, s) from exc
        self.pose = pose
        self.sliders = s
        return self.stacked

    def _input_error(self, pose: Any, sliders: Any) -> InputError:
        """The error of a configuration the specialised code refused, naming the field."""
        def finite(values: Any, size: int) -> bool:
            try:
                return len(values) == size and all(math.isfinite(float(v)) for v in values)
            except (TypeError, ValueError):
                return False
        k = self.robot.n_sliders
        if not finite(pose, 3):
            return InputError(f'pose: expected (x, y, phi), three finite values (m, m, rad), got {pose!r}')
        return InputError(f'sliders: expected {k} finite slider coordinates (m), got {sliders!r}')

    def equality_rhs(self, slider_accel: Any = None) -> np.ndarray:
        """Right-hand side ``equality_mass * (a - g . d)`` of the slider rows (N; see
        :meth:`WrenchJacobian.equality_rhs`); ``slider_accel`` has exactly one value per slider."""
        return _equality_rhs(self.equality_mass, self.equality_sliders, self.carriage_gravity, slider_accel,
                             self.robot.n_sliders, exact=True)

    def jacobian(self) -> WrenchJacobian:
        """The last update as a :class:`WrenchJacobian` (copies; geometry recomputed by the reference)."""
        if self.pose is None:
            raise InputError('WrenchKernel.jacobian: no configuration yet (call update first)')
        g = cable_geometry(self.robot, np.array(self.pose, dtype=float), np.array(self.sliders, dtype=float))
        return WrenchJacobian(formulation='statics', frame=self.frame, rows=ROWS, columns=self.columns,
                              matrix=self.matrix.copy(), equality_matrix=self.equality_matrix.copy(),
                              equality_names=self.equality_names, equality_status=self.equality_status,
                              equality_sliders=self.equality_sliders.copy(),
                              equality_mass=self.equality_mass.copy(), lower=self.lower.copy(),
                              upper=self.upper.copy(), geometry=g, carriage_gravity=self.carriage_gravity.copy())
