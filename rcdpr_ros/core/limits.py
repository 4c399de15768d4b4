r"""Limits derived from the robot: PD stability, slider-target speed and carriage separation, goal rates.

A parameter range that is a generous constant (``kp`` in ``[0, 1e6]``) lets a user pick a value that
makes the rig unstable while every check says OK. The bounds here come from the robot and the loop:

* :func:`pd_gain_problem`: the sampled PD loop of the pose controller, per axis
  ``m a = u - c v`` (mass ``m`` and damping ``c`` for ``x`` and ``y``, inertia ``I`` and angular
  damping for ``phi``), the command held over the control period ``T`` (zero-order hold), applied
  after ``delay`` s (transport and computation, rounded up to whole periods) through a first-order
  actuator lag (the winch tension loop). The closed loop is linear and time-invariant: it is stable
  iff the spectral radius of its transition matrix is below 1 (:func:`pd_spectral_radius`). Gains are
  accepted when the loop stays stable with every gain multiplied by ``gain_margin`` (default 2, i.e.
  6 dB: the platform mass may be half the nominal one, or the delay longer, before it oscillates).
* :func:`check_slider_targets`: slider targets whose velocity exceeds the hold law's speed limit,
  or that would drive two carriages of one rail closer than a minimum separation (or through each
  other).
* :class:`RateGate`: at most one event per period (goal processing under a flood of goals).
* :func:`command_writers_problem`: more than one writer (or one not allowed) on a command topic.

SI units throughout; slider coordinates in m along their rails.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .errors import ConfigError
from .robot import ACTIVE, Robot
from .spatial import is_spatial

__all__ = ['LoopTiming', 'pd_spectral_radius', 'largest_stable_kp', 'pd_gain_problem', 'check_slider_targets',
           'RateGate', 'command_writers_problem', 'AXES']

#: Pose axes of the PD law with their units (stiffness, damping).
AXES = (('x', 'N/m', 'N s/m'), ('y', 'N/m', 'N s/m'), ('phi', 'N m/rad', 'N m s/rad'))


class LoopTiming:
    """Timing of the pose loop.

    Parameters
    ----------
    period : float
        Control period ``T`` (s), > 0.
    delay : float
        Time (s, >= 0) from the measurement to the command taking effect, rounded up to whole periods.
    actuator_lag : float
        Time constant (s, >= 0) of the actuator force (0: none).
    """

    def __init__(self, period: float, delay: float = 0.0, actuator_lag: float = 0.0):
        for name, v, positive in (('period', period, True), ('delay', delay, False),
                                  ('actuator_lag', actuator_lag, False)):
            if not (math.isfinite(v) and (v > 0 if positive else v >= 0)):
                raise ConfigError(f'LoopTiming.{name}: must be finite and {"> 0" if positive else ">= 0"}, got {v!r}')
        self.period, self.delay, self.actuator_lag = float(period), float(delay), float(actuator_lag)

    @property
    def delay_steps(self) -> int:
        """Whole control periods of delay (``ceil(delay / T)``, a little tolerance for rounding)."""
        return int(math.ceil(self.delay / self.period - 1e-9))

    def describe(self) -> str:
        """Short text: loop rate, delay in periods and actuator lag."""
        return (f'{1.0 / self.period:g} Hz, {self.delay_steps} period(s) of delay, '
                f'{self.actuator_lag:g} s actuator lag')


def pd_spectral_radius(mass: float, damping: float, kp: float, kd: float, timing: LoopTiming) -> float:
    r"""Spectral radius of the sampled PD loop of one axis (stable iff < 1).

    Plant ``m x'' = f - c x'``, actuator ``tau f' = u - f`` (``f = u`` without lag), command
    ``u_k = -kp x_k - kd v_k`` computed at each sample, held for one period and applied ``d`` periods
    later.

    Parameters
    ----------
    mass : float
        ``m`` (kg, or kg m^2 for the rotation), > 0.
    damping : float
        ``c`` (N s/m, N m s/rad), >= 0.
    kp, kd : float
        Gains (N/m, N s/m or N m/rad, N m s/rad), >= 0.
    timing : LoopTiming
    """
    if not (mass > 0 and damping >= 0 and kp >= 0 and kd >= 0):
        raise ConfigError(f'pd_spectral_radius: need mass > 0, damping, kp, kd >= 0; got {mass}, {damping}, '
                          f'{kp}, {kd}')
    import scipy.linalg     # (here: sim_hardware and model_node import this module and start faster without)
    tau = timing.actuator_lag
    if tau > 0:
        a = np.array([[0.0, 1.0, 0.0], [0.0, -damping / mass, 1.0 / mass], [0.0, 0.0, -1.0 / tau]])
        b = np.array([0.0, 0.0, 1.0 / tau])
    else:
        a = np.array([[0.0, 1.0], [0.0, -damping / mass]])
        b = np.array([0.0, 1.0 / mass])
    n = a.shape[0]
    # zero-order hold: expm of the block [[A, B], [0, 0]] gives Ad and Bd at once
    block = np.zeros((n + 1, n + 1))
    block[:n, :n], block[:n, n] = a, b
    e = scipy.linalg.expm(block * timing.period)
    ad, bd = e[:n, :n], e[:n, n]
    k = np.zeros(n)
    k[0], k[1] = kp, kd
    d = timing.delay_steps
    # state [z_k, u_{k-1}, ..., u_{k-d}]; u_k = -k z_k
    size = n + d
    m = np.zeros((size, size))
    if d == 0:
        m[:n, :n] = ad - np.outer(bd, k)
    else:
        m[:n, :n] = ad
        m[:n, n + d - 1] = bd              # the command of d periods ago acts now
        m[n, :n] = -k                      # the new command enters the delay line
        for j in range(1, d):
            m[n + j, n + j - 1] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def largest_stable_kp(mass: float, damping: float, kd: float, timing: LoopTiming, gain_margin: float = 2.0,
                      upper: float = 1e7) -> float:
    """Largest ``kp`` (bisection, 0.1 % resolution) for which the loop with ``kd`` stays stable with both
    gains multiplied by ``gain_margin``; 0 when no ``kp`` down to 1e-9 is (``kd`` too large)."""
    def ok(kp: float) -> bool:
        return pd_spectral_radius(mass, damping, gain_margin * kp, gain_margin * kd, timing) < 1.0
    # (kp = 0 leaves a pole at 1: start from a small kp, going down until one is stable)
    lo, hi = 0.0, 1.0
    while not ok(hi):
        hi *= 0.25
        if hi < 1e-9:
            return 0.0
    lo, hi = hi, 4.0 * hi
    while ok(hi):
        lo, hi = hi, hi * 4.0
        if hi > upper:
            return upper
    while hi - lo > 1e-3 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def pd_gain_problem(robot: Robot, kp: Sequence[float], kd: Sequence[float], timing: LoopTiming,
                    gain_margin: float = 2.0) -> str | None:
    """Why the pose controller's gains are not acceptable on ``robot`` with ``timing``, or ``None``.

    Each axis (``x``, ``y`` with the platform mass and linear damping, ``phi`` with its inertia and
    angular damping) must be stable with its gains times ``gain_margin`` (see the module docstring).
    The reason names the axis, the gains, the loop and the largest stable ``kp`` for that ``kd``.
    """
    if not (math.isfinite(gain_margin) and gain_margin >= 1.0):
        raise ConfigError(f'gain_margin: must be finite and >= 1, got {gain_margin!r}')
    pf = robot.platform
    # a spatial platform (3 x 3 inertia): its smallest principal inertia, the axis the phi gains hit hardest
    inertia = float(np.min(np.linalg.eigvalsh(pf.inertia))) if np.ndim(pf.inertia) == 2 else pf.inertia
    plant = ((pf.mass, pf.linear_damping), (pf.mass, pf.linear_damping), (inertia, pf.angular_damping))
    for i, ((mass, damping), (axis, kp_unit, kd_unit)) in enumerate(zip(plant, AXES)):
        rho = pd_spectral_radius(mass, damping, gain_margin * kp[i], gain_margin * kd[i], timing)
        if rho < 1.0:
            continue
        best = largest_stable_kp(mass, damping, kd[i], timing, gain_margin)
        hint = (f'the largest stable kp[{i}] with this kd is {best:.3g} {kp_unit}' if best > 0 else
                f'no kp is stable with kd[{i}] = {kd[i]:g} {kd_unit}: lower kd')
        return (f'kp[{i}] = {kp[i]:g} {kp_unit}, kd[{i}] = {kd[i]:g} {kd_unit} ({axis}): the sampled PD loop of '
                f'{robot.name} ({"mass" if i < 2 else "inertia"} {mass:g}, {timing.describe()}) is unstable with '
                f'a gain margin of {gain_margin:g} (spectral radius {rho:.3g} >= 1); {hint}')
    return None


def check_slider_targets(robot: Robot, names: Sequence[str], positions: Any, velocities: Any,
                         current_targets: Any, measured: Any, max_speed: float, min_separation: float) -> tuple:
    """Slider targets that must not be applied, and why: ``(reasons, refused names)``.

    Refused are a target velocity faster than ``max_speed`` (m/s; the hold law's speed limit, which a
    moving target would otherwise bypass), and a target that brings two carriages of one rail line
    closer than ``min_separation`` (m) or through each other. The order of a pair is that of the
    ``measured`` positions; a pair already closer than ``min_separation`` may not get closer.
    Entries that name no active slider, or are non-finite, are left to the caller's own checks.

    Parameters
    ----------
    names : sequence of str
        Slider names of the message.
    positions, velocities : array_like, (len(names),)
        Targets (m) and their velocities (m/s; empty: at rest).
    current_targets : array_like, (k,)
        Targets in force per slider (m; NaN: none).
    measured : array_like (k,) or None
        Measured slider positions (m); ``None``: the current targets give the order.

    Returns
    -------
    reasons : list of str
        One line per refusal, naming the slider(s) and the limit.
    refused : set of str
        Names whose entries must be dropped (the others may be applied).
    """
    from .reconfiguration import slider_constraints
    pos = np.asarray(positions, dtype=float).reshape(-1)
    vel = np.zeros(pos.shape) if velocities is None or len(velocities) == 0 else \
        np.asarray(velocities, dtype=float).reshape(-1)
    problems: list = []
    refused: set = set()
    if vel.shape != pos.shape or len(names) != pos.shape[0]:
        return problems, refused          # malformed: the caller's own checks say why
    index = {n: j for j, n in enumerate(robot.slider_names)}
    proposed = np.array(current_targets, dtype=float).reshape(-1).copy()
    for name, p, v in zip(names, pos, vel):
        j = index.get(name)
        if j is None or robot.slider_status[j] != ACTIVE or not (math.isfinite(p) and math.isfinite(v)):
            continue
        if abs(v) > max_speed * (1.0 + 1e-9):
            problems.append(f'{name}: target velocity {v:.4g} m/s exceeds slider_max_speed {max_speed:g} m/s')
            refused.add(name)
            continue
        proposed[j] = p
    order_from = np.asarray(measured, dtype=float).reshape(-1) if measured is not None else \
        np.array(current_targets, dtype=float).reshape(-1)
    if is_spatial(robot):   # 3D rails: pairs on one line, b's coordinate on a's rail
        from .spatial_workspace import _shared_rail_pairs
        pairs = [(a, b, order_from[a], order_from[b] * dot + shift, proposed[a], proposed[b] * dot + shift)
                 for a, b, dot, shift in _shared_rail_pairs(robot)]
    else:
        cons = slider_constraints(robot, min_gap=min_separation)
        if cons.pair_a.size == 0:
            return problems, refused
        line_now = cons.line_positions(order_from)
        line_new = cons.line_positions(proposed)
        pairs = [(a, b, line_now[a], line_now[b], line_new[a], line_new[b]) for a, b in zip(cons.pair_a, cons.pair_b)]
    for a, b, now_a, now_b, new_a, new_b in pairs:
        na, nb = robot.slider_names[a], robot.slider_names[b]
        if not (math.isfinite(new_a) and math.isfinite(new_b) and math.isfinite(now_a) and math.isfinite(now_b)):
            continue
        sign = 1.0 if now_a >= now_b else -1.0
        gap_now = sign * (now_a - now_b)
        gap_new = sign * (new_a - new_b)
        if gap_new >= min(min_separation, gap_now) - 1e-9:
            continue
        moved = [n for n in (na, nb) if n in names and n not in refused]
        for n in moved:
            refused.add(n)
        if moved:
            problems.append(f'{" and ".join(moved)}: target(s) leave {gap_new:.4g} m between {na} and {nb} on '
                            f'their shared rail, less than the minimum separation {min_separation:g} m '
                            f'(carriages cannot pass each other)')
    return problems, refused


class RateGate:
    """At most one event per ``period`` s (monotonic time of the caller)."""

    def __init__(self, period: float):
        if not (math.isfinite(period) and period >= 0):
            raise ConfigError(f'RateGate.period: must be finite and >= 0, got {period!r}')
        self.period = float(period)
        self._last = -math.inf

    def ready(self, now: float) -> bool:
        """Whether an event may happen at ``now`` (does not consume it)."""
        return now - self._last >= self.period

    def take(self, now: float) -> bool:
        """Consume the slot at ``now`` if it is free; whether it was."""
        if not self.ready(now):
            return False
        self._last = float(now)
        return True


def command_writers_problem(topic: str, writers: Sequence[str], allowed: Sequence[str] = ()) -> str | None:
    """Why the writers of a command topic must not drive the rig, or ``None``.

    Parameters
    ----------
    topic : str
    writers : sequence of str
        Fully qualified names (``/namespace/name``) of the nodes publishing on ``topic`` whose QoS lets
        their messages arrive.
    allowed : sequence of str
        Nodes allowed to write (fully qualified, or a bare name in any namespace); empty: any one node.

    A message does not say which writer sent it, so a topic with a writer that is not allowed (or,
    with ``allowed`` empty, with more than one writer) cannot be filtered: every command on it is
    refused until the graph is right again.
    """
    def ok(name: str) -> bool:
        return any(name == a or (not a.startswith('/') and name.rsplit('/', 1)[-1] == a) for a in allowed)
    if allowed:
        others = sorted(w for w in writers if not ok(w))
        if others:
            return (f'{topic}: {len(writers)} writers ({", ".join(sorted(writers))}); not in command_sources '
                    f'{list(allowed)}: {", ".join(others)}')
        return None
    if len(set(writers)) > 1:
        return (f'{topic}: {len(writers)} writers ({", ".join(sorted(writers))}); only one may command the rig '
                f'(name it in command_sources or stop the others)')
    return None
