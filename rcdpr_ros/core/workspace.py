r"""Wrench-feasible workspace (WFW): batched capacity-margin sweeps over an ``(x, y, phi)`` grid.

A pose belongs to the WFW when its capacity margin (:func:`~rcdpr_ros.core.aws.robot_capacity_margin`,
platform frame) reaches :func:`~rcdpr_ros.core.aws.feasibility_threshold`:

* with a user-given required wrench set (``required`` a box or a non-zero wrench): the set lies inside
  the available wrench set, margin ``>= -tol``;
* with the default required set, the zero wrench: wrench closure, margin ``>= +tol`` (strictly
  positive). With ``T_min = 0`` the zero wrench is always available (every cable slack), so its margin
  is never negative and ``>= -tol`` would mark every pose feasible; closure puts the zero wrench
  strictly inside the AWS.

``tol`` is :data:`FEASIBILITY_RTOL` times the largest cable tension (N). The sweep evaluates a
cell-centred grid over the frame rectangle (``x_i = -W/2 + (i + 1/2) W / n_x``, same for ``y``; a
cell-centred grid is mirror-symmetric) and a list of orientations, in large vectorised batches.

Excluded poses are not evaluated and are counted separately:

* ``outside_frame``: a platform corner leaves the frame rectangle;
* ``cable_length``: a cable length is outside ``[l_min, l_max]`` (for optimal sliders: at every
  slider configuration the planner tried).

Slider modes: ``fixed`` keeps every slider at the given coordinates (home by default); ``optimal``
plans the sliders of every pose with :func:`~rcdpr_ros.core.reconfiguration.plan_sliders_batch`
(maximum margin, starting from the fixed coordinates). :func:`compare_workspaces` reports what
the optimal placement gains.

Large sweeps can be spread over processes (``workers``); poses are cut into the same chunks whatever
the number of workers, so the result does not depend on it.
"""
from __future__ import annotations

import csv
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .aws import RequiredWrenchSet, as_required
from .errors import InputError, RcdprError
from .kinematics import as_array
from .reconfiguration import (DEFAULT_TOLERANCE, FEASIBILITY_RTOL, METHODS, cable_lengths_ok,  # noqa: F401
                              configuration_margin, configuration_margin_and_lengths, feasibility_threshold,
                              plan_sliders_batch)
from .robot import Robot

#: Pose status codes stored in :attr:`WorkspaceMap.status`.
STATUS_EVALUATED, STATUS_OUTSIDE_FRAME, STATUS_CABLE_LENGTH = 0, 1, 2
STATUS_NAMES = ('evaluated', 'outside_frame', 'cable_length')
SLIDER_MODES = ('fixed', 'optimal')
#: Planner budget per pose used by sweeps with optimal sliders (cheaper than a single-pose plan).
SWEEP_PLAN_BUDGET = 1000
#: Poses per chunk: fixed sliders (one margin call each), optimal sliders (one planner batch each).
CHUNK_FIXED = 4096
CHUNK_OPTIMAL = 64


# ======================================================================================================
# Grid and pose validity
# ======================================================================================================

@dataclass(frozen=True)
class WorkspaceGrid:
    """A cell-centred ``(x, y, phi)`` grid over the frame.

    Attributes
    ----------
    x : ndarray (nx,)
        Cell centres (m, world frame).
    y : ndarray (ny,)
    phi : ndarray (nphi,)
        Orientations (rad).
    cell : tuple
        ``(dx, dy)`` cell size (m).
    """

    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    cell: tuple

    @property
    def shape(self) -> tuple:
        """Grid shape ``(nx, ny, nphi)``."""
        return (self.x.size, self.y.size, self.phi.size)

    @property
    def cell_area(self) -> float:
        """Area of one ``(x, y)`` cell (m^2)."""
        return float(self.cell[0] * self.cell[1])

    def poses(self) -> np.ndarray:
        """Every pose, shape ``(nx, ny, nphi, 3)``."""
        xx, yy, pp = np.meshgrid(self.x, self.y, self.phi, indexing='ij')
        return np.stack([xx, yy, pp], axis=-1)


