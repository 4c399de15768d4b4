r"""Reconfiguration planner: where to put the sliders for a platform pose.

The sliders of an r-CDPR move its cable exit points. In the physically consistent ``statics``
model (:mod:`rcdpr_ros.core.wrench`) a slider adds no wrench at the platform, so its value lies in
*where* it puts the exit point: the planner chooses slider coordinates ``s`` (m) that maximise the
capacity margin of the available wrench set (:func:`~rcdpr_ros.core.aws.robot_capacity_margin`) at a
given pose, or that reach a required margin with the least slider travel from the current positions.

Constraints
-----------
* **Rails**: every movable slider stays inside its travel ``[s_min, s_max]``.
* **Cable lengths**: configurations with a cable outside ``[l_min, l_max]`` are inadmissible
  (margin ``-inf``).
* **No crossing** (``min_gap`` not ``None``): sliders on the same rail line (same direction up to sign,
  origins on one line: chains 1-2 on the top edge and 3-4 on the bottom edge of the bundled robots)
  keep the order they have in ``current_sliders`` with at least ``min_gap`` (m) between them.
* **Movable sliders**: by default every slider that is not ``passive``: active sliders move on their
  own, locked ones are released, moved and braked again (a discrete reconfiguration between tasks).
  Passive sliders stay where they are.

Algorithm (deterministic)
-------------------------
1. *Multi-start in one batch*: a grid over the movable slider coordinates (as fine as the ``budget``
   allows, restricted to the admissible ordering), the current and home positions, and a few seeded
   random samples, all evaluated in a single call of the batched margin.
2. *Local refinement*: a batched pattern search from the best starts. Each iteration evaluates the
   full ``3^k - 1`` stencil (or the ``2k`` compass for ``k > 4``) around every start at once; the
   centre moves to the best neighbour when it improves, otherwise the step halves, until the step is
   below ``tolerance`` or the evaluation ``budget`` is spent.

The margin is evaluated for many candidates per numpy call, so the cost is dominated by a few dozen
calls: a few tens of milliseconds per pose at the default budget (see
``benchmarks/bench_workspace.py``); :data:`FAST_BUDGET` trades optimality for speed in control loops.
The default ``method='fast'`` (:mod:`.slider_search`) runs this same search on a fused margin kernel
with several step halvings per call: the same plans in about half the time; ``method='reference'``
runs the implementation below.

Travel is the total slider motion ``sum_j |s_j - current_j|`` (m).

Feasibility
-----------
A configuration is *wrench-feasible* when its margin reaches :func:`feasibility_threshold`:

* a user-given required wrench set (a box or a non-zero wrench): margin ``>= -tol`` (the set lies in
  the AWS; round-off at the boundary counts as feasible);
* the default required set, the zero wrench: margin ``>= +tol``, i.e. the zero wrench lies strictly
  inside the AWS. With ``T_min = 0`` the zero wrench (every cable slack) is always in the AWS, on its
  boundary unless the cables have wrench closure, so its margin is never below 0 and ``>= -tol``
  would call every pose feasible; ``>= +tol`` is wrench closure (with ``T_min > 0``: closure with the
  zero wrench sustainable inside the tension limits).

``tol`` is :data:`FEASIBILITY_RTOL` times the largest cable tension (N).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .aws import (FEASIBILITY_RTOL, as_required, capacity_margin, feasibility_threshold,  # noqa: F401
                  is_zero_wrench, robot_capacity_margin, robot_feasibility_threshold)
from .errors import InputError
from .kinematics import as_array, cable_geometry
from .robot import ACTIVE, MIN_LENGTH, PASSIVE, Robot
from .wrench import FORMULATIONS, carriage_weight, paper_wrench_matrix

#: Default number of margin evaluations per pose.
DEFAULT_BUDGET = 3000
#: A cheaper budget for control loops (a coarser grid and a shorter refinement).
FAST_BUDGET = 1000
#: Stop refining once every step is below this (m).
DEFAULT_TOLERANCE = 1e-3
OBJECTIVES = ('max_margin', 'min_travel')
#: Planner implementations: the reference search and its fast equivalent (:mod:`.slider_search`).
METHODS = ('reference', 'fast')

_STENCIL_FULL_MAX_DIM = 4  # full 3^k stencil up to 4 movable sliders (80 neighbours)
_STARTS_SMALL, _STARTS_LARGE = 2, 3  # local searches kept for the first iterations
_SHRINK = 0.5  # step factor of the pattern search after an iteration without improvement
_MULTI_START_ITERATIONS = 3  # iterations that keep several starts before keeping the best one
_CONFIGS_PER_CALL = 60000  # configurations per batched margin call (memory bound)


# ======================================================================================================
# Constraints
# ======================================================================================================

@dataclass(frozen=True)
class SliderConstraints:
    """Admissible slider coordinates of a robot for the planner.

    Attributes
    ----------
    lower, upper : ndarray (k,)
        Travel limits of every slider (m).
    movable : ndarray of bool (k,)
        Sliders the planner may move (the others keep their current coordinate).
    pair_a, pair_b : ndarray of int (q,)
        Pairs of sliders on one rail line (indices into the slider list).
    line_offset, line_sign : ndarray (k,)
        Position of slider ``j`` along its rail line is ``line_offset[j] + line_sign[j] * s_j`` (m), so
        coordinates of sliders on one line are comparable even if their rail origins differ.
    min_gap : float or None
        Least distance between sliders of a pair (m); ``None`` disables the ordering constraint.
    """

    lower: np.ndarray
    upper: np.ndarray
    movable: np.ndarray
    pair_a: np.ndarray
    pair_b: np.ndarray
    line_offset: np.ndarray
    line_sign: np.ndarray
    min_gap: float | None

    @property
    def n_pairs(self) -> int:
        """Number of slider pairs with a gap constraint (0 without ``min_gap``)."""
        return int(self.pair_a.size) if self.min_gap is not None else 0

    def line_positions(self, sliders: np.ndarray) -> np.ndarray:
        """Positions along the rail lines, shape ``(..., k)`` (m)."""
        return self.line_offset + self.line_sign * sliders

    def order_signs(self, current: np.ndarray, home: np.ndarray) -> np.ndarray:
        """Order to keep for every pair: ``+1`` if slider ``a`` is ahead of ``b``; shape ``(..., q)``.

        Taken from ``current`` (..., k); ties are broken by the home positions, then by index.
        """
        if not self.n_pairs:
            return np.zeros(current.shape[:-1] + (0,))
        pos = self.line_positions(current)
        diff = pos[..., self.pair_a] - pos[..., self.pair_b]
        hpos = self.line_positions(home)
        hdiff = hpos[self.pair_a] - hpos[self.pair_b]
        fallback = np.where(np.abs(hdiff) > 1e-12, np.sign(hdiff), -1.0)
        return np.where(np.abs(diff) > 1e-12, np.sign(diff), fallback)

    def admissible(self, sliders: np.ndarray, signs: np.ndarray | None) -> np.ndarray:
        """Whether coordinates ``(..., k)`` respect the rails and the pair order ``signs (..., q)``."""
        eps = 1e-12
        ok = np.all((sliders >= self.lower - eps) & (sliders <= self.upper + eps), axis=-1)
        if self.n_pairs and signs is not None:
            pos = self.line_positions(sliders)
            sep = signs * (pos[..., self.pair_a] - pos[..., self.pair_b])
            ok &= np.all(sep >= self.min_gap - eps, axis=-1)
        return ok


def rail_lines(robot: Robot, tol: float = 1e-9) -> list:
    """Groups of sliders whose rails lie on one straight line (indices into the slider list).

    Two rails share a line when their directions are parallel (same or opposite sense) and the
    difference of their origins is along that direction.
    """
    groups: list = []
    for j, i in enumerate(robot.slider_chains):
        o, d = robot.rail_origins[:, i], robot.rail_directions[:, i]
        for g in groups:
            i0 = robot.slider_chains[g[0]]
            o0, d0 = robot.rail_origins[:, i0], robot.rail_directions[:, i0]
            delta = o - o0
            if abs(d[0] * d0[1] - d[1] * d0[0]) < tol and abs(delta[0] * d0[1] - delta[1] * d0[0]) < tol:
                g.append(j)
                break
        else:
            groups.append([j])
    return groups


def slider_constraints(robot: Robot, movable: Sequence[str] | None = None,
                       min_gap: float | None = 0.0) -> SliderConstraints:
    """The planner's constraints for ``robot``.

    Parameters
    ----------
    movable : sequence of slider names, optional
        Sliders the planner may move; default every slider whose status is not ``passive``.
    min_gap : float or None
        Least gap between sliders on one rail line (m, >= 0); ``None`` lets them cross.
    """
    k = robot.n_sliders
    if movable is None:
        mov = np.array([s != PASSIVE for s in robot.slider_status], dtype=bool)
    else:
        unknown = [m for m in movable if m not in robot.slider_names]
        if unknown:
            raise InputError(f'movable: unknown slider(s) {unknown}; sliders are {list(robot.slider_names)}')
        mov = np.array([n in movable for n in robot.slider_names], dtype=bool)
    if min_gap is not None and (not np.isfinite(min_gap) or min_gap < 0):
        raise InputError(f'min_gap: must be a finite number >= 0 or None, got {min_gap!r}')
    offset, sign = np.zeros(k), np.ones(k)
    pa, pb = [], []
    for group in rail_lines(robot):
        i0 = robot.slider_chains[group[0]]
        o0, d0 = robot.rail_origins[:, i0], robot.rail_directions[:, i0]
        for j in group:
            i = robot.slider_chains[j]
            offset[j] = float(np.dot(robot.rail_origins[:, i] - o0, d0))
            sign[j] = float(np.sign(np.dot(robot.rail_directions[:, i], d0)))
        for a, b in itertools.combinations(group, 2):
            pa.append(a)
            pb.append(b)
    return SliderConstraints(lower=np.array(robot.slider_travel_min), upper=np.array(robot.slider_travel_max),
                             movable=mov, pair_a=np.array(pa, dtype=np.intp), pair_b=np.array(pb, dtype=np.intp),
                             line_offset=offset, line_sign=sign,
                             min_gap=None if min_gap is None else float(min_gap))


# ======================================================================================================
# Feasibility
# ======================================================================================================

# (is_zero_wrench, feasibility_threshold and robot_feasibility_threshold live in .aws, where the
# AWS summary uses them too; they are imported above.)


# ======================================================================================================
# Batched evaluation
# ======================================================================================================

def cable_lengths_ok(robot: Robot, poses: np.ndarray, sliders: np.ndarray) -> np.ndarray:
    """Whether every cable length lies in ``[l_min, l_max]`` (and is non-degenerate), shape ``(...)``."""
    g = cable_geometry(robot, poses, sliders, check=False)
    lengths = g.lengths
    return np.all((lengths >= np.maximum(robot.length_min, MIN_LENGTH)) & (lengths <= robot.length_max), axis=-1)


def statics_generators(robot: Robot, poses: np.ndarray, sliders: np.ndarray) -> tuple:
    r"""Platform-frame statics wrench matrices, effective tension bounds and cable lengths of a batch, fused.

    The same quantities as :func:`~rcdpr_ros.core.wrench.wrench_matrix` (``frame='platform'``),
    :func:`~rcdpr_ros.core.wrench.effective_tension_bounds` (zero slider accelerations) and the cable
    lengths of :func:`~rcdpr_ros.core.kinematics.cable_geometry`, equal to round-off, from one pass
    over the batch: the cable vector is taken to the platform frame once, ``q_i = R^T (a_i - p) - b_i``,
    and every output is written into its final array (no intermediate geometry object, no stacking).
    Inputs are not validated (callers have: this is the sweep's inner loop).

    Parameters
    ----------
    poses : ndarray (B, 3)
        ``(x, y, phi)`` (m, m, rad).
    sliders : ndarray (B, k)
        Slider coordinates (m).

    Returns
    -------
    matrices : ndarray (B, 3, n)
        Wrench per unit tension in ``{O}``.
    lower, upper : ndarray (B, n)
        Effective tension bounds (N); ``lower > upper`` where the slider limits leave no tension.
    lengths : ndarray (B, n)
        Cable lengths (m); a zero length gives NaN directions (callers exclude such poses by length).
    """
    mats, ux, uy, lengths = _statics_matrices(robot, poses, sliders)
    lo, hi = _statics_tension_bounds(robot, ux, uy)
    return mats, lo, hi, lengths


def _statics_matrices(robot: Robot, poses: np.ndarray, sliders: np.ndarray) -> tuple:
    """The geometry half of :func:`statics_generators`: wrench matrices ``(B, 3, n)`` in ``{O}``, the
    world-frame cable unit vectors ``u_x, u_y`` ``(B, n)`` and the cable lengths ``(B, n)`` (m)."""
    bsz, n = poses.shape[0], robot.n_cables
    c = np.cos(poses[:, 2])[:, None]
    sn = np.sin(poses[:, 2])[:, None]
    chains = list(robot.slider_chains)
    bx, by = robot.attachments
    # The reference's operations in the reference's order, so every value is bitwise the same: exit
    # point a = o + s d, arm R b, v = (a - p) - R b, u = v / |v| (world), then the force rotated into {O}.
    ax = np.broadcast_to(robot.rail_origins[0], (bsz, n)).copy()
    ay = np.broadcast_to(robot.rail_origins[1], (bsz, n)).copy()
    if chains:
        ax[:, chains] += sliders * robot.rail_directions[0, chains]
        ay[:, chains] += sliders * robot.rail_directions[1, chains]
    arm_x = c * bx - sn * by
    arm_y = sn * bx + c * by
    ax -= poses[:, 0, None]
    ax -= arm_x
    ay -= poses[:, 1, None]
    ay -= arm_y
    lengths = np.hypot(ax, ay)
    ax /= lengths                       # world-frame unit vectors u
    ay /= lengths
    mats = np.empty((bsz, 3, n))
    np.multiply(arm_x, ay, out=mats[:, 2])          # (R b) x u
    arm_y *= ax
    mats[:, 2] -= arm_y
    np.multiply(c, ax, out=mats[:, 0])              # force rows in {O}: R^T u
    mats[:, 0] += sn * ay
    np.multiply(-sn, ax, out=mats[:, 1])
    mats[:, 1] += c * ay
    return mats, ax, ay, lengths


def _statics_tension_bounds(robot: Robot, ax: np.ndarray, ay: np.ndarray) -> tuple:
    """The bounds half of :func:`statics_generators`: effective tension bounds ``(B, n)`` (N) from the
    world-frame cable unit vectors ``(ax, ay)`` ``(B, n)`` (slider equilibrium, zero accelerations)."""
    bsz = ax.shape[0]
    lo = np.repeat(robot.tension_min[None], bsz, axis=0)
    hi = np.repeat(robot.tension_max[None], bsz, axis=0)
    status = robot.slider_status
    act = [j for j, st in enumerate(status) if st == ACTIVE]
    pas = [j for j, st in enumerate(status) if st == PASSIVE]
    if act or pas:
        # rail projection u . d (world), for every slider chain at once
        js = act + pas
        ii = [robot.slider_chains[j] for j in js]
        ci = ax[:, ii] * robot.rail_directions[0, ii] + ay[:, ii] * robot.rail_directions[1, ii]   # u . d
        na = len(act)
        if na:
            ca, ia = ci[:, :na], ii[:na]
            fmin, fmax = robot.slider_force_min[act], robot.slider_force_max[act]
            weight = carriage_weight(robot, act)    # along the rail (N)
            if np.any(weight):      # F_j = c_i T_i - m_j g . d_j within [F_min, F_max]
                fmin, fmax = fmin + weight, fmax + weight
            pos, neg = ca > 0, ca < 0
            a = np.where(pos, fmin / ca, np.where(neg, fmax / ca, -np.inf))
            b = np.where(pos, fmax / ca, np.where(neg, fmin / ca, np.inf))
            zero = np.abs(ca) <= 1e-12
            if zero.any():
                feasible = np.broadcast_to((fmin <= 0) & (fmax >= 0), ca.shape)
                a[zero] = np.where(feasible[zero], -np.inf, np.inf)
                b[zero] = np.where(feasible[zero], np.inf, -np.inf)
            lo[:, ia] = np.maximum(lo[:, ia], a)
            hi[:, ia] = np.minimum(hi[:, ia], b)
        if pas:
            ip = ii[na:]
            along = np.abs(ci[:, na:]) > 1e-9
            lo[:, ip] = np.where(along, np.maximum(lo[:, ip], 0.0), lo[:, ip])
            hi[:, ip] = np.where(along, np.minimum(hi[:, ip], 0.0), hi[:, ip])
    return lo, hi


def configuration_margin(robot: Robot, poses: Any, sliders: Any, formulation: str = 'statics',
                         required: Any = None) -> np.ndarray:
    """Capacity margin at a batch of configurations, ``-inf`` where a cable length is out of its limits.

    Parameters
    ----------
    poses : array_like (..., 3)
        ``(x, y, phi)`` (m, m, rad).
    sliders : array_like (..., k)
        Slider coordinates (m).

    Returns
    -------
    ndarray (...)
        Margin (see :func:`~rcdpr_ros.core.aws.capacity_margin`).
    """
    return configuration_margin_and_lengths(robot, poses, sliders, formulation, required)[0]


def configuration_margin_and_lengths(robot: Robot, poses: Any, sliders: Any, formulation: str = 'statics',
                                     required: Any = None) -> tuple:
    """:func:`configuration_margin` and :func:`cable_lengths_ok` of the same configurations, from one
    cable geometry per configuration (the length check, the wrench matrices and the effective tension
    bounds all read it; the reference computes it once for each).

    Returns
    -------
    margin : ndarray (...)
        As :func:`configuration_margin`.
    lengths_ok : ndarray of bool (...)
        As :func:`cable_lengths_ok`.
    """
    if formulation not in FORMULATIONS:
        raise InputError(f"formulation: {formulation!r} is not one of ('statics', 'paper')")
    poses = as_array(poses, 'pose', (3,))
    sliders = as_array(sliders, 'sliders', (robot.n_sliders,))
    shape = np.broadcast_shapes(poses.shape[:-1], sliders.shape[:-1])
    p = np.broadcast_to(poses, shape + (3,)).reshape(-1, 3)
    s = np.broadcast_to(sliders, shape + (robot.n_sliders,)).reshape(-1, robot.n_sliders)
    out = np.full(p.shape[0], -np.inf)
    req = as_required(required)
    ok = np.zeros(p.shape[0], dtype=bool)
    lmin = np.maximum(robot.length_min, MIN_LENGTH)
    for start in range(0, p.shape[0], _CONFIGS_PER_CALL):
        ps, ss = p[start:start + _CONFIGS_PER_CALL], s[start:start + _CONFIGS_PER_CALL]
        with np.errstate(invalid='ignore', divide='ignore'):
            if formulation == 'statics':
                mats, lo, hi, lengths = statics_generators(robot, ps, ss)
            else:
                g = cable_geometry(robot, ps, ss, check=False)
                lengths = g.lengths
            good = np.all((lengths >= lmin) & (lengths <= robot.length_max), axis=-1)
            ok[start:start + ps.shape[0]] = good
            idx = np.flatnonzero(good)
            if idx.size == 0:
                continue
            if formulation == 'statics':
                mats, lo, hi = mats[idx], lo[idx], hi[idx]
            else:
                mats = paper_wrench_matrix(robot, ps, None, geometry=g)[idx]
                act = list(robot.active_sliders)
                lo = np.concatenate([robot.tension_min, robot.slider_force_min[act]])
                hi = np.concatenate([robot.tension_max, robot.slider_force_max[act]])
        out[start + idx] = capacity_margin(mats, lo, hi, req)
    return out.reshape(shape), ok.reshape(shape)


# ======================================================================================================
# Results
# ======================================================================================================

@dataclass(frozen=True)
class SliderPlan:
    """Planned slider coordinates for one pose.

    Attributes
    ----------
    sliders : ndarray (k,)
        Chosen coordinates (m), every slider (unmoved ones keep their current value).
    margin : float
        Capacity margin at the chosen coordinates.
    margin_before : float
        Capacity margin at ``current_sliders`` (``-inf`` if a cable is out of its length limits there).
    gain : float
        ``margin - margin_before``; ``0`` if both are ``-inf``, ``inf`` if only ``margin_before`` is.
    travel : float
        Total slider motion ``sum |sliders - current|`` (m).
    evaluations : int
        Margin evaluations spent.
    objective : str
        ``'max_margin'`` or ``'min_travel'``.
    target_margin : float or None
        Margin to reach (``min_travel``; by default :func:`feasibility_threshold`).
    reached : bool
        ``margin >= target_margin`` when a target is set (always for ``min_travel``), otherwise
        (``max_margin``) ``margin >= feasibility_threshold``: the configuration is wrench-feasible
        (a user-given required set lies in the AWS; the default zero wrench: wrench closure).
    slider_names : tuple
    movable : tuple
        Names of the sliders the planner was allowed to move.
    """

    sliders: np.ndarray
    margin: float
    margin_before: float
    gain: float
    travel: float
    evaluations: int
    objective: str
    target_margin: float | None
    reached: bool
    slider_names: tuple
    movable: tuple

    def as_dict(self) -> dict:
        """JSON-ready plan (``-inf`` margins become ``None``)."""
        def num(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None
        return {'objective': self.objective, 'sliders': dict(zip(self.slider_names, self.sliders.tolist())),
                'margin': num(self.margin), 'margin_before': num(self.margin_before),
                'gain': num(self.gain), 'travel': self.travel, 'evaluations': self.evaluations,
                'target_margin': self.target_margin, 'reached': self.reached, 'movable': list(self.movable)}


@dataclass(frozen=True)
class SliderPlanBatch:
    """Plans for a batch of poses; arrays have a leading pose dimension ``P``.

    Attributes
    ----------
    sliders : ndarray (P, k)
    margin, margin_before, gain, travel : ndarray (P,)
    evaluations : ndarray of int (P,)
    reached : ndarray of bool (P,)
    objective, target_margin, slider_names, movable : as :class:`SliderPlan`
    """

    sliders: np.ndarray
    margin: np.ndarray
    margin_before: np.ndarray
    gain: np.ndarray
    travel: np.ndarray
    evaluations: np.ndarray
    reached: np.ndarray
    objective: str
    target_margin: float | None
    slider_names: tuple
    movable: tuple

    def __len__(self) -> int:
        return int(self.margin.shape[0])

    def plan(self, p: int) -> SliderPlan:
        """The plan of pose ``p``."""
        return SliderPlan(sliders=self.sliders[p].copy(), margin=float(self.margin[p]),
                          margin_before=float(self.margin_before[p]), gain=float(self.gain[p]),
                          travel=float(self.travel[p]), evaluations=int(self.evaluations[p]),
                          objective=self.objective, target_margin=self.target_margin,
                          reached=bool(self.reached[p]), slider_names=self.slider_names, movable=self.movable)


def _gain(after: np.ndarray, before: np.ndarray) -> np.ndarray:
    with np.errstate(invalid='ignore'):
        g = after - before
    return np.where(np.isneginf(after) & np.isneginf(before), 0.0, g)


# ======================================================================================================
# Candidate sets
# ======================================================================================================

def _ordered_grid(cons: SliderConstraints, signs: np.ndarray, points: int) -> np.ndarray:
    """Grid of the movable coordinates (``points`` per slider) that keeps the pair order; (C, k_m)."""
    mov = np.flatnonzero(cons.movable)
    axes = [np.linspace(cons.lower[j], cons.upper[j], points) for j in mov]
    # Split the movable sliders into independent blocks (connected by pairs) to filter cheaply.
    pos_of = {j: a for a, j in enumerate(mov)}
    parent = list(range(len(mov)))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    pairs = []
    for q in range(cons.n_pairs):
        a, b = int(cons.pair_a[q]), int(cons.pair_b[q])
        if a in pos_of and b in pos_of:
            pairs.append((pos_of[a], pos_of[b], signs[q]))
            parent[find(pos_of[a])] = find(pos_of[b])
    blocks: dict = {}
    for a in range(len(mov)):
        blocks.setdefault(find(a), []).append(a)
    block_values = []
    block_members = []
    for members in blocks.values():
        grids = np.array(list(itertools.product(*[axes[a] for a in members]))).reshape(-1, len(members))
        keep = np.ones(len(grids), dtype=bool)
        for a, b, sg in pairs:
            if a in members and b in members:
                ja, jb = mov[a], mov[b]
                pa = cons.line_offset[ja] + cons.line_sign[ja] * grids[:, members.index(a)]
                pb = cons.line_offset[jb] + cons.line_sign[jb] * grids[:, members.index(b)]
                keep &= sg * (pa - pb) >= cons.min_gap - 1e-12
        block_values.append(grids[keep])
        block_members.append(members)
    out = np.zeros((int(np.prod([len(v) for v in block_values])), len(mov)))
    if out.shape[0] == 0:
        return out
    idx = np.array(list(itertools.product(*[range(len(v)) for v in block_values]))).reshape(-1, len(block_values))
    for b, (vals, members) in enumerate(zip(block_values, block_members)):
        out[:, members] = vals[idx[:, b]]
    return out


def _grid_points_for(cons: SliderConstraints, signs: np.ndarray, budget: int) -> int:
    """Largest per-slider grid resolution whose ordered grid has at most ``budget`` points (>= 2)."""
    k_m = int(cons.movable.sum())
    best = 2
    for points in range(3, 34):
        if points ** k_m > 50 * budget:  # before filtering; avoid enumerating huge products
            break
        if _ordered_grid(cons, signs, points).shape[0] <= budget:
            best = points
        else:
            break
    return best


def _random_candidates(cons: SliderConstraints, signs: np.ndarray, count: int, seed: int) -> np.ndarray:
    """Seeded uniform samples of the movable coordinates that keep the pair order; (<= count, k_m)."""
    mov = np.flatnonzero(cons.movable)
    if count <= 0 or mov.size == 0:
        return np.zeros((0, mov.size))
    rng = np.random.default_rng(seed)
    u = rng.uniform(cons.lower[mov], cons.upper[mov], size=(8 * count, mov.size))
    full = np.tile(0.5 * (cons.lower + cons.upper), (u.shape[0], 1))
    full[:, mov] = u
    # Only pairs between movable sliders can be checked here; the others are checked per pose.
    both = np.isin(cons.pair_a, mov) & np.isin(cons.pair_b, mov) if cons.n_pairs else np.zeros(0, bool)
    keep = np.ones(u.shape[0], dtype=bool)
    if cons.n_pairs:
        pos = cons.line_positions(full)
        sep = signs * (pos[:, cons.pair_a] - pos[:, cons.pair_b])
        keep = np.all((sep >= cons.min_gap - 1e-12) | ~both, axis=1)
    return u[keep][:count]


def _stencil(k_m: int, full: bool = True) -> np.ndarray:
    """Unit moves of the pattern search, shape (S, k_m): the full ``3^k - 1`` stencil or the compass."""
    if full and k_m <= _STENCIL_FULL_MAX_DIM:
        moves = np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=k_m)))
        return moves[np.any(moves != 0, axis=1)]
    eye = np.eye(k_m)
    return np.vstack([eye, -eye])


# ======================================================================================================
# Planner
# ======================================================================================================

def _check_common(robot: Robot, poses: Any, current: Any, objective: str, budget: int) -> tuple:
    poses = as_array(poses, 'pose', (3,))
    if objective not in OBJECTIVES:
        raise InputError(f'objective: {objective!r} is not one of {OBJECTIVES}')
    if not isinstance(budget, (int, np.integer)) or budget < 10:
        raise InputError(f'budget: must be an integer >= 10 margin evaluations, got {budget!r}')
    if robot.n_sliders == 0:
        raise InputError(f'robot {robot.name}: has no sliders to plan')
    cur = robot.home_sliders() if current is None else as_array(current, 'current_sliders', (robot.n_sliders,))
    return poses, cur


def plan_sliders_batch(robot: Robot, poses: Any, current_sliders: Any = None, formulation: str = 'statics',
                       required: Any = None, objective: str = 'max_margin', target_margin: float | None = None,
                       *, budget: int = DEFAULT_BUDGET, movable: Sequence[str] | None = None,
                       min_gap: float | None = 0.0, tolerance: float = DEFAULT_TOLERANCE,
                       seed: int = 0, method: str = 'fast', warm_start: Any = None) -> SliderPlanBatch:
    """Plan slider coordinates for a batch of poses (see :func:`plan_sliders` for the parameters).

    Parameters
    ----------
    poses : array_like (P, 3)
        Platform poses ``(x, y, phi)`` (m, m, rad).
    current_sliders : array_like (k,) or (P, k), optional
        Current slider coordinates (m); home when omitted.
    warm_start : array_like (k,) or (P, k), optional
        ``method='fast'``, ``statics`` and ``max_margin`` only: an extra start per pose (m), e.g. the
        neighbour's plan in a sweep or the previous plan of a control loop; it adds one local search and
        never lowers the margin.

    Notes
    -----
    ``max_margin`` is vectorised over the poses (every pose's search is independent of the others, so
    the result for a pose does not depend on the batch it is planned in). ``min_travel`` plans one pose
    after the other.
    """
    poses, cur = _check_common(robot, poses, current_sliders, objective, budget)
    if method not in METHODS:
        raise InputError(f'method: {method!r} is not one of {METHODS}')
    if warm_start is not None and (method != 'fast' or formulation != 'statics' or objective != 'max_margin'):
        raise InputError("warm_start: only method='fast' with the statics formulation and the max_margin "
                         'objective takes a warm start')
    if poses.ndim != 2:
        raise InputError(f'poses: expected shape (P, 3), got {poses.shape}')
    n_poses = poses.shape[0]
    cur = np.broadcast_to(cur, (n_poses, robot.n_sliders)).astype(float)
    req = as_required(required)
    cons = slider_constraints(robot, movable, min_gap)
    if not tolerance > 0:
        raise InputError(f'tolerance: must be > 0, got {tolerance!r}')
    threshold = robot_feasibility_threshold(robot, req)
    if objective == 'min_travel':
        target = threshold if target_margin is None else float(target_margin)
        plans = [_plan_min_travel(robot, poses[p], cur[p], formulation, req, target, budget, cons,
                                  tolerance, seed, method) for p in range(n_poses)]
        return SliderPlanBatch(sliders=np.array([pl[0] for pl in plans]).reshape(n_poses, robot.n_sliders),
                               margin=np.array([pl[1] for pl in plans]),
                               margin_before=np.array([pl[2] for pl in plans]),
                               gain=_gain(np.array([pl[1] for pl in plans]), np.array([pl[2] for pl in plans])),
                               travel=np.array([pl[3] for pl in plans]),
                               evaluations=np.array([pl[4] for pl in plans], dtype=int),
                               reached=np.array([pl[1] >= target for pl in plans], dtype=bool),
                               objective=objective, target_margin=target, slider_names=robot.slider_names,
                               movable=tuple(n for n, m in zip(robot.slider_names, cons.movable) if m))
    warm = _warm_starts(robot, warm_start, n_poses)
    if method == 'fast' and formulation == 'statics':
        from .slider_search import fast_max_margin
        best_s, best_m, before, evals = fast_max_margin(robot, poses, cur, req, budget, cons, tolerance, seed,
                                                        warm=warm)
    else:
        best_s, best_m, before, evals = _plan_max_margin(robot, poses, cur, formulation, req, budget, cons,
                                                         tolerance, seed)
    target = None if target_margin is None else float(target_margin)
    reached = best_m >= (threshold if target is None else target)
    return SliderPlanBatch(sliders=best_s, margin=best_m, margin_before=before, gain=_gain(best_m, before),
                           travel=np.abs(best_s - cur).sum(axis=1), evaluations=evals, reached=reached,
                           objective=objective, target_margin=target, slider_names=robot.slider_names,
                           movable=tuple(n for n, m in zip(robot.slider_names, cons.movable) if m))


def _warm_starts(robot: Robot, warm_start: Any, n_poses: int) -> np.ndarray | None:
    """``warm_start`` as a checked ``(P, k)`` array (``None`` when not given)."""
    if warm_start is None:
        return None
    w = as_array(warm_start, 'warm_start', (robot.n_sliders,))
    if w.ndim not in (1, 2) or (w.ndim == 2 and w.shape[0] != n_poses):
        raise InputError(f'warm_start: expected shape ({robot.n_sliders},) or ({n_poses}, {robot.n_sliders}), '
                         f'got {w.shape}')
    return np.array(np.broadcast_to(w, (n_poses, robot.n_sliders)), dtype=float)


def plan_sliders(robot: Robot, pose: Any, current_sliders: Any = None, formulation: str = 'statics',
                 required: Any = None, objective: str = 'max_margin', target_margin: float | None = None,
                 *, budget: int = DEFAULT_BUDGET, movable: Sequence[str] | None = None,
                 min_gap: float | None = 0.0, tolerance: float = DEFAULT_TOLERANCE, seed: int = 0,
                 method: str = 'fast', warm_start: Any = None) -> SliderPlan:
    """Choose slider coordinates for one pose.

    Parameters
    ----------
    robot : Robot
    pose : array_like (3,)
        Platform pose ``(x, y, phi)`` (m, m, rad).
    current_sliders : array_like (k,), optional
        Current slider coordinates (m); home when omitted. Travel is measured from here and the
        order of sliders sharing a rail is kept as it is here.
    formulation : {'statics', 'paper'}
    required : None, (3,), (2, 3) or RequiredWrenchSet
        Required wrench set of the capacity margin (platform frame; default the zero wrench).
    objective : {'max_margin', 'min_travel'}
        Maximise the margin, or reach ``target_margin`` with the least total slider travel.
    target_margin : float, optional
        Margin to reach for ``min_travel``, and the margin ``reached`` is judged by. Default
        :func:`feasibility_threshold`: wrench-feasible (a user-given required set within the AWS,
        margin ``>= -tol``; the default zero wrench: wrench closure, margin ``>= +tol``).
    budget : int
        Margin evaluations allowed (default :data:`DEFAULT_BUDGET`; :data:`FAST_BUDGET` is cheaper).
    movable : sequence of str, optional
        Sliders that may move (default: every non-passive slider).
    min_gap : float or None
        Least gap between sliders on one rail (m); ``None`` lets them cross.
    tolerance : float
        Final step of the local search (m).
    seed : int
        Seed of the random part of the multi-start (the result is deterministic for a given seed).
    method : {'fast', 'reference'}
        ``'fast'`` (the default; ``statics``, otherwise the reference runs) follows the reference's search
        on a fused margin kernel, with several step halvings per call for ``max_margin``
        (:func:`~rcdpr_ros.core.slider_search.fast_max_margin`): the same plan (the same sliders and
        margin, to round-off; ``evaluations`` as the reference counts them) in about half the time.
        ``'reference'`` runs the original implementation.
    warm_start : array_like (k,), optional
        ``method='fast'``, ``statics``, ``max_margin``: an extra start (m), e.g. the previous plan; it
        never lowers the margin.

    Returns
    -------
    SliderPlan
        If no admissible configuration exists (every candidate has a cable out of its length limits)
        the plan keeps ``current_sliders`` with ``margin = -inf`` and ``reached = False``.
    """
    pose = as_array(pose, 'pose', (3,))
    if pose.ndim != 1:
        raise InputError(f'pose: plan_sliders takes one pose, got shape {pose.shape}; use plan_sliders_batch')
    return plan_sliders_batch(robot, pose[None], current_sliders, formulation, required, objective, target_margin,
                              budget=budget, movable=movable, min_gap=min_gap, tolerance=tolerance,
                              seed=seed, method=method, warm_start=warm_start).plan(0)


_CANDIDATE_CACHE: dict = {}


def _coarse_candidates(cons: SliderConstraints, signs: np.ndarray, budget: int, seed: int) -> tuple:
    """Grid + random candidates of the movable coordinates for one order pattern, (C, k_m) (cached)."""
    key = (cons.lower.tobytes(), cons.upper.tobytes(), cons.movable.tobytes(), cons.pair_a.tobytes(),
           cons.pair_b.tobytes(), cons.line_offset.tobytes(), cons.line_sign.tobytes(), cons.min_gap,
           np.asarray(signs, dtype=float).tobytes(), int(budget), int(seed))
    hit = _CANDIDATE_CACHE.get(key)
    if hit is None:
        if len(_CANDIDATE_CACHE) > 256:
            _CANDIDATE_CACHE.clear()
        hit = _CANDIDATE_CACHE[key] = _build_coarse_candidates(cons, signs, budget, seed)
    return hit[0].copy(), hit[1]


def _build_coarse_candidates(cons: SliderConstraints, signs: np.ndarray, budget: int, seed: int) -> tuple:
    coarse_budget = max(8, int(0.35 * budget))
    points = _grid_points_for(cons, signs, coarse_budget)
    grid = _ordered_grid(cons, signs, points)
    rand = _random_candidates(cons, signs, max(0, min(int(0.05 * budget), coarse_budget - grid.shape[0])), seed)
    return np.vstack([grid, rand]), points


def _plan_max_margin(robot: Robot, poses: np.ndarray, cur: np.ndarray, formulation: str, req: Any,
                     budget: int, cons: SliderConstraints, tolerance: float, seed: int) -> tuple:
    """Vectorised multi-start + pattern search; returns (sliders (P,k), margin (P,), before (P,), evals (P,))."""
    n_poses, k = cur.shape
    mov = np.flatnonzero(cons.movable)
    k_m = mov.size
    home = robot.home_sliders()
    before = configuration_margin(robot, poses, cur, formulation, req)
    evals = np.ones(n_poses, dtype=int)
    best_s = cur.copy()
    best_m = np.where(cons.admissible(cur, cons.order_signs(cur, home)), before, -np.inf)
    if k_m == 0:
        return best_s, before.copy(), before, evals
    signs_all = cons.order_signs(cur, home)
    patterns, pattern_of = np.unique(signs_all.reshape(n_poses, -1), axis=0, return_inverse=True)
    pattern_of = np.asarray(pattern_of).reshape(-1)
    for q, signs in enumerate(patterns):
        sel = np.flatnonzero(pattern_of == q)
        cand_m, points = _coarse_candidates(cons, signs, budget, seed)
        span = cons.upper[mov] - cons.lower[mov]
        step0 = 0.5 * span / max(points - 1, 1)
        # Candidates per pose: current, home, grid, random (movable coordinates replaced).
        n_c = cand_m.shape[0] + 2
        block = max(1, _CONFIGS_PER_CALL // n_c)
        for start in range(0, sel.size, block):
            ps = sel[start:start + block]
            base = cur[ps]
            cands = np.repeat(base[:, None, :], n_c, axis=1)
            cands[:, 1, mov] = home[mov]
            cands[:, 2:, :][..., mov] = cand_m[None]
            _refine_block(robot, poses[ps], base, cands, signs, formulation, req, budget, cons, tolerance,
                          step0, ps, best_s, best_m, evals)
    margin = np.where(np.isneginf(best_m), before, best_m)
    keep_current = np.isneginf(best_m)
    best_s[keep_current] = cur[keep_current]
    return best_s, margin, before, evals


def _n_starts(budget: int) -> int:
    """Local searches the multi-start keeps for its first iterations at this budget."""
    return 1 if budget < 800 else (_STARTS_SMALL if budget < 2500 else _STARTS_LARGE)


def _refine_block(robot: Robot, poses: np.ndarray, base: np.ndarray, cands: np.ndarray, signs: np.ndarray,
                  formulation: str, req: Any, budget: int, cons: SliderConstraints, tolerance: float,
                  step0: np.ndarray, ps: np.ndarray, best_s: np.ndarray, best_m: np.ndarray,
                  evals: np.ndarray) -> None:
    """Coarse evaluation and pattern search for the poses ``ps`` (results written into the outputs)."""
    n_p, n_c, k = cands.shape
    mov = np.flatnonzero(cons.movable)
    adm = cons.admissible(cands, signs)
    margins = np.full((n_p, n_c), -np.inf)
    pi, ci = np.nonzero(adm)
    margins[pi, ci] = configuration_margin(robot, poses[pi], cands[pi, ci], formulation, req)
    evals[ps] += adm.sum(axis=1)
    # Best starts: highest margin, ties broken by the least travel from the current coordinates.
    travel = np.abs(cands - base[:, None, :]).sum(axis=2)
    n_starts = min(_n_starts(budget), n_c)
    order = np.lexsort((travel, -np.where(np.isfinite(margins), margins, -1e300)), axis=1)[:, :n_starts]
    rows = np.arange(n_p)[:, None]
    centre = cands[rows, order]  # (n_p, K, k)
    cmarg = margins[rows, order]  # (n_p, K)
    step = np.broadcast_to(step0, (n_p, n_starts, mov.size)).copy()
    # Few numpy calls with many candidates each: the call overhead dominates the cost.
    moves = _stencil(mov.size)
    n_s = moves.shape[0]
    alive = np.isfinite(cmarg)
    iteration = 0
    while True:
        if iteration == _MULTI_START_ITERATIONS and n_starts > 1:
            top = np.argmax(np.where(np.isfinite(cmarg), cmarg, -1e300), axis=1)
            centre = centre[np.arange(n_p), top][:, None]
            cmarg = cmarg[np.arange(n_p), top][:, None]
            step = step[np.arange(n_p), top][:, None]
            alive = alive[np.arange(n_p), top][:, None]
            n_starts = 1
        alive &= np.any(step >= tolerance, axis=2)
        alive &= (evals[ps] + n_starts * n_s <= budget)[:, None]
        ap, ak = np.nonzero(alive)
        if ap.size == 0:
            break
        nb = np.repeat(centre[ap, ak][:, None, :], n_s, axis=1)  # (A, S, k)
        nb[..., mov] = np.clip(nb[..., mov] + moves[None] * step[ap, ak][:, None, :], cons.lower[mov],
                               cons.upper[mov])
        ok = cons.admissible(nb, signs)
        nm = np.full(ok.shape, -np.inf)
        ai, si = np.nonzero(ok)
        nm[ai, si] = configuration_margin(robot, poses[ap[ai]], nb[ai, si], formulation, req)
        np.add.at(evals, ps[ap], ok.sum(axis=1))
        j = np.argmax(nm, axis=1)
        cand_best = nm[np.arange(ap.size), j]
        improve = cand_best > cmarg[ap, ak] + 1e-12 * np.maximum(1.0, np.abs(cmarg[ap, ak]))
        upd = np.flatnonzero(improve)
        centre[ap[upd], ak[upd]] = nb[upd, j[upd]]
        cmarg[ap[upd], ak[upd]] = cand_best[upd]
        shrink = np.flatnonzero(~improve)
        step[ap[shrink], ak[shrink]] *= _SHRINK
        iteration += 1
    top = np.argmax(np.where(np.isfinite(cmarg), cmarg, -1e300), axis=1)
    final_m = cmarg[np.arange(n_p), top]
    final_s = centre[np.arange(n_p), top]
    better = final_m > best_m[ps]
    best_m[ps[better]] = final_m[better]
    best_s[ps[better]] = final_s[better]


class _PoseMargins:
    """Capacity margins of candidate slider rows at one pose (``-inf`` where the order or the rails
    forbid them), counting the evaluations in ``count``."""

    def __init__(self, robot: Robot, pose: np.ndarray, formulation: str, req: Any, cons: SliderConstraints,
                 signs: np.ndarray, count: int, kernel: Any = None) -> None:
        self.robot, self.pose, self.formulation, self.req = robot, pose, formulation, req
        self.cons, self.signs, self.count, self.kernel = cons, signs, count, kernel

    def __call__(self, cands: np.ndarray) -> np.ndarray:
        ok = self.cons.admissible(cands, self.signs)
        out = np.full(cands.shape[0], -np.inf)
        if ok.any():
            out[ok] = (configuration_margin(self.robot, self.pose, cands[ok], self.formulation, self.req)
                       if self.kernel is None else self.kernel(self.pose, cands[ok]))
        self.count += int(ok.sum())
        return out


def _plan_min_travel(robot: Robot, pose: np.ndarray, cur: np.ndarray, formulation: str, req: Any,
                     target: float, budget: int, cons: SliderConstraints, tolerance: float, seed: int,
                     method: str = 'reference') -> tuple:
    """Least-travel plan reaching ``target`` for one pose: (sliders, margin, before, travel, evals).

    ``method='fast'`` (``statics``) evaluates the margins on the fused kernel and maximises with
    :func:`~rcdpr_ros.core.slider_search.fast_max_margin`: the same steps, margins equal to round-off.
    """
    home = robot.home_sliders()
    signs = cons.order_signs(cur, home)
    mov = np.flatnonzero(cons.movable)
    kernel = None
    if method == 'fast' and formulation == 'statics':
        from .slider_search import StaticsMarginKernel
        kernel = StaticsMarginKernel(robot, req)
        before = float(kernel(pose, cur[None])[0])
    else:
        before = float(configuration_margin(robot, pose, cur, formulation, req))
    cur_ok = bool(cons.admissible(cur, signs))
    if (cur_ok and before >= target) or mov.size == 0:
        return cur.copy(), before, before, 0.0, 1
    evaluate = _PoseMargins(robot, pose, formulation, req, cons, signs, 1, kernel)
    # 1. One batch: single-slider moves along each rail, and the multi-start grid.
    cands = _min_travel_candidates(cons, signs, cur, mov, budget, seed)
    margins = evaluate(cands)
    feasible = margins >= target
    if not feasible.any():
        # 2. Nothing reaches the target on the coarse set: maximise the margin instead.
        rest = max(10, budget - evaluate.count)
        if kernel is None:
            s, m, _, e = _plan_max_margin(robot, pose[None], cur[None], formulation, req, rest, cons, tolerance, seed)
        else:
            from .slider_search import fast_max_margin
            s, m, _, e = fast_max_margin(robot, pose[None], cur[None], req, rest, cons, tolerance, seed)
        evaluate.count += int(e[0])
        if not m[0] >= target:
            return s[0], float(m[0]), before, float(np.abs(s[0] - cur).sum()), evaluate.count
        best = s[0]
        best_margin = float(m[0])
    else:
        travel = np.abs(cands - cur).sum(axis=1)
        i = int(np.argmin(np.where(feasible, travel, np.inf)))
        best, best_margin = cands[i].copy(), float(margins[i])
    # 3. Pull the solution back towards the current coordinates while the target holds.
    best, best_margin = _pull_back(evaluate, cur, best, best_margin, mov, target, budget, tolerance)
    return best, best_margin, before, float(np.abs(best - cur).sum()), evaluate.count


def _min_travel_candidates(cons: SliderConstraints, signs: np.ndarray, cur: np.ndarray, mov: np.ndarray,
                           budget: int, seed: int) -> np.ndarray:
    """Step 1 of :func:`_plan_min_travel`: single-slider moves from ``cur`` along each movable rail
    (24 points each), then the multi-start grid of the movable coordinates, as one ``(C, k)`` batch."""
    axis_points = 24
    singles = []
    for j in mov:
        vals = np.linspace(cons.lower[j], cons.upper[j], axis_points)
        c = np.repeat(cur[None], axis_points, axis=0)
        c[:, j] = vals
        singles.append(c)
    grid_m, _ = _coarse_candidates(cons, signs, max(10, budget // 2), seed)
    grid = np.repeat(cur[None], grid_m.shape[0], axis=0)
    grid[:, mov] = grid_m
    return np.vstack(singles + [grid])


def _pull_back(evaluate: _PoseMargins, cur: np.ndarray, best: np.ndarray, best_margin: float, mov: np.ndarray,
               target: float, budget: int, tolerance: float) -> tuple:
    """Step 3 of :func:`_plan_min_travel`: move ``best`` back towards ``cur`` (the whole segment, then
    one slider at a time) while the margin stays at or above ``target``; up to six rounds, stopping
    when a round gains nothing or the budget is spent. Returns ``(best, best_margin)``."""
    fractions = np.linspace(0.0, 1.0, 17)[:-1]
    for _ in range(6):
        if evaluate.count >= budget:
            break
        improved = False
        # Along the segment current -> best (all coordinates together).
        seg = cur + fractions[:, None] * (best - cur)
        sm = evaluate(seg)
        ok = np.flatnonzero(sm >= target)
        if ok.size:
            f0 = fractions[ok[0]]
            lo_f = fractions[ok[0] - 1] if ok[0] > 0 else f0
            fine = np.linspace(lo_f, f0, 9)
            fs = cur + fine[:, None] * (best - cur)
            fm = evaluate(fs)
            okf = np.flatnonzero(fm >= target)
            if okf.size:
                cand = fs[okf[0]]
                if np.abs(cand - cur).sum() < np.abs(best - cur).sum() - 1e-12:
                    best, best_margin, improved = cand, float(fm[okf[0]]), True
        # One slider at a time.
        moved = [j for j in mov if abs(best[j] - cur[j]) > tolerance]
        if moved:
            trial = np.repeat(best[None], len(moved) * fractions.size, axis=0)
            for a, j in enumerate(moved):
                rows = slice(a * fractions.size, (a + 1) * fractions.size)
                trial[rows, j] = cur[j] + fractions * (best[j] - cur[j])
            tm = evaluate(trial)
            tt = np.abs(trial - cur).sum(axis=1)
            ok = tm >= target
            if ok.any():
                i = int(np.argmin(np.where(ok, tt, np.inf)))
                if tt[i] < np.abs(best - cur).sum() - 1e-12:
                    best, best_margin, improved = trial[i].copy(), float(tm[i]), True
        if not improved:
            break
    return best, best_margin
