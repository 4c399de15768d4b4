r"""Planar kinematics of an r-CDPR: cable geometry, inverse and forward kinematics.

Poses are ``(x, y, phi)``: platform centre in the world frame (m) and rotation about z (rad). Slider
coordinates ``s`` (m) place each exit point on its rail. Every function broadcasts over leading batch
dimensions: ``pose`` of shape ``(..., 3)`` and ``sliders`` of shape ``(..., k)`` give geometry of shape
``(..., 2, n)`` (vectors) or ``(..., n)`` (scalars per cable).

For the body-twist / Lie-group view of each chain (the paper's section 3) see :mod:`rcdpr_ros.core.lie`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import GeometryError, InputError, KinematicsError
from .robot import MIN_LENGTH, Robot


def as_array(value: Any, name: str, shape_tail: tuple) -> np.ndarray:
    """Float array whose trailing dimensions are ``shape_tail``; raises :class:`InputError` naming ``name``.

    NaN and inf are rejected.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f'{name}: not numeric ({value!r})') from exc
    tail = arr.shape[arr.ndim - len(shape_tail):] if arr.ndim >= len(shape_tail) else arr.shape
    if arr.ndim < len(shape_tail) or tuple(tail) != tuple(shape_tail):
        raise InputError(f'{name}: expected shape (..., {", ".join(map(str, shape_tail))}), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        bad = arr[~np.isfinite(arr)].ravel()[0]
        raise InputError(f'{name}: contains non-finite value {bad}')
    return arr


def rotation(phi: Any) -> np.ndarray:
    """Rotation matrices ``R(phi)``, shape ``(..., 2, 2)``."""
    phi = np.asarray(phi, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def sliders_or_home(robot: Robot, sliders: Any) -> np.ndarray:
    """Validated slider coordinates, shape ``(..., k)``; ``None`` means the robot's home positions."""
    if sliders is None:
        return robot.home_sliders()
    return as_array(sliders, 'sliders', (robot.n_sliders,))


def exit_points(robot: Robot, sliders: Any = None) -> np.ndarray:
    """Cable exit points on the frame (m, world), shape ``(..., 2, n)``.

    Exit point ``i`` is ``rail_origin_i + s_j * rail_direction_i`` for the slider ``j`` of chain ``i``,
    or the fixed anchor of an RPR chain.
    """
    s = sliders_or_home(robot, sliders)
    n = robot.n_cables
    coord = np.zeros(s.shape[:-1] + (n,))
    if robot.n_sliders:
        coord[..., list(robot.slider_chains)] = s
    return robot.rail_origins + coord[..., None, :] * robot.rail_directions


@dataclass(frozen=True)
class CableGeometry:
    r"""Cable geometry at a pose (world frame), shapes for a batch ``...`` of poses.

    Attributes
    ----------
    exit_points : ndarray, (..., 2, n)
        Exit points ``a_i`` on the frame (m).
    arms : ndarray, (..., 2, n)
        Platform attachment vectors ``R(phi) b_i`` from the platform centre (m).
    directions : ndarray, (..., 2, n)
        Unit vectors ``u_i`` from the attachment ``p + R b_i`` to the exit point: a tension ``T_i``
        pulls the platform with force ``T_i u_i``.
    lengths : ndarray, (..., n)
        Cable lengths ``l_i = |a_i - p - R b_i|`` (m).
    moments : ndarray, (..., n)
        ``(R b_i) x u_i`` (m): moment about the platform centre per newton of tension.
    rail_projection : ndarray, (..., n)
        ``u_i . d_i`` with ``d_i`` the rail direction (0 for fixed exit points): the cable pulls its
        slider carriage along the rail with ``-T_i * rail_projection_i``.
    """

    exit_points: np.ndarray
    arms: np.ndarray
    directions: np.ndarray
    lengths: np.ndarray
    moments: np.ndarray
    rail_projection: np.ndarray


def cable_geometry(robot: Robot, pose: Any, sliders: Any = None, *, check: bool = True) -> CableGeometry:
    """Cable vectors, lengths, unit directions and moment arms at ``pose``.

    Parameters
    ----------
    robot : Robot
    pose : array_like, (..., 3)
        ``(x, y, phi)`` in m, m, rad (world frame).
    sliders : array_like, (..., k), optional
        Slider coordinates (m); home when omitted.
    check : bool
        Validate inputs and raise on degenerate geometry (default). Hot loops that already validated may
        pass ``False``.

    Raises
    ------
    InputError
        Wrong shapes or non-finite values.
    GeometryError
        A cable of (near) zero length: its direction is undefined.
    """
    if robot.attachments.shape[0] != 2:  # planar code given a spatial robot would broadcast silently
        raise InputError(f'robot: {robot.name!r} is a spatial (6-DOF) robot; this computation is planar '
                         f'(use rcdpr_ros.core.se3 and spatial_statics)')
    if check:
        pose = as_array(pose, 'pose', (3,))
        s = sliders_or_home(robot, sliders)
    else:
        pose = np.asarray(pose, dtype=float)
        s = robot.home_sliders() if sliders is None else np.asarray(sliders, dtype=float)
    a = exit_points(robot, s) if check else _exit_points_fast(robot, s)
    c, sn = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    bx, by = robot.attachments[0], robot.attachments[1]
    arm_x = c[..., None] * bx - sn[..., None] * by
    arm_y = sn[..., None] * bx + c[..., None] * by
    vx = a[..., 0, :] - pose[..., 0, None] - arm_x
    vy = a[..., 1, :] - pose[..., 1, None] - arm_y
    lengths = np.hypot(vx, vy)
    if check and np.any(lengths < MIN_LENGTH):
        i = int(np.argmin(np.min(lengths.reshape(-1, robot.n_cables), axis=0)))
        raise GeometryError(f'cable {robot.cable_names[i]}: zero length at this pose (exit point on the '
                            f'attachment); its direction is undefined')
    with np.errstate(invalid='ignore', divide='ignore'):
        ux, uy = vx / lengths, vy / lengths
    moments = arm_x * uy - arm_y * ux
    d = robot.rail_directions
    proj = ux * d[0] + uy * d[1]
    return CableGeometry(exit_points=a, arms=np.stack([arm_x, arm_y], -2),
                         directions=np.stack([ux, uy], -2), lengths=lengths, moments=moments,
                         rail_projection=proj)


def _exit_points_fast(robot: Robot, s: np.ndarray) -> np.ndarray:
    coord = np.zeros(s.shape[:-1] + (robot.n_cables,))
    if robot.n_sliders:
        coord[..., list(robot.slider_chains)] = s
    return robot.rail_origins + coord[..., None, :] * robot.rail_directions


def limit_problems(robot: Robot, pose: Any, sliders: Any = None, tol: float = 1e-9) -> list:
    """What puts one configuration outside the robot's mechanical limits (empty when it is within).

    Checks every slider against its rail travel, every platform corner against the frame rectangle
    and every cable length against its ``[l_min, l_max]``. It only reports: the core evaluates such
    configurations anyway (workspace sweeps and planners rely on it); the CLI warns about them.

    Parameters
    ----------
    pose : array_like, (3,)
        ``(x, y, phi)`` (m, m, rad, world frame).
    sliders : array_like, (k,), optional
        Slider coordinates (m); home when omitted.
    tol : float
        Slack (m) before a value counts as outside.

    Returns
    -------
    list of str
        One line per problem, naming the field (``sliders[j]``, ``pose``, ``cable length``) and the value.

    Raises
    ------
    InputError
        Malformed pose or sliders (one configuration only).
    """
    pose = as_array(pose, 'pose', (3,))
    s = sliders_or_home(robot, sliders)
    if pose.shape != (3,) or s.shape != (robot.n_sliders,):
        raise InputError(f'pose/sliders: limit_problems takes one configuration, got shapes {pose.shape}, {s.shape}')
    problems = []
    for j, (name, v) in enumerate(zip(robot.slider_names, s)):
        lo, hi = robot.slider_travel_min[j], robot.slider_travel_max[j]
        if not lo - tol <= v <= hi + tol:
            problems.append(f'sliders[{j}] ({name}) = {v:.6g} m is outside its travel [{lo:.6g}, {hi:.6g}] m')
    fw, fh = robot.frame_half
    hw, hh = 0.5 * robot.platform.width, 0.5 * robot.platform.height
    corners = rotation(pose[2]) @ np.array([[hw, -hw, -hw, hw], [hh, hh, -hh, -hh]]) + pose[:2, None]
    out = (np.abs(corners[0]) > fw + tol) | (np.abs(corners[1]) > fh + tol)
    if np.any(out):
        where = ', '.join(f'({cx:.6g}, {cy:.6g})' for cx, cy in corners.T[out])
        problems.append(f'pose = {pose.tolist()}: platform corner(s) {where} m outside the '
                        f'{2 * fw:.6g} x {2 * fh:.6g} m frame')
    return problems + cable_length_problems(robot, cable_geometry(robot, pose, s, check=False).lengths, tol)


def cable_length_problems(robot: Robot, lengths: Any, tol: float = 0.0) -> list:
    """One line per cable whose length (m, shape ``(n,)``, measured or computed) is outside its
    ``[l_min, l_max]`` by more than ``tol`` (m); empty when all are inside."""
    return [f'cable length {name} = {v:.6g} m is outside its limits [{lo:.6g}, {hi:.6g}] m'
            for name, v, lo, hi in zip(robot.cable_names, lengths, robot.length_min, robot.length_max)
            if not lo - tol <= v <= hi + tol]


def cable_lengths(robot: Robot, pose: Any, sliders: Any = None) -> np.ndarray:
    """Cable lengths (m), shape ``(..., n)`` (inverse kinematics of the cables)."""
    return cable_geometry(robot, pose, sliders).lengths


def length_jacobian(robot: Robot, pose: Any, sliders: Any = None) -> np.ndarray:
    r"""Derivative of cable lengths with respect to the pose, shape ``(..., n, 3)``.

    ``dl_i/d(x, y) = -u_i`` and ``dl_i/dphi = -(R b_i) x u_i``, so ``dl/dpose = -W^T`` with ``W`` the
    world-frame wrench matrix: the statics wrench matrix is the virtual-work dual of the length Jacobian.
    """
    g = cable_geometry(robot, pose, sliders)
    return -np.stack([g.directions[..., 0, :], g.directions[..., 1, :], g.moments], -1)


def slider_length_jacobian(robot: Robot, pose: Any, sliders: Any = None) -> np.ndarray:
    """Derivative of cable lengths with respect to the slider coordinates, shape ``(..., n, k)``.

    ``dl_i/ds_j = u_i . d_i`` for the slider ``j`` of chain ``i`` (0 otherwise).
    """
    g = cable_geometry(robot, pose, sliders)
    out = np.zeros(g.lengths.shape + (robot.n_sliders,))
    for j, i in enumerate(robot.slider_chains):
        out[..., i, j] = g.rail_projection[..., i]
    return out


@dataclass(frozen=True)
class ChainJoints:
    r"""Joint values of every chain at a pose (the paper's PRPR joint vector per chain).

    Attributes
    ----------
    l1 : ndarray, (n,)
        Slider coordinate (m); NaN for fixed exit points.
    theta2 : ndarray, (n,)
        Pivot angle (rad) at the exit point: angle from the rail direction to the cable direction
        (exit point -> attachment), counter-clockwise, wrapped to (-pi, pi]; for fixed exit points the
        angle from the world x axis.
    l3 : ndarray, (n,)
        Cable length (m).
    gamma : ndarray, (n,)
        Contact angle (rad), defined as in the paper's Case-2 column: the direction from the attachment to
        the exit point, in the platform frame, is ``(-cos gamma, sin gamma)``.
    contact : ndarray, (2, n)
        Attachment points ``(x_oc, y_oc)`` in the platform frame (m).
    """

    l1: np.ndarray
    theta2: np.ndarray
    l3: np.ndarray
    gamma: np.ndarray
    contact: np.ndarray


def wrap_angle(a: Any) -> np.ndarray:
    """Wrap angles to ``(-pi, pi]``."""
    a = np.asarray(a, dtype=float)
    return -((-a + np.pi) % (2 * np.pi) - np.pi)


def inverse_kinematics(robot: Robot, pose: Any, sliders: Any = None) -> ChainJoints:
    """Joint values ``(l1, theta2, l3, gamma)`` of every chain at a single pose.

    See :class:`ChainJoints` for the angle conventions (they reproduce the paper's body-twist Jacobian).
    """
    pose = as_array(pose, 'pose', (3,))
    if pose.ndim != 1:
        raise InputError(f'pose: inverse_kinematics takes one pose, got shape {pose.shape}')
    s = sliders_or_home(robot, sliders)
    g = cable_geometry(robot, pose, s)
    phi = pose[2]
    # Direction attachment -> exit point in the platform frame.
    rt = rotation(-phi)
    d_body = rt @ g.directions
    gamma = np.arctan2(d_body[1], -d_body[0])
    # Cable direction exit point -> attachment (world), angle relative to the rail (or world x).
    inward = -g.directions
    ang_cable = np.arctan2(inward[1], inward[0])
    d = robot.rail_directions
    has_rail = np.hypot(d[0], d[1]) > 0.5
    ang_rail = np.where(has_rail, np.arctan2(d[1], d[0]), 0.0)
    theta2 = wrap_angle(ang_cable - ang_rail)
    l1 = np.full(robot.n_cables, np.nan)
    l1[list(robot.slider_chains)] = s
    return ChainJoints(l1=l1, theta2=theta2, l3=g.lengths, gamma=gamma, contact=np.array(robot.attachments))


@dataclass(frozen=True)
class FKResult:
    """Result of :func:`forward_kinematics`.

    Attributes
    ----------
    pose : ndarray, (3,)
        Estimated ``(x, y, phi)``.
    residual : float
        Largest absolute cable-length error at the estimate (m).
    iterations : int
        Levenberg-Marquardt iterations used.
    converged : bool
    """

    pose: np.ndarray
    residual: float
    iterations: int
    converged: bool


def _levenberg_marquardt(robot: Robot, lengths: np.ndarray, s: np.ndarray, x0: np.ndarray, tolerance: float,
                         max_iterations: int) -> tuple:
    """Damped Gauss-Newton from ``x0``: ``(pose, max |length residual|, iterations, converged)``."""
    x = x0.copy()
    lam = 1e-6

    def residual_and_jacobian(p: np.ndarray):
        g = cable_geometry(robot, p, s, check=False)
        return g.lengths - lengths, -np.stack([g.directions[0], g.directions[1], g.moments], -1)

    r, jac = residual_and_jacobian(x)
    cost = float(r @ r)
    it = 0
    converged = False
    for it in range(1, max_iterations + 1):
        jtj = jac.T @ jac
        grad = jac.T @ r
        try:
            step = -np.linalg.solve(jtj + lam * np.diag(np.diag(jtj) + 1e-12), grad)
        except np.linalg.LinAlgError:
            lam *= 10.0
            continue
        x_new = x + step
        r_new, jac_new = residual_and_jacobian(x_new)
        cost_new = float(r_new @ r_new)
        if np.isfinite(cost_new) and cost_new <= cost:
            x, r, jac, cost = x_new, r_new, jac_new, cost_new
            lam = max(lam * 0.1, 1e-12)
            if np.max(np.abs(step)) < tolerance:
                converged = True
                break
        else:
            lam *= 10.0
            if lam > 1e8:
                break
    res = float(np.max(np.abs(r))) if np.all(np.isfinite(r)) else float('inf')
    x[2] = float(wrap_angle(x[2]))
    if not converged and res < 1e-12:
        converged = True
    return x, res, it, converged and bool(np.all(np.isfinite(x)))


def cold_start_poses(robot: Robot, lengths: np.ndarray, sliders: Any = None, samples: int = 144,
                     keep: int = 3) -> np.ndarray:
    r"""Initial pose guesses for forward kinematics without a previous estimate, shape ``(K, 3)``.

    For a fixed orientation ``phi`` the cable equations ``|e_i - p|^2 = l_i^2`` with
    ``e_i = a_i - R(phi) b_i`` become linear in the position ``p`` once the first one is subtracted:
    ``2 (e_i - e_0) . p = |e_i|^2 - |e_0|^2 - l_i^2 + l_0^2``. The least-squares position is found on a
    grid of ``samples`` orientations; the (at most ``keep``) orientations where the length residual has a
    local minimum, best first, are returned with their positions. Empty when no orientation determines
    a position (the normal matrix of the linear system is singular there, as with fewer than 3 cables).
    """
    a = exit_points(robot, sliders_or_home(robot, sliders))                  # (2, n)
    phis = np.linspace(-np.pi, np.pi, samples, endpoint=False)
    arms = rotation(phis) @ robot.attachments                                  # (P, 2, n)
    e = a[None] - arms                                                         # (P, 2, n)
    ee = np.sum(e * e, axis=1)                                                 # (P, n)
    mat = 2.0 * np.swapaxes(e[:, :, 1:] - e[:, :, :1], 1, 2)                   # (P, n-1, 2)
    rhs = ee[:, 1:] - ee[:, :1] - lengths[1:] ** 2 + lengths[0] ** 2           # (P, n-1)
    normal = np.swapaxes(mat, 1, 2) @ mat                                      # (P, 2, 2)
    det = normal[:, 0, 0] * normal[:, 1, 1] - normal[:, 0, 1] * normal[:, 1, 0]
    ok = np.abs(det) > 1e-12 * np.maximum(np.einsum('pii->p', normal) ** 2, 1e-300)
    if not np.any(ok):
        return np.zeros((0, 3))
    atb = np.einsum('pki,pk->pi', mat[ok], rhs[ok])
    pos = np.linalg.solve(normal[ok], atb[..., None])[..., 0]                 # (P', 2)
    resid = np.max(np.abs(np.linalg.norm(e[ok] - pos[:, :, None], axis=1) - lengths), axis=1)
    phis = phis[ok]
    # Local minima of the residual along the (periodic) orientation grid.
    is_min = (resid <= np.roll(resid, 1)) & (resid <= np.roll(resid, -1))
    order = [k for k in np.argsort(resid) if is_min[k]][:keep]
    return np.column_stack([pos[order], phis[order]])


def forward_kinematics(robot: Robot, lengths: Any, sliders: Any = None, initial_pose: Any = None, *,
                       tolerance: float = 1e-10, max_iterations: int = 50,
                       residual_limit: float | None = None) -> FKResult:
    r"""Platform pose from cable lengths and slider coordinates (damped Gauss-Newton / LM).

    Solves ``min_pose ||l(pose) - lengths||^2`` starting from ``initial_pose`` (the last estimate in a
    control loop), with the analytic Jacobian of :func:`length_jacobian`. Without ``initial_pose`` it
    starts from the best guesses of :func:`cold_start_poses` (an orientation scan; the frame centre
    when that has none) and keeps the lowest residual, so a cold start does not stop in a local
    minimum near the frame centre. With more cables than 3 the problem is over-determined, so
    measurement noise leaves a non-zero residual; the solution is the least-squares pose.

    Parameters
    ----------
    lengths : array_like, (n,)
        Measured cable lengths (m).
    sliders : array_like, (k,), optional
        Slider coordinates (m); home when omitted.
    initial_pose : array_like, (3,), optional
    tolerance : float
        Stop when the pose step is below this (m / rad), ``>= 0``.
    max_iterations : int
        Iterations per start, ``>= 1``.
    residual_limit : float, optional
        Largest acceptable length residual (m) at convergence, ``>= 0``; default
        ``1e-6 + 1e-3 * max(lengths)``.

    Raises
    ------
    InputError
        Malformed lengths, sliders, initial pose or settings.
    KinematicsError
        No convergence within ``max_iterations`` or residual above ``residual_limit`` (inconsistent
        lengths); carries ``residual`` and ``iterations``.
    """
    lengths = as_array(lengths, 'lengths', (robot.n_cables,))
    if lengths.ndim != 1:
        raise InputError(f'lengths: forward_kinematics takes one set of lengths, got shape {lengths.shape}')
    if np.any(lengths <= 0):
        raise InputError(f'lengths: must be > 0, got {lengths.tolist()}')
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1:
        raise InputError(f'max_iterations: expected an integer >= 1, got {max_iterations!r}')
    for name, value in (('tolerance', tolerance), ('residual_limit', residual_limit)):
        if value is None and name == 'residual_limit':
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                or not np.isfinite(value) or value < 0:
            raise InputError(f'{name}: expected a finite number >= 0, got {value!r}')
    s = sliders_or_home(robot, sliders)
    if residual_limit is None:
        residual_limit = 1e-6 + 1e-3 * float(np.max(lengths))
    if initial_pose is not None:
        starts = [as_array(initial_pose, 'initial_pose', (3,)).reshape(3)]
    else:
        starts = list(cold_start_poses(robot, lengths, s)) or [np.zeros(3)]
    best = None
    for x0 in starts:
        x, res, it, converged = _levenberg_marquardt(robot, lengths, s, np.asarray(x0, dtype=float), tolerance,
                                                     max_iterations)
        if best is None or (converged, -res) > (best[3], -best[1]):
            best = (x, res, it, converged)
        if converged and res < 1e-12:
            break
    x, res, it, converged = best
    if not converged or res > residual_limit:
        raise KinematicsError(f'forward kinematics did not converge: residual {res:.3g} m after {it} '
                              f'iterations (limit {residual_limit:.3g} m)', residual=res, iterations=it)
    return FKResult(pose=x, residual=res, iterations=it, converged=True)
