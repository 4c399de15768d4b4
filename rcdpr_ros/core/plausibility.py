r"""Plausibility of joint-state samples: finite but wrong sensor values do not reach the estimators.

A driver can report values that are finite, inside every message check, and still wrong: an encoder
glitch that reports 30 m/s on a cable whose length does not change, a length that jumps further than
the winch could have moved since the previous sample, a cable longer than its drum holds. Fed to the
twist estimate such a sample gives a wrong velocity feedback, and the controllers act on it.

:class:`JointPlausibility` checks each sample against the previous *accepted* one:

* **length or slider jump**: ``|q - q_prev| > v_max dt + position_tolerance`` (``v_max`` the
  fastest the winch / carriage can move, ``dt`` from the sample times): the sample is rejected
  (:class:`ImplausibleSample`, naming the joint). Comparing with the last accepted sample, a real
  step is accepted once the time since then makes it reachable.
* **out of range**: a cable longer than ``l_max + length_tolerance`` (more rope than the drum holds)
  is rejected; shorter than ``l_min`` stays a report of the callers (a real platform can get there).
* **velocity**: a reported velocity faster than ``v_max``, or one that disagrees with the
  differentiated position ``(q - q_prev) / dt`` by more than
  ``velocity_tolerance + velocity_relative_tolerance |v_diff|``, is replaced by the differentiated
  value for this sample (named in :attr:`PlausibleSample.problems`).
* **not measured** (``velocity: []``): every velocity is the differentiated position (zero on the
  first sample, where there is nothing to differentiate); :attr:`PlausibleSample.measured` says so.

Between samples further apart than ``max_gap`` the differentiated position says nothing about the
instantaneous velocity: the velocity check is skipped (measured values are used as reported, within
``v_max``), the jump check still applies. A sample less than ``min_interval`` after the reference (two
messages of one measurement cycle, or a driver whose publisher fired twice) is not differentiated
either: a reported velocity beyond ``v_max`` takes the reference's, and the sample does not become
the reference.

Every length is in m, velocity in m/s, time in s (the caller's clock: the samples' stamps).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import ConfigError, InputError
from .robot import Robot

__all__ = ['PlausibilityLimits', 'PlausibleSample', 'ImplausibleSample', 'JointPlausibility']


class ImplausibleSample(InputError):
    """A joint-state sample that cannot be a real configuration of the rig (the message names the joint)."""


@dataclass(frozen=True)
class PlausibilityLimits:
    """Limits of :class:`JointPlausibility` (validated; :class:`ConfigError` names the field).

    Attributes
    ----------
    max_cable_speed : float
        Fastest a winch pays out or reels in (m/s), > 0.
    max_slider_speed : float
        Fastest a carriage moves on its rail (m/s), > 0.
    velocity_tolerance : float
        Absolute disagreement allowed between a reported velocity and the differentiated position
        (m/s), >= 0 (encoder quantisation over one sample, acceleration over half a sample).
    velocity_relative_tolerance : float
        Disagreement allowed per m/s of the differentiated velocity, >= 0 (jitter of the sample times).
    position_tolerance : float
        Jump allowed on top of ``v_max dt`` (m), >= 0 (encoder noise).
    length_tolerance : float
        How far a cable length may exceed ``l_max`` before the sample is rejected (m), >= 0.
    max_gap : float
        Samples further apart than this (s, > 0) are not differentiated.
    min_interval : float
        Samples closer than this (s, >= 0) to the reference are not differentiated either (a position
        quotient over a fraction of a millisecond is noise; a driver may send two samples of one
        measurement cycle); they do not replace the reference.
    """

    max_cable_speed: float = 10.0
    max_slider_speed: float = 5.0
    velocity_tolerance: float = 0.3
    velocity_relative_tolerance: float = 0.5
    position_tolerance: float = 1e-3
    length_tolerance: float = 0.05
    max_gap: float = 0.25
    min_interval: float = 0.002

    def __post_init__(self) -> None:
        for name in ('max_cable_speed', 'max_slider_speed', 'max_gap'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f'PlausibilityLimits.{name}: must be finite and > 0, got {v!r}')
        for name in ('velocity_tolerance', 'velocity_relative_tolerance', 'position_tolerance',
                     'length_tolerance', 'min_interval'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f'PlausibilityLimits.{name}: must be finite and >= 0, got {v!r}')


@dataclass(frozen=True)
class PlausibleSample:
    """A joint-state sample after the checks of :class:`JointPlausibility`.

    Attributes
    ----------
    slider_positions, cable_positions : ndarray, (k,), (n,)
        As reported (m).
    slider_velocities, cable_velocities : ndarray, (k,), (n,)
        The velocities to use (m/s): reported, or differentiated where the report was implausible or
        missing.
    time : float
        Sample time (s).
    measured : bool
        The sample carried velocities.
    differentiated : bool
        Differentiated positions were available (a previous accepted sample within ``max_gap``).
    substituted : tuple of str
        Joints whose reported velocity was replaced by the differentiated one.
    problems : tuple of str
        One line per substituted joint, naming it and both values.
    reference : bool
        :meth:`JointPlausibility.accept` makes it the reference of the next checks (not when it came
        less than ``min_interval`` after the current reference).
    """

    slider_positions: np.ndarray
    cable_positions: np.ndarray
    slider_velocities: np.ndarray
    cable_velocities: np.ndarray
    time: float
    measured: bool
    differentiated: bool
    substituted: tuple = ()
    problems: tuple = field(default_factory=tuple)
    reference: bool = True


class JointPlausibility:
    """Checks joint-state samples against the rig's limits and the previous accepted sample.

    Call :meth:`check` with every sample, then :meth:`accept` with its result once the sample was
    used (e.g. after forward kinematics converged): only accepted samples are the reference of the
    jump check and of the differentiation.

    Parameters
    ----------
    robot : Robot
    limits : PlausibilityLimits, optional
    """

    def __init__(self, robot: Robot, limits: PlausibilityLimits | None = None):
        self.robot = robot
        self.limits = limits or PlausibilityLimits()
        self._last: PlausibleSample | None = None
        self.substitutions = 0
        self.rejections = 0

    @property
    def limits(self) -> PlausibilityLimits:
        """The plausibility limits in use."""
        return self._limits

    @limits.setter
    def limits(self, limits: PlausibilityLimits) -> None:
        r = self.robot
        self._limits = limits
        self._names = r.slider_names + r.cable_names
        self._vmax = np.concatenate([np.full(r.n_sliders, limits.max_slider_speed),
                                     np.full(r.n_cables, limits.max_cable_speed)])
        self._length_limit = r.length_max + limits.length_tolerance

    def set_robot(self, robot: Robot) -> None:
        """Same rig, other slider statuses: the joints and their limits are unchanged."""
        self.robot = robot
        self.limits = self._limits

    def reset(self) -> None:
        """Forget the previous sample (the next one is checked against the limits only)."""
        self._last = None

    def check(self, slider_positions: Any, cable_positions: Any, slider_velocities: Any = None,
              cable_velocities: Any = None, time: float = 0.0) -> PlausibleSample:
        """Check one sample (positions m, velocities m/s or ``None`` when not measured, time s).

        Raises
        ------
        ImplausibleSample
            A joint jumped further than it can move since the last accepted sample, or a cable is
            longer than its drum holds; the message names the joint and the values.
        InputError
            Wrong sizes.
        """
        r, lim = self.robot, self.limits
        s = _array(slider_positions, 'slider_positions', r.n_sliders)
        c = _array(cable_positions, 'cable_positions', r.n_cables)
        measured = slider_velocities is not None and cable_velocities is not None
        over = np.flatnonzero(c > self._length_limit)
        if over.size:
            i = int(over[0])
            self.rejections += 1
            raise ImplausibleSample(f'{r.cable_names[i]}: length {c[i]:.6g} m is beyond its maximum '
                                    f'{r.length_max[i]:g} m (+ {lim.length_tolerance:g} m): not a configuration '
                                    f'of the rig')
        names, vmax = self._names, self._vmax
        q = np.concatenate([s, c])
        last = self._last
        dt = None if last is None else float(time) - last.time
        if last is not None:
            q_prev = np.concatenate([last.slider_positions, last.cable_positions])
            step = np.abs(q - q_prev)
            reach = vmax * max(dt, 0.0) + lim.position_tolerance
            jump = np.flatnonzero(step > reach)
            if jump.size:
                i = int(jump[0])
                self.rejections += 1
                raise ImplausibleSample(f'{names[i]}: moved {step[i]:.4g} m in {max(dt, 0.0):.4g} s, faster than '
                                        f'it can move ({vmax[i]:g} m/s): sample rejected')
        can_diff = dt is not None and lim.min_interval <= dt <= lim.max_gap and dt > 0.0
        close = dt is not None and dt < lim.min_interval
        if can_diff:
            v_diff = (q - q_prev) / dt
        elif close:     # too close to differentiate: the reference's velocities stand in
            v_diff = np.concatenate([last.slider_velocities, last.cable_velocities])
        else:
            v_diff = np.zeros(q.size)
        if measured:
            v = np.concatenate([_array(slider_velocities, 'slider_velocities', r.n_sliders),
                                _array(cable_velocities, 'cable_velocities', r.n_cables)])
            bad = np.abs(v) > vmax
            if can_diff:
                bad |= np.abs(v - v_diff) > lim.velocity_tolerance + lim.velocity_relative_tolerance * np.abs(v_diff)
            idx = np.flatnonzero(bad)
            problems = tuple(f'{names[i]}: reported velocity {v[i]:.4g} m/s ' +
                             (f'disagrees with its differentiated position ({v_diff[i]:.4g} m/s): differentiated '
                              f'value used' if can_diff else
                              f'exceeds {vmax[i]:g} m/s: {v_diff[i]:.4g} m/s used') for i in idx)
            v = v.copy()
            v[idx] = v_diff[idx]
            substituted = tuple(names[i] for i in idx)
            self.substitutions += len(idx)
        else:
            v, problems, substituted = v_diff, (), ()
        k = r.n_sliders
        return PlausibleSample(slider_positions=s, cable_positions=c, slider_velocities=v[:k], cable_velocities=v[k:],
                               time=float(time), measured=measured, differentiated=can_diff,
                               substituted=substituted, problems=problems, reference=not close)

    def accept(self, sample: PlausibleSample) -> None:
        """Make ``sample`` the reference of the next checks (unless it was too close to the current one)."""
        if sample.reference or self._last is None:
            self._last = sample


def _array(value: Any, name: str, size: int) -> np.ndarray:
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (size,):
        raise InputError(f'{name}: expected {size} values, got {v.shape[0]}')
    if not np.all(np.isfinite(v)):
        raise InputError(f'{name}: non-finite value in {v.tolist()}')
    return v
