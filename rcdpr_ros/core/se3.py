r"""SE(3) kinematics of a spatial r-CDPR: poses, inverse kinematics with pulleys, twist Jacobians, FK.

Poses
-----
A pose is ``(x, y, z, rx, ry, rz)``: the platform origin in the world frame (m) and a rotation vector
(axis times angle, rad), or ``(x, y, z, qx, qy, qz, qw)`` with a quaternion (normalised here). Every
function broadcasts over leading batch dimensions (``pose`` of shape ``(..., 6)``).

Twists and wrenches
-------------------
Twists are ``V = (v, w)``: the velocity of the point of the platform at its origin and the angular
velocity, both in the world frame ("mixed" frame). Wrenches are ``(f, m)``: force and moment about the
platform origin, world frame, so that the power is ``f . v + m . w``. The adjoint of ``T = (R, t)`` in
this (linear, angular) ordering is ``[[R, [t]x R], [0, R]]``; :func:`chain_twist_jacobian` builds each
joint's twist as ``Ad(T_joint) S_local`` from its screw in its own frame.

Cable geometry with a pulley (Pott's WireX model)
-------------------------------------------------
The cable arrives at the pivot point ``A`` along the swivel axis ``z_A``; the pulley (radius ``r``)
swivels about ``z_A`` by ``gamma`` so that its plane contains the attachment ``B``, its centre is
``M = A + r x'`` (``x'`` the unit part of ``B - A`` normal to ``z_A``), and the cable wraps by
``beta`` before it leaves at the tangent point ``C``. In the pulley plane with coordinates
``(x', z_A)`` about ``M``, ``B - M = Rot(beta) (-r, -l_f)`` with the free length
``l_f = sqrt(|B - M|^2 - r^2)``; the cable length is ``r beta + l_f`` and its direction at the
platform is ``u = (C - B) / l_f``. Because ``C`` is a tangent point, ``dl/dB = -u`` exactly, so the
wrench model below is the point-exit-point one with ``C`` in place of the exit point (tested by finite
differences). ``gamma`` is measured about ``z_A`` from a reference axis ``x_A`` normal to it (the
world x axis projected, or the world y axis when ``z_A`` is along x).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import GeometryError, InputError, KinematicsError
from .kinematics import as_array
from .spatial import MIN_LENGTH, SpatialRobot

#: Rotation angles below which the series expansions of Rodrigues' formula are used (rad).
_SMALL_ANGLE = 1e-8


# ======================================================================================================
# SO(3) / SE(3) helpers
# ======================================================================================================

def hat(w: Any) -> np.ndarray:
    """Skew matrices ``[w]x`` of vectors ``w`` (..., 3) -> (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    z = np.zeros(w.shape[:-1])
    return np.stack([np.stack([z, -w[..., 2], w[..., 1]], -1),
                     np.stack([w[..., 2], z, -w[..., 0]], -1),
                     np.stack([-w[..., 1], w[..., 0], z], -1)], -2)


def rotvec_to_matrix(rv: Any) -> np.ndarray:
    """Rotation matrices from rotation vectors (axis times angle, rad), (..., 3) -> (..., 3, 3)."""
    rv = np.asarray(rv, dtype=float)
    th = np.linalg.norm(rv, axis=-1)[..., None, None]
    k = hat(rv)
    small = th < _SMALL_ANGLE
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th ** 2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th ** 2 / 24.0, (1.0 - np.cos(ths)) / ths ** 2)
    return np.eye(3) + a * k + b * (k @ k)


def matrix_to_rotvec(rot: Any) -> np.ndarray:
    """Rotation vectors (rad) of rotation matrices (..., 3, 3) -> (..., 3), angle in ``[0, pi]``."""
    rot = np.asarray(rot, dtype=float)
    q = matrix_to_quaternion(rot)
    return quaternion_to_rotvec(q)


