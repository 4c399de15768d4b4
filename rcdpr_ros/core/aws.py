r"""Available wrench set (AWS) of a planar r-CDPR: polytope, capacity margin, wrench closure.

The AWS at a configuration is the zonotope

.. math:: \mathcal{A} = \{ W x \;:\; \underline{x} \le x \le \overline{x} \} \subset \mathbb{R}^3,

with ``W`` (3, m) a wrench Jacobian (:mod:`rcdpr_ros.core.wrench`) and the bounds of its actuators.
For the ``statics`` formulation the slider forces add no column; instead each slider's equilibrium
narrows its cable's tension interval (:func:`~rcdpr_ros.core.wrench.effective_tension_bounds`), so the
AWS is the zonotope of the cable columns over those effective intervals — exactly the set of
platform wrenches reachable with every slider inside its force limits.

Capacity margin (hyperplane shifting, Gouttefarde & Krut)
---------------------------------------------------------
Every facet of a 3-D zonotope is parallel to two generators ``w_i, w_j``, so its normal is
``c_ij = w_i x w_j``. With centre ``W (lo + hi) / 2`` and half-ranges ``r = (hi - lo) / 2``, the two
facets along ``+-c`` sit at support ``c . centre +- sum_k r_k |c . w_k|``. For a required wrench set
``R`` (a point or an axis-aligned box with centre ``w_r`` and half-widths ``h``) the signed distance
of ``R`` to the facets of direction ``+-c`` is

.. math:: s_{ij} = \frac{\sum_k r_k |c\cdot w_k| - \sum_a h_a |c_a| - |c\cdot(\mathrm{centre} - w_r)|}{\|c\|}

and the capacity margin is ``min_ij s_ij``: positive when ``R`` lies inside the AWS (the distance
from ``R`` to the nearest facet), negative when some wrench of ``R`` cannot be produced. It is exact
(equal to the hull-based distance) for full-dimensional zonotopes; :func:`capacity_margin` computes it
for a whole batch of configurations at once.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from itertools import combinations
from typing import Any, Sequence

import numpy as np

from .errors import InputError
from .kinematics import as_array, cable_geometry
from .robot import Robot
from .wrench import effective_tension_bounds, paper_wrench_matrix, wrench_matrix

#: Largest number of actuators for which the 2^m extreme images are enumerated.
MAX_ENUMERATED_ACTUATORS = 16


# ======================================================================================================
# Required wrench sets
# ======================================================================================================

@dataclass(frozen=True)
class RequiredWrenchSet:
    """An axis-aligned box of wrenches that must be producible (a point when ``half_widths`` is 0).

    Attributes
    ----------
    center : ndarray (3,)
        ``(f_x, f_y, m_z)`` in N, N, N m (frame of the AWS).
    half_widths : ndarray (3,)
        Non-negative half widths of the box.
    """

    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    half_widths: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        c = as_array(self.center, 'required.center', (3,))
        h = as_array(self.half_widths, 'required.half_widths', (3,))
        if c.shape != (3,) or h.shape != (3,):
            raise InputError(f'required: center and half_widths must have shape (3,), got {c.shape}, {h.shape}')
        if np.any(h < 0):
            raise InputError(f'required.half_widths: must be >= 0, got {h.tolist()}')
        object.__setattr__(self, 'center', c)
        object.__setattr__(self, 'half_widths', h)

    @classmethod
    def point(cls, wrench: Any = (0.0, 0.0, 0.0)) -> 'RequiredWrenchSet':
        return cls(np.asarray(wrench, dtype=float), np.zeros(3))

    @classmethod
    def box(cls, lower: Any, upper: Any) -> 'RequiredWrenchSet':
        """Box from its lower and upper corners (each (3,))."""
        lo = as_array(lower, 'required.lower', (3,))
        hi = as_array(upper, 'required.upper', (3,))
        if np.any(lo > hi):
            raise InputError(f'required: lower {lo.tolist()} > upper {hi.tolist()}')
        return cls(0.5 * (lo + hi), 0.5 * (hi - lo))

    def vertices(self) -> np.ndarray:
        """The 8 corners (or the point), shape (V, 3)."""
        signs = np.array(list(np.ndindex(2, 2, 2)), dtype=float) * 2 - 1
        v = self.center + signs * self.half_widths
        return np.unique(v, axis=0)


def as_required(required: Any) -> RequiredWrenchSet:
    """``None`` (origin), a wrench (3,), a (2, 3) ``[lower, upper]`` box, or a RequiredWrenchSet."""
    if required is None:
        return RequiredWrenchSet.point()
    if isinstance(required, RequiredWrenchSet):
        return required
    arr = np.asarray(required, dtype=float)
    if arr.shape == (3,):
        return RequiredWrenchSet.point(arr)
    if arr.shape == (2, 3):
        return RequiredWrenchSet.box(arr[0], arr[1])
    raise InputError(f'required: expected a wrench (3,) or a box [[lower], [upper]] (2, 3), got shape {arr.shape}')


# ======================================================================================================
# Batched hyperplane shifting
# ======================================================================================================

@lru_cache(maxsize=64)
def _pair_tables(m: int) -> tuple:
    """Index tables for the pairs and triples of ``m`` generators (cached)."""
    pairs = list(combinations(range(m), 2))
    triples = list(combinations(range(m), 3))
    pi = np.array([p[0] for p in pairs], dtype=np.intp)
    pj = np.array([p[1] for p in pairs], dtype=np.intp)
    pair_index = {p: q for q, p in enumerate(pairs)}
    # For each triple (a, b, c): its det is c_ab . w_c; it contributes r_c |det| to pair (a, b),
    # r_b |det| to (a, c) and r_a |det| to (b, c).
    t_pair = np.array([pair_index[(a, b)] for a, b, c in triples], dtype=np.intp)
    t_k = np.array([c for a, b, c in triples], dtype=np.intp)
    contrib = []  # (pair, triple, third index)
    for t, (a, b, c) in enumerate(triples):
        contrib += [(pair_index[(a, b)], t, c), (pair_index[(a, c)], t, b), (pair_index[(b, c)], t, a)]
    contrib.sort()
    c_triple = np.array([x[1] for x in contrib], dtype=np.intp)
    c_third = np.array([x[2] for x in contrib], dtype=np.intp)
    return pi, pj, t_pair, t_k, c_triple, c_third, len(pairs), max(m - 2, 0)


def _margin_chunk(w: np.ndarray, lo: np.ndarray, hi: np.ndarray, center: np.ndarray,
                  half: np.ndarray) -> np.ndarray:
    """Capacity margins of one chunk, component-major inputs: ``w`` (3, m, B), ``lo``/``hi`` (m, B)."""
    m, batch = w.shape[1], w.shape[2]
    pi, pj, t_pair, t_k, c_triple, c_third, n_pairs, per_pair = _pair_tables(m)
    wi, wj = w[:, pi, :], w[:, pj, :]
    cx = wi[1] * wj[2] - wi[2] * wj[1]
    cy = wi[2] * wj[0] - wi[0] * wj[2]
    cz = wi[0] * wj[1] - wi[1] * wj[0]
    r = 0.5 * (hi - lo)
    mid = 0.5 * (hi + lo)
    if per_pair:
        wk = w[:, t_k, :]
        det = np.abs(cx[t_pair] * wk[0] + cy[t_pair] * wk[1] + cz[t_pair] * wk[2])
        support = (det[c_triple] * r[c_third]).reshape(n_pairs, per_pair, batch).sum(axis=1)
    else:
        support = np.zeros((n_pairs, batch))
    cen = np.einsum('xkb,kb->xb', w, mid) - center.reshape(3, -1)
    offset = np.abs(cx * cen[0] + cy * cen[1] + cz * cen[2])
    if np.any(half):
        h = half.reshape(3, -1)
        support = support - (np.abs(cx) * h[0] + np.abs(cy) * h[1] + np.abs(cz) * h[2])
    norm = np.sqrt(cx * cx + cy * cy + cz * cz)
    scale = np.einsum('xkb,xkb->b', w, w) / max(m, 1)
    valid = norm > 1e-10 * scale
    with np.errstate(divide='ignore', invalid='ignore'):
        s = np.where(valid, (support - offset) / np.where(valid, norm, 1.0), np.inf)
    margin = s.min(axis=0) if n_pairs else np.full(batch, -np.inf)
    margin[~valid.any(axis=0)] = -np.inf  # rank <= 1: no interior at all
    margin[np.any(lo > hi, axis=0)] = -np.inf  # empty AWS
    return margin


def capacity_margin(wrench_matrices: Any, lower: Any, upper: Any, required: Any = None, *,
                    chunk: int = 4096) -> np.ndarray:
    r"""Capacity margin of the zonotope AWS for a batch of configurations (hyperplane shifting).

    Parameters
    ----------
    wrench_matrices : array_like, (..., 3, m)
        Wrench Jacobians (columns are generators, rows ``(f_x, f_y, m_z)``).
    lower, upper : array_like, (..., m) or (m,)
        Actuator bounds (N); ``lower > upper`` anywhere means an empty AWS (margin ``-inf``).
    required : None, (3,), (2, 3) or RequiredWrenchSet
        Required wrench set (default: the zero wrench).
    chunk : int
        Configurations processed per vectorised block (cache-sized).

    Returns
    -------
    ndarray, (...)
        Signed margin (N-ish units of the wrench space): ``>= 0`` iff the required set lies in the AWS.
        ``-inf`` for an empty AWS or one of rank <= 1.
    """
    w = np.asarray(wrench_matrices, dtype=float)
    if w.ndim < 2 or w.shape[-2] != 3:
        raise InputError(f'wrench_matrices: expected shape (..., 3, m), got {w.shape}')
    m = w.shape[-1]
    batch_shape = w.shape[:-2]
    lo = np.broadcast_to(np.asarray(lower, dtype=float), batch_shape + (m,))
    hi = np.broadcast_to(np.asarray(upper, dtype=float), batch_shape + (m,))
    req = as_required(required)
    wf = w.reshape(-1, 3, m)
    lof, hif = lo.reshape(-1, m), hi.reshape(-1, m)
    total = wf.shape[0]
    out = np.empty(total)
    for start in range(0, total, chunk):
        sl = slice(start, min(start + chunk, total))
        out[sl] = _margin_chunk(np.ascontiguousarray(wf[sl].transpose(1, 2, 0)),
                                np.ascontiguousarray(lof[sl].T), np.ascontiguousarray(hif[sl].T),
                                req.center, req.half_widths)
    return out.reshape(batch_shape)


def closure_bounds(lower: Any, upper: Any) -> tuple:
    """Unit bounds that keep only the sign pattern of each actuator's interval (for wrench closure)."""
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    empty = lo > hi
    unit_lo = np.where(lo < 0, -1.0, 0.0)
    unit_hi = np.where(hi > 0, 1.0, 0.0)
    unit_lo = np.where(empty, 0.0, unit_lo)
    unit_hi = np.where(empty, 0.0, unit_hi)
    return unit_lo, unit_hi