def workspace_grid(robot: Robot, nx: int, ny: int, orientations: Sequence[float] = (0.0,)) -> WorkspaceGrid:
    """Cell-centred grid of ``nx`` x ``ny`` positions over the robot's frame and the given orientations.

    Parameters
    ----------
    nx, ny : int
        Cells along x and y (>= 1).
    orientations : sequence of float
        Platform orientations ``phi`` (rad).
    """
    for name, v in (('nx', nx), ('ny', ny)):
        if not isinstance(v, (int, np.integer)) or v < 1:
            raise InputError(f'grid.{name}: must be an integer >= 1, got {v!r}')
    phi = as_array(np.atleast_1d(np.asarray(orientations, dtype=float)), 'orientations', ())
    if phi.ndim != 1 or phi.size == 0:
        raise InputError(f'orientations: expected a non-empty list of angles, got {orientations!r}')
    w, h = robot.frame_size
    dx, dy = w / nx, h / ny
    x = -0.5 * w + (np.arange(nx) + 0.5) * dx
    y = -0.5 * h + (np.arange(ny) + 0.5) * dy
    return WorkspaceGrid(x=x, y=y, phi=phi.copy(), cell=(dx, dy))


def orientation_range(lo: float, hi: float, n: int) -> np.ndarray:
    """``n`` evenly spaced orientations from ``lo`` to ``hi`` inclusive (rad)."""
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f'phi_range.n: must be an integer >= 1, got {n!r}')
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
        raise InputError(f'phi_range: expected finite lo <= hi, got {lo!r}, {hi!r}')
    return np.linspace(lo, hi, n) if n > 1 else np.array([0.5 * (lo + hi)])


def platform_inside_frame(robot: Robot, poses: Any) -> np.ndarray:
    """Whether the whole platform rectangle lies inside the frame, shape ``(...)`` for poses ``(..., 3)``."""
    poses = as_array(poses, 'pose', (3,))
    hw, hh = 0.5 * robot.platform.width, 0.5 * robot.platform.height
    fw, fh = robot.frame_half
    c, s = np.cos(poses[..., 2]), np.sin(poses[..., 2])
    # Farthest corner extent along x and y of the rotated rectangle.
    ex = np.abs(c) * hw + np.abs(s) * hh
    ey = np.abs(s) * hw + np.abs(c) * hh
    eps = 1e-12
    return (np.abs(poses[..., 0]) + ex <= fw + eps) & (np.abs(poses[..., 1]) + ey <= fh + eps)


# ======================================================================================================
# Result
# ======================================================================================================

