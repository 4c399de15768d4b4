r"""Statics and wrench sets of a spatial r-CDPR: 6 x n wrench matrix, gravity, capacity margin in 6D.

Convention
----------
Rows ``(fx, fy, fz, mx, my, mz)``: force (N) and moment about the **platform origin** (N m), world frame
by default (``frame='platform'`` rotates both by ``R^T``). Column ``i`` is ``(u_i, R b_i x u_i)``, the
wrench a unit tension in cable ``i`` exerts on the platform (``u_i`` from the attachment to the effective
exit point, :mod:`rcdpr_ros.core.se3`). Virtual work: ``W = -(dl/dV)^T`` for platform twists about the
origin (tested by finite differences). The cables must produce ``w = -w_gravity - w_external``.

Slider equilibrium is the planar model's (:mod:`rcdpr_ros.core.wrench`) plus the carriage's weight
along its rail (vertical pillar rails carry it): the carriage of slider ``j`` on chain ``i`` feels
``-T_i u_i`` from its cable and ``m_j g``, so along the rail ``F_j = c_i T_i + m_j (a_j - g . d_i)`` with
``c_i = u_i . d_i``. A slider force adds no platform wrench; it caps its cable's tension
(:func:`~rcdpr_ros.core.wrench.effective_tension_bounds`, dimension-free, reused with the acceleration
``a_j - g . d_i``). :func:`spatial_allocation_problem` puts the weight on the right-hand side of the
slider rows.

The paper formulation (SNRW) in 6D
----------------------------------
Not provided, because it is not well defined: the paper's selectively non-reciprocal wrench of an
actuated joint is the wrench reciprocal to every *other* joint of the chain broken after the cable.
In the plane that chain (P, R, P) leaves a one-dimensional reciprocal space per actuator, so the
wrench is unique up to scale. In 3D the broken chain is P, S (three revolutes), P: the wrenches
reciprocal to the four joints other than the cable form a 2-D space (6 - 4), and those reciprocal to
the four other than the slider a 2-D space as well, so the SNRW needs a choice the paper does not
make. ``formulation='paper'`` is refused for spatial robots with this reason.

Capacity margin in 6D (hyperplane shifting)
-------------------------------------------
A facet of a zonotope in R^6 is spanned by 5 linearly independent generators; its normal ``c_S`` is
their generalised cross product (the signed 5 x 5 cofactors). With scaled generators ``g_k = r_k w_k``
(``r_k`` the half-range), centre ``W mid`` and the required set ``R`` with vertices ``v``, the signed
distance of ``R`` to the two facets along ``+-c`` is

.. math:: s_S = \frac{\sum_k |c_S\cdot g_k| - \max_{v\in R} |c_S\cdot(v - \mathrm{centre})|}{\|c_S\|}

and the margin is ``min_S s_S``. A subset whose normal is small relative to the product of its
generator norms (parallel or zero-range generators, relative ``1e-10``) spans no facet and is
skipped, which keeps pairs of parallel cables (IPAnema's coincident attachments) harmless. A flat
AWS (rank < 6) has margin ``0`` when ``R`` lies in it (LP check) and ``-inf`` otherwise; an empty
interval gives ``-inf``.
"""
from __future__ import annotations

from functools import lru_cache
from itertools import combinations
from math import comb
from typing import Any

import numpy as np

from .argcheck import batched_bounds
from .aws import FEASIBILITY_RTOL, wrench_closure
from .errors import InputError
from .se3 import SpatialGeometry, spatial_geometry
from .spatial import SpatialRobot
from .wrench import WrenchJacobian, carriage_gravity, effective_tension_bounds, slider_equality_rows

ROWS6 = ('fx', 'fy', 'fz', 'mx', 'my', 'mz')
FRAMES = ('world', 'platform')
#: Relative size (to the product of its generators' norms) below which a 5-subset spans no facet.
_PARALLEL_TOL = 1e-10
#: Configurations per vectorised block of the 6D margin.
_CHUNK = 256


def _check_frame(frame: str) -> str:
    if frame not in FRAMES:
        raise InputError(f'frame: {frame!r} is not one of {FRAMES}')
    return frame