def wrench_closure(wrench_matrices: Any, lower: Any, upper: Any, tol: float = 1e-9) -> np.ndarray:
    r"""Wrench closure: can the actuators balance every wrench, ignoring their magnitudes?

    True when the zero wrench is in the interior of the cone generated by the columns with the sign
    freedom of each actuator (cables pull only; bidirectional sliders push and pull; actuators with an
    empty or zero interval drop out). Equivalent to a positive null-space combination of a full-rank
    matrix. Shapes as :func:`capacity_margin`; returns booleans ``(...)``.
    """
    ulo, uhi = closure_bounds(lower, upper)
    w = np.asarray(wrench_matrices, dtype=float)
    scale = np.sqrt(np.mean(np.sum(w * w, axis=-2), axis=-1))
    return capacity_margin(w, ulo, uhi) > tol * np.maximum(scale, 1e-300)


# ======================================================================================================
# Robot-level batched evaluation
# ======================================================================================================

def aws_generators(robot: Robot, pose: Any, sliders: Any = None, formulation: str = 'statics',
                   frame: str = 'platform', slider_accel: Any = None) -> tuple:
    """Generators and bounds of the AWS for a batch of configurations.

    Returns
    -------
    matrices : ndarray (..., 3, m)
        ``statics``: the cable columns (m = n); ``paper``: cables then active sliders.
    lower, upper : ndarray (..., m)
        ``statics``: effective tension bounds (slider equilibrium); ``paper``: actuator bounds.
    names : tuple
        Actuator of each column.
    """
    pose = as_array(pose, 'pose', (3,))
    g = cable_geometry(robot, pose, sliders)
    if formulation == 'statics':
        mats = wrench_matrix(robot, pose, sliders, frame, geometry=g)
        lo, hi = effective_tension_bounds(robot, g, slider_accel)
        return mats, lo, hi, robot.cable_names
    if formulation == 'paper':
        mats = paper_wrench_matrix(robot, pose, sliders, geometry=g)
        if frame == 'world':
            phi = pose[..., 2, None]
            c, s = np.cos(phi), np.sin(phi)
            mats = np.stack([c * mats[..., 0, :] - s * mats[..., 1, :],
                             s * mats[..., 0, :] + c * mats[..., 1, :], mats[..., 2, :]], -2)
        act = list(robot.active_sliders)
        lo = np.concatenate([robot.tension_min, robot.slider_force_min[act]])
        hi = np.concatenate([robot.tension_max, robot.slider_force_max[act]])
        shape = mats.shape[:-2] + (len(lo),)
        return mats, np.broadcast_to(lo, shape), np.broadcast_to(hi, shape), robot.actuator_names
    raise InputError(f"formulation: {formulation!r} is not one of ('statics', 'paper')")