@dataclass(frozen=True)
class WorkspaceMap:
    """Capacity margin over a workspace grid.

    Attributes
    ----------
    robot : str
        Robot name.
    formulation : str
    slider_mode : str
        ``'fixed'`` or ``'optimal'``.
    required : RequiredWrenchSet
        Required wrench set (platform frame).
    grid : WorkspaceGrid
    margin : ndarray (nx, ny, nphi)
        Capacity margin; ``-inf`` where the pose is excluded (see ``status``) or its AWS is empty.
    status : ndarray of int8 (nx, ny, nphi)
        :data:`STATUS_EVALUATED`, :data:`STATUS_OUTSIDE_FRAME` or :data:`STATUS_CABLE_LENGTH`.
    sliders : ndarray (nx, ny, nphi, k)
        Slider coordinates used at each pose (m).
    slider_names : tuple
    tension_scale : float
        Largest cable tension (N): the scale of the feasibility tolerance.
    evaluations : int
        Margin evaluations spent.
    elapsed : float
        Wall time of the sweep (s).
    """

    robot: str
    formulation: str
    slider_mode: str
    required: RequiredWrenchSet
    grid: WorkspaceGrid
    margin: np.ndarray
    status: np.ndarray
    sliders: np.ndarray
    slider_names: tuple
    tension_scale: float
    evaluations: int
    elapsed: float = field(default=0.0, compare=False)

    @property
    def evaluated(self) -> np.ndarray:
        """Poses that were evaluated (not excluded), bool (nx, ny, nphi)."""
        return self.status == STATUS_EVALUATED

    @property
    def threshold(self) -> float:
        """Smallest feasible margin: ``+tol`` (wrench closure) for the zero required wrench, else ``-tol``."""
        return feasibility_threshold(self.required, self.tension_scale)

    @property
    def feasible(self) -> np.ndarray:
        """Wrench-feasible poses, bool (nx, ny, nphi): evaluated and ``margin >= threshold``."""
        return self.evaluated & (self.margin >= self.threshold)

    @property
    def feasible_union(self) -> np.ndarray:
        """Positions feasible in at least one orientation, bool (nx, ny)."""
        return self.feasible.any(axis=2)

    @property
    def margin_max(self) -> np.ndarray:
        """Largest margin over the orientations, (nx, ny) (``-inf`` where nothing was evaluated)."""
        return np.where(self.evaluated, self.margin, -np.inf).max(axis=2)

    def feasible_area(self) -> np.ndarray:
        """Feasible area of each orientation slice (m^2), shape (nphi,)."""
        return self.feasible.sum(axis=(0, 1)) * self.grid.cell_area

    def union_area(self) -> float:
        """Area of the positions feasible in some orientation (m^2)."""
        return float(self.feasible_union.sum() * self.grid.cell_area)

    def mean_margin(self) -> float:
        """Mean margin over the evaluated poses with a finite margin (``-inf`` if there are none)."""
        m = self.margin[self.evaluated & np.isfinite(self.margin)]
        return float(m.mean()) if m.size else float('-inf')

    def summary(self) -> dict:
        """JSON-ready numbers of the sweep."""
        n_total = int(self.status.size)
        counts = {name: int((self.status == code).sum()) for code, name in enumerate(STATUS_NAMES)}
        n_feas = int(self.feasible.sum())
        n_eval = counts['evaluated']
        slices = [{'phi': float(p), 'feasible_area_m2': float(a),
                   'feasible_fraction': float(a / (self.grid.cell_area * self.grid.x.size * self.grid.y.size))}
                  for p, a in zip(self.grid.phi, self.feasible_area())]
        frame_area = self.grid.cell_area * self.grid.x.size * self.grid.y.size
        mean = self.mean_margin()
        return {'robot': self.robot, 'formulation': self.formulation, 'sliders': self.slider_mode,
                'required': {'lower': (self.required.center - self.required.half_widths).tolist(),
                             'upper': (self.required.center + self.required.half_widths).tolist()},
                'criterion': 'wrench_closure' if self.threshold > 0 else 'required_set_available',
                'feasibility_threshold': self.threshold,
                'grid': {'nx': int(self.grid.x.size), 'ny': int(self.grid.y.size),
                         'phi': self.grid.phi.tolist(), 'cell_m2': self.grid.cell_area},
                'poses': n_total, 'status_counts': counts, 'feasible_poses': n_feas,
                'feasible_fraction': n_feas / n_total if n_total else 0.0,
                'feasible_fraction_of_evaluated': n_feas / n_eval if n_eval else 0.0,
                'union_area_m2': self.union_area(), 'union_fraction': self.union_area() / frame_area,
                'slices': slices, 'mean_margin': mean if np.isfinite(mean) else None,
                'evaluations': self.evaluations, 'elapsed_s': self.elapsed}

    # ----- files ---------------------------------------------------------------------------------------
    def save(self, out_dir: str | Path, stem: str) -> dict:
        """Write ``<stem>.npz`` (every array) and ``<stem>.csv`` (one row per pose); returns the paths."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        npz = out / f'{stem}.npz'
        np.savez_compressed(npz, x=self.grid.x, y=self.grid.y, phi=self.grid.phi, margin=self.margin,
                            status=self.status, feasible=self.feasible, sliders=self.sliders,
                            slider_names=np.array(self.slider_names), robot=np.array(self.robot),
                            formulation=np.array(self.formulation), slider_mode=np.array(self.slider_mode),
                            required_center=self.required.center, required_half_widths=self.required.half_widths,
                            tension_scale=np.array(self.tension_scale), cell=np.array(self.grid.cell),
                            evaluations=np.array(self.evaluations))
        path_csv = out / f'{stem}.csv'
        poses = self.grid.poses().reshape(-1, 3)
        margin = self.margin.reshape(-1)
        status = self.status.reshape(-1)
        feas = self.feasible.reshape(-1)
        sl = self.sliders.reshape(-1, len(self.slider_names))
        with path_csv.open('w', newline='') as fh:
            wr = csv.writer(fh)
            wr.writerow(['x_m', 'y_m', 'phi_rad', 'status', 'margin', 'feasible']
                        + [f'{n}_m' for n in self.slider_names])
            for p, m, st, f, s in zip(poses, margin, status, feas, sl):
                wr.writerow([f'{p[0]:.6g}', f'{p[1]:.6g}', f'{p[2]:.6g}', STATUS_NAMES[st],
                             '' if st != STATUS_EVALUATED else ('-inf' if np.isneginf(m) else f'{m:.9g}'),
                             int(f)] + [f'{v:.6g}' for v in s])
        return {'npz': str(npz), 'csv': str(path_csv)}

    @classmethod
    def load(cls, path: str | Path) -> 'WorkspaceMap':
        """Read a map written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as d:
            cell = tuple(float(v) for v in d['cell'])
            grid = WorkspaceGrid(x=d['x'], y=d['y'], phi=d['phi'], cell=cell)
            return cls(robot=str(d['robot']), formulation=str(d['formulation']),
                       slider_mode=str(d['slider_mode']),
                       required=RequiredWrenchSet(d['required_center'], d['required_half_widths']), grid=grid,
                       margin=d['margin'], status=d['status'], sliders=d['sliders'],
                       slider_names=tuple(str(n) for n in d['slider_names']),
                       tension_scale=float(d['tension_scale']), evaluations=int(d['evaluations']))


