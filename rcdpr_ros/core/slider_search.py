r"""Fast slider search: the reference planner's search on a fused margin kernel, with fewer calls.

The reference planner (:func:`~rcdpr_ros.core.reconfiguration.plan_sliders`, ``method='reference'``)
spends its time in ~20 sequential batched margin calls per pose, most of it numpy's per-call overhead.
This module gives the same plans for less:

* :class:`StaticsMarginKernel`: the capacity margin of the ``statics`` formulation for a batch of slider
  settings, fused for the planner (cable geometry, effective tension bounds and hyperplane shifting over
  precomputed pair/triple tables, in cache-sized blocks): about half the time of
  :func:`~rcdpr_ros.core.reconfiguration.configuration_margin` per call and 1.7x less per configuration.
  It performs the reference's operations in the reference's order (margins equal to round-off; for the
  bundled four-cable robots bitwise equal to the reference's batched path), and hands the rows the
  reference treats specially (parallel generators, flat zonotopes, a cable perpendicular to an active
  rail) to the reference itself.
* :func:`pattern_search`: the reference's pattern search for many searches at once, evaluating several
  step halvings per call and taking the move the reference would take, budget rule included, so every
  search follows the reference's trajectory in fewer calls.
* :func:`fast_max_margin`: the reference's multi-start and local search on those two, plus an optional
  warm start (the neighbour's plan in a sweep, the previous plan of a control loop) that adds one search
  and never lowers the margin.
"""
from __future__ import annotations

import itertools
from functools import lru_cache
from typing import Any

import numpy as np

from .aws import _FLAT_TOL, _PARALLEL_TOL, as_required
from .robot import ACTIVE, MIN_LENGTH, PASSIVE, Robot
from .wrench import carriage_weight

#: Configurations per kernel block (the temporaries stay in cache).
_CHUNK = 1024


