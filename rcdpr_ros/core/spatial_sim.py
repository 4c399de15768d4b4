r"""Rigid-body simulation of a spatial r-CDPR (pure numpy): the 6-DOF physics a spatial ``sim_hardware`` needs.

Model (the planar :mod:`rcdpr_ros.core.sim` in 3D)
--------------------------------------------------
* **Platform**: a rigid body with mass ``m``, inertia ``I`` about its centre of gravity (platform frame),
  viscous damping ``c_lin`` (N s/m) on the CoG velocity and ``c_ang`` (N m s/rad) on the angular velocity,
  and gravity. State: CoG position, orientation (rotation matrix, reported as a quaternion), CoG velocity
  and angular velocity (world frame).
* **Cables** pull the platform at their attachment with ``T_i u_i`` (:mod:`rcdpr_ros.core.se3`, pulleys
  included) and their slider carriage with ``-T_i u_i``; the tension is an input (force-controlled winch).
* **Winches** track the commanded tension with a first-order lag (time constant ``winch_time_constant``,
  discretised exactly); the command is clamped to ``[T_min, T_max]``, a command ``<= 0`` releases (0 N).
* **Sliders**: carriages of mass ``m_j`` on their rails with damping ``c_j`` and gravity along the rail;
  active sliders apply the commanded force clamped to their limits, passive ones none, locked ones do not
  move. End stops are inelastic.

Integration (fixed step, semi-implicit)
---------------------------------------
Translation: symplectic Euler with implicit damping, ``v+ = (v + dt F/m) / (1 + dt c/m)``, ``p+ = p + dt v+``.
Rotation: a kick of the world angular momentum ``L+ = L + dt tau`` (damping implicit), then the free
rotation ``R+ = exp(dt w) R`` with ``w = R I^-1 R^T L+``; ``L`` is unchanged by the free rotation, so the
angular momentum of a torque-free body is conserved to round-off and its kinetic energy drifts only
at O(dt) (tested), and the rotation stays orthonormal (one Newton step of the polar decomposition,
``R <- R (3 I - R^T R) / 2``, after each step).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .errors import InputError
from .se3 import (length_jacobian_from_geometry, matrix_to_quaternion, point_cable_geometry, pose_vector,
                  rotation_of_rotvec, spatial_geometry)
from .sim import END_STOP_LOAD_FRACTION, RigSimulator, Saturation, SimCommand, SimMeasurement, SimParameters
from .spatial import ACTIVE, LOCKED, SpatialRobot

#: Default integration rate (Hz).
DEFAULT_RATE_HZ = 1000.0


@dataclass(frozen=True)
class SpatialSimParameters:
    """``dt`` (s), ``winch_time_constant`` (s, 0: ideal winches)."""

    dt: float = 1.0 / DEFAULT_RATE_HZ
    winch_time_constant: float = 0.01

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise InputError(f'dt: must be > 0 (s), got {self.dt!r}')
        if not (np.isfinite(self.winch_time_constant) and self.winch_time_constant >= 0):
            raise InputError(f'winch_time_constant: must be >= 0 (s), got {self.winch_time_constant!r}')


@dataclass(frozen=True)
class SpatialSimState:
    """State of the rig: CoG position ``cog`` (3,), ``rotation`` (3, 3), CoG velocity ``velocity`` (3,),
    angular velocity ``omega`` (3,) (world), ``tensions`` (n,), ``sliders`` and ``slider_velocities`` (k,),
    ``time`` (s)."""

    cog: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    tensions: np.ndarray
    sliders: np.ndarray
    slider_velocities: np.ndarray
    time: float = 0.0

    def pose(self, robot: SpatialRobot) -> np.ndarray:
        """Platform-origin pose ``(x, y, z, rx, ry, rz)``."""
        return pose_vector(self.cog - self.rotation @ robot.platform.center_of_gravity, self.rotation)

    def quaternion(self) -> np.ndarray:
        """Orientation ``(qx, qy, qz, qw)``."""
        return matrix_to_quaternion(self.rotation)


def initial_state(robot: SpatialRobot, pose: Any = None, sliders: Any = None, tensions: Any = None) -> SpatialSimState:
    """State at rest at ``pose`` (default the home pose) with ``sliders`` (home) and ``tensions`` (T_min)."""
    pose = robot.home_pose() if pose is None else np.asarray(pose, dtype=float)
    g = spatial_geometry(robot, pose, sliders)
    rot = np.array(g.rotation)
    cog = g.position + rot @ robot.platform.center_of_gravity
    s = robot.home_sliders() if sliders is None else np.array(sliders, dtype=float)
    t = np.array(robot.tension_min) if tensions is None else np.array(tensions, dtype=float)
    return SpatialSimState(cog=np.array(cog), rotation=rot, velocity=np.zeros(3), omega=np.zeros(3), tensions=t,
                           sliders=s, slider_velocities=np.zeros(robot.n_sliders))


def mechanical_energy(robot: SpatialRobot, state: SpatialSimState) -> float:
    """Kinetic plus gravitational energy of the platform (J, potential 0 at the world origin)."""
    m = robot.platform.mass
    inertia = state.rotation @ robot.platform.inertia @ state.rotation.T
    return float(0.5 * m * state.velocity @ state.velocity + 0.5 * state.omega @ inertia @ state.omega
                 - m * robot.gravity @ state.cog)


def _cables(robot: SpatialRobot, state: SpatialSimState) -> tuple:
    """``(directions (3, n), attachment points (3, n), rail projections (n,))`` of the state's geometry.

    Point exit points are computed directly from ``(p, R)``; robots with pulleys go through
    :func:`~rcdpr_ros.core.se3.spatial_geometry` (tangent points).
    """
    if robot.has_pulleys:
        g = spatial_geometry(robot, state.pose(robot), state.sliders)
        return g.directions, g.attachment_points, g.rail_projection
    rot = state.rotation
    origin = state.cog - rot @ robot.platform.center_of_gravity
    g = point_cable_geometry(robot, origin, rot, state.sliders)
    return g.directions, g.attachment_points, g.rail_projection


def step(robot: SpatialRobot, state: SpatialSimState, tension_command: Any, slider_force: Any = None,
         params: SpatialSimParameters = SpatialSimParameters()) -> SpatialSimState:
    """Advance the rig by ``params.dt``.

    Parameters
    ----------
    tension_command : array_like, (n,)
        Commanded cable tensions (N); ``<= 0`` releases a cable.
    slider_force : array_like, (k_active,), optional
        Commanded forces of the active sliders (N), zero by default.
    """
    dt = params.dt
    n, k = robot.n_cables, robot.n_sliders
    cmd = np.asarray(tension_command, dtype=float)
    if cmd.shape != (n,) or not np.all(np.isfinite(cmd)):
        raise InputError(f'tension_command: expected {n} finite tensions (N), got {cmd.tolist()}')
    target = np.where(cmd > 0, np.clip(cmd, robot.tension_min, robot.tension_max), 0.0)
    alpha = 1.0 if params.winch_time_constant == 0 else 1.0 - np.exp(-dt / params.winch_time_constant)
    tensions = state.tensions + alpha * (target - state.tensions)
    pf = robot.platform
    directions, attachment_points, rail_projection = _cables(robot, state)
    forces = directions * tensions  # (3, n)
    f = forces.sum(1) + pf.mass * robot.gravity
    arms = attachment_points - state.cog[:, None]
    tau = np.cross(arms, forces, axis=0).sum(1)
    v = (state.velocity + dt * f / pf.mass) / (1.0 + dt * pf.linear_damping / pf.mass)
    cog = state.cog + dt * v
    rot = state.rotation
    inertia_w = rot @ pf.inertia @ rot.T
    momentum = inertia_w @ state.omega + dt * tau
    # implicit angular damping: (I + dt c) w = L
    omega_mid = np.linalg.solve(inertia_w + dt * pf.angular_damping * np.eye(3), momentum)
    momentum = inertia_w @ omega_mid
    rot_new = rotation_of_rotvec(dt * omega_mid) @ rot
    rot_new = rot_new @ (1.5 * np.eye(3) - 0.5 * rot_new.T @ rot_new)  # re-orthonormalise (a polar Newton step)
    omega = np.linalg.solve(rot_new @ pf.inertia @ rot_new.T, momentum)
    # sliders
    s, sv = state.sliders.copy(), state.slider_velocities.copy()
    if k:
        fa = np.zeros(len(robot.active_sliders)) if slider_force is None else np.asarray(slider_force, dtype=float)
        if fa.shape != (len(robot.active_sliders),) or not np.all(np.isfinite(fa)):
            raise InputError(f'slider_force: expected {len(robot.active_sliders)} finite forces (N), got {fa.tolist()}')
        act = {j: a for a, j in enumerate(robot.active_sliders)}
        for j, (i, status) in enumerate(zip(robot.slider_chains, robot.slider_status)):
            if status == LOCKED:
                sv[j] = 0.0
                continue
            d = robot.rail_directions[:, i]
            chain = robot.chains[i].slider
            drive = (np.clip(fa[act[j]], robot.slider_force_min[j], robot.slider_force_max[j])
                     if status == ACTIVE else 0.0)
            force = drive - tensions[i] * rail_projection[i] + chain.mass * robot.gravity @ d
            sv[j] = (sv[j] + dt * force / chain.mass) / (1.0 + dt * chain.damping / chain.mass)
            s[j] += dt * sv[j]
            lo, hi = robot.slider_travel_min[j], robot.slider_travel_max[j]
            if s[j] <= lo or s[j] >= hi:
                s[j] = min(max(s[j], lo), hi)
                sv[j] = 0.0
    return replace(state, cog=cog, rotation=rot_new, velocity=v, omega=omega, tensions=tensions, sliders=s,
                   slider_velocities=sv, time=state.time + dt)


def origin_twist(robot: SpatialRobot, state: SpatialSimState) -> np.ndarray:
    """Twist ``(v, w)`` (6,) of the platform origin (world frame): ``v = v_cog - w x (R c)``."""
    arm = state.rotation @ robot.platform.center_of_gravity
    return np.concatenate([state.velocity - np.cross(state.omega, arm), state.omega])


def measure(robot: SpatialRobot, state: SpatialSimState, slider_forces: Any = None):
    """What the rig's sensors report: a :class:`~rcdpr_ros.core.sim.SimMeasurement` (joint_states content).

    Cable lengths from the pivot points and their rates ``l_dot = J_l V + J_s s_dot`` (the length
    Jacobians of :mod:`rcdpr_ros.core.se3`, exact for the rigid body); ``slider_forces`` (k,) are the
    efforts reported for the sliders (zero when omitted).
    """
    g = spatial_geometry(robot, state.pose(robot), state.sliders)
    ldot = length_jacobian_from_geometry(g) @ origin_twist(robot, state)
    if robot.n_sliders:
        chains = list(robot.slider_chains)
        ldot[chains] += g.rail_projection[chains] * state.slider_velocities
    forces = np.zeros(robot.n_sliders) if slider_forces is None else np.asarray(slider_forces, dtype=float)
    return SimMeasurement(slider_positions=state.sliders.copy(), slider_velocities=state.slider_velocities.copy(),
                          slider_forces=forces, cable_lengths=np.array(g.lengths),
                          cable_length_rates=ldot, tensions=state.tensions.copy())


# ---------------------------------------------------------------------------------------------------
# the rig with its watchdog and safe hold: what sim_hardware runs for a spatial robot
# ---------------------------------------------------------------------------------------------------

def power_up_tensions6(robot: SpatialRobot, pose: Any, sliders: Any = None, params: Any = None) -> np.ndarray:
    r"""Pretensions (n,) of a rig powered up braked at ``pose``: the tensions closest to the hold tension
    within ``[T_min, ceiling]`` that balance gravity (``W t = -w_gravity``, 6 rows), least squares beyond."""
    from scipy.optimize import lsq_linear

    from .spatial_statics import gravity_wrench, wrench_matrix6

    params = params or SimParameters()
    w = wrench_matrix6(robot, pose, sliders)
    rhs = -gravity_wrench(robot, pose)
    lo = np.array(robot.tension_min, dtype=float)
    hi = np.maximum(np.minimum(params.hold_ceilings(robot), robot.tension_max), lo)
    t0 = params.hold_tensions(robot)
    scale = 1e3 * max(1.0, float(np.max(hi)))
    a = np.vstack([scale * w, np.eye(robot.n_cables)])
    return np.clip(lsq_linear(a, np.r_[scale * rhs, t0], bounds=(lo, hi + 1e-12)).x, lo, hi)


class SpatialRigSimulator(RigSimulator):
    r"""The 6-DOF rig with the command watchdog of :class:`~rcdpr_ros.core.sim.RigSimulator` (same interface).

    Commands, the watchdog (``params.command_timeout``), ``set_robot`` and ``advance`` are the planar
    simulator's; the physics is :func:`step` (winches tracking the command with a first-order lag,
    sliders with their carriage weight, end stops). Parameters are a :class:`~rcdpr_ros.core.sim.SimParameters`
    (``winch_rate_limit`` and ``end_stop_margin`` are not modelled in 3D; the travel ends are inelastic stops).

    Safe hold (power-up, command timeout, inactive): every slider brakes and every winch holds its cable
    length: on entry each cable keeps its unstretched length ``L0 = l - T / k`` and then pulls with
    ``T = clip(k (l - L0) + c l_dot, 0, ceiling)`` (``k`` = ``hold_stiffness``, default ``T_max / 2 mm``;
    ``c`` from ``hold_damping_ratio``; a held tension between 0 and ``T_min`` is applied as ``T_min``).
    At power-up the cables are braked at the pretensions of :func:`power_up_tensions6`.
    """

    def __init__(self, robot: SpatialRobot, params: Any = None, *, pose: Any = None, sliders: Any = None):
        self.params = params or SimParameters()
        self.robot = robot
        pose = robot.home_pose() if pose is None else np.asarray(pose, dtype=float)
        s = robot.home_sliders() if sliders is None else np.clip(np.asarray(sliders, dtype=float),
                                                                 robot.slider_travel_min, robot.slider_travel_max)
        self.state = initial_state(robot, pose, s, power_up_tensions6(robot, pose, s, self.params))
        self.command = None
        self.last_command_time = -math.inf
        self.commands_received = 0
        self._accumulator = 0.0
        self._hold_lengths: np.ndarray | None = None
        self._robots: dict = {}
        self._physics_cache: dict = {}

    def _with_brakes(self, braked: np.ndarray) -> SpatialRobot:
        """The robot with the braked sliders locked (cached per brake pattern and status)."""
        key = (tuple(bool(b) for b in braked), self.robot.slider_status)
        hit = self._robots.get(key)
        if hit is None or hit[0] is not self.robot:
            status = [LOCKED if b else st for b, st in zip(braked, self.robot.slider_status)]
            hit = self._robots[key] = (self.robot, self.robot.with_slider_status(status))
        return hit[1]

    @property
    def applied_command(self):
        """The command the actuators follow now (:meth:`~rcdpr_ros.core.sim.SimCommand.hold` while in hold)."""
        return SimCommand.hold(self.robot, self.params) if self.in_hold else self.command

    def _physics(self, held: bool) -> SpatialSimParameters:
        """The step settings of the current ``params`` (held winches apply their tension without lag)."""
        key = (self.params.dt, 0.0 if held else self.params.winch_time_constant)
        cached = self._physics_cache.get(key)
        if cached is None:
            cached = self._physics_cache[key] = SpatialSimParameters(dt=key[0], winch_time_constant=key[1])
        return cached

    def _hold_tensions(self, lengths: np.ndarray, rates: np.ndarray) -> np.ndarray:
        p, r = self.params, self.robot
        k = p.hold_stiffnesses(r)
        if self._hold_lengths is None:
            self._hold_lengths = lengths - self.state.tensions / k
        c = 2.0 * p.hold_damping_ratio * np.sqrt(k * r.platform.mass / r.n_cables)
        return np.clip(k * (lengths - self._hold_lengths) + c * rates, 0.0, p.hold_ceilings(r))

    def step(self, n: int = 1) -> SpatialSimState:
        """Integrate ``n`` fixed steps of ``params.dt``; returns the new state."""
        for _ in range(int(n)):
            r = self.robot
            if self.in_hold:
                m = measure(r, self.state)
                t = self._hold_tensions(m.cable_lengths, m.cable_length_rates)
                held = self._with_brakes(np.ones(r.n_sliders, bool))
                self.state = step(held, replace(self.state, tensions=t), t, None, self._physics(True))
                continue
            self._hold_lengths = None
            cmd = self.command
            robot = self._with_brakes(cmd.slider_hold) if np.any(cmd.slider_hold) else r
            forces = cmd.slider_forces[list(robot.active_sliders)]
            self.state = step(robot, self.state, cmd.tensions, forces, self._physics(False))
        return self.state

    def slider_efforts(self) -> np.ndarray:
        """Force along each rail (k,) the slider's actuator or brake exerts (N): the clamped command of a free
        active slider, the balancing brake reaction of a braked or locked one, 0 for a passive one."""
        r, cmd = self.robot, self.applied_command
        directions, _, proj = _cables(r, self.state)
        out = np.zeros(r.n_sliders)
        for j, (i, status) in enumerate(zip(r.slider_chains, r.slider_status)):
            braked = status == LOCKED or bool(cmd.slider_hold[j])
            if braked:
                out[j] = self.state.tensions[i] * proj[i] - r.slider_mass[j] * (r.gravity @ r.rail_directions[:, i])
            elif status == ACTIVE:
                out[j] = min(max(cmd.slider_forces[j], r.slider_force_min[j]), r.slider_force_max[j])
        return out

    def measure(self):
        """The measurement (:class:`~rcdpr_ros.core.sim.SimMeasurement`) of the current state."""
        return measure(self.robot, self.state, self.slider_efforts())

    def saturation(self):
        """Where the command or the rig hits a limit (:class:`~rcdpr_ros.core.sim.Saturation`; no contact model)."""
        r, cmd, st = self.robot, self.applied_command, self.state
        hold = self.in_hold
        t = np.asarray(cmd.tensions)
        t_clamped = np.zeros(r.n_cables, bool) if hold else (t > 0) & ((t < r.tension_min) | (t > r.tension_max))
        f = np.asarray(cmd.slider_forces)
        active = np.array([s == ACTIVE for s in r.slider_status], bool)
        f_clamped = active & ~np.asarray(cmd.slider_hold, bool) & ((f < r.slider_force_min) | (f > r.slider_force_max))
        _, _, proj = _cables(r, st)
        lengths = measure(r, st).cable_lengths
        out_of_range = (lengths < r.length_min) | (lengths > r.length_max)
        stop = np.zeros(r.n_sliders, bool)
        drive = self.slider_efforts()
        for j, i in enumerate(r.slider_chains):
            if r.slider_status[j] == LOCKED or cmd.slider_hold[j]:
                continue
            net = drive[j] - st.tensions[i] * proj[i] + r.slider_mass[j] * (r.gravity @ r.rail_directions[:, i])
            load = END_STOP_LOAD_FRACTION * (r.slider_force_max[j] - r.slider_force_min[j])
            at_low, at_high = st.sliders[j] <= r.slider_travel_min[j], st.sliders[j] >= r.slider_travel_max[j]
            stop[j] = bool((at_low and net < -load) or (at_high and net > load))
        slipping = (np.asarray(st.tensions) >= self.params.hold_ceilings(r) - 1e-9) if hold \
            else np.zeros(r.n_cables, bool)
        return Saturation(tension_clamped=t_clamped, slider_force_clamped=f_clamped, at_end_stop=stop,
                          length_out_of_range=out_of_range, in_contact=False, brake_slipping=slipping)