# ======================================================================================================
# Sweep
# ======================================================================================================

@dataclass(frozen=True)
class _SweepJob:
    """Everything a worker needs to evaluate chunks of poses (picklable)."""

    robot: Robot
    formulation: str
    required: RequiredWrenchSet
    slider_mode: str
    fixed_sliders: np.ndarray
    budget: int
    min_gap: float | None
    movable: tuple | None
    tolerance: float
    seed: int
    method: str = 'fast'


def _evaluate_chunk(job: _SweepJob, poses: np.ndarray) -> tuple:
    """Margins, status, sliders and evaluations for one chunk of poses ``(c, 3)``."""
    robot = job.robot
    n = poses.shape[0]
    k = robot.n_sliders
    margin = np.full(n, -np.inf)
    status = np.full(n, STATUS_OUTSIDE_FRAME, dtype=np.int8)
    sliders = np.broadcast_to(job.fixed_sliders, (n, k)).copy()
    inside = platform_inside_frame(robot, poses)
    idx = np.flatnonzero(inside)
    evaluations = 0
    if idx.size == 0:
        return margin, status, sliders, evaluations
    if job.slider_mode == 'fixed':
        # one cable geometry per pose serves the length check and the margin
        m, lengths_ok = configuration_margin_and_lengths(robot, poses[idx], sliders[idx], job.formulation,
                                                         job.required)
        evaluations = int(idx.size)
    else:
        plan = plan_sliders_batch(robot, poses[idx], job.fixed_sliders, job.formulation, job.required,
                                  'max_margin', budget=job.budget,
                                  movable=None if job.movable is None else list(job.movable),
                                  min_gap=job.min_gap, tolerance=job.tolerance, seed=job.seed,
                                  method=job.method)
        m = plan.margin
        sliders[idx] = plan.sliders
        evaluations = int(plan.evaluations.sum())
        lengths_ok = cable_lengths_ok(robot, poses[idx], sliders[idx])
    # -inf from the length check (or an empty AWS): tell the two apart with the length test.
    status[idx] = np.where(lengths_ok, STATUS_EVALUATED, STATUS_CABLE_LENGTH)
    margin[idx] = np.where(lengths_ok, m, -np.inf)
    return margin, status, sliders, evaluations