def check_formulation(formulation: str) -> None:
    """Only ``'statics'`` is defined for spatial robots (see the module docstring)."""
    if formulation != 'statics':
        raise InputError(f"formulation: {formulation!r} is not defined for a spatial robot: the paper's "
                         f"selectively non-reciprocal wrenches are not unique in 6D (use 'statics')")


def wrench_matrix6(robot: SpatialRobot, pose: Any, sliders: Any = None, frame: str = 'world',
                   geometry: SpatialGeometry | None = None) -> np.ndarray:
    """Cable wrench matrix, (..., 6, n): columns ``(u_i, R b_i x u_i)`` (world) or rotated by ``R^T``."""
    _check_frame(frame)
    g = spatial_geometry(robot, pose, sliders) if geometry is None else geometry
    w = np.concatenate([g.directions, g.moments], -2)
    if frame == 'platform':
        rt = np.swapaxes(g.rotation, -1, -2)
        w = np.concatenate([rt @ w[..., :3, :], rt @ w[..., 3:, :]], -2)
    return w


def gravity_wrench(robot: SpatialRobot, pose: Any, frame: str = 'world') -> np.ndarray:
    """Wrench of gravity on the platform, (..., 6): ``(m g, R c x m g)`` about the platform origin.

    ``c`` is the centre of gravity (platform frame). The cables must produce its negative.
    """
    from .se3 import as_pose

    _check_frame(frame)
    _, rot = as_pose(pose)
    f = robot.platform.mass * robot.gravity
    arm = rot @ robot.platform.center_of_gravity
    out = np.concatenate([np.broadcast_to(f, arm.shape), np.cross(arm, f)], -1)
    if frame == 'platform':
        rt = np.swapaxes(rot, -1, -2)
        out = np.concatenate([(rt @ out[..., :3, None])[..., 0], (rt @ out[..., 3:, None])[..., 0]], -1)
    return out


def spatial_wrench_jacobian(robot: SpatialRobot, pose: Any, sliders: Any = None, formulation: str = 'statics',
                            frame: str = 'world') -> WrenchJacobian:
    """Wrench Jacobian (6 x m) with slider-equilibrium rows at one configuration.

    The same :class:`~rcdpr_ros.core.wrench.WrenchJacobian` as the planar robot, with rows
    ``ROWS6``: columns every cable then every active slider (slider columns are zero), one equality
    row per active (``F_j - c_i T_i = m_j a_j``) or passive (``c_i T_i = 0``) slider.
    """
    check_formulation(formulation)
    _check_frame(frame)
    g = spatial_geometry(robot, pose, sliders)
    if g.lengths.ndim != 1:
        raise InputError(f'pose: spatial_wrench_jacobian takes one pose, got shape {np.shape(pose)}')
    n = robot.n_cables
    act = robot.active_sliders
    m = n + len(act)
    mat = np.zeros((6, m))
    mat[:, :n] = wrench_matrix6(robot, pose, sliders, frame, geometry=g)
    eq, names, sl, mass = slider_equality_rows(robot, g.rail_projection)
    lower = np.concatenate([robot.tension_min, robot.slider_force_min[list(act)]])
    upper = np.concatenate([robot.tension_max, robot.slider_force_max[list(act)]])
    return WrenchJacobian(formulation='statics', frame=frame, rows=ROWS6, columns=robot.actuator_names,
                          matrix=mat, equality_matrix=eq,
                          equality_names=tuple(names), equality_status=tuple(robot.slider_status[j] for j in sl),
                          equality_sliders=np.array(sl, dtype=int),
                          equality_mass=np.array(mass, dtype=float), lower=lower, upper=upper, geometry=g,
                          carriage_gravity=carriage_gravity(robot))