def robot_capacity_margin(robot: Robot, pose: Any, sliders: Any = None, formulation: str = 'statics',
                          required: Any = None, frame: str = 'platform', slider_accel: Any = None) -> np.ndarray:
    """Capacity margin of the robot's AWS at a batch of poses ``(..., 3)`` (and sliders ``(..., k)``)."""
    mats, lo, hi, _ = aws_generators(robot, pose, sliders, formulation, frame, slider_accel)
    return capacity_margin(mats, lo, hi, required)


def robot_wrench_closure(robot: Robot, pose: Any, sliders: Any = None, formulation: str = 'statics') -> np.ndarray:
    """Wrench closure of the robot at a batch of poses (see :func:`wrench_closure`)."""
    mats, lo, hi, _ = aws_generators(robot, pose, sliders, formulation)
    return wrench_closure(mats, lo, hi)


def closure_intervals(robot: Robot, position: Any, sliders: Any = None, formulation: str = 'statics',
                      phi_range: Sequence[float] = (-np.pi / 2, np.pi / 2), samples: int = 721,
                      tol: float = 1e-7) -> list:
    """Orientation intervals with wrench closure at a fixed platform position.

    Samples ``phi`` over ``phi_range``, then refines every boundary by bisection to ``tol`` rad.

    Returns
    -------
    list of [phi_lo, phi_hi]
        Closed intervals (rad), in increasing order; an interval touching ``phi_range`` ends at it.
    """
    pos = as_array(position, 'position', (2,))
    phis = np.linspace(phi_range[0], phi_range[1], samples)

    def closed(phi: np.ndarray) -> np.ndarray:
        poses = np.column_stack([np.full(len(phi), pos[0]), np.full(len(phi), pos[1]), phi])
        s = None if sliders is None else np.broadcast_to(np.asarray(sliders, float), (len(phi), robot.n_sliders))
        return robot_wrench_closure(robot, poses, s, formulation)

    flags = closed(phis)

    def refine(a: float, b: float, fa: bool) -> float:
        # closure(a) == fa, closure(b) != fa; returns the boundary.
        while b - a > tol:
            mid = 0.5 * (a + b)
            if bool(closed(np.array([mid]))[0]) == fa:
                a = mid
            else:
                b = mid
        return 0.5 * (a + b)

    intervals = []
    start = phis[0] if flags[0] else None
    for k in range(1, len(phis)):
        if flags[k] != flags[k - 1]:
            edge = refine(phis[k - 1], phis[k], bool(flags[k - 1]))
            if flags[k]:
                start = edge
            else:
                intervals.append([float(start), float(edge)])
                start = None
    if start is not None:
        intervals.append([float(start), float(phis[-1])])
    return intervals


