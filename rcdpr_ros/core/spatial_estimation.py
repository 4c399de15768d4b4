r"""Configuration estimation of a spatial (6-DOF) robot: the spatial counterpart of :mod:`.estimation`.

:class:`SpatialConfigurationEstimator` has the interface of
:class:`~rcdpr_ros.core.estimation.ConfigurationEstimator` (``update``, ``set_robot``, ``last``,
``tolerance``) and returns the same :class:`~rcdpr_ros.core.estimation.ConfigurationEstimate`, with
poses ``(x, y, z, rx, ry, rz)`` (m, rotation vector in rad, world frame) and twists
``(v_x, v_y, v_z, w_x, w_y, w_z)`` (velocity of the platform origin and angular velocity, world frame,
m/s and rad/s).

Why a subclass that overrides ``update`` rather than one generic estimator: the planar fast path is a
Gauss-Newton on ``(x, y, phi)`` with an angle wrap, tuned and mutation-tested for the planar robots; the
spatial update lives on SE(3) (``p <- p + v``, ``R <- exp([w]) R``). The subclass shares the sample
checks (slider travel, positive lengths), the warm-start state and ``set_robot``; every planar answer
stays byte-identical, and the node picks the class by ``robot.dof``.

Per sample: a plain Gauss-Newton on SE(3) warm-started from the last pose (at most
:attr:`SpatialConfigurationEstimator.FAST_ITERATIONS` steps, stopping when the twist step is below
``tolerance``; least squares, so 8 inconsistent lengths still give the best-fit pose); when it does not
converge to the residual limit, :func:`~rcdpr_ros.core.se3.forward_kinematics` (Levenberg-Marquardt
from the warm start, then from its grid of cold starts). The twist is the least-squares solution of
``l_dot = J_l V + J_s s_dot`` (:func:`spatial_twist_from_joint_rates`).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .argcheck import as_vector
from .errors import KinematicsError
from .estimation import ConfigurationEstimate, ConfigurationEstimator, _twist_from_geometry
from .se3 import (SpatialGeometry, forward_kinematics, length_jacobian_from_geometry, point_cable_geometry,
                  pose_vector, rotation_of_rotvec, spatial_geometry)
from .spatial import SpatialRobot

__all__ = ['SpatialConfigurationEstimator', 'spatial_twist_from_joint_rates']


def spatial_twist_from_joint_rates(robot: SpatialRobot, pose: Any, sliders: Any, length_rates: Any,
                                   slider_rates: Any = None) -> np.ndarray:
    r"""Platform twist (6,) from cable length rates (n,) and slider velocities (k,) (least squares).

    ``l_dot_i = -u_i . v - (R b_i x u_i) . w + c_i s_dot_j`` (``c_i = u_i . d_i``); with ``n >= 6``
    cables ``V = (v, w)`` (world frame, m/s and rad/s) is the least-squares solution.
    """
    g = spatial_geometry(robot, pose, sliders)
    ldot = as_vector(length_rates, 'length_rates', robot.n_cables)
    sdot = None if slider_rates is None else as_vector(slider_rates, 'slider_rates', robot.n_sliders)
    return _twist_from_geometry(robot, g, ldot, sdot, length_jacobian_from_geometry)


class SpatialConfigurationEstimator(ConfigurationEstimator):
    """Forward kinematics on SE(3) warm-started from the previous estimate, plus the least-squares twist.

    Parameters
    ----------
    robot : SpatialRobot
    tolerance : float
        Twist step (m / rad) at which the Gauss-Newton iterations stop, > 0.
    residual_limit : float, optional
        Largest acceptable cable-length residual (m); default ``1e-6 + 1e-3 max(l)``.
    initial_pose : array_like (6,), optional
        Starting guess of the first solve (the frame-box centre grid of
        :func:`~rcdpr_ros.core.se3.default_starts` by default).
    """

    FAST_ITERATIONS = 6

    def __init__(self, robot: SpatialRobot, tolerance: float = 1e-9, residual_limit: float | None = None,
                 initial_pose: Any = None):
        super().__init__(robot, tolerance, residual_limit)
        self._initial = None if initial_pose is None else as_vector(initial_pose, 'initial_pose', 6)

    def _limit(self, lengths: np.ndarray) -> float:
        return self.residual_limit if self.residual_limit is not None else 1e-6 + 1e-3 * float(np.max(lengths))

    def update(self, sliders: Any, lengths: Any, slider_velocities: Any = None, length_rates: Any = None,
               stamp: float = 0.0) -> ConfigurationEstimate:
        """Estimate the configuration of one joint-state sample (see the class docstring).

        Raises
        ------
        KinematicsError
            Forward kinematics did not reach the residual limit (the previous estimate stays the warm start).
        InputError
            Wrong sizes, non-finite values, a slider off its rail, a length <= 0.
        """
        r = self.robot
        s, l_meas = self._checked_sample(sliders, lengths)
        limit = self._limit(l_meas)
        start = self.last.pose if self.last is not None else self._initial
        fast = self._warm_gauss_newton(l_meas, s, start, limit) if start is not None else None
        if fast is not None:
            pose, residual, iterations, g = fast
        else:
            fk = forward_kinematics(r, l_meas, s, initial_pose=start, tolerance=max(self.tolerance, 1e-12))
            if not fk.residual <= limit:
                raise KinematicsError(f'forward_kinematics: best residual {fk.residual:.3g} m above the limit '
                                      f'{limit:.3g} m after {fk.starts_tried} start(s)', residual=fk.residual,
                                      iterations=fk.iterations)
            pose, residual, iterations = fk.pose, fk.residual, fk.iterations
            g = spatial_geometry(r, pose, s)
        sv = np.zeros(r.n_sliders) if slider_velocities is None else \
            as_vector(slider_velocities, 'slider_velocities', r.n_sliders)
        if length_rates is None:
            twist = np.zeros(6)
        else:
            twist = _twist_from_geometry(r, g, as_vector(length_rates, 'length_rates', r.n_cables), sv,
                                         length_jacobian_from_geometry)
        self.last = ConfigurationEstimate(pose=pose, twist=twist, sliders=s, slider_velocities=sv,
                                          residual=residual, iterations=iterations, stamp=float(stamp))
        return self.last

    def _warm_gauss_newton(self, lengths: np.ndarray, sliders: np.ndarray, start: np.ndarray,
                           limit: float) -> tuple | None:
        """Gauss-Newton on SE(3) from ``start``: ``(pose, residual, iterations, geometry)`` or ``None``.

        Without pulleys the iterations run on :func:`~rcdpr_ros.core.se3.point_cable_geometry` (no pose
        conversions); with pulleys on :func:`~rcdpr_ros.core.se3.spatial_geometry`.
        """
        r = self.robot
        fast = not r.has_pulleys

        def geometry(p: np.ndarray, rot: np.ndarray) -> SpatialGeometry:
            return point_cable_geometry(r, p, rot, sliders) if fast else \
                spatial_geometry(r, pose_vector(p, rot), sliders)

        try:
            p, rot = np.array(start[:3], dtype=float), rotation_of_rotvec(start[3:6])
            g = geometry(p, rot)
        except Exception:  # noqa: BLE001 - a degenerate warm start: the damped solver decides
            return None
        for it in range(1, self.FAST_ITERATIONS + 1):
            jac = length_jacobian_from_geometry(g)
            try:
                step = np.linalg.solve(jac.T @ jac, -(jac.T @ (g.lengths - lengths)))
            except np.linalg.LinAlgError:
                return None
            p = p + step[:3]
            rot = rotation_of_rotvec(step[3:]) @ rot
            if not np.all(np.isfinite(p)):
                return None
            try:
                g = geometry(p, rot)
            except Exception:  # noqa: BLE001
                return None
            if float(np.max(np.abs(step))) < self.tolerance:
                residual = float(np.max(np.abs(g.lengths - lengths)))
                return None if residual > limit else (pose_vector(p, rot), residual, it, g)
        return None