def spatial_allocation_problem(robot: SpatialRobot, pose: Any, sliders: Any, wrench: Any, frame: str = 'world',
                               slider_accel: Any = None, x_prev: Any = None):
    """Allocation problem (6 x m, slider rows) at one configuration, carriage weights included.

    The slider rows read ``F_j - c_i T_i = m_j (a_j - g . d_i)`` (active) and ``c_i T_i = 0`` (passive);
    ``slider_accel`` (k,) defaults to zero and may be nonzero only for active sliders.
    """
    from .allocation import AllocationProblem
    from .wrench import check_drivable_slider_accel, slider_accelerations

    jac = spatial_wrench_jacobian(robot, pose, sliders, frame=frame)
    acc = np.zeros(robot.n_sliders) if slider_accel is None else slider_accelerations(robot, slider_accel)
    check_drivable_slider_accel(acc, 'statics', robot.slider_status)
    rhs = jac.equality_rhs(acc)       # equality_mass * (a - g . d): the carriage weights included
    return AllocationProblem(matrix=jac.matrix, wrench=wrench, lower=jac.lower, upper=jac.upper,
                             n_cables=robot.n_cables, equality_matrix=jac.equality_matrix, equality_rhs=rhs,
                             columns=tuple(jac.columns), equality_names=tuple(jac.equality_names), x_prev=x_prev,
                             formulation='statics', frame=frame)


# ======================================================================================================
# Required wrench sets in 6D
# ======================================================================================================

def required_vertices(required: Any = None) -> np.ndarray:
    """Vertices (V, 6) of a required wrench set.

    Parameters
    ----------
    required : None, (6,), (2, 6) or (V, 6) with V > 2
        ``None``: the zero wrench; a wrench; a box ``[lower, upper]`` (its 64 corners); or the vertices
        of a user polytope (its convex hull is the set).
    """
    if required is None:
        return np.zeros((1, 6))
    try:
        arr = np.asarray(required, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f'required: not numeric ({required!r})') from exc
    if not np.all(np.isfinite(arr)):
        raise InputError(f'required: contains non-finite values {arr.tolist()}')
    if arr.shape == (6,):
        return arr[None, :]
    if arr.shape == (2, 6):
        lo, hi = arr
        if np.any(lo > hi):
            raise InputError(f'required: lower {lo.tolist()} > upper {hi.tolist()}')
        signs = np.array(list(np.ndindex(*(2,) * 6)), dtype=float)
        return np.unique(lo + signs * (hi - lo), axis=0)
    if arr.ndim == 2 and arr.shape[1] == 6 and arr.shape[0] > 2:
        return arr
    raise InputError(f'required: expected a wrench (6,), a box [[lower], [upper]] (2, 6) or polytope vertices '
                     f'(V, 6), got shape {arr.shape}')


def gravity_box(robot: SpatialRobot, pose: Any, half_widths: Any = 0.0, frame: str = 'world') -> np.ndarray:
    """Box ``[lower, upper]`` (2, 6) around the wrench the cables must produce to hold the platform:
    ``-gravity_wrench +- half_widths`` (N, N m)."""
    c = -gravity_wrench(robot, pose, frame)
    if c.ndim != 1:
        raise InputError(f'pose: gravity_box takes one pose, got shape {np.shape(pose)}')
    h = np.broadcast_to(np.asarray(half_widths, dtype=float), (6,))
    if np.any(h < 0) or not np.all(np.isfinite(h)):
        raise InputError(f'half_widths: must be finite and >= 0, got {h.tolist()}')
    return np.stack([c - h, c + h])


# ======================================================================================================
# Capacity margin in 6D
# ======================================================================================================

@lru_cache(maxsize=32)
def _subsets(m: int, k: int = 5) -> np.ndarray:
    """The ``k``-subsets of ``range(m)`` in colexicographic order (by largest element, then recursively)."""
    subs = sorted(combinations(range(m), k), key=lambda c: c[::-1])
    out = np.array(subs, dtype=int).reshape(-1, k)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=8)