def quaternion_to_matrix(q: Any) -> np.ndarray:
    """Rotation matrices of quaternions ``(qx, qy, qz, qw)`` (normalised here), (..., 4) -> (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise InputError(f'quaternion: zero quaternion {q.tolist()}')
    x, y, z, w = np.moveaxis(q / norm, -1, 0)
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


def matrix_to_quaternion(rot: Any) -> np.ndarray:
    """Unit quaternions ``(qx, qy, qz, qw)`` with ``qw >= 0`` of rotation matrices, (..., 3, 3) -> (..., 4)."""
    m = np.asarray(rot, dtype=float)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    # Shepperd: pick the largest of 4 candidates for a well-conditioned square root.
    cand = np.stack([1 + 2 * m[..., 0, 0] - tr, 1 + 2 * m[..., 1, 1] - tr, 1 + 2 * m[..., 2, 2] - tr, 1 + tr], -1)
    k = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], -1)[..., 0], 1e-300)) * 2  # 4 |q_k|
    q = np.empty(m.shape[:-2] + (4,))
    r = lambda i, j: m[..., i, j]  # noqa: E731
    opts = [
        np.stack([s / 4, (r(0, 1) + r(1, 0)) / s, (r(0, 2) + r(2, 0)) / s, (r(2, 1) - r(1, 2)) / s], -1),
        np.stack([(r(0, 1) + r(1, 0)) / s, s / 4, (r(1, 2) + r(2, 1)) / s, (r(0, 2) - r(2, 0)) / s], -1),
        np.stack([(r(0, 2) + r(2, 0)) / s, (r(1, 2) + r(2, 1)) / s, s / 4, (r(1, 0) - r(0, 1)) / s], -1),
        np.stack([(r(2, 1) - r(1, 2)) / s, (r(0, 2) - r(2, 0)) / s, (r(1, 0) - r(0, 1)) / s, s / 4], -1)]
    for i in range(4):
        q = np.where((k == i)[..., None], opts[i], q)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def quaternion_to_rotvec(q: Any) -> np.ndarray:
    """Rotation vectors of unit quaternions ``(qx, qy, qz, qw)``, (..., 4) -> (..., 3)."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., 3:4] < 0, -q, q)
    v = q[..., :3]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    th = 2.0 * np.arctan2(s, q[..., 3:4])
    scale = np.where(s < _SMALL_ANGLE, 2.0 / np.maximum(q[..., 3:4], 1e-300), th / np.where(s < _SMALL_ANGLE, 1.0, s))
    return v * scale


def as_pose(pose: Any, name: str = 'pose') -> tuple:
    """Position (..., 3) and rotation (..., 3, 3) of poses (..., 6) (rotation vector) or (..., 7) (quaternion).

    Raises
    ------
    InputError
        Not numeric, non-finite, a last axis other than 6 or 7, or a zero quaternion (naming ``name``).
    """
    try:
        arr = np.asarray(pose, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f'{name}: not numeric ({pose!r})') from exc
    if arr.ndim < 1 or arr.shape[-1] not in (6, 7):
        raise InputError(f'{name}: expected (x, y, z, rx, ry, rz) or (x, y, z, qx, qy, qz, qw), got shape '
                         f'{arr.shape}')
    arr = as_array(arr, name, (arr.shape[-1],))
    rot = rotvec_to_matrix(arr[..., 3:6]) if arr.shape[-1] == 6 else quaternion_to_matrix(arr[..., 3:7])
    return arr[..., :3], rot


def pose_vector(position: Any, rotation: Any) -> np.ndarray:
    """Pose ``(x, y, z, rx, ry, rz)`` from a position (..., 3) and a rotation matrix (..., 3, 3)."""
    return np.concatenate([np.asarray(position, dtype=float), matrix_to_rotvec(rotation)], -1)


