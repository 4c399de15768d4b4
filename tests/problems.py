"""Fixture problems shared by the tests and the benchmarks (as qpsolvers' ``tests/problems.py``).

Random allocation problems that are feasible by construction, smooth sequences of them (a control loop
following a path), configurations near a planar robot's home and actuations inside its bounds, and
random planar and spatial poses. The tests import this module from ``tests/`` (pytest puts the folder
on ``sys.path``); the benchmarks put ``tests/`` on ``sys.path`` themselves, so a benchmark times the
very problems the tests check.

Every generator takes its random state (a seeded ``numpy.random.Generator`` or a seed) from the caller
and draws in a fixed order: the same seed gives the same problems in both places.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import yaml

from rcdpr_ros.core.allocation import AllocationProblem
from rcdpr_ros.core.wrench import effective_tension_bounds


def random_problem(rng: np.random.Generator, m: int, n: int, d: int, r: int, *, margin: float = 0.1,
                   **extra) -> tuple:
    """A random problem with ``m`` actuators, ``n`` cables, ``d`` wrench rows and ``r`` slider rows,
    feasible by construction: ``b = A x_f`` with ``x_f`` strictly inside random bounds.

    Returns
    -------
    (AllocationProblem, ndarray (m,))
        The problem (``extra`` passed to it) and the feasible point ``x_f``.
    """
    A = rng.normal(size=(d + r, m))
    lower = rng.uniform(-1.0, 0.5, m)
    upper = lower + rng.uniform(0.5, 3.0, m)
    x_f = lower + rng.uniform(margin, 1.0 - margin, m) * (upper - lower)
    b = A @ x_f
    problem = AllocationProblem(matrix=A[:d], wrench=b[:d], lower=lower, upper=upper, n_cables=n,
                                equality_matrix=A[d:], equality_rhs=b[d:], **extra)
    return problem, x_f


def smooth_problems(rng: np.random.Generator, m: int, n: int, d: int, r: int, steps: int, *,
                    upper: float = 1.0, drift: float = 0.01, turn: float = 0.013) -> list:
    """``steps`` feasible problems along a smooth path: the constraint matrix drifts as
    ``A0 + 0.3 sin(drift k) dA`` and the feasible point turns as ``upper (0.5 + 0.4 sin(turn k + i))``
    inside the bounds ``[0, upper]`` (same shapes as :func:`random_problem`)."""
    A0, dA = rng.normal(size=(d + r, m)), rng.normal(size=(d + r, m))
    lower, hi = np.zeros(m), np.full(m, float(upper))
    mid, amplitude = 0.5 * upper, 0.4 * upper
    problems = []
    for k in range(steps):
        A = A0 + 0.3 * np.sin(drift * k) * dA
        x_f = mid + amplitude * np.sin(turn * k + np.arange(m))
        b = A @ x_f
        problems.append(AllocationProblem(matrix=A[:d], wrench=b[:d], lower=lower, upper=hi, n_cables=n,
                                          equality_matrix=A[d:], equality_rhs=b[d:]))
    return problems


def sliders_near_home(robot, fraction) -> np.ndarray:
    """Slider coordinates (m) moved from home towards the frame centre by ``fraction`` (scalar or
    ``(n_sliders,)``) of their travel, clipped to the rails."""
    span = robot.slider_travel_max - robot.slider_travel_min
    return np.clip(robot.slider_home - np.sign(robot.slider_home) * fraction * span,
                   robot.slider_travel_min, robot.slider_travel_max)


def sample_configuration(robot, rng: np.random.Generator) -> tuple:
    """A pose ``(x, y, phi)`` (m, m, rad) near the frame centre and sliders near home (within travel)."""
    half = 0.1 * min(robot.frame_size)
    pose = np.array([rng.uniform(-half, half), rng.uniform(-half, half), rng.uniform(-0.15, 0.15)])
    return pose, sliders_near_home(robot, rng.uniform(0.0, 0.2, robot.n_sliders))


def feasible_actuation(robot, jac, fractions: np.random.Generator | Callable[[int], np.ndarray], slider_accel=None,
                       margin: float = 0.1):
    """An actuation ``x_f`` inside the bounds of ``jac`` (a ``WrenchJacobian``) that meets the statics
    slider rows, or ``None`` where the slider limits leave no tension interval.

    ``fractions(k)`` gives ``k`` numbers in [0, 1]: where each tension lies in its interval (all
    ``m`` actuators in the ``paper`` formulation, the ``n`` cables in ``statics``, where the slider
    forces follow from slider equilibrium ``c_i t_i + m_j a_j``). A ``Generator`` draws them uniform in
    ``[margin, 1 - margin]`` (strictly inside). They are asked for once, after the bounds are known
    (nothing is drawn when ``None`` is returned).
    """
    if isinstance(fractions, np.random.Generator):
        rng = fractions

        def fractions(k: int) -> np.ndarray:
            return rng.uniform(margin, 1 - margin, k)
    if jac.formulation == 'paper':
        return jac.lower + fractions(jac.lower.size) * (jac.upper - jac.lower)
    lo, hi = effective_tension_bounds(robot, jac.geometry, slider_accel)
    if np.any(hi - lo <= 1e-6):
        return None
    tensions = lo + fractions(robot.n_cables) * (hi - lo)
    acc = np.zeros(robot.n_sliders) if slider_accel is None else np.asarray(slider_accel, dtype=float)
    c = jac.geometry.rail_projection
    forces = [c[robot.slider_chains[j]] * tensions[robot.slider_chains[j]] + robot.slider_mass[j] * acc[j]
              for j in robot.active_sliders]
    return np.concatenate([tensions, forces])


def random_configuration(robot, rng: np.random.Generator, phi: float = 0.3) -> tuple:
    """A pose ``(x, y, phi)`` well inside the frame (60 % of the half-size left once the platform is taken
    off, ``|phi| <= phi`` rad) and slider coordinates anywhere on their rails (m)."""
    half = robot.frame_half - np.array([robot.platform.width, robot.platform.height])
    pose = np.array([*rng.uniform(-0.6, 0.6, 2) * half, rng.uniform(-phi, phi)])
    return pose, rng.uniform(robot.slider_travel_min, robot.slider_travel_max)


def random_planar_poses(robot, n: int, seed: int, phi: float = 0.3) -> np.ndarray:
    """``(n, 3)`` poses ``(x, y, phi)`` uniform in the central 40 % of the frame, ``|phi| <= phi`` (rad)."""
    rng = np.random.default_rng(seed)
    half = 0.5 * np.asarray(robot.frame_size) - 0.3 * np.asarray(robot.frame_size)
    return np.column_stack([rng.uniform(-half[0], half[0], n), rng.uniform(-half[1], half[1], n),
                            rng.uniform(-phi, phi, n)])


def random_spatial_poses(rng: np.random.Generator, count: int, spread=(1.2, 0.9, 0.5), angle: float = 0.35,
                         centre=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``(count, 6)`` spatial poses: positions uniform in ``centre +- spread`` (m), the three angles
    uniform in ``+- angle`` (rad)."""
    pos = np.asarray(centre) + rng.uniform(-1, 1, (count, 3)) * np.asarray(spread)
    return np.hstack([pos, rng.uniform(-angle, angle, (count, 3))])