def _wedge_terms(k: int) -> tuple:
    """Exterior product of a ``k``-vector with a vector of R^6, as gather indices and signs.

    ``k``-vector components are indexed by the sorted ``k``-subsets of ``range(6)`` in lexicographic order.
    Component ``J`` (a ``(k+1)``-subset) of ``A ^ v`` is ``sum_t sign[t, J] A[part[t, J]] v[elem[t, J]]``
    over the ``k + 1`` ways of removing one element ``i`` from ``J``, with
    ``e_I ^ e_i = (-1)^{#(j in I, j > i)} e_J``.
    """
    rows = {c: p for p, c in enumerate(combinations(range(6), k))}
    cols = list(combinations(range(6), k + 1))
    part = np.zeros((k + 1, len(cols)), dtype=int)
    elem = np.zeros((k + 1, len(cols)), dtype=int)
    sign = np.zeros((k + 1, len(cols)))
    for q, big in enumerate(cols):
        for t, i in enumerate(big):
            rest = tuple(j for j in big if j != i)
            part[t, q], elem[t, q] = rows[rest], i
            sign[t, q] = (-1.0) ** sum(1 for j in rest if j > i)
    for arr in (part, elem, sign):
        arr.setflags(write=False)
    return part, elem, sign


#: Hodge map of a 5-vector of R^6 to its normal: ``c_i`` is the sign of ``e_J ^ e_i`` (``J`` = all but ``i``)
#: times component ``J``, so that ``c . x = (g_a ^ .. ^ g_e ^ x) / e_012345 = det[G_S, x]``.
_HODGE5_INDEX = np.array([5 - i for i in range(6)])  # lexicographic index of the 5-subset missing i
_HODGE5_SIGN = np.array([(-1.0) ** (5 - i) for i in range(6)])


def facet_normals(generators: np.ndarray) -> tuple:
    """Candidate facet normals of zonotopes in R^6 and their validity.

    The normal of a 5-subset ``S`` is its generalised cross product, ``c_S . x = det[G_S, x]``: the
    exterior product ``g_a ^ g_b ^ g_c ^ g_d ^ g_e`` built level by level in colexicographic order,
    so each ``k``-subset's ``k``-vector is computed once and shared by every larger subset.

    Parameters
    ----------
    generators : ndarray, (B, 6, m)

    Returns
    -------
    normals : ndarray, (B, S, 6)
        One per 5-subset (S = C(m, 5)), in the order of ``_subsets(m)``.
    valid : ndarray of bool, (B, S)
        Subsets whose normal is not negligible against the product of their generator norms.
    """
    g = np.asarray(generators, dtype=float)
    batch, _, m = g.shape
    gt = np.swapaxes(g, 1, 2)  # (B, m, 6): 1-vectors in colex order
    kvec = gt
    for k in range(1, 5):
        part, elem, sign = _wedge_terms(k)
        blocks = []
        for e in range(k, m):
            prefix = kvec[:, :comb(e, k)]  # every k-subset of range(e)
            terms = prefix[:, :, part] * (gt[:, e, :][:, elem] * sign)[:, None]
            blocks.append(terms.sum(axis=2))
        kvec = np.concatenate(blocks, axis=1)
    normals = kvec[:, :, _HODGE5_INDEX] * _HODGE5_SIGN  # (B, S, 6)
    sub = _subsets(m)
    gn = np.linalg.norm(g, axis=1)  # (B, m)
    prod = np.prod(gn[:, sub], axis=-1)
    nn = np.linalg.norm(normals, axis=-1)
    valid = (prod > 0) & (nn > _PARALLEL_TOL * prod)
    return normals, valid


def lp_contains(matrix: np.ndarray, lower: np.ndarray, upper: np.ndarray, wrench: np.ndarray,
                tol: float = 1e-9) -> bool:
    """LP verdict: is there ``lower <= x <= upper`` with ``matrix @ x = wrench`` (within ``tol``)?"""
    from scipy.optimize import linprog

    a = np.asarray(matrix, dtype=float)
    m = a.shape[1]
    # min slack s >= 0 with -s <= A x - w <= s, bounds on x
    d = a.shape[0]
    c = np.concatenate([np.zeros(m), [1.0]])
    a_ub = np.block([[a, -np.ones((d, 1))], [-a, -np.ones((d, 1))]])
    b_ub = np.concatenate([wrench, -np.asarray(wrench)])
    bounds = [(float(lo), float(hi)) for lo, hi in zip(lower, upper)] + [(0.0, None)]
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method='highs')
    scale = max(1.0, float(np.max(np.abs(wrench))), float(np.max(np.abs(a)) * np.max(np.abs(
        np.concatenate([lower, upper])))))
    return bool(res.status == 0 and res.fun <= tol * scale)


