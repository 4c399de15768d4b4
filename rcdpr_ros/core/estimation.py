r"""Configuration estimation of ``model_node`` (and of ``tension_allocator``'s own state), as plain numpy.

:class:`ConfigurationEstimator` runs the forward kinematics of every joint-state sample (cable lengths
and slider coordinates), warm-started from the last estimate, and the least-squares platform twist
from the joint rates (``l_dot = J_l twist + J_s s_dot``, :func:`twist_from_joint_rates`). Poses are
``(x, y, phi)`` (m, m, rad) and twists ``(v_x, v_y, omega)`` (m/s, m/s, rad/s), world frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .argcheck import as_vector
from .errors import ConfigError, InputError, KinematicsError
from .kinematics import cable_geometry, forward_kinematics, wrap_angle
from .robot import Robot

__all__ = ['ConfigurationEstimate', 'ConfigurationEstimator', 'twist_from_joint_rates']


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
    ldot = as_vector(length_rates, 'length_rates', robot.n_cables)
    sdot = None if slider_rates is None else as_vector(slider_rates, 'slider_rates', robot.n_sliders)
    return _twist_from_geometry(robot, g, ldot, sdot)


def _length_jacobian(g: Any) -> np.ndarray:
    """``dl/dpose`` (n, 3) of one cable geometry: ``(-u_x, -u_y, -m)`` per cable (see
    :func:`~rcdpr_ros.core.kinematics.length_jacobian`, which builds the geometry itself)."""
    jac = np.empty((g.lengths.shape[-1], 3))
    jac[:, 0], jac[:, 1], jac[:, 2] = -g.directions[0], -g.directions[1], -g.moments
    return jac


def _twist_from_geometry(robot: Robot, g: Any, ldot: np.ndarray, sdot: np.ndarray | None,
                         length_jacobian: Callable[[Any], np.ndarray] = _length_jacobian) -> np.ndarray:
    """Least-squares twist from length rates ``ldot`` (n,) and slider rates ``sdot`` (k,); planar by default,
    spatial with :func:`~rcdpr_ros.core.se3.length_jacobian_from_geometry` as ``length_jacobian``."""
    rhs = ldot.copy()
    if robot.n_sliders and sdot is not None:
        chains = list(robot.slider_chains)
        rhs[chains] -= g.rail_projection[chains] * sdot
    # least squares: every robot has at least DOF + 1 = 4 cables (the loader refuses fewer), so the
    # system is over-determined
    twist, *_ = np.linalg.lstsq(length_jacobian(g), rhs, rcond=None)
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
        self._initial = None if initial_pose is None else as_vector(initial_pose, 'initial_pose', 3)
        self.last: ConfigurationEstimate | None = None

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
        s, l_meas = self._checked_sample(sliders, lengths)
        start = self.last.pose if self.last is not None else self._initial
        fast = self._warm_gauss_newton(l_meas, s, start) if start is not None else None
        if fast is not None:
            pose, residual, iterations, g = fast
        else:
            try:
                fk = forward_kinematics(r, l_meas, s, initial_pose=start, tolerance=self.tolerance,
                                        residual_limit=self.residual_limit)
            except KinematicsError:
                if start is None:
                    raise
                # a bad warm start (e.g. after a jump): retry once from a cold start (orientation scan)
                fk = forward_kinematics(r, l_meas, s, initial_pose=None, tolerance=self.tolerance,
                                        residual_limit=self.residual_limit)
            pose, residual, iterations, g = fk.pose, fk.residual, fk.iterations, None
        sv = np.zeros(r.n_sliders) if slider_velocities is None else \
            as_vector(slider_velocities, 'slider_velocities', r.n_sliders)
        if length_rates is None:
            twist = np.zeros(3)
        elif g is None:
            twist = twist_from_joint_rates(r, pose, s, length_rates, sv)
        else:
            twist = _twist_from_geometry(r, g, as_vector(length_rates, 'length_rates', r.n_cables), sv)
        self.last = ConfigurationEstimate(pose=pose, twist=twist, sliders=s, slider_velocities=sv,
                                          residual=residual, iterations=iterations, stamp=float(stamp))
        return self.last

    def _checked_sample(self, sliders: Any, lengths: Any) -> tuple:
        """``(sliders (k,), lengths (n,))`` of a sample; InputError for a slider off its rail or a length <= 0."""
        r = self.robot
        s = as_vector(sliders, 'sliders', r.n_sliders)
        off = (s < r.slider_travel_min - self.TRAVEL_TOLERANCE) | (s > r.slider_travel_max + self.TRAVEL_TOLERANCE)
        if np.any(off):
            j = int(np.argmax(off))
            raise InputError(f'sliders[{j}] ({r.slider_names[j]}): {s[j]:.6g} m is outside its travel '
                             f'[{r.slider_travel_min[j]:g}, {r.slider_travel_max[j]:g}] m')
        l_meas = as_vector(lengths, 'lengths', r.n_cables)
        if np.any(l_meas <= 0):
            raise InputError(f'lengths: must be > 0, got {l_meas.tolist()}')
        return s, l_meas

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
            jac = _length_jacobian(g)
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