class StaticsMarginKernel:
    """Capacity margin of the ``statics`` AWS at a batch of slider settings (the planner's inner loop).

    Parameters
    ----------
    robot : Robot
        A planar robot.
    required : None, (3,), (2, 3) or RequiredWrenchSet
        Required wrench set (platform frame; default the zero wrench).

    Attributes
    ----------
    calls : int
        Calls so far (diagnostics).

    Notes
    -----
    Equal to :func:`~rcdpr_ros.core.reconfiguration.configuration_margin` (``formulation='statics'``)
    up to round-off (the same formula and order of operations; with more than four cables the facet
    supports are summed in another order): ``-inf`` where a cable length is out of its limits or an
    effective tension interval is empty.
    """

    def __init__(self, robot: Robot, required: Any = None) -> None:
        req = as_required(required)
        self.robot, self.required = robot, req
        n, k = robot.n_cables, robot.n_sliders
        chains = list(robot.slider_chains)
        self.n, self.k = n, k
        self.ox = np.array(robot.rail_origins[0], dtype=float)
        self.oy = np.array(robot.rail_origins[1], dtype=float)
        self.mx = np.zeros((k, n))
        self.my = np.zeros((k, n))
        for j, i in enumerate(chains):
            self.mx[j, i] = robot.rail_directions[0, i]
            self.my[j, i] = robot.rail_directions[1, i]
        self.bx, self.by = (np.array(a, dtype=float) for a in robot.attachments)
        self.lmin = np.maximum(robot.length_min, MIN_LENGTH)
        self.lmax = np.array(robot.length_max, dtype=float)
        self.tmin = np.array(robot.tension_min, dtype=float)
        self.tmax = np.array(robot.tension_max, dtype=float)
        status = robot.slider_status
        act = [j for j, st in enumerate(status) if st == ACTIVE]
        pas = [j for j, st in enumerate(status) if st == PASSIVE]
        self.act = np.array([chains[j] for j in act], dtype=np.intp)
        self.act_dx = robot.rail_directions[0, self.act]
        self.act_dy = robot.rail_directions[1, self.act]
        self.fmin = np.array(robot.slider_force_min[act], dtype=float) if act else np.zeros(0)
        self.fmax = np.array(robot.slider_force_max[act], dtype=float) if act else np.zeros(0)
        weight = carriage_weight(robot, act)
        if np.any(weight):      # carriage weights on inclined rails: F_j = c_i T_i - m_j g . d_j
            self.fmin, self.fmax = self.fmin + weight, self.fmax + weight
        self.all_active = self.act.size == n and bool(np.all(self.act == np.arange(n)))
        self.pas = np.array([chains[j] for j in pas], dtype=np.intp)
        self.pas_dx = robot.rail_directions[0, self.pas]
        self.pas_dy = robot.rail_directions[1, self.pas]
        pairs = list(itertools.combinations(range(n), 2))
        self.pi = np.array([a for a, _ in pairs], dtype=np.intp)
        self.pj = np.array([b for _, b in pairs], dtype=np.intp)
        triples = list(itertools.combinations(range(n), 3))
        index = {p: q for q, p in enumerate(pairs)}
        self.tp = np.array([index[(a, b)] for a, b, _ in triples], dtype=np.intp)
        self.tk = np.array([c for _, _, c in triples], dtype=np.intp)
        self.incidence = np.zeros((len(triples), len(pairs)))
        for t, (a, b, c) in enumerate(triples):
            for p in ((a, b), (a, c), (b, c)):
                self.incidence[t, index[p]] = 1.0
        self.incidence_t = np.ascontiguousarray(self.incidence.T)
        # index grids of the rolled components (x -> y, z, x and z, x, y) of the pair members a and b
        self.roll1_a = np.array([1, 2, 0], dtype=np.intp)[:, None]
        self.roll2_a = np.array([2, 0, 1], dtype=np.intp)[:, None]
        self.pi_b, self.pj_b = self.pi[None, :], self.pj[None, :]
        self.mxt = np.ascontiguousarray(self.mx.T)
        self.myt = np.ascontiguousarray(self.my.T)
        self.center = np.array(req.center, dtype=float)
        self.half = np.array(req.half_widths, dtype=float)
        self.calls = 0

    def __call__(self, poses: np.ndarray, sliders: np.ndarray, counts: Any = None) -> np.ndarray:
        """Margins of the configurations ``(poses, sliders (B, k))``, shape ``(B,)``.

        ``poses`` is one pose ``(3,)`` shared by every row (the cheapest path), one pose per row
        ``(B, 3)``, or with ``counts`` (an int or ``(P,)`` ints summing to ``B``) ``P`` poses ``(P, 3)``,
        pose ``p`` for the next ``counts[p]`` rows (its trigonometry is computed once).
        """
        self.calls += 1
        bsz = sliders.shape[0]
        if bsz == 0:
            return np.zeros(0)
        if poses.ndim == 1:
            c, sn = np.cos(poses[2:3]), np.sin(poses[2:3])
            geo = (c, sn, poses[0], poses[1], (c * self.bx - sn * self.by)[:, None],
                   (sn * self.bx + c * self.by)[:, None])
        else:
            c, sn = np.cos(poses[:, 2]), np.sin(poses[:, 2])
            arm_x = np.multiply.outer(self.bx, c)
            arm_x -= np.multiply.outer(self.by, sn)
            arm_y = np.multiply.outer(self.bx, sn)
            arm_y += np.multiply.outer(self.by, c)
            geo = (c, sn, poses[:, 0], poses[:, 1], arm_x, arm_y)
            if counts is not None:
                geo = tuple(np.repeat(g, counts, axis=-1) for g in geo)
        out = np.empty(bsz)
        redo = np.zeros(bsz, dtype=bool)
        with np.errstate(invalid='ignore', divide='ignore', over='ignore'):
            for a in range(0, bsz, _CHUNK):
                b = min(a + _CHUNK, bsz)
                part = geo if poses.ndim == 1 or b - a == bsz else tuple(g[..., a:b] for g in geo)
                out[a:b], redo[a:b] = self._margins(part, sliders[a:b], b - a)
        rows = np.flatnonzero(redo)
        if rows.size:       # rows the reference treats specially: its own value
            from .reconfiguration import configuration_margin
            if poses.ndim == 1:
                p = poses
            else:
                p = (poses if counts is None else np.repeat(poses, counts, axis=0))[rows]
            out[rows] = configuration_margin(self.robot, p, sliders[rows], 'statics', self.required)
        return out

    def _margins(self, geo: tuple, sliders: np.ndarray, bsz: int) -> tuple:
        # Component-major layout: every array is (n, B) or (pairs, B), rows contiguous. The geometry is the
        # reference's operations in its order (o + s d - p - R b), so its values are bitwise the reference's.
        c, sn, px, py, arm_x, arm_y = geo
        st = sliders.T
        ax = self.mxt @ st
        ax += self.ox[:, None]
        ax -= px
        ax -= arm_x
        ay = self.myt @ st
        ay += self.oy[:, None]
        ay -= py
        ay -= arm_y
        lengths = np.hypot(ax, ay)
        ok = ((lengths >= self.lmin[:, None]) & (lengths <= self.lmax[:, None])).all(axis=0)
        ax /= lengths
        ay /= lengths
        f = np.empty((3, self.n, bsz))   # generators: platform-frame force rows R^T u and the moment (R b) x u
        np.multiply(c, ax, out=f[0])
        f[0] += sn * ay
        np.multiply(c, ay, out=f[1])
        f[1] -= sn * ax
        np.multiply(arm_x, ay, out=f[2])
        f[2] -= arm_y * ax
        special = np.zeros(bsz, dtype=bool)
        if self.all_active:         # every cable on an active slider, in chain order: no scatter
            cu = ax * self.act_dx[:, None]
            cu += ay * self.act_dy[:, None]
            q1, q2 = self.fmin[:, None] / cu, self.fmax[:, None] / cu
            lo = np.maximum(self.tmin[:, None], np.minimum(q1, q2))
            hi = np.minimum(self.tmax[:, None], np.maximum(q1, q2))
        else:
            lo = np.repeat(self.tmin[:, None], bsz, axis=1)
            hi = np.repeat(self.tmax[:, None], bsz, axis=1)
        if self.act.size and not self.all_active:
            cu = ax[self.act] * self.act_dx[:, None]
            cu += ay[self.act] * self.act_dy[:, None]
            q1, q2 = self.fmin[:, None] / cu, self.fmax[:, None] / cu
            lo[self.act] = np.maximum(lo[self.act], np.minimum(q1, q2))
            hi[self.act] = np.minimum(hi[self.act], np.maximum(q1, q2))
        if self.act.size:
            a_cu = np.abs(cu)
            if a_cu.min() <= 1e-12:     # a cable perpendicular to its rail: the reference's special case
                special |= (a_cu <= 1e-12).any(axis=0)
        if self.pas.size:
            along = np.abs(ax[self.pas] * self.pas_dx[:, None] + ay[self.pas] * self.pas_dy[:, None]) > 1e-9
            lo[self.pas] = np.where(along, np.maximum(lo[self.pas], 0.0), lo[self.pas])
            hi[self.pas] = np.where(along, np.minimum(hi[self.pas], 0.0), hi[self.pas])
        empty = (lo > hi).any(axis=0)
        r = hi - lo
        r *= 0.5
        mid = hi + lo
        mid *= 0.5
        g = f * r                          # scaled generators (3, n, B)
        f *= mid
        q = f.sum(axis=1)                  # AWS centre (3, B), summed over the cables in order
        if self.center.any():
            q -= self.center[:, None]
        # facet normals c = g_a x g_b (3, pairs, B), from the rolled components of both generators
        cn = g[self.roll1_a, self.pi_b] * g[self.roll2_a, self.pj_b]
        cn -= g[self.roll2_a, self.pi_b] * g[self.roll1_a, self.pj_b]
        det = (cn[:, self.tp] * g[:, self.tk]).sum(axis=0)   # triple products, summed x, y, z in order
        np.abs(det, out=det)
        support = self.incidence_t @ det
        off = (cn * q[:, None, :]).sum(axis=0)
        np.abs(off, out=off)
        num = support - off
        for a in range(3):
            if self.half[a]:
                num -= self.half[a] * np.abs(cn[a])
        norm = np.square(cn).sum(axis=0)
        np.sqrt(norm, out=norm)
        num /= norm
        margin = num.min(axis=0)
        np.square(g, out=g)
        gscale = g.sum(axis=(0, 1))
        gscale *= 1.0 / self.n
        special |= norm.min(axis=0) <= _PARALLEL_TOL * gscale
        # flat (rank-2) candidates as the reference tests them: small margin and a thin zonotope
        nmax = norm.max(axis=0)
        nmax *= np.sqrt(nmax)
        nmax *= _FLAT_TOL
        thin = support.max(axis=0) <= nmax
        if thin.any():
            special |= thin & (margin <= _FLAT_TOL * np.sqrt(gscale))
        bad = ~ok | empty
        margin[bad] = -np.inf
        return margin, special & ~bad