def capacity_margin6(wrench_matrices: Any, lower: Any, upper: Any, required: Any = None, *,
                     chunk: int = _CHUNK) -> np.ndarray:
    r"""Capacity margin of the 6D zonotope AWS for a batch of configurations (hyperplane shifting).

    Parameters
    ----------
    wrench_matrices : array_like, (..., 6, m)
    lower, upper : array_like, (..., m) or (m,)
        Actuator (effective) bounds (N); ``lower > upper`` anywhere gives ``-inf``.
    required : see :func:`required_vertices`
        Same frame as the matrices.

    Returns
    -------
    ndarray, (...)
        Signed distance (N and N m mixed, as the planar margin) from the required set to the nearest facet
        plane; ``>= 0`` iff the set lies in the AWS.
    """
    w = np.asarray(wrench_matrices, dtype=float)
    if w.ndim < 2 or w.shape[-2] != 6:
        raise InputError(f'wrench_matrices: expected shape (..., 6, m), got {w.shape}')
    if not np.all(np.isfinite(w)):
        raise InputError('wrench_matrices: contains non-finite values')
    m = w.shape[-1]
    batch = w.shape[:-2]
    lo, hi = batched_bounds(lower, upper, batch, m)
    verts = required_vertices(required)
    wf = w.reshape(-1, 6, m)
    total = wf.shape[0]
    out = np.full(total, -np.inf)
    if m < 6 or total == 0:
        return out.reshape(batch)
    empty = np.any(lo > hi, axis=-1)
    finite = np.all(np.isfinite(lo) & np.isfinite(hi), axis=-1)
    if np.any(~finite & ~empty):
        raise InputError('lower/upper: non-finite bound of a non-empty interval')
    for start in range(0, total, max(1, int(chunk))):
        sl = slice(start, min(start + int(chunk), total))
        out[sl] = _margin_block(wf[sl], lo[sl], hi[sl], verts)
    out[empty] = -np.inf
    return out.reshape(batch)


def _margin_block(w: np.ndarray, lo: np.ndarray, hi: np.ndarray, verts: np.ndarray) -> np.ndarray:
    r = np.maximum(0.5 * (hi - lo), 0.0)
    mid = 0.5 * (hi + lo)
    g = w * r[:, None, :]
    centre = np.einsum('bij,bj->bi', w, mid)
    normals, valid = facet_normals(g)
    support = np.abs(np.einsum('bsi,bik->bsk', normals, g)).sum(-1)  # (B, S)
    rel = verts[None, :, :] - centre[:, None, :]  # (B, V, 6)
    proj = np.einsum('bsi,bvi->bsv', normals, rel)
    reach = np.max(np.abs(proj), axis=-1) if verts.shape[0] == 1 else \
        np.maximum(np.max(proj, axis=-1), -np.min(proj, axis=-1))
    nn = np.linalg.norm(normals, axis=-1)
    s = np.where(valid, (support - reach) / np.where(valid, nn, 1.0), np.inf)
    out = np.min(s, axis=-1)
    # Flat (rank < 6) zonotopes: no facet normal at all, or a support of ~0 along some normal.
    scale = np.linalg.norm(g, axis=1).max(axis=-1)
    thin = np.where(valid, support / np.where(valid, nn, 1.0), np.inf).min(axis=-1) <= 1e-9 * np.maximum(scale, 1e-300)
    flat = ~np.any(valid, axis=-1) | thin
    for b in np.nonzero(flat)[0]:
        inside = all(lp_contains(w[b], lo[b], hi[b], v) for v in verts)
        out[b] = 0.0 if inside else -np.inf
    return out


