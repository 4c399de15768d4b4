r"""The per-command work of ``tension_allocator`` as plain numpy: slider hold, allocation, output guard.

Wrenches are ``(f_x, f_y, m_z)`` (N, N, N m) in the world or platform frame; actuator commands are
cable tensions then active slider forces (``robot.actuator_names`` order, N).

Pieces
------
* :class:`SliderHoldGains` and :func:`slider_hold_acceleration`:
  ``a_des = clip(kp (s_t - s) + kd (v_t - v), +-a_max)``, the desired acceleration that goes into the
  slider-equilibrium rows of the allocation.
* :func:`hold_command` (the safe hold) and :func:`command_in_layout` (the layouts a driver expects).
* :class:`AllocationLoop`: slider targets and the hold law, the wrench Jacobian of each new
  configuration (:class:`~rcdpr_ros.core.wrench.WrenchKernel` for the ``statics`` formulation), the
  persistent DAQP allocator (:class:`~rcdpr_ros.core.allocation.TensionAllocator`, its
  ``solve_kernel`` path for world-frame commands) and **the** output guard of the suite
  (:meth:`AllocationLoop.guard`): every command finite and inside the actuator bounds, else the last
  safe command, else the safe hold.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .allocation import STATUS_INFEASIBLE, AllocationSettings, TensionAllocator
from .argcheck import as_vector
from .errors import ConfigError, InputError
from .estimation import ConfigurationEstimate, ConfigurationEstimator
from .robot import ACTIVE, Robot
from .sim import HOLD_FRACTION
from .wrench import (FORMULATIONS, WrenchJacobian, WrenchKernel, carriage_weight, rotate_wrench_rows,
                     wrench_jacobian)

__all__ = ['SliderHoldGains', 'slider_hold_acceleration', 'hold_command', 'command_in_layout',
           'AllocationOutput', 'AllocationLoop', 'COMMAND_FRAMES', 'STATUS_HOLD', 'STATUS_LAST_SAFE']

#: Frames a wrench command may be expressed in ('' means world).
COMMAND_FRAMES = ('world', 'platform', '')
#: Output statuses of :class:`AllocationLoop` besides the allocator's own.
STATUS_LAST_SAFE = 'last_safe_command'
STATUS_HOLD = 'safe_hold'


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
    v = as_vector(values, 'values', len(robot.actuator_names))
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
    every active slider force balancing its cable's rail pull and its carriage's weight along the rail,
    ``F_j = c_i T_i - m_j (g . d_j)`` clamped to its limits (so the carriage does not accelerate);
    ``c_i = 0`` without a geometry.
    """
    lo, hi = robot.tension_min, robot.tension_max
    t = lo + HOLD_FRACTION * (hi - lo) if hold_tension is None else np.clip(float(hold_tension), lo, hi)
    act = list(robot.active_sliders)
    chains = [robot.slider_chains[j] for j in act]
    c = np.zeros(len(act)) if geometry is None else np.asarray(geometry.rail_projection)[chains]
    weight = carriage_weight(robot, act)
    f = np.clip(c * t[chains] - weight, robot.slider_force_min[act], robot.slider_force_max[act])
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


def _finite_wrench(wrench: Any) -> np.ndarray:
    """A wrench command as a float array (3,): a finite float64 array of that shape is taken as it is
    (the command path's case, one sum checks it), anything else goes through :func:`as_vector`."""
    if type(wrench) is np.ndarray and wrench.shape == (3,) and wrench.dtype == np.float64:
        fx, fy, mz = wrench.tolist()
        total = fx + fy + mz
        if total - total == 0.0:        # NaN and inf fail
            return wrench.copy()
    return as_vector(wrench, 'wrench', 3)