def evaluate_chunk(job: _SweepJob, poses: np.ndarray) -> tuple:
    """One chunk of a sweep, for an engine given to :func:`sweep_workspace` as ``runner``: the margins
    (c,), status codes (c,), slider coordinates (c, k) and evaluations of the poses ``(c, 3)``."""
    return _evaluate_chunk(job, poses)


_WORKER_JOB: _SweepJob | None = None


def _worker_init(job: _SweepJob) -> None:
    global _WORKER_JOB
    _WORKER_JOB = job


def _worker_chunk(poses: np.ndarray) -> tuple:
    assert _WORKER_JOB is not None
    return _evaluate_chunk(_WORKER_JOB, poses)


def _pool_context() -> Any:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context('forkserver' if 'forkserver' in methods else 'spawn')


def sweep_workspace(robot: Robot, grid: WorkspaceGrid, formulation: str = 'statics', required: Any = None,
                    sliders: str = 'fixed', *, fixed_sliders: Any = None, budget: int = SWEEP_PLAN_BUDGET,
                    min_gap: float | None = 0.0, movable: Sequence[str] | None = None,
                    tolerance: float = DEFAULT_TOLERANCE, seed: int = 0, workers: int = 1,
                    chunk: int | None = None,
                    progress: Callable[[int, int], None] | None = None,
                    runner: Callable | None = None, method: str = 'fast') -> WorkspaceMap:
    """Capacity margin of every pose of ``grid``.

    Parameters
    ----------
    robot : Robot
    grid : WorkspaceGrid
        From :func:`workspace_grid`.
    formulation : {'statics', 'paper'}
    required : None, (3,), (2, 3) or RequiredWrenchSet
        Required wrench set (platform frame). Default the zero wrench: a pose is then feasible when the
        cables have wrench closure (margin ``> 0``, see :attr:`WorkspaceMap.threshold`).
    sliders : {'fixed', 'optimal'}
        Keep the sliders at ``fixed_sliders`` or plan them per pose (maximum margin).
    fixed_sliders : array_like (k,), optional
        Slider coordinates of the ``fixed`` mode and start of the ``optimal`` one (m); home by default.
    budget, min_gap, movable, tolerance, seed, method
        Planner options (see :func:`~rcdpr_ros.core.reconfiguration.plan_sliders`; ``method='reference'``
        runs the original planner implementation, which gives the same map more slowly).
    workers : int
        Processes to spread the chunks over (1: in this process). The pool uses the ``forkserver`` (or
        ``spawn``) start method, so a calling script needs the ``if __name__ == '__main__':`` guard.
    chunk : int, optional
        Poses per chunk (default :data:`CHUNK_FIXED` or :data:`CHUNK_OPTIMAL`).
    progress : callable(done, total), optional
        Called after every chunk with the number of poses done.
    runner : callable(evaluate, job, chunks, deliver), optional
        Another engine for the chunks (e.g. a Dask cluster, see ``rcdpr workspace --engine dask``):
        called once with :func:`evaluate_chunk`, the picklable job, the list of ``(start, stop, poses)``
        chunks, and ``deliver(start, stop, result)``, which it calls once per chunk as that chunk
        completes (in any order; each result is copied into the map at once, so the engine need not keep
        it). The chunks and their results are those of the local run, so the map is identical.
        ``workers`` is ignored then.

    Returns
    -------
    WorkspaceMap
    """
    job, size = _sweep_job(robot, formulation, required, sliders, fixed_sliders, budget, min_gap, movable,
                           tolerance, seed, workers, chunk, method)
    poses = grid.poses().reshape(-1, 3)
    total = poses.shape[0]
    bounds = [(a, min(a + size, total)) for a in range(0, total, size)]
    t0 = time.perf_counter()
    results = _ChunkResults(bounds, total, robot.n_sliders, progress)
    _run_chunks(job, poses, bounds, results, workers, runner)
    shape = grid.shape
    return WorkspaceMap(robot=robot.name, formulation=formulation, slider_mode=sliders, required=job.required,
                        grid=grid, margin=results.margin.reshape(shape), status=results.status.reshape(shape),
                        sliders=results.sliders.reshape(shape + (robot.n_sliders,)), slider_names=robot.slider_names,
                        tension_scale=float(np.max(robot.tension_max)), evaluations=results.evaluations,
                        elapsed=time.perf_counter() - t0)


