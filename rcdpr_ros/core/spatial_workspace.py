r"""Workspace sweeps and slider planning for spatial r-CDPRs (batched 6D capacity margins).

* :func:`spatial_limit_problems`: why a configuration is outside the robot's limits (slider travel,
  frame box, cable lengths), as the planar :func:`~rcdpr_ros.core.kinematics.limit_problems`.
* :func:`plan_spatial_sliders`: slider coordinates that maximise the capacity margin at one pose: a
  batched cross-entropy search inside the rails' travel (every candidate of a round is one batched margin
  call), cable length limits respected, sliders that share a rail kept in their home order.
* :func:`sweep_spatial_workspace`: margins over a cell-centred ``(x, y, z)`` grid inside the frame box at
  given orientations, with fixed (home) or per-pose planned sliders; the feasible volume is the number of
  feasible cells times the cell volume.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .errors import GeometryError, InputError
from .kinematics import as_array
from .se3 import as_pose, sliders_or_home, spatial_geometry
from .spatial import SpatialRobot
from .spatial_statics import (required_vertices, spatial_capacity_margin, spatial_feasibility_threshold)

#: Margin evaluations per pose of the slider planner (default).
PLAN_BUDGET = 256


def spatial_limit_problems(robot: SpatialRobot, pose: Any, sliders: Any = None, tol: float = 1e-9) -> list:
    """Reasons (strings) why one configuration is outside the robot's limits; empty when within them."""
    s = sliders_or_home(robot, sliders)
    p, _ = as_pose(pose)
    problems = []
    for j, name in enumerate(robot.slider_names):
        if not robot.slider_travel_min[j] - tol <= s[j] <= robot.slider_travel_max[j] + tol:
            problems.append(f'slider {name} at {s[j]:.6g} m outside its travel '
                            f'[{robot.slider_travel_min[j]:.6g}, {robot.slider_travel_max[j]:.6g}] m')
    lo, hi = robot.frame_bounds
    if np.any(p < lo - tol) or np.any(p > hi + tol):
        problems.append(f'platform origin {np.round(p, 6).tolist()} outside the frame box '
                        f'{lo.tolist()} .. {hi.tolist()}')
    try:
        lengths = spatial_geometry(robot, pose, s).lengths
    except GeometryError as exc:
        return problems + [str(exc)]
    for i, name in enumerate(robot.cable_names):
        if not robot.length_min[i] - tol <= lengths[i] <= robot.length_max[i] + tol:
            problems.append(f'cable {name} length {lengths[i]:.6g} m outside [{robot.length_min[i]:.6g}, '
                            f'{robot.length_max[i]:.6g}] m')
    return problems


def _shared_rail_pairs(robot: SpatialRobot) -> list:
    """Pairs ``(a, b)`` of sliders on one rail line with overlapping travel, ordered by home (s_a <= s_b)."""
    pairs = []
    k = robot.n_sliders
    for a in range(k):
        for b in range(a + 1, k):
            ia, ib = robot.slider_chains[a], robot.slider_chains[b]
            da, db = robot.rail_directions[:, ia], robot.rail_directions[:, ib]
            off = robot.rail_origins[:, ib] - robot.rail_origins[:, ia]
            if abs(abs(da @ db) - 1) > 1e-9 or np.linalg.norm(off - (off @ da) * da) > 1e-9:
                continue
            shift = off @ da  # coordinates of b expressed on a's rail: s_b * (da.db) + shift
            lo_b = min(robot.slider_travel_min[b] * (da @ db), robot.slider_travel_max[b] * (da @ db)) + shift
            hi_b = max(robot.slider_travel_min[b] * (da @ db), robot.slider_travel_max[b] * (da @ db)) + shift
            if hi_b < robot.slider_travel_min[a] or lo_b > robot.slider_travel_max[a]:
                continue
            pairs.append((a, b, float(da @ db), float(shift)))
    return pairs