# ======================================================================================================
# Single-configuration polytope (V- and H-representation)
# ======================================================================================================

@dataclass(frozen=True)
class Polytope:
    r"""The AWS of one configuration with both representations.

    Attributes
    ----------
    names : tuple
        Actuator of each generator column.
    generators : ndarray (3, m)
    lower, upper : ndarray (m,)
        Actuator bounds used (effective bounds for ``statics``).
    combinations : ndarray of bool (2^m, m)
        Extreme actuator combinations (True = actuator at its upper bound), in binary order.
    images : ndarray (2^m, 3)
        Wrench image of each combination.
    vertices : ndarray (V, 3)
        Hull vertices (unique points).
    vertex_combinations : list of list of int
        For each hull vertex, the combinations (rows of ``combinations``) mapping onto it.
    internal_points : ndarray (I, 3)
        Distinct images strictly inside the hull or on it without being a vertex.
    internal_multiplicity : ndarray of int (I,)
        Number of combinations mapping to each internal point.
    internal_combinations : list of list of int
    A, b : ndarray (F, 3), (F,)
        H-representation ``A w <= b`` with unit normals, one row per (merged) facet.
    triangles : ndarray of int (T, 3)
        Outward-oriented triangulation of the boundary, indices into ``vertices``.
    volume : float
        Volume (N^2 N m); 0 when degenerate.
    degenerate : bool
        The AWS has no interior (rank < 3 or an empty actuator interval).
    empty : bool
        Some actuator interval is empty: no wrench is available at all.
    """

    names: tuple
    generators: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    combinations: np.ndarray
    images: np.ndarray
    vertices: np.ndarray
    vertex_combinations: list
    internal_points: np.ndarray
    internal_multiplicity: np.ndarray
    internal_combinations: list
    A: np.ndarray
    b: np.ndarray
    triangles: np.ndarray
    volume: float
    degenerate: bool
    empty: bool

    @property
    def n_images(self) -> int:
        return int(self.images.shape[0])

    @property
    def n_hull_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_internal_vertices(self) -> int:
        """Combinations whose image is not a hull vertex (counting multiplicity)."""
        return int(self.internal_multiplicity.sum())

    def centroid(self) -> np.ndarray:
        """Centre of the zonotope ``W (lo + hi) / 2`` (its centre of symmetry), shape (3,)."""
        return self.generators @ (0.5 * (self.lower + self.upper))

    def contains(self, wrench: Any, tol: float = 1e-9) -> np.ndarray:
        """Whether wrenches ``(..., 3)`` lie in the AWS (H-representation test)."""
        w = np.asarray(wrench, dtype=float)
        if self.empty or self.A.shape[0] == 0:
            return np.zeros(w.shape[:-1], dtype=bool)
        return np.all(w @ self.A.T <= self.b + tol, axis=-1)

    def capacity_margin(self, required: Any = None) -> float:
        """Hull-based capacity margin: ``min_facets (b - a . v)`` over the required set's vertices."""
        if self.empty or self.degenerate:
            return float('-inf') if self.empty else float(capacity_margin(self.generators, self.lower,
                                                                          self.upper, required))
        v = as_required(required).vertices()
        return float(np.min(self.b[:, None] - self.A @ v.T))

    def with_actuator_fixed(self, actuator: int | str, at: str = 'max') -> 'Polytope':
        """Sub-polytope with one actuator held at its upper (``'max'``) or lower (``'min'``) bound."""
        k = self.names.index(actuator) if isinstance(actuator, str) else int(actuator)
        lo, hi = self.lower.copy(), self.upper.copy()
        value = hi[k] if at == 'max' else lo[k]
        lo[k] = hi[k] = value
        return polytope(self.generators, lo, hi, self.names)

    def summary(self) -> dict:
        """JSON-ready numbers of the AWS."""
        return {'images': self.n_images, 'hull_vertices': self.n_hull_vertices,
                'internal_vertices': self.n_internal_vertices,
                'internal_distinct_points': int(self.internal_points.shape[0]),
                'facets': int(self.A.shape[0]), 'volume': self.volume, 'degenerate': self.degenerate,
                'empty': self.empty}


