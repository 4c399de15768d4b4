r"""Rigid-body simulation of a planar r-CDPR rig (pure numpy): the physics behind ``sim_hardware``.

Model
-----
* **Platform**: a rigid body in the plane with mass ``m``, inertia ``I`` about z, viscous damping
  ``c_lin`` (N s/m) and ``c_ang`` (N m s/rad), and gravity ``robot.gravity`` (world frame). Its state is
  the pose ``(x, y, phi)`` and the world-frame twist ``(v_x, v_y, omega)``.
* **Cables**: massless and taut while their tension is positive. Cable ``i`` pulls the platform at its
  attachment with ``T_i u_i`` (``u_i`` from :func:`~rcdpr_ros.core.kinematics.cable_geometry`: unit
  vector from the attachment to the exit point) and pulls its slider carriage with ``-T_i u_i``, of
  which the rail component ``-T_i (u_i . d_i)`` moves the carriage. A tension of 0 is a slack cable
  (no force).
* **Winches** have two modes.

  - *Tension mode* (a command is in force): the winch tracks the commanded tension with a first-order
    lag (time constant ``winch_time_constant``, discretised exactly) and a rate limit (N/s). A positive
    command is first clamped to ``[T_min, T_max]`` of the cable; a command ``<= 0`` releases the cable
    (target 0: slack).
  - *Position hold* (brake engaged, :attr:`SimCommand.winch_hold`): the drum stops where it is. On entry
    the winch keeps the cable's unstretched length ``L0 = l - T / k`` (the tension is continuous); then
    the cable is a spring-damper ``T = k (l - L0) + c dl/dt``, never below 0 (slack when ``l < L0``) and
    never above the tension ceiling (the brake slips and pays out cable, ``L0`` grows). ``k`` is the
    series stiffness of brake, drum and cable (default ``T_max`` per 2 mm of stretch: 50 kN/m on the
    lab rig, of the order of ``EA / l`` of a 1.5 mm Dyneema line); ``c`` gives the platform's cable
    modes the damping ratio ``hold_damping_ratio``. The held rig is a stiff, damped equilibrium.
* **Sliders**: carriages of mass ``m_j`` on their rails with viscous damping ``c_j`` (the chain's
  ``slider.damping``) and gravity along the rail. *Active* sliders apply the commanded actuator force
  clamped to their force limits; *passive* sliders apply none (they move under the cable's pull);
  *locked* sliders, and any slider whose brake the command engages (``slider_hold``), keep their
  position with zero velocity (the brake takes the reaction).
* **End stops**: the rail's ``travel`` is the working range. An active slider's drive stops its carriage
  at the travel ends (soft limits: the velocity out of the range is removed). The mechanical end stops
  sit ``end_stop_margin`` beyond each travel end; a passive carriage runs into them (inelastic). The
  bundled robots home their sliders at the travel ends, never at a mechanical stop.
* **Contact**: the platform (a ``width x height`` rectangle) cannot leave the frame rectangle nor pass
  an exit point, and no cable gets shorter than its ``l_min`` (the cable's end fitting meets the exit
  pulley). A corner that would cross a frame wall, an exit point that would enter the platform, or an
  attachment closer than ``l_min`` to its exit point is pushed back, and the velocity into the contact
  is removed by an inelastic impulse at the contact point (frictionless, exit points treated as fixed).

Integration: fixed step (default 1 kHz) semi-implicit (symplectic) Euler, with the viscous terms
treated implicitly, ``v+ = (v + dt F/m) / (1 + dt c/m)``, so damping never destabilises the step. In
tension mode the applied forces depend on the pose only through the cable directions (tension is an
input, not a spring), so the step is stable for any of the bundled robots at 1 kHz, including 100 N
tensions on the 2 kg lab platform. While a winch holds, the step is split into sub-steps short enough
for the stiffest cable mode (``omega h <= 1``, the cable damping implicit), at any ``dt``.

Safe hold (power-up and command timeout): every winch holds its cable length and every slider brakes
(:meth:`SimCommand.hold`). At power-up (:class:`RigSimulator`) the cables are braked in a pretensioned
equilibrium: the tensions closest to the hold tension ``T_min + 10 % (T_max - T_min)`` (10.45 N on the
lab rig, 0.1 N on the paper robots) that balance gravity at the initial pose. A held rig stays where
it is: the platform moves by ``(unbalanced force) / k``, sub-millimetre, and then stays put.

All quantities are SI and in the world frame unless stated otherwise.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .argcheck import as_number
from .errors import ConfigError, GeometryError, InputError
from .kinematics import as_array, cable_geometry
from .robot import ACTIVE, LOCKED, MIN_LENGTH, PASSIVE, Robot

__all__ = ['SimParameters', 'SimState', 'SimCommand', 'SimMeasurement', 'Saturation', 'step', 'measure',
           'saturation', 'mechanical_energy', 'power_up_tensions', 'RigSimulator', 'DEFAULT_RATE_HZ']

#: Default integration rate (Hz).
DEFAULT_RATE_HZ = 1000.0
#: Default hold tension as a fraction of each cable's tension range above ``T_min``.
HOLD_FRACTION = 0.1
#: Default winch rate limit: this many times ``T_max`` per second.
RATE_LIMIT_PER_TMAX = 10.0
#: Default hold stiffness: ``T_max`` stretches a held cable by this much (m).
HOLD_STRETCH_AT_TMAX = 2e-3
#: Largest ``omega h`` of a sub-step while a winch holds (semi-implicit Euler is stable below 2; the
#: cable damping is implicit and adds no bound).
HOLD_STEP_LIMIT = 1.0
#: Net force beyond a travel end (fraction of the slider's force range) that counts as pushing on the stop.
END_STOP_LOAD_FRACTION = 0.01


@dataclass(frozen=True)
class SimParameters:
    """Simulation settings that are not part of the robot description.

    Attributes
    ----------
    dt : float
        Integration step (s); default 1 ms (1 kHz).
    winch_time_constant : float
        First-order time constant of the winch tension loop (s), ``>= 0`` (0: no lag). Default 20 ms,
        a typical current-controlled winch (about 8 Hz bandwidth).
    winch_rate_limit : float or None
        Largest tension rate (N/s); ``None`` means ``10 T_max`` per second for each cable
        (1000 N/s on the lab rig).
    hold_tension : float or None
        Pretension (N) of the power-up hold, clamped to each cable's ``[T_min, T_max]``; ``None`` means
        ``T_min + 10 % (T_max - T_min)``. The power-up tensions are the ones closest to it that balance
        gravity (see :meth:`RigSimulator.__init__`).
    command_timeout : float
        Time without a command (s) after which :class:`RigSimulator` goes to the safe hold.
    hold_stiffness : float or None
        Series stiffness (N/m) of brake, drum and cable of a held winch; ``None`` means ``T_max / 2 mm``
        per cable (50 kN/m on the lab rig).
    hold_damping_ratio : float
        Damping ratio of the held cables' platform modes, ``>= 0`` (default 0.5): each held cable damps
        with ``c = 2 zeta sqrt(k m / n)`` (N s/m), ``m`` the platform mass, ``n`` the number of cables.
    hold_tension_ceiling : float or None
        Tension (N) above which a held winch's brake slips (pays out cable, keeping the tension at the
        ceiling); ``None`` means each cable's ``T_max``.
    end_stop_margin : float
        Distance (m) between each travel end and the rail's mechanical end stop, ``>= 0`` (default 10 mm).
    """

    dt: float = 1.0 / DEFAULT_RATE_HZ
    winch_time_constant: float = 0.02
    winch_rate_limit: float | None = None
    hold_tension: float | None = None
    command_timeout: float = 0.5
    hold_stiffness: float | None = None
    hold_damping_ratio: float = 0.5
    hold_tension_ceiling: float | None = None
    end_stop_margin: float = 0.01

    def __post_init__(self) -> None:
        as_number(self.dt, 'dt', positive=True)
        as_number(self.winch_time_constant, 'winch_time_constant', nonnegative=True)
        if self.winch_rate_limit is not None:
            as_number(self.winch_rate_limit, 'winch_rate_limit', positive=True)
        if self.hold_tension is not None:
            as_number(self.hold_tension, 'hold_tension', nonnegative=True)
        as_number(self.command_timeout, 'command_timeout', positive=True)
        as_number(self.hold_damping_ratio, 'hold_damping_ratio', nonnegative=True)
        as_number(self.end_stop_margin, 'end_stop_margin', nonnegative=True)
        if self.hold_stiffness is not None:
            as_number(self.hold_stiffness, 'hold_stiffness', positive=True)
        if self.hold_tension_ceiling is not None:
            as_number(self.hold_tension_ceiling, 'hold_tension_ceiling', positive=True)

    def hold_tensions(self, robot: Robot) -> np.ndarray:
        """Power-up hold pretension of each cable (N), shape ``(n,)``."""
        lo, hi = robot.tension_min, robot.tension_max
        if self.hold_tension is None:
            return lo + HOLD_FRACTION * (hi - lo)
        return np.clip(float(self.hold_tension), lo, hi)

    def rate_limits(self, robot: Robot) -> np.ndarray:
        """Winch rate limit of each cable (N/s), shape ``(n,)``."""
        if self.winch_rate_limit is None:
            return RATE_LIMIT_PER_TMAX * np.maximum(robot.tension_max, 1e-9)
        return np.full(robot.n_cables, float(self.winch_rate_limit))

    def hold_stiffnesses(self, robot: Robot) -> np.ndarray:
        """Stiffness of each held cable (N/m), shape ``(n,)``."""
        if self.hold_stiffness is None:
            return np.maximum(robot.tension_max, 1e-9) / HOLD_STRETCH_AT_TMAX
        return np.full(robot.n_cables, float(self.hold_stiffness))

    def hold_ceilings(self, robot: Robot) -> np.ndarray:
        """Tension ceiling of each held winch (N), shape ``(n,)``: the brake slips above it."""
        if self.hold_tension_ceiling is None:
            return np.array(robot.tension_max, dtype=float)
        return np.full(robot.n_cables, float(self.hold_tension_ceiling))


@dataclass(frozen=True)
class SimState:
    """State of the rig.

    Attributes
    ----------
    pose : ndarray, (3,)
        ``(x, y, phi)`` (m, m, rad), ``phi`` wrapped to ``(-pi, pi]``.
    twist : ndarray, (3,)
        ``(v_x, v_y, omega)`` world frame (m/s, m/s, rad/s).
    sliders : ndarray, (k,)
        Slider coordinates (m).
    slider_velocities : ndarray, (k,)
        (m/s).
    tensions : ndarray, (n,)
        Actual cable tensions (N), the winch outputs.
    time : float
        Simulated time (s).
    hold_lengths : ndarray (n,) or None
        Unstretched length ``L0`` (m) of each cable whose winch holds, NaN for a winch in tension
        mode; ``None``: no winch holds.
    """

    pose: np.ndarray
    twist: np.ndarray
    sliders: np.ndarray
    slider_velocities: np.ndarray
    tensions: np.ndarray
    time: float = 0.0
    hold_lengths: np.ndarray | None = None

    @classmethod
    def at_rest(cls, robot: Robot, pose: Any = (0.0, 0.0, 0.0), sliders: Any = None,
                tensions: Any = None) -> 'SimState':
        """Still rig at ``pose`` with sliders at ``sliders`` (home when omitted), clamped to their travel,
        and cable tensions ``tensions`` (zero when omitted)."""
        p = as_array(pose, 'pose', (3,)).reshape(3).copy()
        s = robot.home_sliders() if sliders is None else as_array(sliders, 'sliders', (robot.n_sliders,))
        s = np.clip(np.asarray(s, dtype=float).reshape(robot.n_sliders), robot.slider_travel_min,
                    robot.slider_travel_max)
        t = np.zeros(robot.n_cables) if tensions is None else as_array(tensions, 'tensions', (robot.n_cables,))
        return cls(pose=p, twist=np.zeros(3), sliders=s, slider_velocities=np.zeros(robot.n_sliders),
                   tensions=np.asarray(t, dtype=float).reshape(robot.n_cables).copy(), time=0.0)


@dataclass(frozen=True)
class SimCommand:
    """What the actuators are told to do (independent of the slider statuses).

    Attributes
    ----------
    tensions : ndarray, (n,)
        Commanded cable tensions (N); ``<= 0`` releases the cable (slack).
    slider_forces : ndarray, (k,)
        Commanded actuator force of every slider (N, along its rail); used for active sliders only.
    slider_hold : ndarray of bool, (k,)
        Engage the slider's brake (it then behaves as locked, whatever its status).
    winch_hold : ndarray of bool (n,) or None
        Engage the winch's brake: position hold of the cable, ``tensions`` is then ignored for it;
        ``None``: every winch in tension mode.
    """

    tensions: np.ndarray
    slider_forces: np.ndarray
    slider_hold: np.ndarray
    winch_hold: np.ndarray | None = None

    @classmethod
    def from_actuators(cls, robot: Robot, values: Any) -> 'SimCommand':
        """Command from an actuator vector in ``robot.actuator_names`` order.

        Parameters
        ----------
        values : array_like, (n + a,)
            Cable tensions, then the forces of the active sliders (N).

        Raises
        ------
        InputError
            Wrong length or non-finite value (the message names the actuator).
        """
        names = robot.actuator_names
        try:
            v = np.asarray(values, dtype=float).reshape(-1) if np.ndim(values) else np.array([values], float)
        except (TypeError, ValueError) as exc:
            raise InputError(f'actuator command: not numeric ({values!r})') from exc
        if v.shape[0] != len(names):
            raise InputError(f'actuator command: expected {len(names)} values ({", ".join(names)}), '
                             f'got {v.shape[0]}')
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise InputError(f'actuator command[{bad[0]}] ({names[bad[0]]}): non-finite value {v[bad[0]]}')
        n = robot.n_cables
        forces = np.zeros(robot.n_sliders)
        forces[list(robot.active_sliders)] = v[n:]
        return cls(tensions=v[:n].copy(), slider_forces=forces, slider_hold=np.zeros(robot.n_sliders, bool))

    @classmethod
    def hold(cls, robot: Robot, params: SimParameters) -> 'SimCommand':
        """Safe hold: every winch holds its cable length, every slider braked.

        ``tensions`` carries the power-up pretension (informative: a held winch ignores it).
        """
        return cls(tensions=params.hold_tensions(robot), slider_forces=np.zeros(robot.n_sliders),
                   slider_hold=np.ones(robot.n_sliders, bool), winch_hold=np.ones(robot.n_cables, bool))

    def actuator_values(self, robot: Robot) -> np.ndarray:
        """The command as an actuator vector in ``robot.actuator_names`` order."""
        return np.concatenate([self.tensions, self.slider_forces[list(robot.active_sliders)]])


@dataclass(frozen=True)
class SimMeasurement:
    """What the rig's sensors report (the content of ``joint_states``).

    Attributes
    ----------
    slider_positions, slider_velocities : ndarray, (k,)
        m, m/s.
    slider_forces : ndarray, (k,)
        Force the slider's actuator or brake exerts along the rail (N): the applied (clamped) command for
        a free active slider, the brake reaction for a locked or held one, 0 for a passive one.
    cable_lengths, cable_length_rates : ndarray, (n,)
        m, m/s.
    tensions : ndarray, (n,)
        N.
    """

    slider_positions: np.ndarray
    slider_velocities: np.ndarray
    slider_forces: np.ndarray
    cable_lengths: np.ndarray
    cable_length_rates: np.ndarray
    tensions: np.ndarray

    @property
    def joint_positions(self) -> np.ndarray:
        """Positions in ``robot.joint_names`` order (sliders then cables), m."""
        return np.concatenate([self.slider_positions, self.cable_lengths])

    @property
    def joint_velocities(self) -> np.ndarray:
        """Velocities in ``robot.joint_names`` order (sliders then cables), m/s."""
        return np.concatenate([self.slider_velocities, self.cable_length_rates])

    @property
    def joint_efforts(self) -> np.ndarray:
        """Efforts in ``robot.joint_names`` order (slider forces then cable tensions), N."""
        return np.concatenate([self.slider_forces, self.tensions])


@dataclass(frozen=True)
class Saturation:
    """Where the command or the rig hits a limit (for diagnostics).

    Attributes
    ----------
    tension_clamped : ndarray of bool, (n,)
        Positive commanded tension outside ``[T_min, T_max]`` (winches in tension mode).
    slider_force_clamped : ndarray of bool, (k,)
        Active slider command outside its force limits.
    at_end_stop : ndarray of bool, (k,)
        Carriage at a mechanical end stop, or held at a travel end by its drive while the net force on
        it pushes out of the travel (more than 1 % of its force range). A carriage parked at a travel
        end (home) with its brake on, or balanced, is not at an end stop.
    length_out_of_range : ndarray of bool, (n,)
        Cable length outside ``[l_min, l_max]``.
    in_contact : bool
        The platform touches a frame wall or an exit point.
    brake_slipping : ndarray of bool, (n,)
        A held winch at its tension ceiling (its brake pays out cable).
    """

    tension_clamped: np.ndarray
    slider_force_clamped: np.ndarray
    at_end_stop: np.ndarray
    length_out_of_range: np.ndarray
    in_contact: bool = False
    brake_slipping: np.ndarray | None = None

    @property
    def any(self) -> bool:
        """True if any limit is hit: a clamped tension or slider force, an end stop, a cable length, contact or a
        slipping brake."""
        return bool(self.tension_clamped.any() or self.slider_force_clamped.any() or self.at_end_stop.any()
                    or self.length_out_of_range.any() or self.in_contact
                    or (self.brake_slipping is not None and self.brake_slipping.any()))


_DEFAULT_PARAMS = SimParameters()

# ---------------------------------------------------------------------------------------------------
# pure functions
# ---------------------------------------------------------------------------------------------------


class _Model:
    """Arrays of a (robot, params) pair precomputed for the step (one cached entry, by identity)."""

    _cache: dict = {}

    def __init__(self, robot: Robot, params: SimParameters):
        self.robot, self.params = robot, params
        self.chains = np.array(robot.slider_chains, dtype=int)
        status = robot.slider_status
        self.active = np.array([st == ACTIVE for st in status], dtype=bool)
        self.locked = np.array([st == LOCKED for st in status], dtype=bool)
        self.passive = np.array([st == PASSIVE for st in status], dtype=bool)
        self.rail = robot.rail_directions[:, self.chains]
        self.slider_mass = np.asarray(robot.slider_mass, dtype=float)
        self.slider_damping = np.array([robot.chains[i].slider.damping for i in robot.slider_chains], dtype=float)
        self.slider_weight = self.slider_mass * (robot.gravity @ self.rail) if robot.n_sliders else np.zeros(0)
        self.rate_limits = params.rate_limits(robot)
        self.hold = SimCommand.hold(robot, params)
        pf = robot.platform
        self.weight = pf.mass * np.asarray(robot.gravity, dtype=float)
        margin = params.end_stop_margin
        self.stop_min = robot.slider_travel_min - margin
        self.stop_max = robot.slider_travel_max + margin
        self.end_stop_load = END_STOP_LOAD_FRACTION * (robot.slider_force_max - robot.slider_force_min)
        # Held cables: stiffness, damping, ceiling and the sub-step that resolves their fastest mode.
        self.stiffness = params.hold_stiffnesses(robot)
        self.cable_damping = 2.0 * params.hold_damping_ratio * np.sqrt(self.stiffness * pf.mass / robot.n_cables)
        self.ceiling = params.hold_ceilings(robot)
        r2 = float(np.max(np.sum(robot.attachments ** 2, axis=0)))
        inv_mass = 1.0 / pf.mass + r2 / pf.inertia
        if robot.n_sliders:
            inv_mass = max(inv_mass, float(np.max(1.0 / self.slider_mass)))
        self.omega_max = math.sqrt(float(np.sum(self.stiffness)) * inv_mass)
        # Platform outline (platform frame) and the frame walls.
        hw, hh = 0.5 * pf.width, 0.5 * pf.height
        self.corners = np.array([[hw, -hw, -hw, hw], [hh, hh, -hh, -hh]])
        self.half_extent = np.array([hw, hh])
        self.radius = math.hypot(hw, hh)
        self.inertia3 = np.array([pf.mass, pf.mass, pf.inertia])
        self.drag3 = np.array([pf.linear_damping, pf.linear_damping, pf.angular_damping])
        self.weight3 = np.r_[self.weight, 0.0]
        self.zero_cables = np.zeros(robot.n_cables)
        self.zero_cables.setflags(write=False)
        self.length_floor = np.maximum(robot.length_min, 100.0 * MIN_LENGTH)
        self.max_length_floor = float(np.max(self.length_floor))
        self.arm_norms = np.hypot(robot.attachments[0], robot.attachments[1])
        self.no_hold = np.zeros(robot.n_cables, bool)
        self.no_hold.setflags(write=False)
        self.frame_half = robot.frame_half

    def substeps(self, dt: float) -> int:
        """Sub-steps of a step ``dt`` while a winch holds (``omega_max h <= HOLD_STEP_LIMIT``)."""
        return max(1, int(math.ceil(dt * self.omega_max / HOLD_STEP_LIMIT)))

    @classmethod
    def of(cls, robot: Robot, params: SimParameters) -> '_Model':
        key = (id(robot), id(params))
        hit = cls._cache.get(key)
        if hit is None or hit.robot is not robot or hit.params is not params:
            if len(cls._cache) >= 8:
                cls._cache.clear()
            hit = cls._cache[key] = cls(robot, params)
        return hit


def _tension_targets(robot: Robot, commanded: np.ndarray) -> np.ndarray:
    return np.where(commanded > 0.0, np.minimum(np.maximum(commanded, robot.tension_min), robot.tension_max), 0.0)


def _braked(model: _Model, command: SimCommand) -> np.ndarray:
    return model.locked | np.asarray(command.slider_hold, bool)


def _winch_hold(model: _Model, command: SimCommand) -> np.ndarray:
    h = command.winch_hold
    return model.no_hold if h is None else np.asarray(h, bool).reshape(model.robot.n_cables)


def _slider_loads(model: _Model, tensions: np.ndarray, geometry) -> np.ndarray:
    """Cable pull plus gravity on each carriage along its rail (N), shape ``(k,)``."""
    c = model.chains
    return model.slider_weight - tensions[c] * geometry.rail_projection[c]


def _actuator_forces(model: _Model, command: SimCommand) -> np.ndarray:
    r = model.robot
    f = np.minimum(np.maximum(command.slider_forces, r.slider_force_min), r.slider_force_max)
    return np.where(model.active, f, 0.0)


def _geometry(robot: Robot, pose: np.ndarray, sliders: np.ndarray):
    g = cable_geometry(robot, pose, sliders, check=False)
    if np.any(g.lengths < MIN_LENGTH):
        i = int(np.argmin(g.lengths))
        raise GeometryError(f'cable {robot.cable_names[i]}: zero length (platform attachment on the exit point)')
    return g


def _exit_points(robot: Robot, sliders: np.ndarray) -> np.ndarray:
    coord = np.zeros(robot.n_cables)
    if robot.n_sliders:
        coord[list(robot.slider_chains)] = sliders
    return robot.rail_origins + coord * robot.rail_directions


def _length_rates(robot: Robot, g, twist: np.ndarray, slider_velocities: np.ndarray) -> np.ndarray:
    """``dl/dt`` of every cable (m/s), shape ``(n,)``, from the platform twist and the carriage speeds."""
    att_vx = twist[0] - twist[2] * g.arms[1]
    att_vy = twist[1] + twist[2] * g.arms[0]
    coord_rate = np.zeros(robot.n_cables)
    if robot.n_sliders:
        coord_rate[list(robot.slider_chains)] = slider_velocities
    exit_vx = coord_rate * robot.rail_directions[0]
    exit_vy = coord_rate * robot.rail_directions[1]
    return g.directions[0] * (exit_vx - att_vx) + g.directions[1] * (exit_vy - att_vy)


def _solve3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a^-1 b`` for a symmetric positive definite 3 x 3 ``a`` (Cramer's rule: no LAPACK call overhead)."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = a.tolist()
    b0, b1, b2 = b.tolist()
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a01 * c01 + a02 * c02
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return np.array([(c00 * b0 + c01 * b1 + c02 * b2) / det, (c01 * b0 + c11 * b1 + c12 * b2) / det,
                     (c02 * b0 + c12 * b1 + c22 * b2) / det])


def _held_substep(model: _Model, g, twist: np.ndarray, sv: np.ndarray, tensions: np.ndarray, held: np.ndarray,
                  rest: np.ndarray, h: float) -> tuple:
    """Platform twist after ``h`` with the held cables as springs and their damping treated implicitly.

    Returns ``(twist, tensions, rest)``: the new twist, every cable's tension over the sub-step (held
    ones from the spring-damper law, never below 0 nor above the ceiling) and the rest lengths after any
    brake slip.
    """
    robot = model.robot
    stretch = g.lengths - rest
    spring = np.where(held & (stretch > 0.0), model.stiffness * stretch, 0.0)
    slip = held & (spring > model.ceiling)
    if slip.any():  # the brake slips: cable pays out until the tension is back at the ceiling
        rest = np.where(slip, g.lengths - model.ceiling / model.stiffness, rest)
        spring = np.where(slip, model.ceiling, spring)
    jac = np.vstack([g.directions, g.moments[None, :]])  # (3, n): wrench of a unit tension
    if robot.n_sliders and np.any(sv):
        coord_rate = np.zeros(robot.n_cables)
        coord_rate[model.chains] = sv
        exit_rate = coord_rate * (g.directions[0] * robot.rail_directions[0]
                                  + g.directions[1] * robot.rail_directions[1])
    else:
        exit_rate = model.zero_cables
    base = np.where(held, spring, tensions)
    inertia = model.inertia3 / h
    damped = held & (spring > 0.0) & ~slip
    for _ in range(2):  # a second pass without the damping of cables that would push
        c = np.where(damped, model.cable_damping, 0.0)
        a = (jac * c) @ jac.T
        a.flat[::4] += inertia + model.drag3
        new_twist = _solve3(a, inertia * twist + jac @ (base + c * exit_rate) + model.weight3)
        t = base + c * (exit_rate - jac.T @ new_twist)
        pushing = damped & (t < 0.0)
        if not pushing.any():
            break
        damped = damped & ~pushing
    t = np.where(held, np.minimum(np.maximum(t, 0.0), model.ceiling), t)
    return new_twist, t, rest


def _rigid_step(model: _Model, pose, twist, force, torque, h):
    pf = model.robot.platform
    lin = 1.0 + h * pf.linear_damping / pf.mass
    vx = (twist[0] + h * force[0] / pf.mass) / lin
    vy = (twist[1] + h * force[1] / pf.mass) / lin
    w = (twist[2] + h * torque / pf.inertia) / (1.0 + h * pf.angular_damping / pf.inertia)
    return np.array([pose[0] + h * vx, pose[1] + h * vy, pose[2] + h * w]), np.array([vx, vy, w])


def _slider_step(model: _Model, command: SimCommand, sliders, sv, tensions, g, h):
    """Carriage motion over ``h`` with brakes, the drives' soft limits and the mechanical end stops."""
    robot = model.robot
    braked = _braked(model, command)
    if braked.all():  # every carriage braked: nothing moves (the same result as the full update)
        return sliders, np.zeros_like(sv)
    load = _slider_loads(model, tensions, g) + _actuator_forces(model, command)
    m = model.slider_mass
    sv = (sv + h * load / m) / (1.0 + h * model.slider_damping / m)
    sv = np.where(braked, 0.0, sv)
    new = sliders + h * sv
    lo, hi = robot.slider_travel_min, robot.slider_travel_max
    # An active drive stops its carriage at the travel ends (never pulls it back if it is beyond).
    driven = model.active & ~braked
    soft = driven & (((new < lo) & (sv < 0)) | ((new > hi) & (sv > 0)))
    new = np.where(soft, np.where(sv < 0, np.minimum(sliders, lo), np.maximum(sliders, hi)), new)
    hard = ((new < model.stop_min) & (sv < 0)) | ((new > model.stop_max) & (sv > 0))
    new = np.minimum(np.maximum(new, model.stop_min), model.stop_max)
    return new, np.where(soft | hard, 0.0, sv)