@dataclass(frozen=True)
class SpatialPlan:
    """Planner answer at one pose: ``sliders`` (k,) (m), ``margin``, ``start_margin`` (at ``current``),
    ``evaluations``, ``feasible`` (margin at or above the feasibility threshold)."""

    sliders: np.ndarray
    margin: float
    start_margin: float
    evaluations: int
    feasible: bool

    def as_dict(self) -> dict:
        """The plan as plain numbers for JSON (non-finite margins as ``None``)."""
        fin = (lambda v: float(v) if np.isfinite(v) else None)  # noqa: E731
        return {'sliders': self.sliders.tolist(), 'capacity_margin': fin(self.margin),
                'start_margin': fin(self.start_margin), 'evaluations': self.evaluations, 'feasible': self.feasible}


def _admissible(robot: SpatialRobot, pose: np.ndarray, cand: np.ndarray, pairs: list, home: np.ndarray) -> np.ndarray:
    ok = np.ones(cand.shape[0], dtype=bool)
    for a, b, dot, shift in pairs:
        order = np.sign((home[b] * dot + shift) - home[a])
        ok &= order * ((cand[:, b] * dot + shift) - cand[:, a]) >= -1e-12
    try:
        lengths = spatial_geometry(robot, pose, cand).lengths
        ok &= np.all((lengths >= robot.length_min) & (lengths <= robot.length_max), axis=-1)
    except GeometryError:
        ok &= False
    return ok