def _group_points(points: np.ndarray, tol: float) -> tuple:
    """Unique points (within ``tol``) and, for each input point, the index of its group."""
    key = np.round(points / tol).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return points[first], np.asarray(inverse).reshape(-1)


def polytope(generators: Any, lower: Any, upper: Any, names: Sequence[str] | None = None) -> Polytope:
    """AWS polytope of one configuration from its generators and actuator bounds (qhull).

    Parameters
    ----------
    generators : array_like (3, m)
    lower, upper : array_like (m,)
    names : sequence of str, optional
    """
    from scipy.spatial import ConvexHull, QhullError

    w = as_array(generators, 'generators', (3, np.shape(generators)[-1] if np.ndim(generators) else 0))
    if w.ndim != 2:
        raise InputError(f'generators: expected shape (3, m), got {w.shape}')
    m = w.shape[1]
    if m > MAX_ENUMERATED_ACTUATORS:
        raise InputError(f'generators: {m} actuators; enumeration is limited to {MAX_ENUMERATED_ACTUATORS}')
    lo = as_array(lower, 'lower', (m,))
    hi = as_array(upper, 'upper', (m,))
    names = tuple(names) if names is not None else tuple(f'u{k}' for k in range(m))
    combos = ((np.arange(2 ** m)[:, None] >> np.arange(m)[None, :]) & 1).astype(bool)
    empty = bool(np.any(lo > hi))
    values = np.where(combos, hi, lo)
    images = values @ w.T
    scale = max(float(np.abs(images).max()), 1e-12)
    tol = 1e-9 * scale
    pts, group = _group_points(images, tol)
    members = [[] for _ in range(len(pts))]
    for idx, gi in enumerate(group):
        members[gi].append(idx)
    nothing = np.zeros((0, 3))
    if empty:
        return Polytope(names, w, lo, hi, combos, images, nothing, [], nothing, np.zeros(0, int), [],
                        nothing, np.zeros(0), np.zeros((0, 3), int), 0.0, True, True)
    centred = pts - pts.mean(axis=0)
    rank = int(np.linalg.matrix_rank(centred, tol=tol)) if len(pts) > 1 else 0
    if rank < 3:
        return Polytope(names, w, lo, hi, combos, images, pts, members, nothing, np.zeros(0, int), [],
                        nothing, np.zeros(0), np.zeros((0, 3), int), 0.0, True, False)
    try:
        hull = ConvexHull(pts)
    except QhullError as exc:  # pragma: no cover - rank was checked
        raise InputError(f'generators: qhull failed on the AWS images ({exc})') from exc
    vidx = np.array(sorted(hull.vertices))
    vmap = {v: k for k, v in enumerate(vidx)}
    internal = [k for k in range(len(pts)) if k not in vmap]
    normals, offsets = hull.equations[:, :3], -hull.equations[:, 3]
    # Merge coplanar triangles into facets.
    key = np.round(np.column_stack([normals, offsets / scale]) * 1e8).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    first = np.sort(first)
    tris = []
    for simplex, nrm in zip(hull.simplices, normals):
        a, b, c = pts[simplex]
        if np.dot(np.cross(b - a, c - a), nrm) < 0:
            simplex = simplex[[0, 2, 1]]
        tris.append([vmap[s] for s in simplex])
    return Polytope(names=names, generators=w, lower=lo, upper=hi, combinations=combos, images=images,
                    vertices=pts[vidx], vertex_combinations=[members[v] for v in vidx],
                    internal_points=pts[internal] if internal else nothing,
                    internal_multiplicity=np.array([len(members[k]) for k in internal], dtype=int),
                    internal_combinations=[members[k] for k in internal],
                    A=normals[first], b=offsets[first], triangles=np.array(tris, dtype=int).reshape(-1, 3),
                    volume=float(hull.volume), degenerate=False, empty=False)