def _apply_impulse(model: _Model, twist: np.ndarray, arm: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Remove the velocity of the platform point at ``arm`` along ``-normal`` (inelastic, frictionless)."""
    pf = model.robot.platform
    vn = normal[0] * (twist[0] - twist[2] * arm[1]) + normal[1] * (twist[1] + twist[2] * arm[0])
    if vn >= 0.0:
        return twist
    rn = arm[0] * normal[1] - arm[1] * normal[0]
    j = -vn / (1.0 / pf.mass + rn * rn / pf.inertia)
    return np.array([twist[0] + j * normal[0] / pf.mass, twist[1] + j * normal[1] / pf.mass,
                     twist[2] + j * rn / pf.inertia])


def _contacts(model: _Model, pose: np.ndarray, twist: np.ndarray, exits: np.ndarray,
              clearance: float | None = None) -> tuple:
    """Keep the platform inside the frame and off the exit points; returns ``(pose, twist, touching)``.

    ``clearance``: a lower bound (m) of the distance from the platform centre to every exit point, when
    the caller knows one (it saves the exit-point test).
    """
    # Quick rejection: the platform's circumscribed circle clears the walls and every exit point.
    r = model.radius + 1e-9
    x, y = float(pose[0]), float(pose[1])
    if abs(x) + r < model.frame_half[0] and abs(y) + r < model.frame_half[1]:
        if clearance is not None and clearance > r + model.max_length_floor:
            return pose, twist, False
        dx, dy = exits[0] - x, exits[1] - y
        reach = r + model.length_floor
        if np.all(dx * dx + dy * dy > reach * reach):
            return pose, twist, False
    touching = False
    for _ in range(4):  # one correction may push into another contact: the walls come last
        moved = False
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rot = np.array([[c, -s], [s, c]])
        # Exit points: none may lie inside the platform rectangle.
        local = rot.T @ (exits - pose[:2, None])
        inside = model.half_extent[:, None] - np.abs(local)
        for q in np.flatnonzero((inside[0] > 0.0) & (inside[1] > 0.0)):
            axis = 0 if inside[0, q] < inside[1, q] else 1
            n_local = np.zeros(2)
            n_local[axis] = 1.0 if local[axis, q] >= 0 else -1.0
            normal = -(rot @ n_local)  # the exit point pushes the platform away from itself
            pose = pose.copy()
            pose[:2] += normal * inside[axis, q]
            twist = _apply_impulse(model, twist, exits[:, q] - pose[:2], normal)
            touching = moved = True
        # Cable end fittings: no cable gets shorter than its l_min (the fitting meets the exit pulley).
        arms = rot @ model.robot.attachments
        vec = exits - pose[:2, None] - arms
        lengths = np.hypot(vec[0], vec[1])
        for q in np.flatnonzero(lengths < model.length_floor):
            normal = -vec[:, q] / lengths[q] if lengths[q] > 0.0 else -pose[:2] / max(np.hypot(*pose[:2]), 1e-12)
            pose = pose.copy()
            pose[:2] += normal * (model.length_floor[q] - lengths[q])
            twist = _apply_impulse(model, twist, arms[:, q], normal)
            touching = moved = True
        # Frame walls: every platform corner inside the frame rectangle.
        arms = rot @ model.corners
        pts = pose[:2, None] + arms
        for axis in (0, 1):
            half = model.frame_half[axis]
            for sign in (1.0, -1.0):
                depth = sign * pts[axis] - half
                k = int(np.argmax(depth))
                if depth[k] >= -1e-12:
                    touching = True
                    normal = np.zeros(2)
                    normal[axis] = -sign
                    if depth[k] > 0.0:
                        pose = pose.copy()
                        pose[axis] -= sign * depth[k]
                        pts[axis] -= sign * depth[k]
                        moved = True
                    for q in np.flatnonzero(depth >= -1e-12):
                        twist = _apply_impulse(model, twist, arms[:, q], normal)
        if not moved:
            break
    return pose, twist, touching


def _wrap(phi: float) -> float:
    if not -math.pi < phi <= math.pi:
        phi = -((-phi + math.pi) % (2.0 * math.pi) - math.pi)
    return phi


def step(robot: Robot, state: SimState, command: SimCommand, dt: float,
         params: SimParameters | None = None) -> SimState:
    """Advance the rig by one fixed step ``dt`` (s); pure function (the inputs are not modified).

    Parameters
    ----------
    robot : Robot
        Geometry, masses, limits and slider statuses.
    state : SimState
    command : SimCommand
        Winches in tension mode follow ``tensions``; winches with ``winch_hold`` hold their length.
    dt : float
        Step (s), > 0.
    params : SimParameters, optional
        Winch, hold and end-stop settings (``dt`` of ``params`` is not used here).

    Raises
    ------
    InputError
        ``dt`` not finite and positive.
    GeometryError
        A cable reached zero length.
    """
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)) \
            or not math.isfinite(dt) or dt <= 0:
        raise InputError(f'dt: time step must be finite and > 0 s, got {dt!r}')
    params = params or _DEFAULT_PARAMS
    model = _Model.of(robot, params)
    held = _winch_hold(model, command)
    if held.all():
        tensions = state.tensions  # every winch holds: the tensions come from the held cables below
    else:
        # Winches in tension mode: exact first-order response, then the rate limit.
        target = _tension_targets(robot, np.asarray(command.tensions, dtype=float))
        tau = params.winch_time_constant
        alpha = 1.0 if tau <= 0 else -math.expm1(-dt / tau)
        limit = model.rate_limits * dt
        delta = np.minimum(np.maximum(alpha * (target - state.tensions), -limit), limit)
        tensions = np.maximum(state.tensions + delta, 0.0)

    g = _geometry(robot, state.pose, state.sliders)
    g0_lengths = g.lengths
    if not held.any():
        pose, twist = _rigid_step(model, state.pose, state.twist, g.directions @ tensions + model.weight,
                                  float(g.moments @ tensions), dt)
        sliders, sv = state.sliders, state.slider_velocities
        if robot.n_sliders:
            sliders, sv = _slider_step(model, command, sliders, sv, tensions, g, dt)
        rest = None
    else:
        # Held winches: spring-damper cables (damping implicit), sub-stepped for their fastest mode.
        rest = np.full(robot.n_cables, np.nan) if state.hold_lengths is None else np.array(state.hold_lengths)
        new = held & np.isnan(rest)
        if new.any():  # brake engages: keep the unstretched length that gives today's tension
            rest[new] = g.lengths[new] - state.tensions[new] / model.stiffness[new]
        rest[~held] = np.nan
        n_sub = model.substeps(dt)
        h = dt / n_sub
        pose, twist = state.pose, state.twist
        sliders, sv = state.sliders, state.slider_velocities
        free = tensions
        for k in range(n_sub):
            if k:
                g = _geometry(robot, pose, sliders)
            twist, tensions, rest_h = _held_substep(model, g, twist, sv, free, held, np.where(held, rest, 0.0), h)
            rest = np.where(held, rest_h, np.nan)
            pose = pose + h * twist
            if robot.n_sliders:
                sliders, sv = _slider_step(model, command, sliders, sv, tensions, g, h)
    exits = g.exit_points if sliders is state.sliders else _exit_points(robot, sliders)
    # |centre - exit_i| >= l_i - |b_i| at the start of the step, less what the platform moved since
    moved = math.hypot(pose[0] - state.pose[0], pose[1] - state.pose[1]) + model.radius * abs(pose[2] - state.pose[2])
    clearance = float(np.min(g0_lengths - model.arm_norms)) - moved if sliders is state.sliders else None
    pose, twist, _ = _contacts(model, pose, twist, exits, clearance)
    pose = np.array([pose[0], pose[1], _wrap(float(pose[2]))])
    return SimState(pose=pose, twist=twist, sliders=sliders, slider_velocities=sv, tensions=tensions,
                    time=state.time + dt, hold_lengths=rest)


def measure(robot: Robot, state: SimState, command: SimCommand) -> SimMeasurement:
    """Sensor readings of the rig in ``state`` under ``command`` (see :class:`SimMeasurement`).

    Every cable length is the straight-line distance from exit point to attachment, taut or slack.
    """
    g = _geometry(robot, state.pose, state.sliders)
    rates = _length_rates(robot, g, state.twist, state.slider_velocities)
    if robot.n_sliders:
        model = _Model.of(robot, _DEFAULT_PARAMS)
        reaction = -_slider_loads(model, state.tensions, g)
        forces = np.where(_braked(model, command), reaction, _actuator_forces(model, command))
    else:
        forces = np.zeros(0)
    return SimMeasurement(slider_positions=state.sliders.copy(), slider_velocities=state.slider_velocities.copy(),
                          slider_forces=forces, cable_lengths=g.lengths.copy(), cable_length_rates=rates,
                          tensions=state.tensions.copy())


def saturation(robot: Robot, state: SimState, command: SimCommand,
               params: SimParameters | None = None) -> Saturation:
    """Limits hit by ``command`` and by the rig in ``state`` (see :class:`Saturation`)."""
    model = _Model.of(robot, params or _DEFAULT_PARAMS)
    held = _winch_hold(model, command)
    t = np.asarray(command.tensions, dtype=float)
    t_clamped = ~held & (t > 0) & ((t < robot.tension_min) | (t > robot.tension_max))
    active = model.active
    braked = _braked(model, command)
    f = np.asarray(command.slider_forces, dtype=float)
    f_clamped = active & ~braked & ((f < robot.slider_force_min) | (f > robot.slider_force_max))
    tol = 1e-12
    g = cable_geometry(robot, state.pose, state.sliders, check=False)
    s = state.sliders
    hard = (s <= model.stop_min + tol) | (s >= model.stop_max - tol)
    if robot.n_sliders:
        load = _slider_loads(model, state.tensions, g) + _actuator_forces(model, command)
        pushed = (((s <= robot.slider_travel_min + tol) & (load < -model.end_stop_load))
                  | ((s >= robot.slider_travel_max - tol) & (load > model.end_stop_load)))
        stop = hard | (active & ~braked & pushed)
    else:
        stop = np.zeros(0, bool)
    lengths = g.lengths
    out = (lengths < robot.length_min) | (lengths > robot.length_max)
    _, _, touching = _contacts(model, np.asarray(state.pose, float), np.zeros(3), _exit_points(robot, s))
    slipping = held & (state.tensions >= model.ceiling * (1.0 - 1e-9))
    return Saturation(tension_clamped=t_clamped, slider_force_clamped=f_clamped, at_end_stop=stop,
                      length_out_of_range=out, in_contact=touching, brake_slipping=slipping)


def mechanical_energy(robot: Robot, state: SimState) -> float:
    r"""Kinetic energy plus gravity potential plus the work potential ``sum T_i l_i`` of the cables (J).

    With constant tensions and no damping this is conserved by the exact dynamics (a constant-tension
    cable acts like a constant force along its own line, with potential ``T l``), which makes it a
    sanity check of the integrator.
    """
    pf = robot.platform
    v = state.twist
    ke = 0.5 * pf.mass * (v[0] ** 2 + v[1] ** 2) + 0.5 * pf.inertia * v[2] ** 2
    ke += 0.5 * float(robot.slider_mass @ state.slider_velocities ** 2) if robot.n_sliders else 0.0
    pe = -pf.mass * float(robot.gravity @ state.pose[:2])
    if robot.n_sliders:
        chains = list(robot.slider_chains)
        exit_pts = robot.rail_origins[:, chains] + state.sliders * robot.rail_directions[:, chains]
        pe -= float(robot.slider_mass @ (robot.gravity @ exit_pts))
    lengths = cable_geometry(robot, state.pose, state.sliders, check=False).lengths
    return float(ke + pe + state.tensions @ lengths)


def power_up_tensions(robot: Robot, pose: Any, sliders: Any = None, params: SimParameters | None = None
                      ) -> np.ndarray:
    r"""Pretensions (N), shape ``(n,)``, of a rig powered up braked at ``pose``: the tensions closest to
    :meth:`SimParameters.hold_tensions` within ``[T_min, ceiling]`` that balance gravity on the platform.

    ``min ||t - t_hold||`` subject to ``W t = -m g`` (``W``: the ``3 x n`` statics wrench matrix). Where no
    tension in ``[T_min, ceiling]`` balances the platform (a pose outside the wrench-closure set), the
    tensions may go down to 0 and the closest balance in the least-squares sense is returned: without
    gravity that is all zero, cables just taut at their held lengths (the held platform then settles by
    ``(residual force) / k``).
    """
    params = params or _DEFAULT_PARAMS
    g = _geometry(robot, as_array(pose, 'pose', (3,)).reshape(3), robot.home_sliders() if sliders is None
                  else as_array(sliders, 'sliders', (robot.n_sliders,)).reshape(robot.n_sliders))
    lo = np.array(robot.tension_min, dtype=float)
    hi = np.maximum(np.minimum(params.hold_ceilings(robot), robot.tension_max), lo)
    t0 = params.hold_tensions(robot)
    w = np.vstack([g.directions, g.moments[None, :]])
    rhs = -np.r_[robot.platform.mass * np.asarray(robot.gravity, dtype=float), 0.0]
    t = t0 - np.linalg.pinv(w) @ (w @ t0 - rhs)
    if np.all(t >= lo - 1e-12) and np.all(t <= hi + 1e-12):
        return np.clip(t, lo, hi)
    from scipy.optimize import lsq_linear  # only off the closed form's bounds (keeps the import cheap)
    scale = 1e3 * max(1.0, float(np.max(hi)))
    a = np.vstack([scale * w, np.eye(robot.n_cables)])
    b = np.r_[scale * rhs, t0]
    # Below T_min rather than unbalanced: a held platform must not move (all zero is always balanced
    # without gravity: the cables are then just taut at their held lengths).
    return np.clip(lsq_linear(a, b, bounds=(np.zeros_like(lo), hi + 1e-12)).x, 0.0, hi)


# ---------------------------------------------------------------------------------------------------
# stateful wrapper
# ---------------------------------------------------------------------------------------------------

class RigSimulator:
    """The rig with its command watchdog: what ``sim_hardware`` runs.

    Parameters
    ----------
    robot : Robot
    params : SimParameters, optional
    pose : array_like (3,), optional
        Initial pose; the frame centre by default.
    sliders : array_like (k,), optional
        Initial slider coordinates; home by default.

    Notes
    -----
    The rig starts in the safe hold (no command received yet): winches braked in a pretensioned
    equilibrium at the initial pose (:func:`power_up_tensions`), sliders braked. A command
    (:meth:`set_command`) is applied until ``params.command_timeout`` of simulated time passes without a
    new one; then the safe hold (:meth:`SimCommand.hold`: every winch holds the length it has, every
    slider brakes) applies until the next command. Leaving the hold, each winch starts from the tension
    it holds.
    """

    def __init__(self, robot: Robot, params: SimParameters | None = None, *, pose: Any = (0.0, 0.0, 0.0),
                 sliders: Any = None):
        self.params = params or SimParameters()
        self.robot = robot
        state = SimState.at_rest(robot, pose, sliders)
        _geometry(robot, state.pose, state.sliders)
        self.state = dataclasses.replace(state, tensions=power_up_tensions(robot, state.pose, state.sliders,
                                                                           self.params))
        self.command: SimCommand | None = None
        self.last_command_time = -math.inf
        self.commands_received = 0
        self._accumulator = 0.0

    # ----- commands ------------------------------------------------------------------------------
    @property
    def in_hold(self) -> bool:
        """True while the safe hold applies (no command yet, or the last one timed out)."""
        return self.command is None or self.state.time - self.last_command_time > self.params.command_timeout

    @property
    def applied_command(self) -> SimCommand:
        """The command the actuators follow now (the safe hold while :attr:`in_hold`)."""
        return _Model.of(self.robot, self.params).hold if self.in_hold else self.command

    def set_command(self, values: Any) -> None:
        """Apply an actuator vector (``robot.actuator_names`` order) from now on.

        Raises
        ------
        InputError
            Wrong length or non-finite values; the previous command stays in force.
        """
        self.command = SimCommand.from_actuators(self.robot, values)
        self.last_command_time = self.state.time
        self.commands_received += 1

    def set_robot(self, robot: Robot) -> None:
        """Switch to a robot with other slider statuses (same geometry), from the next step on.

        Sliders that become active keep their brake on until the next command, which is the first one
        to contain their force.
        """
        same = (robot.name == self.robot.name and robot.joint_names == self.robot.joint_names
                and all(np.array_equal(getattr(robot, a), getattr(self.robot, a))
                        for a in ('attachments', 'rail_origins', 'rail_directions')))
        if not same:
            raise ConfigError(f'set_robot: robot {robot.name!r} is not the simulated rig {self.robot.name!r} '
                              f'with other slider statuses; only slider statuses may change')
        old = self.robot.slider_status
        self.robot = robot
        if self.command is not None:
            hold = self.command.slider_hold.copy()
            for j, (was, now) in enumerate(zip(old, robot.slider_status)):
                if now == ACTIVE and was != ACTIVE:
                    hold[j] = True
            self.command = dataclasses.replace(self.command, slider_hold=hold)

    def set_params(self, params: SimParameters) -> None:
        """New winch, hold or timeout settings from the next step on (``dt`` may change too)."""
        self.params = params

    # ----- time ----------------------------------------------------------------------------------
    def step(self, n: int = 1) -> SimState:
        """Integrate ``n`` fixed steps of ``params.dt``; returns the new state."""
        for _ in range(int(n)):
            self.state = step(self.robot, self.state, self.applied_command, self.params.dt, self.params)
        return self.state

    def advance(self, duration: float, max_steps: int | None = None, budget_s: float | None = None) -> int:
        """Integrate as many whole steps as fit in ``duration`` (s) plus the remainder carried over from
        earlier calls; returns the number of steps taken.

        ``max_steps`` caps the work of one call (a real-time loop that fell behind drops the excess
        instead of spiralling); dropped time is not simulated. ``budget_s`` caps the wall-clock time of
        the call (s) the same way: on an overloaded host the simulation then runs slower than real time
        while its caller keeps its own rate (publishing, taking commands).
        """
        if not math.isfinite(duration) or duration < 0:
            raise InputError(f'duration: must be finite and >= 0, got {duration}')
        self._accumulator += duration
        n = int(math.floor(self._accumulator / self.params.dt + 1e-9))
        if max_steps is not None and n > max_steps:
            n = max_steps
            self._accumulator = 0.0
        else:
            self._accumulator -= n * self.params.dt
        if budget_s is None:
            self.step(n)
            return n
        end = time.perf_counter() + budget_s
        for k in range(n):
            self.step()
            if time.perf_counter() > end and k + 1 < n:
                self._accumulator = 0.0  # out of time: the rest is dropped, not owed
                return k + 1
        return n

    # ----- outputs ---------------------------------------------------------------------------------
    def measure(self) -> SimMeasurement:
        """The measurement (joint positions, velocities, efforts) of the current state under the applied command."""
        return measure(self.robot, self.state, self.applied_command)

    def saturation(self) -> Saturation:
        """The saturation report of the current state under the applied command."""
        return saturation(self.robot, self.state, self.applied_command, self.params)