def adjoint(rotation: Any, translation: Any) -> np.ndarray:
    """Adjoint ``[[R, [t]x R], [0, R]]`` of ``T = (R, t)`` for (linear, angular) twists, (..., 6, 6)."""
    rot = np.asarray(rotation, dtype=float)
    t = np.asarray(translation, dtype=float)
    out = np.zeros(rot.shape[:-2] + (6, 6))
    out[..., :3, :3] = rot
    out[..., 3:, 3:] = rot
    out[..., :3, 3:] = hat(t) @ rot
    return out


def compose_twist(position: Any, rotation: Any, twist: Any) -> tuple:
    """Pose after the small motion ``twist = (dv, dw)`` (world frame): ``p + dv``, ``exp([dw]) R``."""
    twist = np.asarray(twist, dtype=float)
    return np.asarray(position) + twist[..., :3], rotvec_to_matrix(twist[..., 3:]) @ np.asarray(rotation)


# ======================================================================================================
# Cable geometry (inverse kinematics)
# ======================================================================================================

def sliders_or_home(robot: SpatialRobot, sliders: Any) -> np.ndarray:
    """Validated slider coordinates (..., k); ``None`` means home."""
    if sliders is None:
        return robot.home_sliders()
    return as_array(sliders, 'sliders', (robot.n_sliders,))


def pivot_points(robot: SpatialRobot, sliders: Any = None) -> np.ndarray:
    """Pivot points ``A_i`` (m, world): rail origin plus slider coordinate times direction, (..., 3, n)."""
    s = sliders_or_home(robot, sliders)
    coord = np.zeros(s.shape[:-1] + (robot.n_cables,))
    if robot.n_sliders:
        coord[..., list(robot.slider_chains)] = s
    return robot.rail_origins + coord[..., None, :] * robot.rail_directions


def _reference_axes(axis: np.ndarray) -> np.ndarray:
    """Unit reference ``x_A`` normal to each swivel axis (3, n): world x projected, else world y."""
    ref = np.zeros_like(axis)
    ref[0] = 1.0
    ref = ref - np.sum(ref * axis, 0) * axis
    bad = np.linalg.norm(ref, axis=0) < 1e-6
    alt = np.zeros_like(axis)
    alt[1] = 1.0
    alt = alt - np.sum(alt * axis, 0) * axis
    ref = np.where(bad, alt, ref)
    norm = np.linalg.norm(ref, axis=0)
    return ref / np.where(norm > 0, norm, 1.0)


@dataclass(frozen=True)
class SpatialGeometry:
    r"""Cable geometry of a batch ``...`` of configurations (world frame).

    Attributes
    ----------
    position : ndarray, (..., 3)
        Platform origin ``p`` (m).
    rotation : ndarray, (..., 3, 3)
        Platform orientation ``R``.
    pivots : ndarray, (..., 3, n)
        Pivot points ``A_i`` (m), on the rails.
    exit_points : ndarray, (..., 3, n)
        Effective exit points ``C_i`` (m): the pulley tangent point, or ``A_i`` without a pulley.
    arms : ndarray, (..., 3, n)
        ``R b_i`` (m): attachment relative to the platform origin.
    attachment_points : ndarray, (..., 3, n)
        ``B_i = p + R b_i`` (m).
    directions : ndarray, (..., 3, n)
        Unit ``u_i`` from ``B_i`` towards ``C_i``: a tension pulls the platform with ``T_i u_i``.
    lengths : ndarray, (..., n)
        Cable lengths from the pivot point (wrapped arc plus free length) (m).
    free_lengths : ndarray, (..., n)
        ``|C_i - B_i|`` (m).
    swivel, wrap : ndarray, (..., n)
        Pulley angles ``gamma_i`` and ``beta_i`` (rad); 0 without a pulley.
    rail_projection : ndarray, (..., n)
        ``c_i = u_i . d_i`` (0 for a chain without a slider): slider equilibrium ``F_j = c_i T_i + m_j a_j``.
    """

    position: np.ndarray
    rotation: np.ndarray
    pivots: np.ndarray
    exit_points: np.ndarray
    arms: np.ndarray
    attachment_points: np.ndarray
    directions: np.ndarray
    lengths: np.ndarray
    free_lengths: np.ndarray
    swivel: np.ndarray
    wrap: np.ndarray
    rail_projection: np.ndarray

    @property
    def moments(self) -> np.ndarray:
        """``R b_i x u_i`` (m), (..., 3, n): moment about the platform origin per unit tension."""
        return np.cross(self.arms, self.directions, axis=-2)