def plan_spatial_sliders(robot: SpatialRobot, pose: Any, current: Any = None, required: Any = None,
                         budget: int = PLAN_BUDGET, movable: Any = None, seed: int = 0) -> SpatialPlan:
    """Slider coordinates maximising the capacity margin at one pose (batched cross-entropy search).

    Parameters
    ----------
    pose : array_like, (6,) or (7,)
    current : array_like, (k,), optional
        Current sliders (m), home by default; the answer is never worse than ``current``.
    required : see :func:`~rcdpr_ros.core.spatial_statics.required_vertices`
    budget : int
        Margin evaluations (>= 8), spent in rounds of up to 64 candidates.
    movable : sequence of str, optional
        Slider names the planner may move (default: every non-passive slider).
    """
    pose = np.asarray(pose, dtype=float)
    as_pose(pose)
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 8:
        raise InputError(f'budget: expected an integer >= 8, got {budget!r}')
    cur = np.array(sliders_or_home(robot, current), dtype=float)
    required_vertices(required)
    if movable is None:
        move = [j for j, s in enumerate(robot.slider_status) if s != 'passive']
    else:
        unknown = sorted(set(movable) - set(robot.slider_names))
        if unknown:
            raise InputError(f'movable: unknown slider(s) {unknown}; sliders are {list(robot.slider_names)}')
        move = [robot.slider_names.index(n) for n in movable]
    lo, hi = robot.slider_travel_min[move], robot.slider_travel_max[move]
    pairs = _shared_rail_pairs(robot)
    home = robot.home_sliders()
    rng = np.random.default_rng(seed)

    def margins(cand: np.ndarray) -> np.ndarray:
        ok = _admissible(robot, pose, cand, pairs, home)
        out = np.full(cand.shape[0], -np.inf)
        if np.any(ok):
            out[ok] = spatial_capacity_margin(robot, pose, cand[ok], required)
        return out

    start = float(margins(cur[None])[0])
    best_s, best_m, used = cur.copy(), start, 1
    mean, std = cur[move].copy(), 0.5 * (hi - lo)
    while used < budget and move:
        count = int(min(64, budget - used))
        cand = np.repeat(best_s[None], count, axis=0)
        cand[:, move] = np.clip(mean + std * rng.standard_normal((count, len(move))), lo, hi)
        m = margins(cand)
        used += count
        k = int(np.argmax(m))
        if m[k] > best_m:
            best_s, best_m = cand[k].copy(), float(m[k])
        elite = cand[np.argsort(m)[-max(2, count // 8):]][:, move]
        mean = 0.5 * (elite.mean(0) + best_s[move])
        std = np.maximum(0.7 * elite.std(0) + 0.3 * 0.5 * std, 1e-4 * (hi - lo + 1e-12))
    feasible = bool(best_m >= spatial_feasibility_threshold(robot, required))
    return SpatialPlan(sliders=best_s, margin=best_m, start_margin=start, evaluations=used, feasible=feasible)


def spatial_grid(robot: SpatialRobot, counts: Any, orientations: Any = None) -> np.ndarray:
    """Cell-centred grid of poses (N, 6) in the frame box: ``counts = (nx, ny, nz)`` cells, each position at
    every orientation (rotation vectors (q, 3); default the identity)."""
    counts = [int(c) for c in counts]
    if len(counts) != 3 or min(counts) < 1:
        raise InputError(f'grid: expected 3 counts >= 1, got {counts}')
    rv = np.zeros((1, 3)) if orientations is None else as_array(np.atleast_2d(orientations), 'orientations', (3,))
    lo, hi = robot.frame_bounds
    axes = [lo[k] + (np.arange(counts[k]) + 0.5) * (hi[k] - lo[k]) / counts[k] for k in range(3)]
    pos = np.stack(np.meshgrid(*axes, indexing='ij'), -1).reshape(-1, 3)
    return np.concatenate([np.repeat(pos, len(rv), 0), np.tile(rv, (len(pos), 1))], 1)


def sweep_spatial_workspace(robot: SpatialRobot, counts: Any, orientations: Any = None, required: Any = None,
                            slider_mode: str = 'fixed', budget: int = 64, seed: int = 0,
                            progress: Callable | None = None) -> dict:
    """Capacity margins over :func:`spatial_grid`; ``slider_mode`` ``'fixed'`` (home) or ``'optimal'`` (planned
    per pose). Returns a JSON-ready summary with ``margins`` (N,), ``feasible`` (N,), ``feasible_poses``,
    ``feasible_volume_m3`` (per orientation, summed over orientations and as the union), ``poses``."""
    if slider_mode not in ('fixed', 'optimal'):
        raise InputError(f"slider_mode: {slider_mode!r} is not 'fixed' or 'optimal'")
    grid = spatial_grid(robot, counts, orientations)
    nq = 1 if orientations is None else len(np.atleast_2d(orientations))
    home = robot.home_sliders()
    thr = spatial_feasibility_threshold(robot, required)
    if slider_mode == 'fixed':
        margins = np.full(len(grid), -np.inf)
        ok = np.array([not spatial_limit_problems(robot, p, home) for p in grid])
        if np.any(ok):
            margins[ok] = spatial_capacity_margin(robot, grid[ok], home, required)
        sliders = np.broadcast_to(home, (len(grid), robot.n_sliders))
    else:
        margins = np.empty(len(grid))
        sliders = np.empty((len(grid), robot.n_sliders))
        for k, p in enumerate(grid):
            if np.any(p[:3] < robot.frame_bounds[0]) or np.any(p[:3] > robot.frame_bounds[1]):
                margins[k], sliders[k] = -np.inf, home
            else:
                plan = plan_spatial_sliders(robot, p, home, required, budget=budget, seed=seed + k)
                margins[k], sliders[k] = plan.margin, plan.sliders
            if progress is not None:
                progress(k + 1, len(grid))
    feasible = margins >= thr
    size = robot.frame_bounds[1] - robot.frame_bounds[0]
    cell = float(np.prod(size / np.asarray(counts, dtype=float)))
    per_q = feasible.reshape(-1, nq)
    return {'robot': robot.name, 'slider_mode': slider_mode, 'grid': [int(c) for c in counts], 'orientations': nq,
            'poses': int(len(grid)), 'feasible_poses': int(feasible.sum()),
            'feasible_volume_m3': [float(v) for v in per_q.sum(0) * cell],
            'union_volume_m3': float(np.any(per_q, 1).sum() * cell),
            'all_orientations_volume_m3': float(np.all(per_q, 1).sum() * cell),
            'frame_volume_m3': float(np.prod(size)), 'feasibility_threshold': thr,
            'margins': margins, 'feasible': feasible, 'sliders': np.asarray(sliders), 'grid_poses': grid}