# ======================================================================================================
# Fast maximum-margin planner
# ======================================================================================================

#: Step sizes tried per pattern-search call of a single-pose plan (h, h/2, h/4): measured fastest
#: (2 and 4 within 5 %, 1 about 25 % slower).
SINGLE_SCALES = 3
#: Upper bound of pattern-search calls (each makes at least one reference iteration).
MAX_CALLS = 200


@lru_cache(maxsize=32)
def _stencil_moves(k_m: int, levels: int) -> tuple:
    """The reference's unit stencil (``3^k - 1`` moves up to four sliders, else the compass) at ``levels``
    halvings of the step: moves ``(levels * S, k_m)`` with the step factors ``1, 1/2, ...`` applied, the
    stencil size ``S`` and the factors ``(levels,)`` (cached, read-only)."""
    from .reconfiguration import _stencil
    unit = _stencil(k_m)
    factors = 0.5 ** np.arange(levels)
    moves = (unit[None] * factors[:, None, None]).reshape(-1, k_m)
    moves.setflags(write=False)
    factors.setflags(write=False)
    return moves, unit.shape[0], factors


class _OrderCheck:
    """The rail-order part of ``SliderConstraints.admissible`` for rows already inside the rails."""

    def __init__(self, cons: Any) -> None:
        self.active = bool(cons.n_pairs)
        if self.active:
            a, b = cons.pair_a, cons.pair_b
            self.a, self.b = a, b
            self.sa, self.sb = cons.line_sign[a], cons.line_sign[b]
            self.oa, self.ob = cons.line_offset[a], cons.line_offset[b]
            self.gap = cons.min_gap - 1e-12

    def __call__(self, rows: np.ndarray, signs: np.ndarray) -> np.ndarray:
        """``rows (N, R, k)``, ``signs (N, q)``: whether every pair keeps its order, ``(N, R)`` (the
        reference's operations: positions along the line, their difference, the sign)."""
        if not self.active:
            return np.ones(rows.shape[:2], dtype=bool)
        sep = rows[..., self.a] * self.sa
        sep += self.oa
        pb = rows[..., self.b] * self.sb
        pb += self.ob
        sep -= pb
        sep *= signs[:, None, :]
        return (sep >= self.gap).all(axis=2)