def _sweep_job(robot: Robot, formulation: str, required: Any, sliders: str, fixed_sliders: Any, budget: int,
               min_gap: float | None, movable: Sequence[str] | None, tolerance: float, seed: int, workers: int,
               chunk: int | None, method: str = 'fast') -> tuple:
    """The checked arguments of :func:`sweep_workspace` as a picklable job, and the chunk size."""
    if sliders not in SLIDER_MODES:
        raise InputError(f'sliders: {sliders!r} is not one of {SLIDER_MODES}')
    if method not in METHODS:
        raise InputError(f'method: {method!r} is not one of {METHODS}')
    if formulation not in ('statics', 'paper'):
        raise InputError(f"formulation: {formulation!r} is not one of ('statics', 'paper')")
    if not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InputError(f'workers: must be an integer >= 1, got {workers!r}')
    fixed = robot.home_sliders() if fixed_sliders is None else as_array(fixed_sliders, 'fixed_sliders',
                                                                        (robot.n_sliders,))
    if fixed.ndim != 1:
        raise InputError(f'fixed_sliders: expected shape ({robot.n_sliders},), got {fixed.shape}')
    if sliders == 'optimal' and robot.n_sliders == 0:
        raise InputError(f'sliders: robot {robot.name} has no sliders to place optimally')
    req = as_required(required)
    size = chunk if chunk is not None else (CHUNK_FIXED if sliders == 'fixed' else CHUNK_OPTIMAL)
    if not isinstance(size, (int, np.integer)) or size < 1:
        raise InputError(f'chunk: must be an integer >= 1, got {chunk!r}')
    job = _SweepJob(robot=robot, formulation=formulation, required=req, slider_mode=sliders,
                    fixed_sliders=np.array(fixed, dtype=float), budget=int(budget), min_gap=min_gap,
                    movable=None if movable is None else tuple(movable), tolerance=float(tolerance),
                    seed=int(seed), method=method)
    return job, size


class _ChunkResults:
    """The arrays of a sweep, filled chunk by chunk as results arrive (in any order; a chunk delivered
    twice, e.g. retried by an engine, is counted once), with the evaluation count and the progress."""

    def __init__(self, bounds: list, total: int, n_sliders: int,
                 progress: Callable[[int, int], None] | None) -> None:
        self.bounds, self.total, self.progress = bounds, total, progress
        self.margin = np.empty(total)
        self.status = np.empty(total, dtype=np.int8)
        self.sliders = np.empty((total, n_sliders))
        self.evaluations = 0
        self.done = 0
        self.delivered = np.zeros(len(bounds), dtype=bool)
        self._index_of = {a: q for q, (a, _) in enumerate(bounds)}

    def __call__(self, a: int, b: int, result: tuple) -> None:
        """Copy the result of chunk ``[a, b)`` into the arrays (the ``deliver`` of a runner)."""
        q = self._index_of.get(a)
        if q is None or self.bounds[q][1] != b:
            raise RcdprError(f'runner: delivered an unknown chunk [{a}, {b})')
        if self.delivered[q]:        # a chunk computed twice (an engine retried it): same answer, count it once
            return
        m, st, sl, ev = result
        self.margin[a:b], self.status[a:b], self.sliders[a:b] = m, st, sl
        self.delivered[q] = True
        self.evaluations += ev
        self.done += b - a
        if self.progress is not None:
            self.progress(self.done, self.total)