def wrench_closure6(wrench_matrices: Any, lower: Any, upper: Any, tol: float = 1e-9) -> np.ndarray:
    """Wrench closure in 6D: :func:`~rcdpr_ros.core.aws.wrench_closure`, whose margin is 6D for 6-row matrices
    (cables ``[0, 1]``, bidirectional actuators ``[-1, 1]``, margin above ``tol`` times the generator
    scale). Returns booleans (...)."""
    w = np.asarray(wrench_matrices, dtype=float)
    if w.ndim < 2 or w.shape[-2] != 6:
        raise InputError(f'wrench_matrices: expected shape (..., 6, m), got {w.shape}')
    return wrench_closure(w, lower, upper, tol)


# ======================================================================================================
# Robot level
# ======================================================================================================

def spatial_aws_generators(robot: SpatialRobot, pose: Any, sliders: Any = None, frame: str = 'world',
                           slider_accel: Any = None) -> tuple:
    """Generators (..., 6, n) and effective tension bounds (..., n) of the AWS for a batch of configurations.

    Slider equilibrium narrows each cable's interval (active: ``F_min <= c_i T_i + m_j (a_j - g . d_i) <=
    F_max``; passive: ``c_i T_i = 0``), as for planar robots with the carriage weight added.
    """
    g = spatial_geometry(robot, pose, sliders)
    mats = wrench_matrix6(robot, pose, sliders, frame, geometry=g)
    acc = np.zeros(robot.n_sliders) if slider_accel is None else np.asarray(slider_accel, dtype=float)
    lo, hi = effective_tension_bounds(robot, g, acc - carriage_gravity(robot))
    return mats, lo, hi, robot.cable_names


def spatial_capacity_margin(robot: SpatialRobot, pose: Any, sliders: Any = None, required: Any = None,
                            frame: str = 'world', slider_accel: Any = None) -> np.ndarray:
    """Capacity margin of the robot at a batch of configurations (see :func:`capacity_margin6`)."""
    mats, lo, hi, _ = spatial_aws_generators(robot, pose, sliders, frame, slider_accel)
    return capacity_margin6(mats, lo, hi, required)


def spatial_wrench_closure(robot: SpatialRobot, pose: Any, sliders: Any = None) -> np.ndarray:
    """Wrench closure at a batch of configurations (tension magnitudes and slider limits ignored)."""
    mats, lo, hi, _ = spatial_aws_generators(robot, pose, sliders)
    return wrench_closure6(mats, lo, hi)


def spatial_feasibility_threshold(robot: SpatialRobot, required: Any) -> float:
    """Smallest margin that counts as feasible: ``+-FEASIBILITY_RTOL * max T_max`` as for planar robots
    (positive for the zero wrench: closure with the tensions' lower bounds, negative otherwise)."""
    tol = FEASIBILITY_RTOL * float(np.max(robot.tension_max))
    zero = required is None or not np.any(required_vertices(required))
    return tol if zero else -tol


def spatial_feasible(robot: SpatialRobot, pose: Any, sliders: Any = None, required: Any = None,
                     frame: str = 'world') -> np.ndarray:
    """Whether the required set lies in the AWS, for a batch of configurations (booleans (...))."""
    margin = spatial_capacity_margin(robot, pose, sliders, required, frame)
    return margin >= spatial_feasibility_threshold(robot, required)


def spatial_aws_summary(robot: SpatialRobot, pose: Any, sliders: Any = None, required: Any = None,
                        frame: str = 'world', slider_accel: Any = None) -> dict:
    """Capacity margin, feasibility and closure at one configuration (JSON-ready)."""
    mats, lo, hi, names = spatial_aws_generators(robot, pose, sliders, frame, slider_accel)
    if mats.ndim != 2:
        raise InputError(f'pose: spatial_aws_summary takes one pose, got shape {np.shape(pose)}')
    margin = float(capacity_margin6(mats, lo, hi, required))
    return {'capacity_margin': margin,
            'feasible': bool(margin >= spatial_feasibility_threshold(robot, required)),
            'wrench_closure': bool(wrench_closure6(mats, lo, hi)),
            'columns': list(names), 'effective_lower': lo.tolist(), 'effective_upper': hi.tolist(),
            'volume': None, 'formulation': 'statics', 'frame': frame}