def pattern_search(kernel: StaticsMarginKernel, poses: np.ndarray, centre: np.ndarray, cmarg: np.ndarray,
                   step: np.ndarray, cons: Any, signs: np.ndarray, tolerance: float, budget: int | None,
                   counter: np.ndarray, group: np.ndarray, *, levels: int = 1, starts_per_group: int = 1,
                   same_pose: bool = False, max_calls: int = MAX_CALLS) -> tuple:
    """The reference planner's pattern search for ``N`` searches, several step halvings per kernel call.

    The reference evaluates the stencil at step ``h`` around its centre, moves to the best neighbour if
    that raises the margin, else halves ``h``; it stops when every coordinate of ``h`` is below
    ``tolerance`` or when the next iteration could exceed the evaluation ``budget`` of the pose. Here one
    call evaluates the stencil at ``h, h/2, ..., h/2^(levels-1)``, keeps the levels the reference would
    still reach (tolerance and budget), and takes the move the reference takes: the best neighbour of the
    first level with an improving one, or ``h / 2^(levels reached)`` without one. Every search follows
    the reference's trajectory from the same start, a run of halvings costing one call instead of one each.

    Parameters
    ----------
    poses : ndarray (N, 3), or (3,) with ``same_pose``
    centre : ndarray (N, k)
        Start coordinates (m), admissible, with margins ``cmarg (N,)``.
    step : ndarray (N, k_m)
        First step of the movable coordinates (m).
    signs : ndarray (N, q)
        Rail order of every search.
    budget : int or None
        Evaluation budget of a group (``None``: none).
    counter : ndarray of int (G,)
        Evaluations counted so far per group, as the reference counts them (updated in place).
    group : ndarray of int (N,)
        Group (pose) of every search; searches of one group share its counter.
    levels : int
        Step halvings evaluated per call; with several searches per group only 1 is exact.
    starts_per_group : int
        Searches per group in the reference's budget test (``evals + starts * stencil <= budget``).
    max_calls : int
        Kernel calls at most.

    Returns
    -------
    centre (N, k), cmarg (N,), step (N, k_m), evaluations spent (N,)
    """
    mov = np.flatnonzero(cons.movable)
    moves, n_s, factors = _stencil_moves(mov.size, levels)
    n_l = factors.size
    unique = np.unique(group).size == group.size
    centre, cmarg, step = centre.copy(), cmarg.copy(), step.copy()
    n, k = centre.shape
    spent = np.zeros(n, dtype=int)
    lo, hi = cons.lower[mov], cons.upper[mov]
    every = mov.size == k            # every slider movable: the neighbours without a scatter
    order = _OrderCheck(cons)
    cap = np.inf if budget is None else float(budget) - starts_per_group * n_s
    for _ in range(max_calls):
        alive = np.flatnonzero(np.isfinite(cmarg) & np.any(step >= tolerance, axis=1) & (counter[group] <= cap))
        if alive.size == 0:
            break
        a_n = alive.size
        st = step[alive]
        if every:
            nb = moves[None] * st[:, None, :]                                              # (A, L S, k)
            nb += centre[alive][:, None, :]
            np.clip(nb, lo, hi, out=nb)
        else:
            nb = np.repeat(centre[alive][:, None, :], n_l * n_s, axis=1)
            nb[..., mov] = np.clip(nb[..., mov] + moves[None] * st[:, None, :], lo, hi)
        ok = order(nb, signs[alive]).reshape(a_n, n_l, n_s)
        # levels the reference reaches: some coordinate of h / 2^l >= tolerance, and within the budget
        okc = ok.sum(axis=2)                                                               # (A, L)
        before = counter[group[alive]][:, None] + np.cumsum(okc, axis=1) - okc
        reach = np.any(st[:, None, :] * factors[None, :, None] >= tolerance, axis=2) & (before <= cap)
        reach = np.logical_and.accumulate(reach, axis=1)
        use = ok & reach[:, :, None]
        if use.mean() > 0.9:        # nearly every row: one call on the whole block
            nm = kernel(poses if same_pose else poses[alive], nb.reshape(-1, k),
                        None if same_pose else n_l * n_s).reshape(a_n, n_l, n_s)
            nm[~use] = -np.inf
        else:                       # only the rows the reference evaluates (rails, order, levels reached)
            flat = use.reshape(a_n, -1)
            nm = np.full(flat.shape, -np.inf)
            nm[flat] = kernel(poses if same_pose else poses[alive], nb[flat],
                              None if same_pose else flat.sum(axis=1))
            nm = nm.reshape(a_n, n_l, n_s)
        spent[alive] += use.sum(axis=(1, 2))
        j = np.argmax(nm, axis=2)                                                          # (A, L)
        best = nm.max(axis=2)
        cm = cmarg[alive][:, None]
        improve = (best > cm + 1e-12 * np.maximum(1.0, np.abs(cm))) & reach
        moved = improve.any(axis=1)
        lvl = np.where(moved, np.argmax(improve, axis=1), reach.sum(axis=1) - 1)          # last level used
        used = np.where(np.arange(n_l)[None] <= lvl[:, None], okc, 0).sum(axis=1)
        if unique:
            counter[group[alive]] += used
        else:
            counter += np.bincount(group[alive], weights=used, minlength=counter.size).astype(counter.dtype)
        a_m = np.flatnonzero(moved)
        up = alive[a_m]
        centre[up] = nb[a_m, lvl[a_m] * n_s + j[a_m, lvl[a_m]]]
        cmarg[up] = best[a_m, lvl[a_m]]
        step[up] *= factors[lvl[a_m]][:, None]
        a_f = np.flatnonzero(~moved)
        step[alive[a_f]] *= 0.5 * factors[lvl[a_f]][:, None]
    return centre, cmarg, step, spent


