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
* **Winches** track the commanded tension with a first-order lag (time constant
  ``winch_time_constant``, discretised exactly) and a rate limit (N/s). A positive command is first
  clamped to ``[T_min, T_max]`` of the cable; a command ``<= 0`` releases the cable (target 0: slack).
* **Sliders**: carriages of mass ``m_j`` on their rails with viscous damping ``c_j`` (the chain's
  ``slider.damping``) and gravity along the rail. *Active* sliders apply the commanded actuator force
  clamped to their force limits; *passive* sliders apply none (they move under the cable's pull);
  *locked* sliders, and any slider whose brake the command engages (``slider_hold``), keep their
  position with zero velocity (the brake takes the reaction). At a rail end stop the carriage stops
  (inelastic: the velocity into the stop is removed).

Integration: fixed step (default 1 kHz) semi-implicit (symplectic) Euler, with the viscous terms
treated implicitly, ``v+ = (v + dt F/m) / (1 + dt c/m)``, so damping never destabilises the step. The
applied forces depend on the pose only through the cable directions (tension is an input, not a
spring), so the step is stable for any of the bundled robots at 1 kHz, including 100 N tensions on
the 2 kg lab platform.

Safe hold (command timeout): every winch goes to the hold tension and every slider brakes. The
default hold tension is ``T_min + 10 % (T_max - T_min)`` per cable: high enough to keep the cables
taut, low enough to be harmless (10.45 N on the lab rig, 0.1 N on the paper robots). Equal tensions
are not in general in equilibrium: the platform may drift slowly, damped, towards a balanced pose
while the rig waits for commands.

All quantities are SI and in the world frame unless stated otherwise.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .argcheck import as_number
from .errors import ConfigError, GeometryError, InputError
from .kinematics import as_array, cable_geometry
from .robot import ACTIVE, LOCKED, MIN_LENGTH, Robot

__all__ = ['SimParameters', 'SimState', 'SimCommand', 'SimMeasurement', 'Saturation', 'step', 'measure',
           'saturation', 'end_stop_loads', 'mechanical_energy', 'RigSimulator', 'DEFAULT_RATE_HZ']

#: Default integration rate (Hz).
DEFAULT_RATE_HZ = 1000.0
#: Default hold tension as a fraction of each cable's tension range above ``T_min``.
HOLD_FRACTION = 0.1
#: Default winch rate limit: this many times ``T_max`` per second.
RATE_LIMIT_PER_TMAX = 10.0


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
        Tension (N) of the safe hold, clamped to each cable's ``[T_min, T_max]``; ``None`` means
        ``T_min + 10 % (T_max - T_min)``.
    command_timeout : float
        Time without a command (s) after which :class:`RigSimulator` goes to the safe hold.
    """

    dt: float = 1.0 / DEFAULT_RATE_HZ
    winch_time_constant: float = 0.02
    winch_rate_limit: float | None = None
    hold_tension: float | None = None
    command_timeout: float = 0.5

    def __post_init__(self) -> None:
        as_number(self.dt, 'dt', positive=True)
        as_number(self.winch_time_constant, 'winch_time_constant', nonnegative=True)
        if self.winch_rate_limit is not None:
            as_number(self.winch_rate_limit, 'winch_rate_limit', positive=True)
        if self.hold_tension is not None:
            as_number(self.hold_tension, 'hold_tension', nonnegative=True)
        as_number(self.command_timeout, 'command_timeout', positive=True)

    def hold_tensions(self, robot: Robot) -> np.ndarray:
        """Safe-hold tension of each cable (N), shape ``(n,)``."""
        lo, hi = robot.tension_min, robot.tension_max
        if self.hold_tension is None:
            return lo + HOLD_FRACTION * (hi - lo)
        return np.clip(float(self.hold_tension), lo, hi)

    def rate_limits(self, robot: Robot) -> np.ndarray:
        """Winch rate limit of each cable (N/s), shape ``(n,)``."""
        if self.winch_rate_limit is None:
            return RATE_LIMIT_PER_TMAX * np.maximum(robot.tension_max, 1e-9)
        return np.full(robot.n_cables, float(self.winch_rate_limit))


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
    """

    pose: np.ndarray
    twist: np.ndarray
    sliders: np.ndarray
    slider_velocities: np.ndarray
    tensions: np.ndarray
    time: float = 0.0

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
    """

    tensions: np.ndarray
    slider_forces: np.ndarray
    slider_hold: np.ndarray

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
        """Safe hold: hold tension on every cable, every slider braked."""
        return cls(tensions=params.hold_tensions(robot), slider_forces=np.zeros(robot.n_sliders),
                   slider_hold=np.ones(robot.n_sliders, bool))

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
        return np.concatenate([self.slider_velocities, self.cable_length_rates])

    @property
    def joint_efforts(self) -> np.ndarray:
        return np.concatenate([self.slider_forces, self.tensions])


@dataclass(frozen=True)
class Saturation:
    """Where the command or the rig hits a limit (for diagnostics).

    Attributes
    ----------
    tension_clamped : ndarray of bool, (n,)
        Positive commanded tension outside ``[T_min, T_max]``.
    slider_force_clamped : ndarray of bool, (k,)
        Active slider command outside its force limits.
    at_end_stop : ndarray of bool, (k,)
        Slider at a rail end stop.
    length_out_of_range : ndarray of bool, (n,)
        Cable length outside ``[l_min, l_max]``.
    """

    tension_clamped: np.ndarray
    slider_force_clamped: np.ndarray
    at_end_stop: np.ndarray
    length_out_of_range: np.ndarray

    @property
    def any(self) -> bool:
        return bool(self.tension_clamped.any() or self.slider_force_clamped.any() or self.at_end_stop.any()
                    or self.length_out_of_range.any())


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
        self.rail = robot.rail_directions[:, self.chains]
        self.slider_mass = np.asarray(robot.slider_mass, dtype=float)
        self.slider_damping = np.array([robot.chains[i].slider.damping for i in robot.slider_chains], dtype=float)
        self.slider_weight = self.slider_mass * (robot.gravity @ self.rail) if robot.n_sliders else np.zeros(0)
        self.rate_limits = params.rate_limits(robot)
        self.hold = SimCommand.hold(robot, params)
        pf = robot.platform
        self.weight = pf.mass * np.asarray(robot.gravity, dtype=float)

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


def step(robot: Robot, state: SimState, command: SimCommand, dt: float,
         params: SimParameters | None = None) -> SimState:
    """Advance the rig by one fixed step ``dt`` (s); pure function (the inputs are not modified).

    Parameters
    ----------
    robot : Robot
        Geometry, masses, limits and slider statuses.
    state : SimState
    command : SimCommand
    dt : float
        Step (s), > 0.
    params : SimParameters, optional
        Winch time constant and rate limit (``dt`` of ``params`` is not used here).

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
    # Winches: exact first-order response, then the rate limit.
    target = _tension_targets(robot, np.asarray(command.tensions, dtype=float))
    tau = params.winch_time_constant
    alpha = 1.0 if tau <= 0 else -math.expm1(-dt / tau)
    limit = model.rate_limits * dt
    delta = np.minimum(np.maximum(alpha * (target - state.tensions), -limit), limit)
    tensions = np.maximum(state.tensions + delta, 0.0)

    g = _geometry(robot, state.pose, state.sliders)
    pf = robot.platform
    force = g.directions @ tensions + model.weight
    torque = float(g.moments @ tensions)
    v = state.twist
    lin = 1.0 + dt * pf.linear_damping / pf.mass
    vx = (v[0] + dt * force[0] / pf.mass) / lin
    vy = (v[1] + dt * force[1] / pf.mass) / lin
    w = (v[2] + dt * torque / pf.inertia) / (1.0 + dt * pf.angular_damping / pf.inertia)
    x = state.pose[0] + dt * vx
    y = state.pose[1] + dt * vy
    phi = state.pose[2] + dt * w
    if not -math.pi < phi <= math.pi:
        phi = -((-phi + math.pi) % (2.0 * math.pi) - math.pi)

    sliders = state.sliders
    sv = state.slider_velocities
    if robot.n_sliders:
        load = _slider_loads(model, tensions, g) + _actuator_forces(model, command)
        m = model.slider_mass
        sv = (sv + dt * load / m) / (1.0 + dt * model.slider_damping / m)
        sv = np.where(_braked(model, command), 0.0, sv)
        sliders = sliders + dt * sv
        lo, hi = robot.slider_travel_min, robot.slider_travel_max
        stop = ((sliders < lo) & (sv < 0)) | ((sliders > hi) & (sv > 0))
        sliders = np.minimum(np.maximum(sliders, lo), hi)
        sv = np.where(stop, 0.0, sv)
    return SimState(pose=np.array([x, y, phi]), twist=np.array([vx, vy, w]), sliders=sliders,
                    slider_velocities=sv, tensions=tensions, time=state.time + dt)


def measure(robot: Robot, state: SimState, command: SimCommand) -> SimMeasurement:
    """Sensor readings of the rig in ``state`` under ``command`` (see :class:`SimMeasurement`)."""
    g = _geometry(robot, state.pose, state.sliders)
    v = state.twist
    # Velocity of each platform attachment: v + omega x arm.
    att_vx = v[0] - v[2] * g.arms[1]
    att_vy = v[1] + v[2] * g.arms[0]
    coord_rate = np.zeros(robot.n_cables)
    if robot.n_sliders:
        coord_rate[list(robot.slider_chains)] = state.slider_velocities
    exit_vx = coord_rate * robot.rail_directions[0]
    exit_vy = coord_rate * robot.rail_directions[1]
    rates = g.directions[0] * (exit_vx - att_vx) + g.directions[1] * (exit_vy - att_vy)
    if robot.n_sliders:
        model = _Model.of(robot, _DEFAULT_PARAMS)
        reaction = -_slider_loads(model, state.tensions, g)
        forces = np.where(_braked(model, command), reaction, _actuator_forces(model, command))
    else:
        forces = np.zeros(0)
    return SimMeasurement(slider_positions=state.sliders.copy(), slider_velocities=state.slider_velocities.copy(),
                          slider_forces=forces, cable_lengths=g.lengths.copy(), cable_length_rates=rates,
                          tensions=state.tensions.copy())


def saturation(robot: Robot, state: SimState, command: SimCommand) -> Saturation:
    """Limits hit by ``command`` and by the rig in ``state`` (see :class:`Saturation`)."""
    t = np.asarray(command.tensions, dtype=float)
    t_clamped = (t > 0) & ((t < robot.tension_min) | (t > robot.tension_max))
    model = _Model.of(robot, _DEFAULT_PARAMS)
    active = model.active
    braked = _braked(model, command)
    f = np.asarray(command.slider_forces, dtype=float)
    f_clamped = active & ~braked & ((f < robot.slider_force_min) | (f > robot.slider_force_max))
    tol = 1e-12
    stop = (state.sliders <= robot.slider_travel_min + tol) | (state.sliders >= robot.slider_travel_max - tol)
    lengths = cable_geometry(robot, state.pose, state.sliders, check=False).lengths
    out = (lengths < robot.length_min) | (lengths > robot.length_max)
    return Saturation(tension_clamped=t_clamped, slider_force_clamped=f_clamped, at_end_stop=stop,
                      length_out_of_range=out)


def end_stop_loads(robot: Robot, state: SimState, command: SimCommand) -> np.ndarray:
    """Force (N) each slider's end stop carries, shape ``(k,)``: 0 away from the stops and for braked
    sliders (the brake takes the load), else the net carriage force (cable pull, gravity, actuator)
    that pushes into the stop. A carriage resting at its stop with no net force carries 0.
    """
    if not robot.n_sliders:
        return np.zeros(0)
    model = _Model.of(robot, _DEFAULT_PARAMS)
    g = _geometry(robot, state.pose, state.sliders)
    net = _slider_loads(model, state.tensions, g) + _actuator_forces(model, command)
    tol = 1e-12
    into = np.where(state.sliders >= robot.slider_travel_max - tol, np.maximum(net, 0.0), 0.0) + \
        np.where(state.sliders <= robot.slider_travel_min + tol, np.maximum(-net, 0.0), 0.0)
    return np.where(_braked(model, command), 0.0, into)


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
    The rig starts in the safe hold with the cables at the hold tension (no command received yet). A
    command (:meth:`set_command`) is applied until ``params.command_timeout`` of simulated time passes
    without a new one; then the safe hold (:meth:`SimCommand.hold`) applies until the next command.
    """

    def __init__(self, robot: Robot, params: SimParameters | None = None, *, pose: Any = (0.0, 0.0, 0.0),
                 sliders: Any = None):
        self.params = params or SimParameters()
        self.robot = robot
        self.state = SimState.at_rest(robot, pose, sliders, self.params.hold_tensions(robot))
        _geometry(robot, self.state.pose, self.state.sliders)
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

    def advance(self, duration: float, max_steps: int | None = None) -> int:
        """Integrate as many whole steps as fit in ``duration`` (s) plus the remainder carried over from
        earlier calls; returns the number of steps taken.

        ``max_steps`` caps the work of one call (a real-time loop that fell behind drops the excess
        instead of spiralling); dropped time is not simulated.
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
        self.step(n)
        return n

    # ----- outputs ---------------------------------------------------------------------------------
    def measure(self) -> SimMeasurement:
        return measure(self.robot, self.state, self.applied_command)

    def saturation(self) -> Saturation:
        return saturation(self.robot, self.state, self.applied_command)
