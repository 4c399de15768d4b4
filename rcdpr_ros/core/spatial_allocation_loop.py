r"""The per-command work of ``tension_allocator`` for a spatial (6-DOF) robot.

:class:`SpatialAllocationLoop` is an :class:`~rcdpr_ros.core.allocation_loop.AllocationLoop`: the same slider
targets and hold law (:meth:`~rcdpr_ros.core.allocation_loop.AllocationLoop.slider_accelerations`), the
same **one** output guard (:meth:`~rcdpr_ros.core.allocation_loop.AllocationLoop.guard`: finite and
inside the actuator bounds, else the last safe command, else the safe hold), the same
:class:`~rcdpr_ros.core.allocation.TensionAllocator` and the same
:class:`~rcdpr_ros.core.allocation_loop.AllocationOutput`. What differs is overridden:

* the configuration: :class:`~rcdpr_ros.core.spatial_estimation.SpatialConfigurationEstimator` and the
  6 x m wrench Jacobian with slider rows (:func:`~rcdpr_ros.core.spatial_statics.spatial_wrench_jacobian`);
* the command: a wrench ``(f_x, f_y, f_z, m_x, m_y, m_z)`` (N, N m about the platform origin) in the
  world or the platform frame (the platform frame rotates both halves of the rows by ``R^T``);
* the slider rows' right-hand side carries the carriage weight along the rail and the rail's viscous
  friction at the measured slider velocity, ``F_j - c_i T_i = m_j (a_j - g . d_i) + b_j v_j`` (``b_j`` the
  slider's ``damping``; without it a carriage lags its moving target by ``b_j v / kp``, centimetres on the
  pillar rails of ``spatial_8prpr``); the weight and the safe hold are the planar loop's
  (:meth:`~rcdpr_ros.core.wrench.WrenchJacobian.equality_rhs`, :func:`~rcdpr_ros.core.allocation_loop.hold_command`).

Why a subclass and not a generic planar loop: the planar command path is a tuned hot path on
:class:`~rcdpr_ros.core.wrench.WrenchKernel` (3-row scalar code, byte-compared against the reference
solve); the spatial path uses ``solve_fast`` on the 6 x m matrix. The subclass leaves the planar code
unchanged except for one hook (``_safe_hold``), so planar answers are byte-identical.
"""
from __future__ import annotations

import math
import numpy as np

from .allocation import AllocationSettings
from .allocation_loop import AllocationLoop, SliderHoldGains
from .argcheck import as_vector
from .estimation import ConfigurationEstimate
from .spatial import SpatialRobot
from .spatial_estimation import SpatialConfigurationEstimator
from .spatial_statics import check_formulation, spatial_wrench_jacobian
from .wrench import carriage_gravity, slider_equality_rows

__all__ = ['SpatialAllocationLoop']


class SpatialAllocationLoop(AllocationLoop):
    """:class:`~rcdpr_ros.core.allocation_loop.AllocationLoop` for a spatial robot (see the module docstring).

    Parameters are those of the planar loop; ``formulation`` must be ``'statics'``. :meth:`command` is
    the planar one with a 6-vector request (N, N, N, N m, N m, N m) in ``'world'`` or ``'platform'``.
    """

    _check_wrench = staticmethod(lambda wrench: as_vector(wrench, 'wrench', 6))

    def __init__(self, robot: SpatialRobot, formulation: str = 'statics', solver: str = 'daqp',
                 settings: AllocationSettings | None = None, hold: SliderHoldGains | None = None,
                 hold_tension: float | None = None, fk_tolerance: float = 1e-9):
        check_formulation(formulation)
        super().__init__(robot, formulation, solver, settings, hold, hold_tension, fk_tolerance)

    _estimator_class = SpatialConfigurationEstimator
    _planar_kernel = False

    @staticmethod
    def _attachment_radius(robot: SpatialRobot) -> float:
        """Largest distance of an attachment point from the platform origin (m)."""
        return float(np.max(np.linalg.norm(robot.attachments, axis=0)))

    def _use_robot(self, robot: SpatialRobot) -> None:
        super()._use_robot(robot)   # bounds and guard bands (no planar kernel)
        # the slider rows' constants, m_j (a_j - g . d_j) + b_j v_j: rows, masses, gravity and damping
        _, _, rows, mass = slider_equality_rows(robot, np.zeros(robot.n_cables))
        sl = np.array(rows, dtype=int)
        damping = np.array([robot.chains[i].slider.damping for i in robot.slider_chains], dtype=float)
        self._rows = sl
        self._row_mass = np.array(mass, dtype=float)
        self._row_gravity = carriage_gravity(robot)[sl] if sl.size else np.zeros(0)
        self._row_damping = (self._row_mass > 0) * damping[sl] if sl.size else np.zeros(0)

    def _build_jacobian(self, est: ConfigurationEstimate) -> None:
        self._jacobian = spatial_wrench_jacobian(self.robot, est.pose, est.sliders, frame='world')
        rt = self._jacobian.geometry.rotation.T     # platform-frame rows, ready for the planar command path
        m = self._jacobian.matrix
        self._platform_matrix = np.vstack([rt @ m[:3], rt @ m[3:]])

    def _allocate(self, matrix: np.ndarray, w: np.ndarray, acc: np.ndarray, frame: str) -> tuple:
        """``(x, status, solver, message)`` for ``w`` (6,), the slider rows fed by ``acc`` (k,) and the
        carriage weights; a request far beyond the rig's capacity is scaled down first (direction kept)."""
        excess = max(math.sqrt(float(w[:3] @ w[:3])) / self._force_limit,
                     math.sqrt(float(w[3:] @ w[3:])) / self._moment_limit)
        message = f'wrench {excess:.3g} times beyond the limit of the rig, direction kept' if excess > 1.0 else ''
        jac = self._jacobian
        sl = self._rows
        rhs = np.zeros(0)
        if sl.size:     # jac.equality_rhs(acc), m_j (a_j - g . d_i) (0 on passive rows), plus b_j v_j on active ones
            v = self.estimator.last.slider_velocities
            rhs = self._row_mass * (acc[sl] - self._row_gravity) + self._row_damping * v[sl]
        alloc = self.allocator
        x, status = alloc.solve_fast(matrix, w / excess if excess > 1.0 else w, self._lower, self._upper,
                                     self.robot.n_cables, jac.equality_matrix, rhs)
        last = alloc.last_message
        note = message + '; ' + last if message and last else message or last
        return x, status, alloc.last_solver or alloc.solver, note
