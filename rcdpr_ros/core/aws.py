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
(equal to the hull-based ``min_facets (b - a . w)`` over the vertices of ``R``) for full-dimensional
zonotopes; :func:`capacity_margin` computes it for a whole batch of configurations at once.

Degenerate sets: a generator with a zero range (``lo_k = hi_k``) only shifts the centre and spans no
facet, so its pairs are skipped (otherwise they would add directions that are not facet normals and
make negative margins too negative). A flat (rank-2) AWS has no interior: the pair directions all
give its plane normal, and the in-plane edge normals ``n x w_k`` are added, so the margin is ``<= 0``
and is ``0`` exactly when ``R`` lies in the flat set. An AWS of rank <= 1 or with an empty interval
(``lo_k > hi_k``) has margin ``-inf``.

The same facet routine gives the H-representation ``A w <= b`` of the AWS
(:func:`zonotope_halfspaces`), which the pose controller uses to scale its feedback into the set
(:func:`scale_into_halfspaces`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import threading
from functools import lru_cache
from math import comb
from typing import Any, Sequence

import numpy as np

from .argcheck import as_vector, batched_bounds
from .errors import GeometryError, InputError
from .kinematics import as_array, cable_geometry
from .robot import Robot
from .wrench import (FORMULATIONS, carriage_gravity, check_drivable_slider_accel, effective_tension_bounds,
                     paper_wrench_matrix, rotate_wrench_rows, slider_accelerations, wrench_matrix)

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
        c, h = np.array(c), np.array(h)
        c.setflags(write=False)
        h.setflags(write=False)
        object.__setattr__(self, 'center', c)
        object.__setattr__(self, 'half_widths', h)

    @classmethod
    def point(cls, wrench: Any = (0.0, 0.0, 0.0)) -> 'RequiredWrenchSet':
        """A single required wrench ``(3,)``: a box with zero half widths."""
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


_ORIGIN = RequiredWrenchSet.point()


def as_required(required: Any) -> RequiredWrenchSet:
    """``None`` (origin), a wrench (3,), a (2, 3) ``[lower, upper]`` box, or a RequiredWrenchSet."""
    if required is None:
        return _ORIGIN
    if isinstance(required, RequiredWrenchSet):
        return required
    try:
        arr = np.asarray(required, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f'required: not numeric ({required!r})') from exc
    if arr.shape == (3,):
        return RequiredWrenchSet.point(arr)
    if arr.shape == (2, 3):
        return RequiredWrenchSet.box(arr[0], arr[1])
    raise InputError(f'required: expected a wrench (3,) or a box [[lower], [upper]] (2, 3), got shape {arr.shape}')


# ======================================================================================================
# Batched hyperplane shifting
# ======================================================================================================
#
# Layout and algebra (all per configuration, vectorised over a chunk of B configurations held
# component-major, i.e. every quantity is an array whose last axis is the batch):
#
# * Scaled generators ``g_k = r_k w_k`` (``r_k`` the half-range). A zero-range generator becomes the
#   zero vector, so it spans no facet (its pairs get a zero normal and are skipped) and the support of
#   every facet direction ``c = g_a x g_b`` is simply ``sum_k |c . g_k| = sum_k |det(g_a, g_b, g_k)|``.
# * Pairs are stored in colexicographic order, ``(0,1), (0,2), (1,2), (0,3), ...``: the pairs ``(a, b)``
#   with ``a < b`` form one contiguous block per ``b`` (cross products of a slice with one generator)
#   and the pairs with ``b < c`` form a prefix (the triple products ``det(a, b, c) = c_ab . g_c`` of
#   one block of triples). Only the C(m, 3) distinct triple products are computed; each triple
#   ``(a, b, c)`` adds its ``|det|`` to the supports of the pairs ``(a, b)`` (a prefix add) and
#   ``(a, c)``, ``(b, c)`` (a small 0/1 incidence matrix product into the block of ``c``).

#: Relative size below which a facet normal ``|g_a x g_b|`` counts as zero (parallel or zero-range
#: generators), relative to the mean squared scaled generator norm.
_PARALLEL_TOL = 1e-10
#: Relative thickness below which a zonotope counts as flat (rank 2).
_FLAT_TOL = 1e-9
#: Doubles of workspace per configuration above which the chunk is shortened (memory bound).
_WORKSPACE_BUDGET = 1 << 20
#: Chunks up to this many configurations use the gather-based path (fewer numpy calls).
_SMALL_BATCH = 16


@lru_cache(maxsize=64)
def _colex_tables(m: int) -> tuple:
    """Offsets and incidence matrices of the colexicographic pair/triple layout (cached, read-only).

    Returns
    -------
    pair_start : tuple of int
        ``pair_start[b] = C(b, 2)``: first pair ``(0, b)`` of block ``b`` (pairs ``(a, b)``, ``a < b``).
    triple_start : tuple of int
        ``triple_start[c] = C(c, 3)``: first triple ``(0, 1, c)`` of block ``c``.
    incidence : dict int -> ndarray (c, C(c, 2))
        ``incidence[c][a, q] = 1`` when pair ``q`` of the prefix contains generator ``a``: it routes
        ``|det(a, b, c)|`` to the pairs ``(a, c)`` and ``(b, c)``.
    """
    pair_start = tuple(comb(b, 2) for b in range(m + 1))
    triple_start = tuple(comb(c, 3) for c in range(m + 1))
    incidence = {}
    for c in range(2, m):
        e = np.zeros((c, comb(c, 2)))
        q = 0
        for b in range(1, c):
            for a in range(b):
                e[a, q] = e[b, q] = 1.0
                q += 1
        e.setflags(write=False)
        incidence[c] = e
    return pair_start, triple_start, incidence


class _MarginWorkspace:
    """Preallocated component-major buffers for one chunk size ``B`` and ``m`` generators."""

    def __init__(self, m: int, batch: int) -> None:
        n_pairs, n_triples = comb(m, 2), comb(m, 3)
        self.m, self.batch = m, batch
        self.w = np.empty((3, m, batch))        # generators
        self.g = np.empty((3, m, batch))        # scaled generators r_k w_k
        self.r = np.empty((m, batch))           # half ranges
        self.mid = np.empty((m, batch))         # mid points
        self.q = np.empty((3, batch))           # AWS centre minus required centre
        self.c = np.empty((3, n_pairs, batch))  # facet normals g_a x g_b (colex pairs)
        self.det = np.empty((max(n_triples, 1), batch))
        self.support = np.empty((n_pairs, batch))
        self.num = np.empty((n_pairs, batch))
        self.norm = np.empty((n_pairs, batch))
        self.tmp = np.empty((3, n_pairs, batch))


_workspaces = threading.local()


def _workspace(m: int, batch: int) -> _MarginWorkspace:
    """Thread-local cached workspace (the ROS nodes may evaluate margins from several threads)."""
    cache = getattr(_workspaces, 'by_shape', None)
    if cache is None:
        cache = _workspaces.by_shape = {}
    ws = cache.get((m, batch))
    if ws is None:
        if len(cache) >= 8:
            cache.clear()
        ws = cache[(m, batch)] = _MarginWorkspace(m, batch)
    return ws


def _chunk_size(m: int, chunk: int) -> int:
    per_config = 8 * m + 9 * comb(m, 2) + comb(m, 3) + 3  # doubles of one _MarginWorkspace column
    return int(max(16, min(chunk, _WORKSPACE_BUDGET // per_config)))


def _prepare(ws: _MarginWorkspace, w_src: np.ndarray, lo_src: np.ndarray, hi_src: np.ndarray,
             center: np.ndarray) -> tuple:
    """Fill ``ws.w`` (generators), ``ws.g`` (scaled) and ``ws.q`` (centre - required) for one chunk.

    Returns ``(all_empty, empty)``: every configuration has an empty interval, or the mask of those
    that do (``None`` when none).
    """
    w, g, r, mid, q = ws.w, ws.g, ws.r, ws.mid, ws.q
    np.copyto(w, w_src.transpose(1, 2, 0))
    if not np.isfinite(w.sum()) and not np.isfinite(w).all():
        raise InputError('wrench_matrices: contains non-finite values')
    empty = None
    if lo_src.ndim == 1:  # bounds shared by the whole chunk
        if (lo_src > hi_src).any():
            return True, None
        rc, mc = 0.5 * (hi_src - lo_src), 0.5 * (hi_src + lo_src)
        if not (np.isfinite(rc).all() and np.isfinite(mc).all()):
            raise InputError(f'lower/upper: non-finite actuator bounds {lo_src.tolist()}, {hi_src.tolist()}')
        np.multiply(w, rc[:, None], out=g)
        np.einsum('xkb,k->xb', w, mc, out=q)
    else:
        with np.errstate(invalid='ignore'):  # empty intervals may come as [inf, -inf]
            np.subtract(hi_src.T, lo_src.T, out=r)
            np.add(hi_src.T, lo_src.T, out=mid)
        r *= 0.5
        mid *= 0.5
        mask = (lo_src > hi_src).any(axis=1)
        if mask.any():  # their bounds may be +-inf; their margin is -inf anyway
            r[:, mask] = 0.0
            mid[:, mask] = 0.0
            empty = mask
        with np.errstate(invalid='ignore'):
            finite = bool(np.isfinite(r.sum()) and np.isfinite(mid.sum()))
        if not finite and not (np.isfinite(r).all() and np.isfinite(mid).all()):
            raise InputError('lower/upper: non-finite bounds in a non-empty actuator interval')
        np.multiply(w, r, out=g)
        np.einsum('xkb,kb->xb', w, mid, out=q)
    if center.any():
        q -= center[:, None]
    return False, empty


def _facets(ws: _MarginWorkspace, half: np.ndarray) -> None:
    """Facet normals ``ws.c``, their norms ``ws.norm``, supports ``ws.support`` and the margin
    numerators ``ws.num = support - |c . q| - sum_a h_a |c_a|`` (colex layout, see above)."""
    m = ws.m
    pair_start, triple_start, incidence = _colex_tables(m)
    g, q, c, det, support, num, norm, tmp = ws.g, ws.q, ws.c, ws.det, ws.support, ws.num, ws.norm, ws.tmp
    gx, gy, gz = g[0], g[1], g[2]
    cx, cy, cz = c[0], c[1], c[2]
    t = tmp[0]
    # Facet normals, block b = pairs (a, b), a < b.
    for b in range(1, m):
        blk = slice(pair_start[b], pair_start[b] + b)
        tb = t[:b]
        np.multiply(gy[:b], gz[b], out=cx[blk])
        np.multiply(gz[:b], gy[b], out=tb)
        cx[blk] -= tb
        np.multiply(gz[:b], gx[b], out=cy[blk])
        np.multiply(gx[:b], gz[b], out=tb)
        cy[blk] -= tb
        np.multiply(gx[:b], gy[b], out=cz[blk])
        np.multiply(gy[:b], gx[b], out=tb)
        cz[blk] -= tb
    # Distinct triple products, block k = det(a, b, k) for the prefix pairs (a, b), b < k.
    for k in range(2, m):
        np.einsum('xpb,xb->pb', c[:, :pair_start[k]], g[:, k], out=det[triple_start[k]:triple_start[k + 1]])
    np.abs(det, out=det)
    support[0] = 0.0
    for k in range(2, m):
        d = det[triple_start[k]:triple_start[k + 1]]
        np.matmul(incidence[k], d, out=support[pair_start[k]:pair_start[k] + k])
        support[:pair_start[k]] += d
    np.einsum('xpb,xb->pb', c, q, out=num)
    np.abs(num, out=num)
    np.subtract(support, num, out=num)
    for a in range(3):
        if half[a]:
            np.abs(c[a], out=t)
            t *= half[a]
            num -= t
    np.square(c, out=tmp)
    np.add(tmp[0], tmp[1], out=norm)
    norm += tmp[2]
    np.sqrt(norm, out=norm)


def _facets_small(ws: _MarginWorkspace, half: np.ndarray) -> None:
    """Same results as :func:`_facets` with few, gather-based numpy calls (small batches: call
    overhead dominates there)."""
    pi, pj = _colex_pairs(ws.m)
    g, q = ws.g, ws.q
    ga, gb = g[:, pi], g[:, pj]
    c = ws.c
    np.subtract(ga[1] * gb[2], ga[2] * gb[1], out=c[0])
    np.subtract(ga[2] * gb[0], ga[0] * gb[2], out=c[1])
    np.subtract(ga[0] * gb[1], ga[1] * gb[0], out=c[2])
    ws.support[...] = np.abs(np.einsum('xpb,xkb->pkb', c, g)).sum(axis=1)
    num = ws.support - np.abs(np.einsum('xpb,xb->pb', c, q))
    if half.any():
        num -= np.einsum('x,xpb->pb', half, np.abs(c))
    ws.num[...] = num
    ws.norm[...] = np.sqrt(np.einsum('xpb,xpb->pb', c, c))


@lru_cache(maxsize=64)
def _colex_pairs(m: int) -> tuple:
    """Index arrays ``(a, b)`` of the pairs in colexicographic order."""
    pairs = [(a, b) for b in range(1, m) for a in range(b)]
    pi = np.array([p[0] for p in pairs], dtype=np.intp)
    pj = np.array([p[1] for p in pairs], dtype=np.intp)
    pi.setflags(write=False)
    pj.setflags(write=False)
    return pi, pj


def _margin_chunk(ws: _MarginWorkspace, w_src: np.ndarray, lo_src: np.ndarray, hi_src: np.ndarray,
                  center: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Capacity margins of one chunk of ``B = ws.batch`` configurations.

    Parameters
    ----------
    w_src : ndarray (B, 3, m)
        Generators, configuration-major (a view into the caller's array).
    lo_src, hi_src : ndarray (B, m), or (m,) when the bounds are the same for the whole batch.
    center, half : ndarray (3,)
        Required wrench box.
    """
    m, batch = ws.m, ws.batch
    all_empty, empty = _prepare(ws, w_src, lo_src, hi_src, center)
    if all_empty:
        return np.full(batch, -np.inf)
    if batch <= _SMALL_BATCH:
        _facets_small(ws, half)
    else:
        _facets(ws, half)
    g, q, c, support, num, norm = ws.g, ws.q, ws.c, ws.support, ws.num, ws.norm
    with np.errstate(divide='ignore', invalid='ignore'):
        np.divide(num, norm, out=num)
    margin = num.min(axis=0)
    # Parallel or zero-range generators give (near) zero normals: skip those pairs.
    gscale = np.einsum('xkb,xkb->b', g, g)
    gscale *= 1.0 / m                     # mean squared scaled generator norm
    scale = _PARALLEL_TOL * gscale
    bad = np.flatnonzero(norm.min(axis=0) <= scale)
    if bad.size:
        sub = num[:, bad]
        sub[norm[:, bad] <= scale[bad]] = np.inf
        sub = sub.min(axis=0)
        sub[sub == np.inf] = -np.inf      # rank <= 1 (no facet at all): no usable AWS
        margin[bad] = sub
    # Flat (rank-2) zonotopes: the facet directions above are all the plane normal, so they only
    # test the distance to the plane; add the in-plane edge normals. Flat ones have margin <= ~0.
    cand = np.flatnonzero((margin <= _FLAT_TOL * np.sqrt(gscale)) & (margin > -np.inf))
    if cand.size:
        if 8 * cand.size > batch:  # many candidates (e.g. the zero wrench on a vertex): full reductions
            norm_max, thick = norm.max(axis=0)[cand], support.max(axis=0)[cand]
        else:
            norm_max, thick = norm[:, cand].max(axis=0), support[:, cand].max(axis=0)
        flat = cand[thick <= _FLAT_TOL * norm_max ** 1.5]
        if flat.size:
            margin[flat] = np.minimum(margin[flat], _in_plane_margin(g[:, :, flat], c[:, :, flat],
                                                                     norm[:, flat], q[:, flat], half))
    if empty is not None:
        margin[empty] = -np.inf
    return margin


def _in_plane_margin(g: np.ndarray, c: np.ndarray, norm: np.ndarray, q: np.ndarray,
                     half: np.ndarray) -> np.ndarray:
    """Signed margin of flat zonotopes in their own plane (edge normals ``n x g_k``).

    ``g`` (3, m, F) scaled generators, ``c`` (3, P, F) pair normals with ``norm`` (P, F), ``q`` (3, F)
    centre minus required centre. Returns (F,).
    """
    idx = np.argmax(norm, axis=0)
    cols = np.arange(norm.shape[1])
    n = c[:, idx, cols] / norm[idx, cols]                       # (3, F) unit plane normal
    e = np.cross(n[:, None, :], g, axis=0)                       # (3, m, F) in-plane edge normals
    e_norm = np.sqrt(np.einsum('xkf,xkf->kf', e, e))
    sup = np.abs(np.einsum('xkf,xjf->kjf', e, g)).sum(axis=1)    # (m, F)
    off = np.abs(np.einsum('xkf,xf->kf', e, q))
    box = np.einsum('x,xkf->kf', half, np.abs(e))
    scale = _PARALLEL_TOL * np.einsum('xkf,xkf->f', g, g) / g.shape[1]
    with np.errstate(divide='ignore', invalid='ignore'):
        s = np.where(e_norm > np.sqrt(scale), (sup - box - off) / e_norm, np.inf)
    return s.min(axis=0)


def capacity_margin(wrench_matrices: Any, lower: Any, upper: Any, required: Any = None, *,
                    chunk: int = 2048) -> np.ndarray:
    r"""Capacity margin of the zonotope AWS for a batch of configurations (hyperplane shifting).

    Parameters
    ----------
    wrench_matrices : array_like, (..., 3, m)
        Wrench Jacobians (columns are generators, rows ``(f_x, f_y, m_z)``). Six rows (a spatial robot)
        go to :func:`~rcdpr_ros.core.spatial_statics.capacity_margin6` (``required`` as it takes it).
    lower, upper : array_like, (..., m) or (m,)
        Actuator bounds (N); ``lower > upper`` anywhere means an empty AWS (margin ``-inf``). Bounds
        shared by the whole batch (shape ``(m,)``) take a faster path.
    required : None, (3,), (2, 3) or RequiredWrenchSet
        Required wrench set (default: the zero wrench).
    chunk : int
        Configurations processed per vectorised block (cache-sized).

    Returns
    -------
    ndarray, (...)
        Signed margin (units of the wrench space): the smallest distance from the required set to a
        facet plane of the AWS, ``>= 0`` iff the required set lies in the AWS. Generators with a zero
        range span no facet. A flat (rank-2) AWS has margin ``<= 0`` (``0`` when the required set lies
        in it). ``-inf`` for an empty AWS or one of rank <= 1.

    Raises
    ------
    InputError
        Wrong shapes, non-finite generators or non-finite bounds of a non-empty interval.
    """
    w = np.asarray(wrench_matrices, dtype=float)
    if w.ndim >= 2 and w.shape[-2] == 6:  # a spatial robot's wrench set
        from .spatial_statics import capacity_margin6
        return capacity_margin6(w, lower, upper, required)
    if w.ndim < 2 or w.shape[-2] != 3:
        raise InputError(f'wrench_matrices: expected shape (..., 3, m), got {w.shape}')
    m = w.shape[-1]
    batch_shape = w.shape[:-2]
    shared = np.ndim(lower) <= 1 and np.ndim(upper) <= 1   # one bound row for every pose of the batch
    lo, hi = batched_bounds(lower, upper, () if shared else batch_shape, m)
    if shared:
        lo, hi = lo[0], hi[0]
    req = as_required(required)
    wf = w.reshape(-1, 3, m)
    total = wf.shape[0]
    out = np.full(total, -np.inf)
    if m < 2 or total == 0:
        return out.reshape(batch_shape)
    size = _chunk_size(m, chunk)
    center, half = req.center, req.half_widths
    for start in range(0, total, size):
        stop = min(start + size, total)
        ws = _workspace(m, stop - start)
        out[start:stop] = _margin_chunk(ws, wf[start:stop], lo if shared else lo[start:stop],
                                        hi if shared else hi[start:stop], center, half)
    return out.reshape(batch_shape)


def zonotope_halfspaces(generators: Any, lower: Any, upper: Any) -> tuple:
    r"""H-representation ``A w <= b`` of the zonotope ``{G x : lower <= x <= upper}`` in R^3.

    The facets are those of the capacity margin (same routine, see the module docstring): unit normals
    ``c / |c|`` of the pair directions ``c = g_i x g_j`` and offsets ``c . centre +- sum_k |c . g_k|``
    divided by ``|c|`` (scaled generators ``g_k = r_k w_k``, centre ``G (lower + upper) / 2``).
    Generators with a zero range and (near) parallel pairs span no facet. So ``min(b)`` is the
    zero-wrench :func:`capacity_margin` of the same set.

    Parameters
    ----------
    generators : array_like, (3, m)
        Wrench per unit actuator force (columns), rows ``(f_x, f_y, m_z)``.
    lower, upper : array_like, (m,)
        Actuator bounds (N).

    Returns
    -------
    A : ndarray, (F, 3)
        Unit outward normals (in ``+n`` / ``-n`` pairs).
    b : ndarray, (F,)
        Offsets (units of the wrench space). ``F = 0`` when the zonotope is flat (fewer than two
        independent generators) or empty (some ``lower > upper``): then nothing is available and
        callers must treat it so.
    """
    g = np.asarray(generators, dtype=float)
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if g.ndim != 2 or g.shape[0] != 3 or lo.shape != (g.shape[1],) or hi.shape != lo.shape:
        raise InputError(f'generators/lower/upper: expected (3, m), (m,), (m,), got {g.shape}, {lo.shape}, '
                         f'{hi.shape}')
    none = np.zeros((0, 3)), np.zeros(0)
    m = g.shape[1]
    if m < 2 or np.any(lo > hi):
        return none
    ws = _workspace(m, 1)
    _prepare(ws, g[None], lo, hi, np.zeros(3))
    _facets_small(ws, np.zeros(3))
    norm, support = ws.norm[:, 0], ws.support[:, 0]
    keep = norm > _PARALLEL_TOL * float(np.einsum('xk,xk->', ws.g[:, :, 0], ws.g[:, :, 0])) / m
    if not np.any(keep):
        return none
    n = (ws.c[:, keep, 0] / norm[keep]).T
    half = support[keep] / norm[keep]
    mid = n @ ws.q[:, 0]
    return np.vstack([n, -n]), np.concatenate([mid + half, -mid + half])


def scale_into_halfspaces(base: Any, delta: Any, A: np.ndarray, b: np.ndarray, margin: Any = 0.0) -> float:
    r"""Largest ``alpha`` in [0, 1] with ``A (base + alpha delta) <= b - margin``.

    The pose controller keeps its feed-forward ``base`` (3,) and scales its feedback ``delta`` (3,)
    down so the total stays inside the available wrench set ``A w <= b`` (:func:`zonotope_halfspaces`)
    shrunk by ``margin`` (a scalar or one value per half-space). Returns 0 when ``base`` itself is
    outside (or the set is empty).
    """
    base = as_vector(base, 'base', 3)
    delta = as_vector(delta, 'delta', 3)
    if A.shape[0] == 0:
        return 0.0
    slack = b - np.asarray(margin, dtype=float) - A @ base
    if np.any(slack < 0):
        return 0.0
    rate = A @ delta
    grow = rate > 1e-15
    if not np.any(grow):
        return 1.0
    return float(min(1.0, np.min(slack[grow] / rate[grow])))


def closure_bounds(lower: Any, upper: Any) -> tuple:
    """Unit bounds that keep only the sign pattern of each actuator's interval (for wrench closure).

    An empty interval (``lower > upper``) maps to ``[0, 0]`` here; :func:`wrench_closure` then reports
    no closure for that configuration (no wrench at all is available), whatever the other actuators.
    """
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
    matrix. An empty actuator interval (``lower > upper`` anywhere in a configuration) means an empty
    available wrench set: no closure. Shapes as :func:`capacity_margin`; returns booleans ``(...)``.
    """
    ulo, uhi = closure_bounds(lower, upper)
    w = np.asarray(wrench_matrices, dtype=float)
    scale = np.sqrt(np.mean(np.sum(w * w, axis=-2), axis=-1))
    closed = capacity_margin(w, ulo, uhi) > tol * np.maximum(scale, 1e-300)
    empty = np.any(np.asarray(lower, dtype=float) > np.asarray(upper, dtype=float), axis=-1)
    return closed & ~empty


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

    Raises
    ------
    InputError
        Malformed input, or a nonzero ``slider_accel`` entry of a slider that cannot be accelerated
        (locked or passive, or any slider with the ``paper`` formulation, which has no slider rows).
    """
    pose = as_array(pose, 'pose', (3,))
    g = cable_geometry(robot, pose, sliders)
    if slider_accel is not None and formulation in FORMULATIONS:
        acc = slider_accelerations(robot, slider_accel, pose.shape[:-1])
        check_drivable_slider_accel(acc, formulation, robot.slider_status)
    if formulation == 'statics':
        mats = wrench_matrix(robot, pose, sliders, frame, geometry=g)
        weight = carriage_gravity(robot)
        if np.any(weight):      # the carriage weights along inclined rails, as an acceleration -g . d
            acc = slider_accelerations(robot, np.zeros(robot.n_sliders) if slider_accel is None else slider_accel,
                                       pose.shape[:-1])
            slider_accel = acc - weight
        lo, hi = effective_tension_bounds(robot, g, slider_accel)
        return mats, lo, hi, robot.cable_names
    if formulation == 'paper':
        mats = paper_wrench_matrix(robot, pose, sliders, geometry=g)
        if frame == 'world':
            mats = rotate_wrench_rows(mats, pose[..., 2], 'world')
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

    Parameters
    ----------
    position : array_like, (2,)
        Platform position ``(x, y)`` (m, world frame).
    sliders : array_like (k,), optional
        Slider coordinates (m), one per slider; the robot's home when omitted.
    formulation : {'statics', 'paper'}
    phi_range : (float, float)
        Scanned orientations ``lo < hi`` (rad), finite.
    samples : int
        Scan samples, ``>= 2``.
    tol : float
        Bisection tolerance of the boundaries (rad), ``> 0``.

    Returns
    -------
    list of [phi_lo, phi_hi]
        Closed intervals (rad), in increasing order; an interval touching ``phi_range`` ends at it.

    Raises
    ------
    InputError
        A malformed field (named: ``position``, ``sliders``, ``phi_range``, ``samples``, ``tol``).
    """
    pos = as_array(position, 'position', (2,))
    if pos.shape != (2,):
        raise InputError(f'position: expected one position (2,), got shape {pos.shape}')
    s = None
    if sliders is not None:
        s = as_array(sliders, 'sliders', (robot.n_sliders,))
        if s.shape != (robot.n_sliders,):
            raise InputError(f'sliders: expected one coordinate per slider ({robot.n_sliders},), got shape {s.shape}')
    lo_hi = as_array(phi_range, 'phi_range', (2,))
    if lo_hi.shape != (2,) or not lo_hi[0] < lo_hi[1]:
        raise InputError(f'phi_range: expected (lo, hi) with lo < hi, got {np.asarray(phi_range).tolist()}')
    if isinstance(samples, (bool, np.bool_)) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise InputError(f'samples: expected an integer >= 2, got {samples!r}')
    if isinstance(tol, (bool, np.bool_)) or not isinstance(tol, (int, float, np.integer, np.floating)) \
            or not np.isfinite(tol) or tol <= 0:
        raise InputError(f'tol: expected a finite number > 0, got {tol!r}')
    phis = np.linspace(lo_hi[0], lo_hi[1], samples)

    def closed(phi: np.ndarray) -> np.ndarray:
        poses = np.column_stack([np.full(len(phi), pos[0]), np.full(len(phi), pos[1]), phi])
        return robot_wrench_closure(robot, poses, None if s is None else np.broadcast_to(s, (len(phi), s.size)),
                                    formulation)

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
        Extreme actuator combinations (True = actuator at its upper bound), in binary order; none
        (shape (0, m)) when the set is empty.
    images : ndarray (2^m, 3)
        Wrench image of each combination (none when the set is empty).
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
        """Number of vertex images (rows of ``images``)."""
        return int(self.images.shape[0])

    @property
    def n_hull_vertices(self) -> int:
        """Number of vertices of the convex hull."""
        return int(self.vertices.shape[0])

    @property
    def n_internal_vertices(self) -> int:
        """Combinations whose image is not a hull vertex (counting multiplicity)."""
        return int(self.internal_multiplicity.sum())

    def centroid(self) -> np.ndarray:
        """Centre of the zonotope ``W (lo + hi) / 2`` (its centre of symmetry), shape (3,).

        Raises
        ------
        GeometryError
            The set is empty (it has no centre).
        """
        if self.empty:
            raise GeometryError('AWS: the set is empty (an actuator interval has lower > upper); no centroid')
        return self.generators @ (0.5 * (self.lower + self.upper))

    def contains(self, wrench: Any, tol: float = 1e-9) -> np.ndarray:
        """Whether wrenches ``(..., 3)`` lie in the AWS (within ``tol``, in wrench units).

        Full-dimensional sets use the H-representation; a flat set has none, so each wrench is tested
        by the hyperplane-shifting margin of the AWS translated by that wrench (it is appended as a
        zero-range generator ``-w``, which only shifts the centre).
        """
        w = as_array(wrench, 'wrench', (3,))
        if self.empty:
            return np.zeros(w.shape[:-1], dtype=bool)
        if not self.degenerate:
            return np.all(w @ self.A.T <= self.b + tol, axis=-1)
        m = self.generators.shape[1]
        flat = w.reshape(-1, 3)
        gens = np.empty((flat.shape[0], 3, m + 1))
        gens[:, :, :m] = self.generators
        gens[:, :, m] = -flat
        lo = np.append(self.lower, 1.0)
        hi = np.append(self.upper, 1.0)
        return (capacity_margin(gens, lo, hi) >= -tol).reshape(w.shape[:-1])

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
    names = tuple(names) if names is not None else tuple(f'u{k}' for k in range(m))
    nothing = np.zeros((0, 3))
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    if lo.shape == (m,) and hi.shape == (m,) and np.any(lo > hi):
        # Empty: some actuator has no admissible value (effective bounds may then be [inf, -inf]);
        # there are no images at all.
        return Polytope(names, w, lo, hi, np.zeros((0, m), dtype=bool), nothing, nothing, [], nothing,
                        np.zeros(0, int), [], nothing, np.zeros(0), np.zeros((0, 3), int), 0.0, True, True)
    lo = as_array(lower, 'lower', (m,))
    hi = as_array(upper, 'upper', (m,))
    combos = ((np.arange(2 ** m)[:, None] >> np.arange(m)[None, :]) & 1).astype(bool)
    values = np.where(combos, hi, lo)
    images = values @ w.T
    scale = max(float(np.abs(images).max()), 1e-12)
    tol = 1e-9 * scale
    pts, group = _group_points(images, tol)
    members = [[] for _ in range(len(pts))]
    for idx, gi in enumerate(group):
        members[gi].append(idx)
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


# ======================================================================================================
# Feasibility criterion (shared by the AWS summary, the workspace maps, the planner and the controller)
# ======================================================================================================

#: Feasibility tolerance on the margin, relative to the largest cable tension (see :func:`feasibility_threshold`).
FEASIBILITY_RTOL = 1e-9


def is_zero_wrench(required: Any) -> bool:
    """Whether a required wrench set is the single zero wrench (the default, ``None``)."""
    req = as_required(required)
    return not (np.any(req.center != 0.0) or np.any(req.half_widths != 0.0))


def feasibility_threshold(required: Any, tension_scale: float) -> float:
    """Smallest capacity margin that counts as wrench-feasible.

    Parameters
    ----------
    required : None, (3,), (2, 3) or RequiredWrenchSet
        Required wrench set of the margin (platform frame).
    tension_scale : float
        Largest cable tension of the robot (N): the scale of the tolerance.

    Returns
    -------
    float
        ``+FEASIBILITY_RTOL * tension_scale`` when the required set is the zero wrench (wrench
        closure: the zero wrench strictly inside the AWS), ``-FEASIBILITY_RTOL * tension_scale``
        otherwise (the required set inside the AWS, round-off at its boundary included).
    """
    scale = float(tension_scale)
    if not (np.isfinite(scale) and scale > 0):
        raise InputError(f'tension_scale: must be a finite number > 0 (N), got {tension_scale!r}')
    tol = FEASIBILITY_RTOL * scale
    return tol if is_zero_wrench(required) else -tol


def robot_feasibility_threshold(robot: Robot, required: Any) -> float:
    """:func:`feasibility_threshold` with the robot's largest cable tension as the scale."""
    return feasibility_threshold(required, float(np.max(robot.tension_max)))


@dataclass(frozen=True)
class AwsSummary:
    """Numbers the model node publishes about the AWS at the current configuration.

    ``feasible``: the required wrench set lies in the AWS. For the default required set, the zero
    wrench, that means wrench closure (margin above a small positive tolerance): with ``T_min = 0``
    the zero wrench is always available by slackening every cable, which holds nothing.
    """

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
        """The summary fields as a dict."""
        return dict(self.__dict__)


def aws_summary(robot: Robot, pose: Any, sliders: Any = None, formulation: str = 'statics',
                required: Any = None, frame: str = 'platform', slider_accel: Any = None,
                polytope_result: Polytope | None = None) -> AwsSummary:
    """Capacity margin (hyperplane shifting), closure and polytope counts at one configuration."""
    mats, lo, hi, names = aws_generators(robot, pose, sliders, formulation, frame, slider_accel)
    margin = float(capacity_margin(mats, lo, hi, required))
    closure = bool(wrench_closure(mats, lo, hi))
    poly = polytope(mats, lo, hi, names) if polytope_result is None else polytope_result
    feasible = bool(margin >= robot_feasibility_threshold(robot, required))
    return AwsSummary(capacity_margin=margin, feasible=feasible, wrench_closure=closure,
                      volume=poly.volume, images=poly.n_images, hull_vertices=poly.n_hull_vertices,
                      internal_vertices=poly.n_internal_vertices, facets=int(poly.A.shape[0]),
                      formulation=formulation)