def available_wrench_set(robot: Robot, pose: Any, sliders: Any = None, formulation: str = 'statics',
                         frame: str = 'platform', slider_accel: Any = None) -> Polytope:
    """The AWS polytope of the robot at one configuration (see :func:`aws_generators`)."""
    pose = as_array(pose, 'pose', (3,))
    if pose.ndim != 1:
        raise InputError(f'pose: available_wrench_set takes one pose, got shape {pose.shape}')
    mats, lo, hi, names = aws_generators(robot, pose, sliders, formulation, frame, slider_accel)
    return polytope(mats, lo, hi, names)


@dataclass(frozen=True)
class AwsSummary:
    """Numbers the model node publishes about the AWS at the current configuration."""

    capacity_margin: float
    feasible: bool
    wrench_closure: bool
    volume: float
    images: int
    hull_vertices: int
    internal_vertices: int
    facets: int
    formulation: str

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def aws_summary(robot: Robot, pose: Any, sliders: Any = None, formulation: str = 'statics',
                required: Any = None, frame: str = 'platform', slider_accel: Any = None,
                polytope_result: Polytope | None = None) -> AwsSummary:
    """Capacity margin (hyperplane shifting), closure and polytope counts at one configuration."""
    mats, lo, hi, names = aws_generators(robot, pose, sliders, formulation, frame, slider_accel)
    margin = float(capacity_margin(mats, lo, hi, required))
    closure = bool(wrench_closure(mats, lo, hi))
    poly = polytope(mats, lo, hi, names) if polytope_result is None else polytope_result
    return AwsSummary(capacity_margin=margin, feasible=bool(margin >= -1e-12), wrench_closure=closure,
                      volume=poly.volume, images=poly.n_images, hull_vertices=poly.n_hull_vertices,
                      internal_vertices=poly.n_internal_vertices, facets=int(poly.A.shape[0]),
                      formulation=formulation)
