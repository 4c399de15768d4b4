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
at O(dt) (tested), and the rotation stays orthonormal (re-orthonormalised through the quaternion).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .errors import InputError
from .se3 import matrix_to_quaternion, pose_vector, quaternion_to_matrix, rotvec_to_matrix, spatial_geometry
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
    pose = state.pose(robot)
    g = spatial_geometry(robot, pose, state.sliders)
    forces = g.directions * tensions  # (3, n)
    f = forces.sum(1) + pf.mass * robot.gravity
    arms = g.attachment_points - state.cog[:, None]
    tau = np.cross(arms, forces, axis=0).sum(1)
    v = (state.velocity + dt * f / pf.mass) / (1.0 + dt * pf.linear_damping / pf.mass)
    cog = state.cog + dt * v
    rot = state.rotation
    inertia_w = rot @ pf.inertia @ rot.T
    momentum = inertia_w @ state.omega + dt * tau
    # implicit angular damping: (I + dt c) w = L
    omega_mid = np.linalg.solve(inertia_w + dt * pf.angular_damping * np.eye(3), momentum)
    momentum = inertia_w @ omega_mid
    rot_new = rotvec_to_matrix(dt * omega_mid) @ rot
    q = matrix_to_quaternion(rot_new)  # re-orthonormalise
    rot_new = quaternion_to_matrix(q)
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
            force = drive - tensions[i] * g.rail_projection[i] + chain.mass * robot.gravity @ d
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
    from .se3 import length_jacobian_from_geometry
    from .sim import SimMeasurement

    g = spatial_geometry(robot, state.pose(robot), state.sliders)
    ldot = length_jacobian_from_geometry(g) @ origin_twist(robot, state)
    if robot.n_sliders:
        chains = list(robot.slider_chains)
        ldot[chains] += g.rail_projection[chains] * state.slider_velocities
    forces = np.zeros(robot.n_sliders) if slider_forces is None else np.asarray(slider_forces, dtype=float)
    return SimMeasurement(slider_positions=state.sliders.copy(), slider_velocities=state.slider_velocities.copy(),
                          slider_forces=forces, cable_lengths=np.array(g.lengths),
                          cable_length_rates=ldot, tensions=state.tensions.copy())