def fast_max_margin(robot: Robot, poses: np.ndarray, cur: np.ndarray, req: Any, budget: int, cons: Any,
                    tolerance: float, seed: int, warm: np.ndarray | None = None,
                    levels: int | None = None) -> tuple:
    """Maximum-margin plans of a batch of poses (``statics``): the reference's search, made cheaper.

    The same coarse multi-start as the reference (the cached grid and random samples of ``budget``, the
    current and home positions), the same pattern search from its best starts with the same budget
    rule, on the fused :class:`StaticsMarginKernel` and with several step halvings per call
    (:func:`pattern_search`): the plans are the reference's (margins equal to round-off). A ``warm``
    start per pose (the neighbour's optimum in a sweep, the previous plan in a control loop) adds one
    search from there with a budget of its own; the better of the two ends is kept, so a warm start
    never lowers the margin.

    Parameters
    ----------
    poses : ndarray (P, 3)
    cur : ndarray (P, k)
        Current slider coordinates (m).
    warm : ndarray (P, k), optional
        Extra starts (m); rows outside the rails or the rail order are ignored.
    levels : int, optional
        Step halvings per call after the multi-start phase; default :data:`SINGLE_SCALES` for up to four
        poses (calls dominate), else 1 (large batches are bound by the evaluations).

    Returns
    -------
    sliders (P, k), margin (P,), margin at ``cur`` (P,), evaluations (P,)
        Evaluations as the reference counts them (its budget rule reads this count, so it is
        ``<= budget`` like the reference's, plus the warm search's own count); the speculative
        levels of a call are computed but not counted.
    """
    from .reconfiguration import _MULTI_START_ITERATIONS, _coarse_candidates, _n_starts
    n_poses, k = cur.shape
    mov = np.flatnonzero(cons.movable)
    home = robot.home_sliders()
    kernel = StaticsMarginKernel(robot, req)
    one = n_poses == 1
    levels = (SINGLE_SCALES if n_poses <= 4 else 1) if levels is None else int(levels)
    if mov.size == 0:               # nothing to move: the margin at the current coordinates
        before = kernel(poses[0] if one else poses, cur)
        return cur.copy(), before.copy(), before, np.ones(n_poses, dtype=int)
    signs_all = cons.order_signs(cur, home)
    best_s = cur.copy()
    before = np.full(n_poses, -np.inf)
    best_m = np.full(n_poses, -np.inf)
    counted = np.ones(n_poses, dtype=int)          # the margin at the current coordinates
    patterns, pattern_of = np.unique(signs_all.reshape(n_poses, -1), axis=0, return_inverse=True)
    pattern_of = np.asarray(pattern_of).reshape(-1)
    n_starts = _n_starts(budget)
    span = cons.upper[mov] - cons.lower[mov]
    for q, signs in enumerate(patterns):
        ps = np.flatnonzero(pattern_of == q)
        pose_of = (lambda idx: poses[ps[0]]) if one else (lambda idx: poses[ps[idx]])
        cand_m, points = _coarse_candidates(cons, signs, budget, seed)
        step0 = 0.5 * span / max(points - 1, 1)
        n_c = cand_m.shape[0] + 2
        base = cur[ps]
        cands = np.repeat(base[:, None, :], n_c, axis=1)
        cands[:, 1, mov] = home[mov]
        cands[:, 2:, :][..., mov] = cand_m[None]
        adm = cons.admissible(cands, signs)
        margins = np.full(adm.shape, -np.inf)
        pi, ci = np.nonzero(adm)
        margins[pi, ci] = kernel(poses[ps[0]] if one else poses[ps], cands[pi, ci],
                                 None if one else adm.sum(axis=1))
        counter = 1 + adm.sum(axis=1)              # the reference's count per pose
        # margin at the current coordinates (also when they break the rail order)
        before[ps] = margins[:, 0]
        off = np.flatnonzero(~adm[:, 0])
        if off.size:
            before[ps[off]] = kernel(pose_of(off), base[off])
        best_m[ps] = np.where(adm[:, 0], margins[:, 0], -np.inf)
        counted[ps] = counter
        travel = np.abs(cands - base[:, None, :]).sum(axis=2)
        ns = min(n_starts, n_c)
        order = np.lexsort((travel, -np.where(np.isfinite(margins), margins, -1e300)), axis=1)[:, :ns]
        rows = np.arange(ps.size)[:, None]
        flat_s, flat_m = cands[rows, order].reshape(-1, k), margins[rows, order].reshape(-1)
        steps = np.tile(step0, (flat_s.shape[0], 1))
        owner = np.repeat(np.arange(ps.size), ns)
        sg = np.broadcast_to(signs, (flat_s.shape[0], signs.size))
        if ns > 1:
            # the reference's first iterations with every start, then it keeps the best one
            flat_s, flat_m, steps, _ = pattern_search(kernel, pose_of(owner), flat_s, flat_m, steps, cons, sg,
                                                      tolerance, budget, counter, owner, starts_per_group=ns,
                                                      same_pose=one, max_calls=_MULTI_START_ITERATIONS)
            top = np.argmax(np.where(np.isfinite(flat_m), flat_m, -1e300).reshape(ps.size, ns), axis=1)
            pick = np.arange(ps.size) * ns + top
            flat_s, flat_m, steps = flat_s[pick], flat_m[pick], steps[pick]
            owner = np.arange(ps.size)
        group = owner
        if warm is not None:
            w = warm[ps]
            ok_w = np.flatnonzero(cons.admissible(w, signs))
            wm = np.full(ps.size, -np.inf)
            if ok_w.size:
                wm[ok_w] = kernel(pose_of(ok_w), w[ok_w])
            flat_s, flat_m = np.concatenate([flat_s, w]), np.concatenate([flat_m, wm])
            steps = np.concatenate([steps, np.tile(step0, (ps.size, 1))])
            owner = np.concatenate([owner, np.arange(ps.size)])
            counter = np.concatenate([counter, np.isin(np.arange(ps.size), ok_w).astype(int)])   # own budget
            group = np.concatenate([group, ps.size + np.arange(ps.size)])
        sg = np.broadcast_to(signs, (flat_s.shape[0], signs.size))
        fs, fm, _, _ = pattern_search(kernel, pose_of(owner), flat_s, flat_m, steps, cons, sg, tolerance, budget,
                                      counter, group, levels=levels, same_pose=one)
        counted[ps] = counter[:ps.size] + (counter[ps.size:] if warm is not None else 0)
        per = fs.shape[0] // ps.size        # searches per pose: the best start (and the warm one), search-major
        fm = fm.reshape(per, ps.size).T
        fs = fs.reshape(per, ps.size, k).transpose(1, 0, 2)
        top = np.argmax(np.where(np.isfinite(fm), fm, -1e300), axis=1)
        final_m = fm[np.arange(ps.size), top]
        final_s = fs[np.arange(ps.size), top]
        better = final_m > best_m[ps]
        best_m[ps[better]] = final_m[better]
        best_s[ps[better]] = final_s[better]
    margin = np.where(np.isneginf(best_m), before, best_m)
    keep = np.isneginf(best_m)
    best_s[keep] = cur[keep]
    return best_s, margin, before, counted
