r"""Closed-loop laws of the node suite as plain numpy: estimation, pose control, slider holding, allocation.

The ROS nodes (``model_node``, ``tension_allocator``, ``pose_controller``) are thin shells around the
classes and functions of this module, which is unit-tested without DDS. All quantities are SI; poses
are ``(x, y, phi)`` (m, m, rad) and twists ``(v_x, v_y, omega)`` (m/s, m/s, rad/s) in the world frame;
wrenches are ``(f_x, f_y, m_z)`` (N, N, N m), moments about the platform centre.

Pieces
------
* :class:`ConfigurationEstimator`: forward kinematics from cable lengths and slider coordinates,
  warm-started from the last estimate, and the least-squares twist from the joint rates
  (``l_dot = J_l twist + J_s s_dot``, :func:`twist_from_joint_rates`).
* :func:`pd_wrench`: PD pose control with feed-forward ``M a_ref + C v_ref - m g`` along a
  :class:`MinimumJerkMove` reference.
* :func:`zonotope_halfspaces` and :func:`scale_into_halfspaces`: the H-representation of the available
  wrench set (a zonotope) and the largest fraction of a feedback wrench that stays inside it.
* :func:`slider_hold_acceleration`: ``a_des = clip(kp (s_t - s) + kd (v_t - v), +-a_max)``, the
  desired acceleration that goes into the slider-equilibrium rows of the allocation.
* :class:`AllocationLoop`: what ``tension_allocator`` runs per wrench command: slider targets and the
  hold law, the persistent DAQP allocator (:class:`~rcdpr_ros.core.allocation.TensionAllocator`), and
  the output guard (every command finite and inside the actuator bounds, else the last safe command,
  else the safe hold).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

# (.allocation, which loads scipy.optimize, is imported by AllocationLoop only: model_node and
# pose_controller start faster without it)
from .aws import robot_feasibility_threshold
from .errors import ConfigError, InputError, KinematicsError, RcdprError
from .kinematics import cable_geometry, forward_kinematics, wrap_angle
from .robot import ACTIVE, Robot
from .wrench import FORMULATIONS, WrenchJacobian, wrench_jacobian

__all__ = ['ConfigurationEstimate', 'ConfigurationEstimator', 'twist_from_joint_rates', 'pose_error',
           'PoseGains', 'MinimumJerkMove', 'ReferenceSample', 'pd_wrench', 'PdWrench', 'zonotope_halfspaces',
           'scale_into_halfspaces', 'SliderHoldGains', 'slider_hold_acceleration', 'hold_command',
           'AllocationOutput', 'AllocationLoop', 'command_in_layout', 'COMMAND_FRAMES', 'STATUS_HOLD',
           'STATUS_LAST_SAFE',
           'PoseControlSettings', 'GoalDecision', 'ControlOutput', 'PoseControlLoop']

#: Frames a wrench command may be expressed in ('' means world).
COMMAND_FRAMES = ('world', 'platform', '')
#: Output statuses of :class:`AllocationLoop` besides the allocator's own.
STATUS_LAST_SAFE = 'last_safe_command'
STATUS_HOLD = 'safe_hold'


def _vector(value: Any, name: str, size: int) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f'{name}: not numeric ({value!r})') from exc
    if v.shape != (size,):
        raise InputError(f'{name}: expected {size} values, got {v.shape[0]}')
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        raise InputError(f'{name}[{bad[0]}]: non-finite value {v[bad[0]]}')
    return v


def _gains(value: Any, name: str, size: int = 3, *, positive: bool = False) -> np.ndarray:
    v = _vector(np.broadcast_to(np.asarray(value, dtype=float), (size,)), name, size)
    if np.any(v < 0) or (positive and np.any(v <= 0)):
        raise ConfigError(f'{name}: must be {"> 0" if positive else ">= 0"}, got {v.tolist()}')
    return v


# ======================================================================================================
# Estimation
# ======================================================================================================

def twist_from_joint_rates(robot: Robot, pose: Any, sliders: Any, length_rates: Any,
                           slider_rates: Any = None) -> np.ndarray:
    r"""Platform twist from cable length rates and slider velocities (least squares).

    Cable ``i`` changes length as ``l_dot_i = -u_i . v - m_i omega + c_i s_dot_j`` (``u_i`` the unit
    vector from the attachment to the exit point, ``m_i`` its moment arm, ``c_i = u_i . d_i`` its rail
    projection), i.e. ``l_dot = J_l twist + J_s s_dot`` with ``J_l`` (n, 3) the length Jacobian. With
    ``n >= 3`` cables the twist is the least-squares solution of ``J_l twist = l_dot - J_s s_dot``.

    Parameters
    ----------
    pose : array_like, (3,)
    sliders : array_like, (k,)
        Slider coordinates (m).
    length_rates : array_like, (n,)
        Cable length rates (m/s, > 0 paying out).
    slider_rates : array_like, (k,), optional
        Slider velocities (m/s); zero when omitted.

    Returns
    -------
    ndarray, (3,)
        ``(v_x, v_y, omega)`` world frame (m/s, m/s, rad/s).
    """
    g = cable_geometry(robot, pose, sliders)
    ldot = _vector(length_rates, 'length_rates', robot.n_cables)
    sdot = None if slider_rates is None else _vector(slider_rates, 'slider_rates', robot.n_sliders)
    return _twist_from_geometry(robot, g, ldot, sdot)


def _twist_from_geometry(robot: Robot, g: Any, ldot: np.ndarray, sdot: np.ndarray | None) -> np.ndarray:
    rhs = ldot.copy()
    if robot.n_sliders and sdot is not None:
        chains = list(robot.slider_chains)
        rhs[chains] -= g.rail_projection[chains] * sdot
    jl = np.empty((robot.n_cables, 3))
    jl[:, 0], jl[:, 1], jl[:, 2] = -g.directions[0], -g.directions[1], -g.moments
    if robot.n_cables == 3:
        return np.linalg.solve(jl, rhs)
    twist, *_ = np.linalg.lstsq(jl, rhs, rcond=None)
    return twist


@dataclass(frozen=True)
class ConfigurationEstimate:
    """Platform configuration estimated from one joint-state sample.

    Attributes
    ----------
    pose : ndarray, (3,)
        ``(x, y, phi)`` world frame (m, m, rad).
    twist : ndarray, (3,)
        ``(v_x, v_y, omega)`` world frame (m/s, m/s, rad/s); zero when the sample had no velocities.
    sliders : ndarray, (k,)
        Measured slider coordinates (m).
    slider_velocities : ndarray, (k,)
        Measured slider velocities (m/s); zero when not measured.
    residual : float
        Largest cable-length residual of the forward kinematics (m).
    iterations : int
        Forward-kinematics iterations.
    stamp : float
        Time of the sample (s, the caller's clock).
    """

    pose: np.ndarray
    twist: np.ndarray
    sliders: np.ndarray
    slider_velocities: np.ndarray
    residual: float
    iterations: int
    stamp: float


class ConfigurationEstimator:
    """Forward kinematics warm-started from the previous estimate, plus the least-squares twist.

    Parameters
    ----------
    robot : Robot
    tolerance : float
        Pose step (m / rad) at which the Gauss-Newton iterations stop, > 0.
    residual_limit : float, optional
        Largest acceptable cable-length residual (m); default of
        :func:`~rcdpr_ros.core.kinematics.forward_kinematics`.
    initial_pose : array_like (3,), optional
        Starting guess of the first solve (the frame centre by default).

    Slider coordinates more than :attr:`TRAVEL_TOLERANCE` (m) outside their travel are rejected (an
    encoder fault, not a configuration). From a warm start a plain Gauss-Newton iteration runs first
    (at most :attr:`FAST_ITERATIONS` steps, about a quarter of the damped solver's cost); when it does
    not converge to the residual limit, :func:`~rcdpr_ros.core.kinematics.forward_kinematics` (damped,
    with its cold-start strategy) decides.
    """

    TRAVEL_TOLERANCE = 0.01
    FAST_ITERATIONS = 4

    def __init__(self, robot: Robot, tolerance: float = 1e-9, residual_limit: float | None = None,
                 initial_pose: Any = None):
        if not (math.isfinite(tolerance) and tolerance > 0):
            raise ConfigError(f'tolerance: must be finite and > 0, got {tolerance!r}')
        self.robot = robot
        self.tolerance = float(tolerance)
        self.residual_limit = residual_limit
        self._initial = None if initial_pose is None else _vector(initial_pose, 'initial_pose', 3)
        self.last: ConfigurationEstimate | None = None
        self.failures = 0

    def set_robot(self, robot: Robot) -> None:
        """Switch to the same rig with other slider statuses (the estimate is kept as warm start)."""
        self.robot = robot

    def update(self, sliders: Any, lengths: Any, slider_velocities: Any = None, length_rates: Any = None,
               stamp: float = 0.0) -> ConfigurationEstimate:
        """Estimate the configuration of one joint-state sample.

        Raises
        ------
        KinematicsError
            Forward kinematics did not converge (the previous estimate stays the warm start).
        InputError
            Wrong sizes, non-finite values, a slider off its rail.
        """
        r = self.robot
        s = _vector(sliders, 'sliders', r.n_sliders)
        off = (s < r.slider_travel_min - self.TRAVEL_TOLERANCE) | (s > r.slider_travel_max + self.TRAVEL_TOLERANCE)
        if np.any(off):
            j = int(np.argmax(off))
            raise InputError(f'sliders[{j}] ({r.slider_names[j]}): {s[j]:.6g} m is outside its travel '
                             f'[{r.slider_travel_min[j]:g}, {r.slider_travel_max[j]:g}] m')
        l_meas = _vector(lengths, 'lengths', r.n_cables)
        if np.any(l_meas <= 0):
            raise InputError(f'lengths: must be > 0, got {l_meas.tolist()}')
        start = self.last.pose if self.last is not None else self._initial
        fast = self._warm_gauss_newton(l_meas, s, start) if start is not None else None
        if fast is not None:
            pose, residual, iterations, g = fast
        else:
            try:
                fk = forward_kinematics(r, l_meas, s, initial_pose=start, tolerance=self.tolerance,
                                        residual_limit=self.residual_limit)
            except KinematicsError:
                self.failures += 1
                if start is None:
                    raise
                # a bad warm start (e.g. after a jump): retry once from a cold start (orientation scan)
                fk = forward_kinematics(r, l_meas, s, initial_pose=None, tolerance=self.tolerance,
                                        residual_limit=self.residual_limit)
            pose, residual, iterations, g = fk.pose, fk.residual, fk.iterations, None
        sv = np.zeros(r.n_sliders) if slider_velocities is None else \
            _vector(slider_velocities, 'slider_velocities', r.n_sliders)
        if length_rates is None:
            twist = np.zeros(3)
        elif g is None:
            twist = twist_from_joint_rates(r, pose, s, length_rates, sv)
        else:
            twist = _twist_from_geometry(r, g, _vector(length_rates, 'length_rates', r.n_cables), sv)
        self.last = ConfigurationEstimate(pose=pose, twist=twist, sliders=s, slider_velocities=sv,
                                          residual=residual, iterations=iterations, stamp=float(stamp))
        return self.last

    def _warm_gauss_newton(self, lengths: np.ndarray, sliders: np.ndarray, start: np.ndarray) -> tuple | None:
        """Plain Gauss-Newton from the last estimate (the control-loop case: a few micrometres away).

        Returns ``(pose, residual, iterations, geometry at pose)``, or ``None`` when it does not converge
        in :attr:`FAST_ITERATIONS` steps or leaves a residual above the limit: the caller then runs the
        damped solver of :func:`~rcdpr_ros.core.kinematics.forward_kinematics`.
        """
        r = self.robot
        limit = self.residual_limit if self.residual_limit is not None else 1e-6 + 1e-3 * float(np.max(lengths))
        p = np.array(start, dtype=float)
        g = cable_geometry(r, p, sliders, check=False)
        for it in range(1, self.FAST_ITERATIONS + 1):
            res = g.lengths - lengths
            jac = np.empty((r.n_cables, 3))
            jac[:, 0], jac[:, 1], jac[:, 2] = -g.directions[0], -g.directions[1], -g.moments
            try:
                step = np.linalg.solve(jac.T @ jac, -(jac.T @ res))
            except np.linalg.LinAlgError:
                return None
            p += step
            g = cable_geometry(r, p, sliders, check=False)
            if not np.all(np.isfinite(p)) or np.any(g.lengths < 1e-6):
                return None
            if float(np.max(np.abs(step))) < self.tolerance:
                residual = float(np.max(np.abs(g.lengths - lengths)))
                if residual > limit:
                    return None
                p[2] = float(wrap_angle(p[2]))
                return p, residual, it, g
        return None


# ======================================================================================================
# Pose control
# ======================================================================================================

def pose_error(goal: Any, pose: Any) -> np.ndarray:
    """``goal - pose`` with the angle difference wrapped to ``(-pi, pi]``, shape (3,)."""
    e = _vector(goal, 'goal', 3) - _vector(pose, 'pose', 3)
    e[2] = float(wrap_angle(e[2]))
    return e


@dataclass(frozen=True)
class PoseGains:
    """PD gains of the pose controller (world frame).

    Attributes
    ----------
    kp : ndarray, (3,)
        Stiffness ``(N/m, N/m, N m/rad)``, >= 0.
    kd : ndarray, (3,)
        Damping ``(N s/m, N s/m, N m s/rad)``, >= 0.
    ki : ndarray, (3,)
        Integral gains ``(N/(m s), N/(m s), N m/(rad s))``, >= 0 (0 disables the integrator).
    integral_limit : ndarray, (3,)
        Largest magnitude of the integral term ``(N, N, N m)``, >= 0.
    """

    kp: Any
    kd: Any
    ki: Any = 0.0
    integral_limit: Any = 0.0

    def __post_init__(self) -> None:
        for name in ('kp', 'kd', 'ki', 'integral_limit'):
            object.__setattr__(self, name, _gains(getattr(self, name), f'PoseGains.{name}'))


@dataclass(frozen=True)
class ReferenceSample:
    """Reference pose, twist and acceleration at one instant (world frame)."""

    pose: np.ndarray
    twist: np.ndarray
    accel: np.ndarray
    done: bool


@dataclass(frozen=True)
class MinimumJerkMove:
    r"""Minimum-jerk interpolation from ``start`` to ``goal`` (any dimension) over ``duration`` s.

    ``q(t) = q0 + (q1 - q0) (10 s^3 - 15 s^4 + 6 s^5)``, ``s = t / T``: zero velocity and acceleration at
    both ends; the peak speed is ``1.875 |q1 - q0| / T``.

    Attributes
    ----------
    start, goal : ndarray, (d,)
    duration : float
        ``T`` (s), >= 0 (0: a step to ``goal``).
    """

    start: np.ndarray
    goal: np.ndarray
    duration: float

    PEAK_SPEED_FACTOR = 1.875

    @classmethod
    def plan(cls, start: Any, goal: Any, max_speed: Any, min_duration: float = 0.0) -> 'MinimumJerkMove':
        """The shortest move whose peak speed stays below ``max_speed`` (per coordinate, > 0)."""
        q0 = np.asarray(start, dtype=float).reshape(-1)
        q1 = np.asarray(goal, dtype=float).reshape(-1)
        vmax = _gains(np.broadcast_to(np.asarray(max_speed, dtype=float), q0.shape), 'max_speed', q0.size,
                      positive=True)
        duration = max(float(min_duration), float(np.max(cls.PEAK_SPEED_FACTOR * np.abs(q1 - q0) / vmax,
                                                         initial=0.0)))
        return cls(q0, q1, duration)

    def sample(self, t: float) -> tuple:
        """``(position, velocity, acceleration)`` at time ``t`` (s) after the start, each (d,)."""
        delta = self.goal - self.start
        if self.duration <= 0.0 or t >= self.duration:
            z = np.zeros_like(delta)
            return self.goal.copy(), z, z.copy()
        s = max(0.0, float(t)) / self.duration
        p = s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)
        dp = 30.0 * s * s * (1.0 - s) ** 2 / self.duration
        ddp = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / self.duration ** 2
        return self.start + delta * p, delta * dp, delta * ddp

    def fraction(self, t: float) -> float:
        """Progress ``p(t)`` in [0, 1] of the interpolation polynomial."""
        if self.duration <= 0.0 or t >= self.duration:
            return 1.0
        s = max(0.0, float(t)) / self.duration
        return float(s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s))


@dataclass(frozen=True)
class PdWrench:
    """Wrench of the pose controller, split into its parts (world frame, N, N, N m)."""

    feedforward: np.ndarray
    feedback: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.feedforward + self.feedback


def pd_wrench(robot: Robot, pose: Any, twist: Any, reference: ReferenceSample, gains: PoseGains,
              integral: Any = None) -> PdWrench:
    r"""PD pose control with feed-forward, world frame.

    .. math:: w = \underbrace{M a_r + C v_r - m g}_{\text{feed-forward}} +
              \underbrace{K_p (q_r \ominus q) + K_d (v_r - v) + i}_{\text{feedback}}

    with ``M = diag(m, m, I)`` and ``C = diag(c_lin, c_lin, c_ang)`` of the platform, ``g`` the gravity
    of the robot (world frame; the platform weight is compensated) and ``i`` the integral term (given
    by the caller, already limited).

    Parameters
    ----------
    pose, twist : array_like, (3,)
        Current estimate.
    reference : ReferenceSample
    gains : PoseGains
    integral : array_like (3,), optional
        Integral term (N, N, N m).
    """
    pf = robot.platform
    mass = np.array([pf.mass, pf.mass, pf.inertia])
    damping = np.array([pf.linear_damping, pf.linear_damping, pf.angular_damping])
    gravity = np.array([robot.gravity[0], robot.gravity[1], 0.0])
    ff = mass * reference.accel + damping * reference.twist - pf.mass * gravity
    fb = gains.kp * pose_error(reference.pose, pose) + gains.kd * (reference.twist - _vector(twist, 'twist', 3))
    if integral is not None:
        fb = fb + _vector(integral, 'integral', 3)
    return PdWrench(feedforward=ff, feedback=fb)


# ======================================================================================================
# Available wrench set: H-representation and saturation
# ======================================================================================================

def zonotope_halfspaces(generators: Any, lower: Any, upper: Any, tol: float = 1e-9) -> tuple:
    r"""H-representation ``A w <= b`` of the zonotope ``{G x : lower <= x <= upper}`` in R^3.

    Every facet of a 3-D zonotope is parallel to two generators ``g_i, g_j``; its unit normal is
    ``c = (g_i x g_j) / |g_i x g_j|`` and the pair of facets sits at ``c . centre +- sum_k r_k |c . g_k|``
    (centre ``G (lower + upper) / 2``, half ranges ``r``): the hyperplane-shifting construction of the
    capacity margin (:mod:`rcdpr_ros.core.aws`). Generators with a zero range are skipped.

    Parameters
    ----------
    generators : array_like, (3, m)
    lower, upper : array_like, (m,)

    Returns
    -------
    A : ndarray, (F, 3)
        Unit outward normals.
    b : ndarray, (F,)
        Offsets. ``F = 0`` when the zonotope is flat (fewer than two independent generators) or empty
        (some ``lower > upper``): then nothing is available and callers must treat it so.
    """
    g = np.asarray(generators, dtype=float)
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if g.ndim != 2 or g.shape[0] != 3 or lo.shape != (g.shape[1],) or hi.shape != lo.shape:
        raise InputError(f'generators/lower/upper: expected (3, m), (m,), (m,), got {g.shape}, {lo.shape}, '
                         f'{hi.shape}')
    if np.any(lo > hi):
        return np.zeros((0, 3)), np.zeros(0)
    r = 0.5 * (hi - lo)
    centre = g @ (0.5 * (lo + hi))
    use = np.flatnonzero(r > 0)
    if use.size < 2:
        return np.zeros((0, 3)), np.zeros(0)
    i, j = _pairs(use.size)
    a, b = g[:, use[i]], g[:, use[j]]
    c = np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
    nc = np.sqrt(np.sum(c * c, axis=0))
    scale = float(np.max(np.sum(g[:, use] ** 2, axis=0)))
    keep = nc > tol * max(scale, 1e-300)
    if not np.any(keep):
        return np.zeros((0, 3)), np.zeros(0)
    n = (c[:, keep] / nc[keep]).T
    half = np.abs(n @ g) @ r
    mid = n @ centre
    return np.vstack([n, -n]), np.concatenate([mid + half, -mid + half])


def _pairs(m: int) -> tuple:
    """Index arrays ``(i, j)`` of every pair ``i < j`` of ``m`` items."""
    i, j = np.triu_indices(m, 1)
    return i, j


def scale_into_halfspaces(base: Any, delta: Any, A: np.ndarray, b: np.ndarray, margin: Any = 0.0) -> float:
    r"""Largest ``alpha`` in [0, 1] with ``A (base + alpha delta) <= b - margin``.

    The pose controller keeps its feed-forward ``base`` and scales its feedback ``delta`` down so the
    total stays inside the available wrench set shrunk by ``margin`` (N; a scalar or one value per
    half-space). Returns 0 when ``base`` itself is outside (or the set is empty).
    """
    base = _vector(base, 'base', 3)
    delta = _vector(delta, 'delta', 3)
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


# ======================================================================================================
# Slider holding
# ======================================================================================================

@dataclass(frozen=True)
class SliderHoldGains:
    """Gains of the slider hold law (per active slider).

    Attributes
    ----------
    kp : float
        ``1/s^2``, >= 0.
    kd : float
        ``1/s``, >= 0.
    max_accel : float
        ``a_max`` (m/s^2), > 0.
    max_speed : float
        Speed (m/s, > 0) at which the hold reference moves to a new target.
    """

    kp: float = 25.0
    kd: float = 9.0
    max_accel: float = 4.0
    max_speed: float = 0.2

    def __post_init__(self) -> None:
        for name, positive in (('kp', False), ('kd', False), ('max_accel', True), ('max_speed', True)):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0 or (positive and v == 0):
                raise ConfigError(f'SliderHoldGains.{name}: must be finite and {"> 0" if positive else ">= 0"}, '
                                  f'got {getattr(self, name)!r}')
            object.__setattr__(self, name, v)


def slider_hold_acceleration(target: Any, position: Any, velocity: Any, kp: float, kd: float, max_accel: float,
                             target_velocity: Any = 0.0) -> np.ndarray:
    r"""``a_des = clip(kp (s_t - s) + kd (v_t - v), -a_max, a_max)`` (m/s^2), elementwise.

    With ``v_t = 0`` (a target at rest) this is the hold law of the topic contract,
    ``clip(kp (s_t - s) - kd v, +-a_max)``.
    """
    e = np.asarray(target, dtype=float) - np.asarray(position, dtype=float)
    ev = np.asarray(target_velocity, dtype=float) - np.asarray(velocity, dtype=float)
    return np.clip(kp * e + kd * ev, -max_accel, max_accel)


def command_in_layout(robot: Robot, values: Any, layout: str = 'actuator_names') -> tuple:
    r"""An actuator command ``(names, values)`` in the layout a driver expects.

    Parameters
    ----------
    values : array_like, (m,)
        Cable tensions then active slider forces (``robot.actuator_names`` order, N).
    layout : {'actuator_names', 'all_sliders'}
        ``actuator_names``: as given (the order of ``sim_hardware``); ``all_sliders``: every cable then
        every slider in robot order, 0 for locked and passive sliders.
    """
    v = _vector(values, 'values', len(robot.actuator_names))
    if layout == 'actuator_names':
        return robot.actuator_names, v
    if layout != 'all_sliders':
        raise ConfigError(f"layout: {layout!r} is not 'actuator_names' or 'all_sliders'")
    n = robot.n_cables
    full = np.zeros(n + robot.n_sliders)
    full[:n] = v[:n]
    full[n + np.array(robot.active_sliders, dtype=int)] = v[n:]
    return robot.cable_names + robot.slider_names, full


def hold_command(robot: Robot, geometry: Any = None, hold_tension: float | None = None) -> np.ndarray:
    r"""The safe command of the allocator in ``robot.actuator_names`` order (N).

    Every cable at ``hold_tension`` (default ``T_min + 10 %`` of the range), clamped to its limits, and
    every active slider force balancing its cable's rail pull, ``F_j = c_i T_i`` clamped to its limits
    (so the carriage does not accelerate); ``c_i = 0`` without a geometry.
    """
    lo, hi = robot.tension_min, robot.tension_max
    t = lo + 0.1 * (hi - lo) if hold_tension is None else np.clip(float(hold_tension), lo, hi)
    act = list(robot.active_sliders)
    chains = [robot.slider_chains[j] for j in act]
    c = np.zeros(len(act)) if geometry is None else np.asarray(geometry.rail_projection)[chains]
    f = np.clip(c * t[chains], robot.slider_force_min[act], robot.slider_force_max[act])
    return np.concatenate([t, f])


# ======================================================================================================
# Allocation loop
# ======================================================================================================

@dataclass(frozen=True)
class AllocationOutput:
    """One command of :class:`AllocationLoop`.

    Attributes
    ----------
    command : ndarray, (m,)
        Actuator forces in ``names`` order (N), finite and inside the actuator bounds.
    names : tuple of str
        ``robot.actuator_names`` (cables, then active sliders).
    achieved : ndarray, (3,)
        Platform wrench ``J x`` in the frame of the request (N, N, N m).
    requested : ndarray, (3,)
    frame : str
        ``'world'`` or ``'platform'``.
    status : str
        ``'optimal'``, ``'infeasible_least_violation'``, ``'last_safe_command'`` or ``'safe_hold'``.
    solver : str
    solve_time : float
        Allocator wall time (s).
    slider_accel : ndarray, (k,)
        Desired slider accelerations that went into the equilibrium rows (m/s^2; 0 for non-active).
    n_cables : int
        Number of cables (the first entries of ``command``).
    message : str
        Why a fallback was used (empty otherwise).
    """

    command: np.ndarray
    names: tuple
    achieved: np.ndarray
    requested: np.ndarray
    frame: str
    status: str
    solver: str
    solve_time: float
    slider_accel: np.ndarray
    n_cables: int
    message: str = ''

    @property
    def tensions(self) -> np.ndarray:
        """Cable tensions (N), shape (n,)."""
        return self.command[:self.n_cables]

    @property
    def wrench_error(self) -> float:
        """``|achieved - requested|`` (Euclidean, mixed units)."""
        return float(np.linalg.norm(self.achieved - self.requested))


class AllocationLoop:
    r"""The per-command work of ``tension_allocator``, independent of ROS.

    Call :meth:`update_state` with every joint-state sample (forward kinematics, warm-started; the
    wrench Jacobian of the new configuration is computed there, outside the command path), then
    :meth:`command` with every wrench command.

    Slider holding: every active slider has a target, its measured position when it became active (or
    at the first state), or the value set by :meth:`set_slider_targets`. A hold reference moves from
    the previous target to the new one at ``hold.max_speed``; the desired acceleration
    ``a_des = clip(kp (s_ref - s) + kd (v_ref - v), +-a_max)`` goes into the slider-equilibrium rows
    ``F_j - c_i T_i = m_j a_j`` of the ``statics`` formulation (the ``paper`` formulation has no such
    rows; sliders are then held only by the wrench they produce).

    Attributes
    ----------
    TARGET_EXTRAPOLATION_S : float
        Longest time (s) a moving target is extrapolated by its velocity.
    WRENCH_LIMIT_FACTOR : float
        Requests beyond this many times the rig's force (sum of ``T_max``) or moment (that times the
        largest attachment radius) are scaled down to it before the solve (same direction, the answer is
        the least violation anyway); the status stays ``infeasible_least_violation``.

    Parameters
    ----------
    robot : Robot
    formulation : {'statics', 'paper'}
    solver : str
        Allocator backend (see :class:`~rcdpr_ros.core.allocation.TensionAllocator`).
    settings : AllocationSettings, optional
    hold : SliderHoldGains, optional
    hold_tension : float, optional
        Tension (N) of the safe hold command (default ``T_min + 10 %``).
    fk_tolerance : float
    """

    TARGET_EXTRAPOLATION_S = 0.05
    WRENCH_LIMIT_FACTOR = 10.0

    def __init__(self, robot: Robot, formulation: str = 'statics', solver: str = 'daqp',
                 settings: 'AllocationSettings | None' = None, hold: SliderHoldGains | None = None,
                 hold_tension: float | None = None, fk_tolerance: float = 1e-9):
        if formulation not in FORMULATIONS:
            raise ConfigError(f'formulation: {formulation!r} is not one of {FORMULATIONS}')
        self.robot = robot
        self.formulation = formulation
        from .allocation import AllocationSettings, TensionAllocator
        self.settings = settings or AllocationSettings()
        total = float(np.sum(robot.tension_max))
        radius = float(np.max(np.hypot(robot.attachments[0], robot.attachments[1])))
        self._force_limit = self.WRENCH_LIMIT_FACTOR * total
        self._moment_limit = self.WRENCH_LIMIT_FACTOR * total * max(radius, 1e-3)
        self.allocator = TensionAllocator(solver, self.settings)
        self.hold = hold or SliderHoldGains()
        self.hold_tension = hold_tension
        self.estimator = ConfigurationEstimator(robot, fk_tolerance)
        self.targets = np.full(robot.n_sliders, np.nan)       # s_t per slider (NaN: none yet)
        self.target_velocities = np.zeros(robot.n_sliders)    # v_t of moving targets (m/s)
        self.target_times = np.zeros(robot.n_sliders)         # when each target was set (s)
        self.reference = np.full(robot.n_sliders, np.nan)     # moving hold reference s_ref
        self.reference_velocity = np.zeros(robot.n_sliders)
        self._last_time: float | None = None
        self._jacobian: WrenchJacobian | None = None
        self._platform_matrix: np.ndarray | None = None
        self.last_safe: np.ndarray | None = None
        self.last_output: AllocationOutput | None = None

    # ----- configuration -------------------------------------------------------------------------
    @property
    def estimate(self) -> ConfigurationEstimate | None:
        return self.estimator.last

    @property
    def names(self) -> tuple:
        return self.robot.actuator_names

    def carry_state_from(self, other: 'AllocationLoop') -> None:
        """Go on where ``other`` (same robot, other settings) was: its estimate and Jacobian, slider
        targets with their motion (a settings change during a slider move keeps the move's
        feed-forward), and the last safe command and output."""
        self.estimator.last = other.estimator.last
        for name in ('targets', 'target_velocities', 'target_times', 'reference', 'reference_velocity'):
            setattr(self, name, getattr(other, name).copy())
        self._last_time, self.last_safe, self.last_output = other._last_time, other.last_safe, other.last_output
        if other.estimate is not None:
            self._build_jacobian(other.estimate)

    def set_robot(self, robot: Robot) -> None:
        """New slider statuses from the next command on (same rig).

        Sliders that become active take their current measured position as target; the previous
        command of the old layout is forgotten (the allocator starts from a fresh workspace).
        """
        old = self.robot.slider_status
        self.robot = robot
        self.estimator.set_robot(robot)
        est = self.estimator.last
        for j, (was, now) in enumerate(zip(old, robot.slider_status)):
            if now == ACTIVE and was != ACTIVE:
                self.targets[j] = est.sliders[j] if est is not None else np.nan
                self.reference[j] = self.targets[j]
                self.reference_velocity[j] = self.target_velocities[j] = 0.0
            elif now != ACTIVE:
                self.targets[j] = self.reference[j] = np.nan
                self.reference_velocity[j] = self.target_velocities[j] = 0.0
        self.last_safe = None
        if est is not None:
            self._build_jacobian(est)

    def set_slider_targets(self, names: Sequence[str], positions: Any, velocities: Any = None,
                           now: float = 0.0) -> list:
        """Set hold targets of active sliders (m), optionally moving at ``velocities`` (m/s).

        A moving target (the reference of a reconfiguration move) is extrapolated from ``now`` by its
        velocity for up to :attr:`TARGET_EXTRAPOLATION_S`, and its velocity is the feed-forward
        ``v_t`` of the hold law, so a slider follows a smooth reference between two target messages.

        Returns
        -------
        list of str
            One reason per entry that was not applied (unknown or not active slider, outside its
            travel, non-finite); the valid entries are applied.
        """
        r = self.robot
        pos = np.asarray(positions, dtype=float).reshape(-1)
        if len(names) != pos.shape[0]:
            return [f'{len(names)} names but {pos.shape[0]} positions']
        vel = np.zeros(pos.shape[0]) if velocities is None or len(velocities) == 0 else \
            np.asarray(velocities, dtype=float).reshape(-1)
        if vel.shape != pos.shape:
            return [f'{len(names)} names but {vel.shape[0]} velocities']
        problems = []
        index = {n: j for j, n in enumerate(r.slider_names)}
        for name, value, speed in zip(names, pos, vel):
            j = index.get(name)
            if j is None:
                problems.append(f'{name}: not a slider of {r.name} ({", ".join(r.slider_names)})')
            elif r.slider_status[j] != ACTIVE:
                problems.append(f'{name}: is {r.slider_status[j]}, only active sliders take targets')
            elif not (math.isfinite(value) and math.isfinite(speed)):
                problems.append(f'{name}: non-finite target {value} m, {speed} m/s')
            elif not r.slider_travel_min[j] <= value <= r.slider_travel_max[j]:
                problems.append(f'{name}: target {value:.4g} m outside its travel '
                                f'[{r.slider_travel_min[j]:g}, {r.slider_travel_max[j]:g}] m')
            else:
                self.targets[j] = float(value)
                self.target_velocities[j] = float(speed)
                self.target_times[j] = float(now)
                if not math.isfinite(self.reference[j]):
                    self.reference[j] = float(value)
        return problems

    def update_state(self, sliders: Any, lengths: Any, slider_velocities: Any = None,
                     stamp: float = 0.0) -> ConfigurationEstimate:
        """Forward kinematics of one joint-state sample; the Jacobian for the next commands.

        Raises
        ------
        KinematicsError, InputError, GeometryError
            The sample cannot be used; the previous configuration stays in force.
        """
        est = self.estimator.update(sliders, lengths, slider_velocities, None, stamp)  # no twist needed here
        for j in self.robot.active_sliders:
            if not math.isfinite(self.targets[j]):
                self.targets[j] = self.reference[j] = est.sliders[j]
        self._build_jacobian(est)
        return est

    def _build_jacobian(self, est: ConfigurationEstimate) -> None:
        jac = wrench_jacobian(self.robot, est.pose, est.sliders, formulation=self.formulation, frame='world')
        band = 1e-9 * (1.0 + np.maximum(np.abs(jac.lower), np.abs(jac.upper)))
        self._low_band, self._high_band = jac.lower - band, jac.upper + band
        c, s = math.cos(est.pose[2]), math.sin(est.pose[2])
        m = jac.matrix
        self._platform_matrix = np.ascontiguousarray(np.vstack([c * m[0] + s * m[1], -s * m[0] + c * m[1], m[2]]))
        self._jacobian = jac

    @property
    def jacobian(self) -> WrenchJacobian | None:
        """World-frame wrench Jacobian of the latest configuration."""
        return self._jacobian

    # ----- commands ------------------------------------------------------------------------------
    def slider_accelerations(self, now: float) -> np.ndarray:
        """Advance the hold references to ``now`` (s) and return ``a_des`` per slider (k,) (m/s^2).

        Scalar arithmetic per active slider (a handful): cheaper than numpy calls in the command path.
        """
        r, est, h = self.robot, self.estimator.last, self.hold
        acc = np.zeros(r.n_sliders)
        dt = 0.0 if self._last_time is None else min(max(now - self._last_time, 0.0), 0.1)
        self._last_time = now
        if est is None:
            return acc
        kp, kd, amax, vmax = h.kp, h.kd, h.max_accel, h.max_speed
        targets, refs, tvs, ttimes = self.targets, self.reference, self.target_velocities, self.target_times
        s_meas, v_meas = est.sliders, est.slider_velocities
        for j in r.active_sliders:
            t, ref, vt = float(targets[j]), float(refs[j]), float(tvs[j])
            if t != t:   # NaN: no target yet
                continue
            if vt != 0.0:
                age = min(max(now - float(ttimes[j]), 0.0), self.TARGET_EXTRAPOLATION_S)
                t = min(max(t + vt * age, float(r.slider_travel_min[j])), float(r.slider_travel_max[j]))
            if ref != ref:
                ref = t
            step = max(vmax, abs(vt)) * dt
            d = t - ref
            if abs(d) <= step + 1e-12:
                ref, vref = t, max(-vmax, min(vmax, vt))
            else:
                ref, vref = ref + math.copysign(step, d), math.copysign(vmax, d)
            refs[j] = ref
            self.reference_velocity[j] = vref
            a = kp * (ref - float(s_meas[j])) + kd * (vref - float(v_meas[j]))
            acc[j] = max(-amax, min(amax, a))
        return acc

    def command(self, wrench: Any, frame: str = 'world', now: float = 0.0) -> AllocationOutput:
        """Allocate one wrench command; never raises for numerical trouble.

        Parameters
        ----------
        wrench : array_like, (3,)
            Desired platform wrench (N, N, N m) in ``frame``.
        frame : {'world', 'platform', ''}
            ``''`` means world.
        now : float
            Time (s) for the slider hold references.

        Raises
        ------
        InputError
            ``frame`` is not one of :data:`COMMAND_FRAMES`, the wrench is malformed, or there is no
            configuration yet (no joint state received).
        """
        if frame not in COMMAND_FRAMES:
            raise InputError(f"frame: {frame!r} is not one of 'world', 'platform' or '' (world)")
        frame = frame or 'world'
        w = _vector(wrench, 'wrench', 3)
        jac = self._jacobian
        if jac is None:
            raise InputError('no configuration yet: waiting for joint_states')
        acc = self.slider_accelerations(now)
        matrix = jac.matrix if frame == 'world' else self._platform_matrix
        rhs = jac.equality_rhs(acc)
        names = jac.columns
        message = ''
        # A wrench far beyond anything the cables can produce gets the least violation of its direction:
        # scaled to WRENCH_LIMIT_FACTOR times the capacity first (huge magnitudes only slow the fallbacks).
        force, moment = math.hypot(w[0], w[1]), abs(w[2])
        excess = max(force / self._force_limit, moment / self._moment_limit)
        solve_w = w / excess if excess > 1.0 else w
        if excess > 1.0:
            message = f'wrench {excess:.3g} times beyond the limit of the rig, direction kept'
        t0 = time.perf_counter()
        try:
            x, status = self.allocator.solve_fast(matrix, solve_w, jac.lower, jac.upper, self.robot.n_cables,
                                                  jac.equality_matrix, rhs)
            solver = self.allocator.last_solver or self.allocator.solver
            message = '; '.join(m for m in (message, self.allocator.last_message) if m)
        except (RcdprError, ValueError, FloatingPointError) as exc:  # never let a bad solve through
            x, status, solver, message = None, 'infeasible_least_violation', 'none', f'allocation failed: {exc}'
        solve_time = time.perf_counter() - t0
        x, status, message = self._guard(x, status, message, jac)
        achieved = matrix @ x
        out = AllocationOutput(command=x, names=names, achieved=achieved, requested=w, frame=frame, status=status,
                               solver=solver, solve_time=solve_time, slider_accel=acc, n_cables=self.robot.n_cables,
                               message=message)
        self.last_output = out
        return out

    def _guard(self, x: np.ndarray | None, status: str, message: str, jac: WrenchJacobian) -> tuple:
        """Finite and inside the bounds, else the last safe command, else the safe hold."""
        lo, hi = jac.lower, jac.upper
        if x is not None and x.shape == lo.shape:
            # (NaN fails every comparison, so this also rejects non-finite entries)
            if bool(((x >= self._low_band) & (x <= self._high_band)).all()):
                np.maximum(x, lo, out=x)
                np.minimum(x, hi, out=x)
                self.last_safe = x
                return x, status, message
            what = 'not finite' if not np.all(np.isfinite(x)) else 'outside the bounds'
            message = (message + '; ' if message else '') + f'allocator answer {what}'
        elif x is not None:
            message = (message + '; ' if message else '') + 'allocator answer of the wrong size'
        if self.last_safe is not None and self.last_safe.shape == lo.shape:
            return self.last_safe.copy(), STATUS_LAST_SAFE, message
        x = np.minimum(np.maximum(hold_command(self.robot, jac.geometry, self.hold_tension), lo), hi)
        return x, STATUS_HOLD, message

    def safe_hold(self) -> np.ndarray:
        """The safe hold command at the latest configuration (``robot.actuator_names`` order)."""
        jac = self._jacobian
        return hold_command(self.robot, None if jac is None else jac.geometry, self.hold_tension)


# ======================================================================================================
# Pose control loop with reconfiguration
# ======================================================================================================

@dataclass(frozen=True)
class PoseControlSettings:
    """Settings of :class:`PoseControlLoop` (validated; ConfigError names the field).

    Attributes
    ----------
    gains : PoseGains
    formulation : {'statics', 'paper'}
    max_speed : ndarray, (3,)
        Peak reference speed ``(m/s, m/s, rad/s)`` of a move, > 0.
    min_duration : float
        Shortest move (s), >= 0.
    slider_speed : float
        Peak reference speed of a slider move (m/s), > 0.
    aws_usage : float
        Fraction (0, 1] of the available wrench set (scaled about its centre) the commanded wrench may
        use; the feedback part is scaled down to stay inside.
    margin_threshold : float
        Capacity margin at the goal (with the current sliders) below which the sliders are re-planned.
    margin_target : float
        Margin the planner aims for (``min_travel``), >= ``margin_threshold``.
    required : None or array_like (3,) / (2, 3)
        Required wrench set of the margins (platform frame).
    planner_budget : int
        Margin evaluations of one plan (> 0).
    min_gap : float
        Least gap between sliders sharing a rail (m), >= 0.
    aws_refresh_s : float
        Age (s) after which the available wrench set used for the saturation is recomputed, >= 0
        (0: every cycle); it changes slowly with the configuration.
    """

    gains: PoseGains
    formulation: str = 'statics'
    max_speed: Any = (0.25, 0.25, 0.5)
    min_duration: float = 0.5
    slider_speed: float = 0.15
    aws_usage: float = 0.8
    margin_threshold: float = 2.0
    margin_target: float = 4.0
    required: Any = None
    planner_budget: int = 1000
    min_gap: float = 0.1
    aws_refresh_s: float = 0.05

    def __post_init__(self) -> None:
        if not isinstance(self.gains, PoseGains):
            raise ConfigError(f'PoseControlSettings.gains: expected PoseGains, got {type(self.gains).__name__}')
        if self.formulation not in FORMULATIONS:
            raise ConfigError(f'PoseControlSettings.formulation: {self.formulation!r} is not one of {FORMULATIONS}')
        object.__setattr__(self, 'max_speed', _gains(self.max_speed, 'PoseControlSettings.max_speed', positive=True))
        for name, lo, hi in (('min_duration', 0.0, 3600.0), ('slider_speed', 1e-6, 100.0), ('aws_usage', 1e-6, 1.0),
                             ('margin_threshold', -1e9, 1e9), ('margin_target', -1e9, 1e9), ('min_gap', 0.0, 100.0),
                             ('aws_refresh_s', 0.0, 10.0)):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ConfigError(f'PoseControlSettings.{name}: must be in [{lo:g}, {hi:g}], '
                                  f'got {getattr(self, name)!r}')
            object.__setattr__(self, name, v)
        if self.margin_target < self.margin_threshold:
            raise ConfigError(f'PoseControlSettings.margin_target ({self.margin_target:g}) must be >= '
                              f'margin_threshold ({self.margin_threshold:g})')
        if int(self.planner_budget) <= 0:
            raise ConfigError(f'PoseControlSettings.planner_budget: must be > 0, got {self.planner_budget!r}')


@dataclass(frozen=True)
class GoalDecision:
    """What :meth:`PoseControlLoop.set_goal` decided.

    Attributes
    ----------
    accepted : bool
    reason : str
        Why the goal was rejected, or how it is reached.
    goal : ndarray, (3,)
    margin_current : float
        Capacity margin at the goal with the current sliders (``-inf``: a cable out of its length range).
    reconfigure : bool
        The sliders move (a plan was needed).
    slider_goal : ndarray, (k,)
        Slider coordinates at the end of the move (m).
    margin_planned : float
        Margin at the goal with ``slider_goal``.
    path_margin : float
        Smallest margin sampled along the chosen path.
    strategy : str
        ``'together'`` (pose and sliders move at once), ``'sliders_first'`` or ``'pose_first'``.
    duration : float
        Total duration of the reference (s).
    """

    accepted: bool
    reason: str
    goal: np.ndarray
    margin_current: float = float('nan')
    reconfigure: bool = False
    slider_goal: np.ndarray | None = None
    margin_planned: float = float('nan')
    path_margin: float = float('nan')
    strategy: str = ''
    duration: float = 0.0


@dataclass(frozen=True)
class ControlOutput:
    """One cycle of :class:`PoseControlLoop`.

    Attributes
    ----------
    wrench : ndarray, (3,)
        Commanded wrench, world frame (N, N, N m).
    feedforward, feedback : ndarray, (3,)
        Its parts before scaling; ``wrench = feedforward + scale * feedback``.
    scale : float
        Fraction of the feedback kept to stay in the available wrench set (scaled by ``aws_usage``
        about its centre; the whole set when the feed-forward alone is outside the scaled one; 1 when it
        is outside the whole set, where scaling cannot help).
    reference : ReferenceSample
    slider_targets : ndarray, (k,)
        Reference slider coordinates of this instant (m) (only meaningful for active sliders).
    slider_velocities : ndarray, (k,)
        Their reference velocities (m/s).
    error : ndarray, (3,)
        ``goal - pose`` (angle wrapped).
    """

    wrench: np.ndarray
    feedforward: np.ndarray
    feedback: np.ndarray
    scale: float
    reference: ReferenceSample
    slider_targets: np.ndarray
    slider_velocities: np.ndarray
    error: np.ndarray


class PoseControlLoop:
    r"""Pose controller of the suite: goals, reference moves, PD with feed-forward, reconfiguration.

    A new goal is checked (platform inside the frame, cable lengths, capacity margin at the goal with
    the current sliders). When that margin is below ``margin_threshold`` the reconfiguration planner
    (:func:`~rcdpr_ros.core.reconfiguration.plan_sliders`, least travel to ``margin_target``, only the
    active sliders move) chooses new slider coordinates; a goal that no admissible slider placement
    makes wrench-feasible is rejected. The move is a minimum-jerk reference in ``(x, y, phi, s)``; of
    three strategies (pose and sliders together, sliders first, pose first) the one with the largest
    smallest capacity margin along the path is used.

    Each cycle (:meth:`step`) returns the PD wrench with feed-forward, its feedback part scaled so the
    command stays inside the available wrench set (``aws_usage``), and the slider reference, which the
    node publishes as ``slider_targets``.
    """

    PATH_SAMPLES = 11

    def __init__(self, robot: Robot, settings: PoseControlSettings):
        self.robot = robot
        self.settings = settings
        self.goal: np.ndarray | None = None
        self.decision: GoalDecision | None = None
        self._segments: list = []
        self._start_time = 0.0
        self._aws: tuple | None = None     # (time, A, b, b_scaled) of the saturation

    def set_robot(self, robot: Robot) -> None:
        """New slider statuses (same rig); the running move continues."""
        self.robot = robot
        self._aws = None

    def set_settings(self, settings: PoseControlSettings) -> None:
        self.settings = settings
        self._aws = None

    def _halfspaces(self, pose: np.ndarray, sliders: np.ndarray, now: float) -> tuple:
        """``(A, b, b_scaled)`` of the AWS at the current configuration, refreshed every ``aws_refresh_s``."""
        from .aws import aws_generators
        st = self.settings
        cached = self._aws
        if cached is not None and 0.0 <= now - cached[0] < st.aws_refresh_s:
            return cached[1:]
        gens, lo, hi, _ = aws_generators(self.robot, pose, sliders, st.formulation, 'world')
        A, b = zonotope_halfspaces(gens, lo, hi)
        centre = A @ (gens @ (0.5 * (lo + hi))) if A.shape[0] else np.zeros(0)
        scaled = centre + st.aws_usage * (b - centre)
        self._aws = (float(now), A, b, scaled)
        return A, b, scaled

    # ----- goals ---------------------------------------------------------------------------------
    def _margins(self, poses: np.ndarray, sliders: np.ndarray) -> np.ndarray:
        from .reconfiguration import configuration_margin
        return configuration_margin(self.robot, poses, sliders, self.settings.formulation, self.settings.required)

    def check_goal(self, goal: Any) -> str | None:
        """Reason a goal is not acceptable regardless of the sliders (outside the frame), or None."""
        from .workspace import platform_inside_frame
        g = _vector(goal, 'goal', 3)
        if not bool(platform_inside_frame(self.robot, g)):
            fw, fh = self.robot.frame_size
            return (f'goal ({g[0]:.3f}, {g[1]:.3f}, {g[2]:.3f}): the platform '
                    f'({self.robot.platform.width:g} m x {self.robot.platform.height:g} m) does not fit inside '
                    f'the {fw:g} m x {fh:g} m frame at this pose')
        return None

    def set_goal(self, goal: Any, pose: Any, sliders: Any, now: float) -> GoalDecision:
        """Plan the move from the current configuration to ``goal``; returns the decision.

        A rejected goal leaves the running move (or hold) unchanged.
        """
        from .reconfiguration import plan_sliders
        st, r = self.settings, self.robot
        g = _vector(goal, 'goal', 3).copy()
        p0 = _vector(pose, 'pose', 3)
        s0 = _vector(sliders, 'sliders', r.n_sliders)
        g[2] = float(wrap_angle(g[2]))
        reason = self.check_goal(g)
        if reason is not None:
            return GoalDecision(False, reason, g)
        margin_now = float(self._margins(g, s0))
        s_goal, margin_goal, reconfigure = s0.copy(), margin_now, False
        active = [r.slider_names[j] for j in r.active_sliders]
        if margin_now < st.margin_threshold and active:
            plan = plan_sliders(r, g, s0, st.formulation, st.required, objective='min_travel',
                                target_margin=st.margin_target, budget=int(st.planner_budget), movable=active,
                                min_gap=st.min_gap)
            if plan.margin > margin_now:
                s_goal, margin_goal, reconfigure = np.asarray(plan.sliders, dtype=float), float(plan.margin), True
        # wrench closure for the default zero required wrench (a margin of 0 there only says that slack
        # cables give the zero wrench); margin >= -tol for a required box
        threshold = robot_feasibility_threshold(r, st.required)
        if not margin_goal >= threshold:
            what = ('with the current sliders' if not active
                    else f'for any placement of {", ".join(active)} the planner found')
            return GoalDecision(False, f'goal ({g[0]:.3f}, {g[1]:.3f}, {g[2]:.3f}) is not wrench-feasible {what}: '
                                f'capacity margin {margin_goal:.3g} < {threshold:.3g} (current sliders '
                                f'{margin_now:.3g})', g, margin_current=margin_now, margin_planned=margin_goal)
        # The angle moves the short way round.
        g_cont = g.copy()
        g_cont[2] = p0[2] + float(wrap_angle(g[2] - p0[2]))
        q0 = np.concatenate([p0, s0])
        q_mid_s = np.concatenate([p0, s_goal])
        q_mid_p = np.concatenate([g_cont, s0])
        q1 = np.concatenate([g_cont, s_goal])
        options = {'together': [(q0, q1)]}
        if reconfigure:
            options['sliders_first'] = [(q0, q_mid_s), (q_mid_s, q1)]
            options['pose_first'] = [(q0, q_mid_p), (q_mid_p, q1)]
        best = None
        for name, legs in options.items():
            lam = np.linspace(0.0, 1.0, self.PATH_SAMPLES)
            pts = np.concatenate([a + lam[:, None] * (b - a) for a, b in legs])
            worst = float(np.min(self._margins(pts[:, :3], pts[:, 3:])))
            if best is None or worst > best[1] + 1e-9:
                best = (name, worst, legs)
        name, worst, legs = best
        if not worst >= threshold:    # feasible at both ends, not on the way: the move would saturate
            return GoalDecision(False, f'goal ({g[0]:.3f}, {g[1]:.3f}, {g[2]:.3f}): every planned path leaves the '
                                f'wrench-feasible set (smallest capacity margin along the best path, {name}: '
                                f'{worst:.3g} < {threshold:.3g}); send an intermediate goal first', g,
                                margin_current=margin_now, reconfigure=reconfigure, slider_goal=s_goal,
                                margin_planned=margin_goal, path_margin=worst, strategy=name)
        vmax = np.concatenate([st.max_speed, np.full(r.n_sliders, st.slider_speed)])
        self._segments = [MinimumJerkMove.plan(a, b, vmax, st.min_duration) for a, b in legs]
        self._start_time = float(now)
        self.goal = g
        duration = sum(m.duration for m in self._segments)
        how = (f'sliders re-planned ({name}): margin {margin_now:.3g} -> {margin_goal:.3g}' if reconfigure
               else f'current sliders: margin {margin_now:.3g}')
        self.decision = GoalDecision(True, how, g, margin_current=margin_now, reconfigure=reconfigure,
                                     slider_goal=s_goal, margin_planned=margin_goal, path_margin=worst,
                                     strategy=name, duration=duration)
        return self.decision

    def hold(self, pose: Any, sliders: Any, now: float) -> None:
        """Hold ``pose`` (no move) with the sliders where they are, e.g. at start-up."""
        p = _vector(pose, 'pose', 3)
        s = _vector(sliders, 'sliders', self.robot.n_sliders)
        q = np.concatenate([p, s])
        self._segments = [MinimumJerkMove(q, q.copy(), 0.0)]
        self._start_time = float(now)
        self.goal = p.copy()
        self.decision = GoalDecision(True, 'holding the start pose', p.copy(), slider_goal=s.copy(),
                                     strategy='hold')

    @property
    def active(self) -> bool:
        """A goal or hold pose is set."""
        return bool(self._segments)

    def reference(self, now: float) -> tuple:
        """Reference ``(pose sample, slider positions (k,), slider velocities (k,))`` at ``now``."""
        t = float(now) - self._start_time
        for seg in self._segments:
            if t < seg.duration:
                q, dq, ddq = seg.sample(t)
                break
            t -= seg.duration
        else:
            q, dq, ddq = self._segments[-1].sample(math.inf)
        done = float(now) - self._start_time >= sum(s.duration for s in self._segments)
        ref = ReferenceSample(pose=q[:3].copy(), twist=dq[:3].copy(), accel=ddq[:3].copy(), done=done)
        return ref, q[3:].copy(), dq[3:].copy()

    # ----- cycle ---------------------------------------------------------------------------------
    def step(self, pose: Any, twist: Any, sliders: Any, now: float, integral: Any = None) -> ControlOutput:
        """Wrench command of this cycle (world frame).

        Raises
        ------
        InputError
            No goal or hold pose set, or malformed inputs.
        """
        if not self._segments:
            raise InputError('no goal: call set_goal or hold first')
        st, r = self.settings, self.robot
        p = _vector(pose, 'pose', 3)
        s = _vector(sliders, 'sliders', r.n_sliders)
        ref, s_ref, v_ref = self.reference(now)
        pd = pd_wrench(r, p, twist, ref, st.gains, integral)
        A, b, shrunk = self._halfspaces(p, s, now)
        scale = 1.0
        if A.shape[0]:
            # Keep inside the scaled set; if the feed-forward alone is outside it, inside the whole set;
            # if it is outside that too, scaling cannot help: the allocator gives the least violation.
            for bound in (shrunk, b):
                if np.all(A @ pd.feedforward <= bound):
                    scale = scale_into_halfspaces(pd.feedforward, pd.feedback, A, bound)
                    break
        wrench = pd.feedforward + scale * pd.feedback
        err = pose_error(self.goal, p) if self.goal is not None else np.zeros(3)
        return ControlOutput(wrench=wrench, feedforward=pd.feedforward, feedback=pd.feedback, scale=scale,
                             reference=ref, slider_targets=s_ref, slider_velocities=v_ref, error=err)