def rotation_of_rotvec(rv: Any) -> np.ndarray:
    """Rotation matrix (3, 3) of one rotation vector (3,): :func:`rotvec_to_matrix` in scalar code (for loops)."""
    x, y, z = (float(v) for v in rv)
    th2 = x * x + y * y + z * z
    if th2 < _SMALL_ANGLE ** 2:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    return np.array([[1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
                     [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
                     [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)]])


def point_cable_geometry(robot: SpatialRobot, position: np.ndarray, rotation: np.ndarray,
                         sliders: np.ndarray) -> 'SpatialGeometry':
    """:func:`spatial_geometry` of one configuration ``(p (3,), R (3, 3), sliders (k,))`` of a robot **without
    pulleys**, for loops: no pose conversions, no batching; raises :class:`GeometryError` for a zero-length
    cable."""
    arms = rotation @ robot.attachments
    coord = np.zeros(robot.n_cables)
    if robot.n_sliders:
        coord[list(robot.slider_chains)] = sliders
    pivots = robot.rail_origins + coord * robot.rail_directions
    b = position[:, None] + arms
    v = pivots - b
    lengths = np.sqrt(np.einsum('ij,ij->j', v, v))
    if np.any(lengths < MIN_LENGTH):
        raise GeometryError(f'pose: zero-length cable (attachment on exit point) for cable(s) '
                            f'{np.nonzero(lengths < MIN_LENGTH)[0].tolist()}')
    u = v / lengths
    zero = np.zeros(robot.n_cables)
    return SpatialGeometry(position=position, rotation=rotation, pivots=pivots, exit_points=pivots, arms=arms,
                           attachment_points=b, directions=u, lengths=lengths, free_lengths=lengths, swivel=zero,
                           wrap=zero, rail_projection=np.einsum('ij,ij->j', u, robot.rail_directions))


def spatial_geometry(robot: SpatialRobot, pose: Any, sliders: Any = None) -> SpatialGeometry:
    """Inverse kinematics: cable geometry, lengths and pulley angles at poses (..., 6 or 7).

    Raises
    ------
    InputError
        Malformed pose or sliders.
    GeometryError
        A zero-length cable (attachment on its exit point) or an attachment inside a pulley's circle.
    """
    p, rot = as_pose(pose)
    a = pivot_points(robot, sliders)
    batch = np.broadcast_shapes(p.shape[:-1], a.shape[:-2])
    arms = rot @ robot.attachments
    b = p[..., :, None] + arms
    a = np.broadcast_to(a, batch + a.shape[-2:])
    b = np.broadcast_to(b, batch + b.shape[-2:])
    r = robot.pulley_radius
    v = a - b
    lengths = np.linalg.norm(v, axis=-2)
    if np.any(lengths < MIN_LENGTH):
        raise GeometryError(f'pose: zero-length cable (attachment on exit point) for cable(s) '
                            f'{sorted(set(np.nonzero(lengths < MIN_LENGTH)[-1].tolist()))}')
    u = v / lengths[..., None, :]
    c = a.copy()
    free = lengths.copy()
    swivel = np.zeros(lengths.shape)
    wrap = np.zeros(lengths.shape)
    if robot.has_pulleys:
        pi = np.nonzero(r > 0)[0]
        z = robot.pulley_axis[:, pi]
        xa = _reference_axes(z)
        ya = np.cross(z, xa, axis=0)
        ri = r[pi]
        d = b[..., :, pi] - a[..., :, pi]  # A -> B
        dz = np.sum(d * z, -2)
        perp = d - dz[..., None, :] * z
        pn = np.linalg.norm(perp, axis=-2)
        gam = np.arctan2(np.sum(d * ya, -2), np.sum(d * xa, -2))
        xp = np.where(pn[..., None, :] > 1e-12, perp / np.where(pn > 1e-12, pn, 1.0)[..., None, :], xa)
        m = a[..., :, pi] + xp * ri
        dm = b[..., :, pi] - m
        bx = np.sum(dm * xp, -2)
        bz = np.sum(dm * z, -2)
        dist2 = bx * bx + bz * bz
        if np.any(dist2 <= ri * ri * (1 + 1e-12)):
            bad = sorted(set(pi[np.nonzero(dist2 <= ri * ri * (1 + 1e-12))[-1]].tolist()))
            raise GeometryError(f'pose: attachment inside the pulley circle of cable(s) {bad}')
        lf = np.sqrt(dist2 - ri * ri)
        beta = np.mod(np.arctan2(bz, bx) - np.arctan2(-lf, -ri), 2 * np.pi)
        cb, sb = np.cos(beta), np.sin(beta)
        ci = m - ri * (cb[..., None, :] * xp + sb[..., None, :] * z)
        ui = -(sb[..., None, :] * xp - cb[..., None, :] * z)
        c[..., :, pi] = ci
        u[..., :, pi] = ui
        free[..., pi] = lf
        lengths[..., pi] = ri * beta + lf
        swivel[..., pi] = gam
        wrap[..., pi] = beta
    proj = np.sum(u * robot.rail_directions, -2)
    return SpatialGeometry(position=np.broadcast_to(p, batch + (3,)), rotation=np.broadcast_to(rot, batch + (3, 3)),
                           pivots=a, exit_points=c, arms=np.broadcast_to(arms, batch + arms.shape[-2:]),
                           attachment_points=b, directions=u, lengths=lengths, free_lengths=free,
                           swivel=swivel, wrap=wrap, rail_projection=proj)


def cable_lengths(robot: SpatialRobot, pose: Any, sliders: Any = None) -> np.ndarray:
    """Cable lengths (m), (..., n)."""
    return spatial_geometry(robot, pose, sliders).lengths


def length_jacobian(robot: SpatialRobot, pose: Any, sliders: Any = None) -> np.ndarray:
    r"""``dl/dV`` (..., n, 6) for a platform twist ``V = (v, w)`` (world frame, about the platform origin).

    Row ``i`` is ``-(u_i, R b_i x u_i)``: the negative transpose of the wrench matrix (virtual work).
    """
    return length_jacobian_from_geometry(spatial_geometry(robot, pose, sliders))


def length_jacobian_from_geometry(geometry: SpatialGeometry) -> np.ndarray:
    """:func:`length_jacobian` (..., n, 6) of a geometry already computed."""
    g = geometry
    return -np.swapaxes(np.concatenate([g.directions, g.moments], -2), -1, -2)


def slider_length_jacobian(robot: SpatialRobot, pose: Any, sliders: Any = None) -> np.ndarray:
    """``dl/ds`` (..., n, k): moving slider ``j`` (chain ``i``) changes only ``l_i``, by ``c_i = u_i . d_i``."""
    g = spatial_geometry(robot, pose, sliders)
    out = np.zeros(g.lengths.shape + (robot.n_sliders,))
    for j, i in enumerate(robot.slider_chains):
        out[..., i, j] = g.rail_projection[..., i]
    return out


# ======================================================================================================
# Chain twist Jacobians (adjoints)
# ======================================================================================================

#: Local screws (linear, angular) of a revolute and a prismatic joint about / along their frame's z axis.
_REVOLUTE_Z = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
_PRISMATIC_Z = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def _frame_with_z(axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit ``axis``."""
    z = axis / np.linalg.norm(axis)
    x = _reference_axes(z[:, None])[:, 0]
    return np.column_stack([x, np.cross(z, x), z])


def chain_twist_jacobian(robot: SpatialRobot, pose: Any, sliders: Any, chain: int) -> tuple:
    r"""Joint twists of one chain at one configuration, (6, 8), and their joint names.

    The chain P-S-P-S (slider; spherical pivot at ``A`` as three revolutes about world x, y, z; cable
    prismatic from ``A`` towards the attachment; spherical contact at ``B``) maps joint rates to the
    platform twist: ``V = J qdot`` (``V`` about the platform origin, world frame). Each column is
    ``Ad(T_pk) S_local`` with ``T_pk`` the pose of joint frame ``k`` relative to a world-aligned frame at
    the platform origin and ``S_local`` the joint's screw in its own frame. A fixed exit point gives a
    zero slider column. Pulleys are not part of this chain (their effect on the wrench model is exact
    through the tangent point; see the module docstring).

    Raises
    ------
    InputError
        One configuration only; ``chain`` out of range; a chain with a pulley.
    """
    if not 0 <= int(chain) < robot.n_cables:
        raise InputError(f'chain: {chain} is not in [0, {robot.n_cables})')
    i = int(chain)
    if robot.pulley_radius[i] > 0:
        raise InputError(f'chain: chain {i} has a pulley; its twist Jacobian is not modelled as a serial chain')
    g = spatial_geometry(robot, pose, sliders)
    if g.lengths.ndim != 1:
        raise InputError(f'pose: chain_twist_jacobian takes one pose, got shape {np.shape(pose)}')
    p = g.position
    a = g.pivots[:, i]
    b = g.attachment_points[:, i]
    u = g.directions[:, i]
    cols = []
    d = robot.rail_directions[:, i]
    if np.linalg.norm(d) > 0:
        cols.append(adjoint(_frame_with_z(d), a - p) @ _PRISMATIC_Z)
    else:
        cols.append(np.zeros(6))
    for k in range(3):
        cols.append(adjoint(_frame_with_z(np.eye(3)[k]), a - p) @ _REVOLUTE_Z)
    cols.append(adjoint(_frame_with_z(-u), b - p) @ _PRISMATIC_Z)
    for k in range(3):
        cols.append(adjoint(_frame_with_z(np.eye(3)[k]), b - p) @ _REVOLUTE_Z)
    c = robot.chains[i]
    names = ((c.slider.name if c.slider else f'{c.pivot}_fixed',) + tuple(f'{c.pivot}_{ax}' for ax in 'xyz')
             + (c.cable,) + tuple(f'{c.contact}_{ax}' for ax in 'xyz'))
    return np.column_stack(cols), names


# ======================================================================================================
# Forward kinematics (Levenberg-Marquardt on SE(3))
# ======================================================================================================

@dataclass(frozen=True)
class SpatialFKResult:
    """Forward kinematics answer.

    Attributes
    ----------
    pose : ndarray, (6,)
        ``(x, y, z, rx, ry, rz)`` (m, rad).
    rotation : ndarray, (3, 3)
    residual : float
        Largest ``|l(pose) - l_measured|`` (m).
    iterations : int
        LM iterations of the accepted start.
    start : int
        Index of the accepted start pose.
    starts_tried : int
    converged : bool
        ``residual <= tolerance``.
    """

    pose: np.ndarray
    rotation: np.ndarray
    residual: float
    iterations: int
    start: int
    starts_tried: int
    converged: bool


def _lm(robot: SpatialRobot, lengths: np.ndarray, s: np.ndarray, p: np.ndarray, rot: np.ndarray,
        tolerance: float, max_iterations: int) -> tuple:
    lam = 1e-3
    try:
        g = spatial_geometry(robot, np.concatenate([p, matrix_to_rotvec(rot)]), s)
    except Exception:  # noqa: BLE001 - a start on a degenerate configuration is just a bad start
        return p, rot, np.inf, 0
    f = g.lengths - lengths
    cost = float(f @ f)
    it = 0
    for it in range(1, max_iterations + 1):
        if np.max(np.abs(f)) <= tolerance:
            return p, rot, float(np.max(np.abs(f))), it - 1
        jac = -np.vstack([g.directions, g.moments]).T
        jtj = jac.T @ jac
        grad = jac.T @ f
        while True:
            try:
                step = -np.linalg.solve(jtj + lam * (np.diag(np.diag(jtj)) + 1e-12 * np.eye(6)), grad)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            p_new, rot_new = compose_twist(p, rot, step)
            try:
                g_new = spatial_geometry(robot, np.concatenate([p_new, matrix_to_rotvec(rot_new)]), s)
                f_new = g_new.lengths - lengths
                cost_new = float(f_new @ f_new)
            except Exception:  # noqa: BLE001 - a step into a degenerate pose is rejected
                cost_new = np.inf
            if cost_new < cost:
                p, rot, g, f, cost = p_new, rot_new, g_new, f_new, cost_new
                lam = max(lam / 3, 1e-12)
                break
            lam *= 4
            if lam > 1e12:
                return p, rot, float(np.max(np.abs(f))), it
    return p, rot, float(np.max(np.abs(f))), it


def default_starts(robot: SpatialRobot, count: int = 9) -> np.ndarray:
    """Start poses for FK: the frame centre, then a 2 x 2 x 2 grid at the quarter points (identity rotation)."""
    c, h = robot.frame_center, robot.frame_half
    pts = [c] + [c + 0.5 * h * (2 * np.array(q, dtype=float) - 1) for q in np.ndindex(2, 2, 2)]
    return np.array([np.concatenate([q, np.zeros(3)]) for q in pts[:count]])


def forward_kinematics(robot: SpatialRobot, lengths: Any, sliders: Any = None, initial_pose: Any = None, *,
                       tolerance: float = 1e-9, max_iterations: int = 100, starts: Any = None,
                       strict: bool = False) -> SpatialFKResult:
    r"""Pose from cable lengths and slider positions by Levenberg-Marquardt on SE(3).

    Each step solves ``(J^T J + lambda diag(J^T J)) V = -J^T (l(pose) - l)`` for a twist ``V`` (``J`` =
    :func:`length_jacobian`) and updates ``p <- p + v``, ``R <- exp([w]) R``. From ``initial_pose`` first
    (when given), then from ``starts`` (default :func:`default_starts`) until one converges; the best
    answer is returned either way.

    Parameters
    ----------
    lengths : array_like, (n,)
        Measured cable lengths (m).
    sliders : array_like, (k,), optional
        Slider coordinates (m); home by default.
    initial_pose : array_like, (6,) or (7,), optional
    tolerance : float
        Accept when every length residual is below this (m).
    strict : bool
        Raise :class:`KinematicsError` (with residual and iterations) when no start converges.
    """
    lengths = as_array(lengths, 'lengths', (robot.n_cables,))
    if lengths.ndim != 1:
        raise InputError(f'lengths: forward_kinematics takes one configuration, got shape {lengths.shape}')
    s = sliders_or_home(robot, sliders)
    cand = [] if initial_pose is None else [initial_pose]
    cand += list(default_starts(robot) if starts is None else np.atleast_2d(np.asarray(starts, dtype=float)))
    best = None
    for k, start in enumerate(cand):
        p0, r0 = as_pose(start, 'initial_pose')
        p, rot, res, it = _lm(robot, lengths, s, np.array(p0), np.array(r0), tolerance, max_iterations)
        if best is None or res < best[2]:
            best = (p, rot, res, it, k)
        if res <= tolerance:
            break
    p, rot, res, it, k = best
    result = SpatialFKResult(pose=pose_vector(p, rot), rotation=rot, residual=res, iterations=it, start=k,
                             starts_tried=min(len(cand), k + 1) if res <= tolerance else len(cand),
                             converged=bool(res <= tolerance))
    if strict and not result.converged:
        raise KinematicsError(f'forward_kinematics: no start converged (best residual {res:.3g} m after '
                              f'{it} iterations)', residual=res, iterations=it)
    return result