def eight_cable_robot():
    """An 8-cable planar robot: paper_4prpr's four PRPR chains plus four fixed-anchor RPR chains at the
    frame's edge midpoints (mixed active sliders and fixed exit points, 12 actuators)."""
    from rcdpr_ros.core.robot import resolve_robot_path, robot_from_dict
    raw = yaml.safe_load(resolve_robot_path('paper_4prpr').read_text())
    raw['name'] = 'bench_8cable'
    anchors = [([0.5, 0.0], [0.195, 0.0]), ([0.0, 0.5], [0.0, 0.08]), ([-0.5, 0.0], [-0.195, 0.0]),
               ([0.0, -0.5], [0.0, -0.08])]
    for k, (anchor, attach) in enumerate(anchors, start=5):
        raw['chains'].append({'name': f'chain{k}', 'joints': [
            {'name': f'pivot{k}', 'type': 'R', 'status': 'passive', 'anchor': anchor},
            {'name': f'cable{k}', 'type': 'P', 'status': 'active', 'tension': [0.0, 1.0], 'length': [0.01, 1.5]},
            {'name': f'contact{k}', 'type': 'R', 'status': 'passive', 'attachment': attach}]})
    return robot_from_dict(raw, source='bench_8cable')


def fixed_anchor_robot(sliders: int):
    """paper_4prpr with only its first ``sliders`` chains on rails: each other chain is an RPR chain
    whose fixed anchor is its slider's home point (no slider joint at all), so the robot has
    ``sliders`` slider joints (0 to 4) and the same home geometry."""
    from rcdpr_ros.core.robot import resolve_robot_path, robot_from_dict
    raw = yaml.safe_load(resolve_robot_path('paper_4prpr').read_text())
    raw['name'] = f'fixed_anchor_{sliders}'
    for chain in raw['chains'][sliders:]:
        slider, pivot, *rest = chain['joints']
        rail = slider['rail']
        anchor = [o + rail['home'] * d for o, d in zip(rail['origin'], rail['direction'])]
        chain['joints'] = [dict(pivot, anchor=anchor), *rest]
    return robot_from_dict(raw, source=raw['name'])


def inclined_rail_robot(gravity=(-9.81, 0.0)):
    """lab_4prpr stood on its side: gravity along its rails (``-x`` by default), so every carriage
    (1.5 kg) feels 14.7 N along its rail and the platform (2 kg) 19.6 N; otherwise the lab rig."""
    from rcdpr_ros.core.robot import resolve_robot_path, robot_from_dict
    raw = yaml.safe_load(resolve_robot_path('lab_4prpr').read_text())
    raw['name'] = 'lab_4prpr_inclined'
    raw['gravity'] = [float(g) for g in gravity]
    return robot_from_dict(raw, source=raw['name'])