class AllocationLoop:
    r"""The per-command work of ``tension_allocator``, independent of ROS.

    Call :meth:`update_state` with every joint-state sample (forward kinematics, warm-started; the
    wrench Jacobian of the new configuration is computed there, outside the command path), then
    :meth:`command` with every wrench command.

    With the ``statics`` formulation the Jacobian lives in a :class:`~rcdpr_ros.core.wrench.WrenchKernel`
    (world frame) and a world-frame command is allocated by
    :meth:`~rcdpr_ros.core.allocation.TensionAllocator.solve_kernel` on its buffers (the answers of
    ``wrench_jacobian`` + ``solve_fast`` to round-off, tested); platform-frame commands and the
    ``paper`` formulation use ``solve_fast`` on the rotated or reference matrix.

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
    #: The request check of :meth:`command` (a 3-vector here; the spatial loop takes 6).
    _check_wrench = staticmethod(_finite_wrench)
    #: The estimator of the joint states (the spatial loop uses the SE(3) one).
    _estimator_class = ConfigurationEstimator
    #: Whether the robot-specialised planar ``WrenchKernel`` serves the statics formulation.
    _planar_kernel = True

    @staticmethod
    def _attachment_radius(robot: Robot) -> float:
        """Largest distance of an attachment point from the platform origin (m)."""
        return float(np.max(np.hypot(robot.attachments[0], robot.attachments[1])))

    def __init__(self, robot: Robot, formulation: str = 'statics', solver: str = 'daqp',
                 settings: AllocationSettings | None = None, hold: SliderHoldGains | None = None,
                 hold_tension: float | None = None, fk_tolerance: float = 1e-9):
        if formulation not in FORMULATIONS:
            raise ConfigError(f'formulation: {formulation!r} is not one of {FORMULATIONS}')
        self.robot = robot
        self.formulation = formulation
        self.settings = settings or AllocationSettings()
        total = float(np.sum(robot.tension_max))
        radius = self._attachment_radius(robot)
        self._force_limit = self.WRENCH_LIMIT_FACTOR * total
        self._moment_limit = self.WRENCH_LIMIT_FACTOR * total * max(radius, 1e-3)
        self.allocator = TensionAllocator(solver, self.settings)
        self.hold = hold or SliderHoldGains()
        self.hold_tension = hold_tension
        self.estimator = self._estimator_class(robot, fk_tolerance)
        self.targets = np.full(robot.n_sliders, np.nan)       # s_t per slider (NaN: none yet)
        self.target_velocities = np.zeros(robot.n_sliders)    # v_t of moving targets (m/s)
        self.target_times = np.zeros(robot.n_sliders)         # when each target was set (s)
        self.reference = np.full(robot.n_sliders, np.nan)     # moving hold reference s_ref
        self.reference_velocity = np.zeros(robot.n_sliders)
        self._last_time: float | None = None
        self._jacobian: WrenchJacobian | None = None
        self._platform_matrix: np.ndarray | None = None
        self.last_safe: np.ndarray | None = None
        self._use_robot(robot)

    def _use_robot(self, robot: Robot) -> None:
        """The robot-dependent constants of the command path: the kernel, the actuator bounds and their
        guard bands, the slider rows' masses (for their right-hand side on floats)."""
        self._kernel = WrenchKernel(robot, 'world') if self._planar_kernel and self.formulation == 'statics' else None
        act = list(robot.active_sliders)
        self._lower = np.concatenate([robot.tension_min, robot.slider_force_min[act]])
        self._upper = np.concatenate([robot.tension_max, robot.slider_force_max[act]])
        band = 1e-9 * (1.0 + np.maximum(np.abs(self._lower), np.abs(self._upper)))
        self._low_band, self._high_band = self._lower - band, self._upper + band
        # the same as floats, for the guard's per-command check
        self._guard_rows = (self._low_band.tolist(), self._high_band.tolist(), self._lower.tolist(),
                            self._upper.tolist())
        self._active = tuple(robot.active_sliders)
        self._travel = (robot.slider_travel_min.tolist(), robot.slider_travel_max.tolist())
        k = self._kernel
        # (slider, carriage mass, gravity along its rail) of each slider row: rhs = m (a - g . d)
        self._rhs_rows = () if k is None else tuple(zip(k.equality_sliders.tolist(), k.equality_mass.tolist(),
                                                        k.carriage_gravity[k.equality_sliders].tolist()))
        self._jacobian = None
        self._platform_matrix = None

    # ----- configuration -------------------------------------------------------------------------
    @property
    def estimate(self) -> ConfigurationEstimate | None:
        """Latest configuration estimate (``None`` before the first usable joint state)."""
        return self.estimator.last

    def carry_state_from(self, other: 'AllocationLoop') -> None:
        """Go on where ``other`` (same robot, other settings) was: its estimate and Jacobian, slider
        targets with their motion (a settings change during a slider move keeps the move's
        feed-forward), and the last safe command."""
        self.estimator.last = other.estimator.last
        for name in ('targets', 'target_velocities', 'target_times', 'reference', 'reference_velocity'):
            setattr(self, name, getattr(other, name).copy())
        self._last_time, self.last_safe = other._last_time, other.last_safe
        if other.estimate is not None:
            self._build_jacobian(other.estimate)

    def set_robot(self, robot: Robot) -> None:
        """New slider statuses from the next command on (same rig).

        Sliders that become active take their current measured position as target; the previous
        command of the old layout is forgotten (the allocator starts from a fresh workspace).
        """
        old = self.robot.slider_status
        self.robot = robot
        self._use_robot(robot)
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
        if self._kernel is not None:
            self._kernel.update(est.pose, est.sliders)
            self._jacobian = None           # built on demand (the jacobian property, the safe hold)
        else:
            self._jacobian = wrench_jacobian(self.robot, est.pose, est.sliders, formulation=self.formulation,
                                             frame='world')
        self._phi = float(est.pose[2])
        self._platform_matrix = None        # rotated on demand (platform-frame commands)

    @property
    def _configured(self) -> bool:
        """Whether a configuration (and so a Jacobian) is in force."""
        return self._kernel.pose is not None if self._kernel is not None else self._jacobian is not None

    @property
    def jacobian(self) -> WrenchJacobian | None:
        """World-frame wrench Jacobian of the latest configuration."""
        if self._jacobian is None and self._kernel is not None and self._kernel.pose is not None:
            self._jacobian = self._kernel.jacobian()
        return self._jacobian

    def _world_matrices(self) -> tuple:
        """``(J, E)`` of the latest configuration, world frame."""
        if self._kernel is not None:
            return self._kernel.matrix, self._kernel.equality_matrix
        return self._jacobian.matrix, self._jacobian.equality_matrix

    # ----- commands ------------------------------------------------------------------------------
    def slider_accelerations(self, now: float) -> np.ndarray:
        """Advance the hold references to ``now`` (s) and return ``a_des`` per slider (k,) (m/s^2).

        Scalar arithmetic per active slider (a handful) on Python floats (the arrays read once with
        ``tolist``, the references written back per slider): cheaper than numpy calls in the command path.
        """
        est, h = self.estimator.last, self.hold
        k = self.robot.n_sliders
        dt = 0.0 if self._last_time is None else min(max(now - self._last_time, 0.0), 0.1)
        self._last_time = now
        if est is None:
            return np.zeros(k)
        acc = [0.0] * k
        kp, kd, amax, vmax = h.kp, h.kd, h.max_accel, h.max_speed
        refs_out, vref_out = self.reference, self.reference_velocity
        targets, refs, tvs = self.targets.tolist(), refs_out.tolist(), self.target_velocities.tolist()
        ttimes, (tmin, tmax) = self.target_times.tolist(), self._travel
        s_meas, v_meas = est.sliders.tolist(), est.slider_velocities.tolist()
        for j in self._active:     # (conditional expressions: builtin min/max calls cost more here)
            t, ref, vt = targets[j], refs[j], tvs[j]
            if t != t:   # NaN: no target yet
                continue
            if vt != 0.0:
                age = min(max(now - ttimes[j], 0.0), self.TARGET_EXTRAPOLATION_S)
                t = min(max(t + vt * age, tmin[j]), tmax[j])
            if ref != ref:
                ref = t
            speed = -vt if vt < 0.0 else vt
            step = (vmax if vmax >= speed else speed) * dt
            d = t - ref
            if (-d if d < 0.0 else d) <= step + 1e-12:
                ref, vref = t, (-vmax if vt < -vmax else (vmax if vt > vmax else vt))
            else:
                ref, vref = ref + math.copysign(step, d), math.copysign(vmax, d)
            refs_out[j] = ref
            vref_out[j] = vref
            a = kp * (ref - s_meas[j]) + kd * (vref - v_meas[j])
            acc[j] = -amax if a < -amax else (amax if a > amax else a)
        return np.array(acc)

    def command(self, wrench: Any, frame: str = 'world', now: float = 0.0) -> AllocationOutput:
        """Allocate one wrench command; the answer always passes :meth:`guard`.

        Whatever goes wrong in the allocation (numerical trouble, an exception of the allocator or of
        the hold law) gives the last safe command or the safe hold, with the reason in ``message``.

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
            configuration yet (no joint state received): the request itself is refused.
        """
        if frame not in COMMAND_FRAMES:
            raise InputError(f"frame: {frame!r} is not one of 'world', 'platform' or '' (world)")
        frame = frame or 'world'
        w = self._check_wrench(wrench)
        if not self._configured:
            raise InputError('no configuration yet: waiting for joint_states')
        matrix, _ = self._world_matrices()
        if frame == 'platform':
            if self._platform_matrix is None:
                self._platform_matrix = rotate_wrench_rows(matrix, self._phi, 'platform')
            matrix = self._platform_matrix
        t0 = time.perf_counter()
        try:
            acc = self.slider_accelerations(now)
            t0 = time.perf_counter()
            x, status, solver, message = self._allocate(matrix, w, acc, frame)
        except Exception as exc:  # noqa: BLE001 - never let a failed solve through: the guard decides
            acc = np.zeros(self.robot.n_sliders)
            x, status, solver, message = None, STATUS_INFEASIBLE, 'none', f'allocation failed: {exc}'
        solve_time = time.perf_counter() - t0
        x, status, message = self.guard(x, status, message)
        out = AllocationOutput(command=x, names=self.robot.actuator_names, achieved=matrix @ x, requested=w,
                               frame=frame, status=status, solver=solver, solve_time=solve_time, slider_accel=acc,
                               n_cables=self.robot.n_cables, message=message)
        return out

    def _allocate(self, matrix: np.ndarray, w: np.ndarray, acc: np.ndarray, frame: str) -> tuple:
        """``(x, status, solver, message)`` of the allocator for ``w`` (N, N, N m in the frame of ``matrix``)
        with the slider rows fed by the accelerations ``acc`` (k,) (m/s^2).

        A wrench far beyond anything the cables can produce gets the least violation of its direction:
        it is scaled to :attr:`WRENCH_LIMIT_FACTOR` times the capacity first (huge magnitudes only slow
        the fallbacks).
        """
        message = ''
        force, moment = math.hypot(w[0], w[1]), abs(w[2])
        excess = max(force / self._force_limit, moment / self._moment_limit)
        solve_w = w / excess if excess > 1.0 else w
        if excess > 1.0:
            message = f'wrench {excess:.3g} times beyond the limit of the rig, direction kept'
        kernel, alloc = self._kernel, self.allocator
        if kernel is not None:
            a = acc.tolist()        # equality_mass * (a - g . d) of each slider row, as WrenchKernel.equality_rhs
            rhs = [mass * (a[j] - g) for j, mass, g in self._rhs_rows]
            if frame == 'world':
                x, status = alloc.solve_kernel(kernel, solve_w, rhs)
            else:
                x, status = alloc.solve_fast(matrix, solve_w, self._lower, self._upper, self.robot.n_cables,
                                             kernel.equality_matrix, np.array(rhs, dtype=float))
        else:
            jac = self._jacobian
            x, status = alloc.solve_fast(matrix, solve_w, self._lower, self._upper, self.robot.n_cables,
                                         jac.equality_matrix, jac.equality_rhs(acc))
        solver = alloc.last_solver or alloc.solver
        last = alloc.last_message
        return x, status, solver, (message + '; ' + last if message and last else message or last)

    def guard(self, x: np.ndarray | None, status: str, message: str = '') -> tuple:
        """The output guard of the suite: what may go to the actuators, ``(command, status, message)``.

        ``x`` (m,) is passed when finite and inside the actuator bounds of the latest configuration
        (entries within a ``1e-9`` relative band are clipped onto the bound) and becomes the last safe
        command; else the last safe command goes out (``status`` :data:`STATUS_LAST_SAFE`), else the
        safe hold (:func:`hold_command` clipped to the bounds, :data:`STATUS_HOLD`). ``message`` gains
        the reason. ``x=None`` means the allocator gave no answer.

        Raises
        ------
        InputError
            No configuration yet (no bounds to check against).
        """
        if not self._configured:
            raise InputError('no configuration yet: waiting for joint_states')
        lo, hi = self._lower, self._upper
        if x is not None and x.shape == lo.shape:
            # inside the bands, on floats (4-12 entries: cheaper than four ufuncs); NaN fails every
            # comparison, so this also rejects non-finite entries
            inside, outside_bounds = True, False
            for v, low_band, high_band, low, high in zip(x.tolist(), *self._guard_rows):
                if not low_band <= v <= high_band:
                    inside = False
                    break
                if v < low or v > high:
                    outside_bounds = True
            if inside:
                if outside_bounds:        # within the band: onto the bound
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
        x = np.minimum(np.maximum(hold_command(self.robot, self.jacobian.geometry, self.hold_tension), lo), hi)
        return x, STATUS_HOLD, message