def _run_chunks(job: _SweepJob, poses: np.ndarray, bounds: list, deliver: _ChunkResults, workers: int,
                runner: Callable | None) -> None:
    """Evaluate every chunk ``[a, b)`` of ``poses`` on ``runner``, a process pool of ``workers`` or in this
    process, handing each result to ``deliver`` as it completes."""
    if runner is not None:
        runner(evaluate_chunk, job, [(a, b, poses[a:b]) for a, b in bounds], deliver)
        if not deliver.delivered.all():
            missing = [bounds[q] for q in np.flatnonzero(~deliver.delivered)[:3]]
            raise RcdprError(f'runner: {int((~deliver.delivered).sum())} chunk(s) never delivered, e.g. {missing}')
    elif workers == 1 or len(bounds) == 1:
        for a, b in bounds:
            deliver(a, b, _evaluate_chunk(job, poses[a:b]))
    else:
        try:
            with ProcessPoolExecutor(max_workers=int(workers), mp_context=_pool_context(),
                                     initializer=_worker_init, initargs=(job,)) as pool:
                futures = {pool.submit(_worker_chunk, poses[a:b]): (a, b) for a, b in bounds}
                for fut in as_completed(futures):
                    a, b = futures[fut]
                    deliver(a, b, fut.result())
        except BrokenProcessPool as exc:
            raise RcdprError(f'workers: the process pool broke ({exc}); a script that sweeps with workers > 1 '
                             "must guard its entry point with `if __name__ == '__main__':`") from exc


def compare_workspaces(fixed: WorkspaceMap, optimal: WorkspaceMap) -> dict:
    """What optimal slider placement gains over fixed sliders on the same grid.

    Returns
    -------
    dict
        ``union_area_m2`` (fixed, optimal, gain, ratio; ratio ``None`` if the fixed area is 0),
        ``feasible_poses`` (fixed, optimal, gain), ``mean_margin`` over the poses evaluated with a finite
        margin in both maps (fixed, optimal, gain; ``None`` if there are none),
        ``min_pose_gain`` (smallest per-pose margin gain, >= 0 up to round-off) and
        ``improved_poses`` (poses whose margin rose by more than the feasibility tolerance).
    """
    if fixed.grid.shape != optimal.grid.shape or not (
            np.array_equal(fixed.grid.x, optimal.grid.x) and np.array_equal(fixed.grid.y, optimal.grid.y)
            and np.array_equal(fixed.grid.phi, optimal.grid.phi)):
        raise InputError('compare_workspaces: the two maps are not on the same grid')
    both = fixed.evaluated & optimal.evaluated & np.isfinite(fixed.margin) & np.isfinite(optimal.margin)
    gain = optimal.margin[both] - fixed.margin[both]
    tol = FEASIBILITY_RTOL * fixed.tension_scale
    af, ao = fixed.union_area(), optimal.union_area()
    mf = float(fixed.margin[both].mean()) if both.any() else None
    mo = float(optimal.margin[both].mean()) if both.any() else None
    return {'union_area_m2': {'fixed': af, 'optimal': ao, 'gain': ao - af,
                              'ratio': ao / af if af > 0 else None},
            'feasible_poses': {'fixed': int(fixed.feasible.sum()), 'optimal': int(optimal.feasible.sum()),
                               'gain': int(optimal.feasible.sum() - fixed.feasible.sum())},
            'mean_margin': {'fixed': mf, 'optimal': mo, 'gain': None if mf is None else mo - mf,
                            'poses': int(both.sum())},
            'min_pose_gain': float(gain.min()) if gain.size else 0.0,
            'improved_poses': int((gain > tol).sum())}
