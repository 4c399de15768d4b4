r"""Pose control of ``pose_controller`` as plain numpy: goals, reference moves, PD law, integrator.

Poses are ``(x, y, phi)`` (m, m, rad), twists ``(v_x, v_y, omega)`` (m/s, m/s, rad/s) and wrenches
``(f_x, f_y, m_z)`` (N, N, N m, moments about the platform centre), all in the world frame.

Pieces
------
* :func:`pose_error`, :class:`PoseGains`, :class:`MinimumJerkMove` (the reference) and
  :func:`pd_wrench`: PD pose control with feed-forward ``M a_ref + C v_ref - m g``.
* :class:`PoseControlLoop`: what the node runs. A goal is checked and planned (capacity margin at the
  goal, the slider reconfiguration planner when it is too small, :class:`GoalDecision`); every cycle
  (:meth:`PoseControlLoop.step`) gives the PD wrench with its feedback scaled into the available
  wrench set (:func:`~rcdpr_ros.core.aws.scale_into_halfspaces`), the slider reference and the
  integral term with its anti-windup (integrate only while the feedback is not scaled down).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .argcheck import as_number, as_vector
from .aws import aws_generators, robot_feasibility_threshold, scale_into_halfspaces, zonotope_halfspaces
from .errors import ConfigError, InputError
from .kinematics import wrap_angle
from .reconfiguration import configuration_margin, plan_sliders
from .robot import Robot
from .workspace import platform_inside_frame
from .wrench import FORMULATIONS

__all__ = ['pose_error', 'PoseGains', 'MinimumJerkMove', 'ReferenceSample', 'pd_wrench', 'PdWrench',
           'PoseControlSettings', 'GoalDecision', 'ControlOutput', 'PoseControlLoop']


def pose_error(goal: Any, pose: Any) -> np.ndarray:
    """``goal - pose`` with the angle difference wrapped to ``(-pi, pi]``, shape (3,)."""
    e = as_vector(goal, 'goal', 3) - as_vector(pose, 'pose', 3)
    e[2] = float(wrap_angle(e[2]))
    return e


@dataclass(frozen=True)
class PoseGains:
    """PD gains of the pose controller (world frame).

    Attributes
    ----------
    kp : ndarray, (3,)
        Stiffness ``(N/m, N/m, N m/rad)``, >= 0.
    kd : ndarray, (3,)
        Damping ``(N s/m, N s/m, N m s/rad)``, >= 0.
    ki : ndarray, (3,)
        Integral gains ``(N/(m s), N/(m s), N m/(rad s))``, >= 0 (0 disables the integrator).
    integral_limit : ndarray, (3,)
        Largest magnitude of the integral term ``(N, N, N m)``, >= 0.
    """

    kp: Any
    kd: Any
    ki: Any = 0.0
    integral_limit: Any = 0.0

    def __post_init__(self) -> None:
        for name in ('kp', 'kd', 'ki', 'integral_limit'):
            object.__setattr__(self, name, as_vector(getattr(self, name), f'PoseGains.{name}', 3,
                                                     nonnegative=True, broadcast=True, error=ConfigError))


@dataclass(frozen=True)
class ReferenceSample:
    """Reference pose, twist and acceleration at one instant (world frame)."""

    pose: np.ndarray
    twist: np.ndarray
    accel: np.ndarray
    done: bool


@dataclass(frozen=True)
class MinimumJerkMove:
    r"""Minimum-jerk interpolation from ``start`` to ``goal`` (any dimension) over ``duration`` s.

    ``q(t) = q0 + (q1 - q0) (10 s^3 - 15 s^4 + 6 s^5)``, ``s = t / T``: zero velocity and acceleration at
    both ends; the peak speed is ``1.875 |q1 - q0| / T``.

    Attributes
    ----------
    start, goal : ndarray, (d,)
    duration : float
        ``T`` (s), >= 0 (0: a step to ``goal``).
    """

    start: np.ndarray
    goal: np.ndarray
    duration: float

    PEAK_SPEED_FACTOR = 1.875

    @classmethod
    def plan(cls, start: Any, goal: Any, max_speed: Any, min_duration: float = 0.0) -> 'MinimumJerkMove':
        """The shortest move whose peak speed stays below ``max_speed`` (per coordinate, > 0)."""
        q0 = np.asarray(start, dtype=float).reshape(-1)
        q1 = np.asarray(goal, dtype=float).reshape(-1)
        vmax = as_vector(max_speed, 'max_speed', q0.size, positive=True, broadcast=True, error=ConfigError)
        duration = max(float(min_duration), float(np.max(cls.PEAK_SPEED_FACTOR * np.abs(q1 - q0) / vmax,
                                                         initial=0.0)))
        return cls(q0, q1, duration)

    def sample(self, t: float) -> tuple:
        """``(position, velocity, acceleration)`` at time ``t`` (s) after the start, each (d,)."""
        delta = self.goal - self.start
        if self.duration <= 0.0 or t >= self.duration:
            z = np.zeros_like(delta)
            return self.goal.copy(), z, z.copy()
        s = max(0.0, float(t)) / self.duration
        p = s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)
        dp = 30.0 * s * s * (1.0 - s) ** 2 / self.duration
        ddp = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / self.duration ** 2
        return self.start + delta * p, delta * dp, delta * ddp


@dataclass(frozen=True)
class PdWrench:
    """Wrench of the pose controller, split into its parts (world frame, N, N, N m)."""

    feedforward: np.ndarray
    feedback: np.ndarray

    @property
    def total(self) -> np.ndarray:
        """Feed-forward plus feedback wrench, shape (3,)."""
        return self.feedforward + self.feedback


def pd_wrench(robot: Robot, pose: Any, twist: Any, reference: ReferenceSample, gains: PoseGains,
              integral: Any = None) -> PdWrench:
    r"""PD pose control with feed-forward, world frame.

    .. math:: w = \underbrace{M a_r + C v_r - m g}_{\text{feed-forward}} +
              \underbrace{K_p (q_r \ominus q) + K_d (v_r - v) + i}_{\text{feedback}}

    with ``M = diag(m, m, I)`` and ``C = diag(c_lin, c_lin, c_ang)`` of the platform, ``g`` the gravity
    of the robot (world frame; the platform weight is compensated) and ``i`` the integral term (given
    by the caller, already limited).

    Parameters
    ----------
    pose, twist : array_like, (3,)
        Current estimate.
    reference : ReferenceSample
    gains : PoseGains
    integral : array_like (3,), optional
        Integral term (N, N, N m).
    """
    pf = robot.platform
    mass = np.array([pf.mass, pf.mass, pf.inertia])
    damping = np.array([pf.linear_damping, pf.linear_damping, pf.angular_damping])
    gravity = np.array([robot.gravity[0], robot.gravity[1], 0.0])
    ff = mass * reference.accel + damping * reference.twist - pf.mass * gravity
    fb = gains.kp * pose_error(reference.pose, pose) + gains.kd * (reference.twist - as_vector(twist, 'twist', 3))
    if integral is not None:
        fb = fb + as_vector(integral, 'integral', 3)
    return PdWrench(feedforward=ff, feedback=fb)


@dataclass(frozen=True)
class PoseControlSettings:
    """Settings of :class:`PoseControlLoop` (validated; ConfigError names the field).

    Attributes
    ----------
    gains : PoseGains
    formulation : {'statics', 'paper'}
    max_speed : ndarray, (3,)
        Peak reference speed ``(m/s, m/s, rad/s)`` of a move, > 0.
    min_duration : float
        Shortest move (s), >= 0.
    slider_speed : float
        Peak reference speed of a slider move (m/s), > 0.
    aws_usage : float
        Fraction (0, 1] of the available wrench set (scaled about its centre) the commanded wrench may
        use; the feedback part is scaled down to stay inside.
    margin_threshold : float
        Capacity margin at the goal (with the current sliders) below which the sliders are re-planned.
    margin_target : float
        Margin the planner aims for (``min_travel``), >= ``margin_threshold``.
    required : None or array_like (3,) / (2, 3)
        Required wrench set of the margins (platform frame).
    planner_budget : int
        Margin evaluations of one plan (> 0).
    min_gap : float
        Least gap between sliders sharing a rail (m), >= 0.
    aws_refresh_s : float
        Age (s) after which the available wrench set used for the saturation is recomputed, >= 0
        (0: every cycle); it changes slowly with the configuration.
    """

    gains: PoseGains
    formulation: str = 'statics'
    max_speed: Any = (0.25, 0.25, 0.5)
    min_duration: float = 0.5
    slider_speed: float = 0.15
    aws_usage: float = 0.8
    margin_threshold: float = 2.0
    margin_target: float = 4.0
    required: Any = None
    planner_budget: int = 1000
    min_gap: float = 0.1
    aws_refresh_s: float = 0.05

    def __post_init__(self) -> None:
        if not isinstance(self.gains, PoseGains):
            raise ConfigError(f'PoseControlSettings.gains: expected PoseGains, got {type(self.gains).__name__}')
        if self.formulation not in FORMULATIONS:
            raise ConfigError(f'PoseControlSettings.formulation: {self.formulation!r} is not one of {FORMULATIONS}')
        object.__setattr__(self, 'max_speed', as_vector(self.max_speed, 'PoseControlSettings.max_speed', 3,
                                                        positive=True, broadcast=True, error=ConfigError))
        for name, lo, hi in (('min_duration', 0.0, 3600.0), ('slider_speed', 1e-6, 100.0), ('aws_usage', 1e-6, 1.0),
                             ('margin_threshold', -1e9, 1e9), ('margin_target', -1e9, 1e9), ('min_gap', 0.0, 100.0),
                             ('aws_refresh_s', 0.0, 10.0)):
            object.__setattr__(self, name, as_number(getattr(self, name), f'PoseControlSettings.{name}',
                                                     interval=(lo, hi)))
        if self.margin_target < self.margin_threshold:
            raise ConfigError(f'PoseControlSettings.margin_target ({self.margin_target:g}) must be >= '
                              f'margin_threshold ({self.margin_threshold:g})')
        if int(self.planner_budget) <= 0:
            raise ConfigError(f'PoseControlSettings.planner_budget: must be > 0, got {self.planner_budget!r}')


@dataclass(frozen=True)
class GoalDecision:
    """What :meth:`PoseControlLoop.set_goal` decided.

    Attributes
    ----------
    accepted : bool
    reason : str
        Why the goal was rejected, or how it is reached.
    goal : ndarray, (3,)
    margin_current : float
        Capacity margin at the goal with the current sliders (``-inf``: a cable out of its length range).
    reconfigure : bool
        The sliders move (a plan was needed).
    slider_goal : ndarray, (k,)
        Slider coordinates at the end of the move (m).
    margin_planned : float
        Margin at the goal with ``slider_goal``.
    path_margin : float
        Smallest margin sampled along the chosen path.
    strategy : str
        ``'together'`` (pose and sliders move at once), ``'sliders_first'`` or ``'pose_first'``.
    duration : float
        Total duration of the reference (s).
    """

    accepted: bool
    reason: str
    goal: np.ndarray
    margin_current: float = float('nan')
    reconfigure: bool = False
    slider_goal: np.ndarray | None = None
    margin_planned: float = float('nan')
    path_margin: float = float('nan')
    strategy: str = ''
    duration: float = 0.0


@dataclass(frozen=True)
class ControlOutput:
    """One cycle of :class:`PoseControlLoop`.

    Attributes
    ----------
    wrench : ndarray, (3,)
        Commanded wrench, world frame (N, N, N m).
    feedforward, feedback : ndarray, (3,)
        Its parts before scaling; ``wrench = feedforward + scale * feedback``.
    scale : float
        Fraction of the feedback kept to stay in the available wrench set (scaled by ``aws_usage``
        about its centre; the whole set when the feed-forward alone is outside the scaled one; 1 when it
        is outside the whole set, where scaling cannot help).
    reference : ReferenceSample
    slider_targets : ndarray, (k,)
        Reference slider coordinates of this instant (m) (only meaningful for active sliders).
    slider_velocities : ndarray, (k,)
        Their reference velocities (m/s).
    error : ndarray, (3,)
        ``goal - pose`` (angle wrapped).
    """

    wrench: np.ndarray
    feedforward: np.ndarray
    feedback: np.ndarray
    scale: float
    reference: ReferenceSample
    slider_targets: np.ndarray
    slider_velocities: np.ndarray
    error: np.ndarray


class PoseControlLoop:
    r"""Pose controller of the suite: goals, reference moves, PD with feed-forward, reconfiguration.

    A new goal is checked (platform inside the frame, cable lengths, capacity margin at the goal with
    the current sliders). When that margin is below ``margin_threshold`` the reconfiguration planner
    (:func:`~rcdpr_ros.core.reconfiguration.plan_sliders`, least travel to ``margin_target``, only the
    active sliders move) chooses new slider coordinates; a goal that no admissible slider placement
    makes wrench-feasible is rejected. The move is a minimum-jerk reference in ``(x, y, phi, s)``; of
    three strategies (pose and sliders together, sliders first, pose first) the one with the largest
    smallest capacity margin along the path is used.

    Each cycle (:meth:`step`) returns the PD wrench with feed-forward, its feedback part scaled so the
    command stays inside the available wrench set (``aws_usage``), and the slider reference, which the
    node publishes as ``slider_targets``.

    Integrator: with ``ki > 0`` the integral term :attr:`integral` (N, N, N m) adds to the feedback; it
    grows by ``ki * error * dt`` after every cycle whose feedback was not scaled down (anti-windup),
    limited to ``+-integral_limit``, and restarts from zero with every accepted goal. ``dt`` is the time
    since the previous cycle, commanded (:meth:`step`) or not (:meth:`skip`), at most
    :attr:`MAX_INTEGRATION_STEP_S`.
    """

    PATH_SAMPLES = 11
    MAX_INTEGRATION_STEP_S = 0.1

    def __init__(self, robot: Robot, settings: PoseControlSettings):
        self.robot = robot
        self.settings = settings
        self.goal: np.ndarray | None = None
        self.decision: GoalDecision | None = None
        self._segments: list = []
        self._start_time = 0.0
        self._aws: tuple | None = None     # (time, A, b, b_scaled) of the saturation
        self.integral = np.zeros(3)
        self._last_cycle: float | None = None

    def set_robot(self, robot: Robot) -> None:
        """New slider statuses (same rig); the running move continues."""
        self.robot = robot
        self._aws = None

    def set_settings(self, settings: PoseControlSettings) -> None:
        """New settings from the next cycle on (the move and the integral go on)."""
        self.settings = settings
        self._aws = None

    def _halfspaces(self, pose: np.ndarray, sliders: np.ndarray, now: float) -> tuple:
        """``(A, b, b_scaled)`` of the AWS at the current configuration, refreshed every ``aws_refresh_s``."""
        st = self.settings
        cached = self._aws
        if cached is not None and 0.0 <= now - cached[0] < st.aws_refresh_s:
            return cached[1:]
        gens, lo, hi, A, b = self._aws_halfspaces(pose, sliders)
        centre = A @ (gens @ (0.5 * (lo + hi))) if A.shape[0] else np.zeros(0)
        scaled = centre + st.aws_usage * (b - centre)
        self._aws = (float(now), A, b, scaled)
        return A, b, scaled

    def _aws_halfspaces(self, pose: np.ndarray, sliders: np.ndarray) -> tuple:
        """``(generators, lower, upper, A, b)`` of the available wrench set at one configuration (world frame)."""
        gens, lo, hi, _ = aws_generators(self.robot, pose, sliders, self.settings.formulation, 'world')
        return (gens, lo, hi) + zonotope_halfspaces(gens, lo, hi)

    # ----- goals ---------------------------------------------------------------------------------
    def _margins(self, poses: np.ndarray, sliders: np.ndarray) -> np.ndarray:
        return configuration_margin(self.robot, poses, sliders, self.settings.formulation, self.settings.required)

    def check_goal(self, goal: Any) -> str | None:
        """Reason a goal is not acceptable regardless of the sliders (outside the frame), or None."""
        g = as_vector(goal, 'goal', 3)
        if not bool(platform_inside_frame(self.robot, g)):
            fw, fh = self.robot.frame_size
            return (f'goal ({g[0]:.3f}, {g[1]:.3f}, {g[2]:.3f}): the platform '
                    f'({self.robot.platform.width:g} m x {self.robot.platform.height:g} m) does not fit inside '
                    f'the {fw:g} m x {fh:g} m frame at this pose')
        return None

    def set_goal(self, goal: Any, pose: Any, sliders: Any, now: float) -> GoalDecision:
        """Plan the move from the current configuration to ``goal``; returns the decision.

        A rejected goal leaves the running move (or hold) unchanged; an accepted one restarts the
        integral term from zero.
        """
        st, r = self.settings, self.robot
        g = as_vector(goal, 'goal', 3).copy()
        p0 = as_vector(pose, 'pose', 3)
        s0 = as_vector(sliders, 'sliders', r.n_sliders)
        g[2] = float(wrap_angle(g[2]))
        reason = self.check_goal(g)
        if reason is not None:
            return GoalDecision(False, reason, g)
        margin_now = float(self._margins(g, s0))
        s_goal, margin_goal, reconfigure = self._slider_goal(g, s0, margin_now)
        # wrench closure for the default zero required wrench (a margin of 0 there only says that slack
        # cables give the zero wrench); margin >= -tol for a required box
        threshold = robot_feasibility_threshold(r, st.required)
        if not margin_goal >= threshold:
            active = [r.slider_names[j] for j in r.active_sliders]
            what = ('with the current sliders' if not active
                    else f'for any placement of {", ".join(active)} the planner found')
            return GoalDecision(False, f'goal ({g[0]:.3f}, {g[1]:.3f}, {g[2]:.3f}) is not wrench-feasible {what}: '
                                f'capacity margin {margin_goal:.3g} < {threshold:.3g} (current sliders '
                                f'{margin_now:.3g})', g, margin_current=margin_now, margin_planned=margin_goal)
        name, worst, legs = self._best_path(g, p0, s0, s_goal, reconfigure)
        if not worst >= threshold:    # feasible at both ends, not on the way: the move would saturate
            return GoalDecision(False, f'goal ({g[0]:.3f}, {g[1]:.3f}, {g[2]:.3f}): every planned path leaves the '
                                f'wrench-feasible set (smallest capacity margin along the best path, {name}: '
                                f'{worst:.3g} < {threshold:.3g}); send an intermediate goal first', g,
                                margin_current=margin_now, reconfigure=reconfigure, slider_goal=s_goal,
                                margin_planned=margin_goal, path_margin=worst, strategy=name)
        vmax = np.concatenate([st.max_speed, np.full(r.n_sliders, st.slider_speed)])
        segments = [MinimumJerkMove.plan(a, b, vmax, st.min_duration) for a, b in legs]
        return self._start_move(g, segments, now, name, worst, margin_now, margin_goal, reconfigure, s_goal)

    def _start_move(self, goal: np.ndarray, segments: list, now: float, strategy: str, path_margin: float,
                    margin_now: float, margin_goal: float, reconfigure: bool, slider_goal: np.ndarray) -> GoalDecision:
        """Start the move along ``segments`` (integrator reset) and record the accepted decision."""
        self._segments = segments
        self._start_time = float(now)
        self.goal = goal
        self.integral = np.zeros_like(self.integral)
        how = (f'sliders re-planned ({strategy}): margin {margin_now:.3g} -> {margin_goal:.3g}' if reconfigure
               else f'current sliders: margin {margin_now:.3g}')
        self.decision = GoalDecision(True, how, goal, margin_current=margin_now, reconfigure=reconfigure,
                                     slider_goal=slider_goal, margin_planned=margin_goal, path_margin=path_margin,
                                     strategy=strategy, duration=sum(m.duration for m in segments))
        return self.decision

    def _slider_goal(self, goal: np.ndarray, sliders: np.ndarray, margin_now: float) -> tuple:
        """``(slider goal (k,), margin there, reconfigure)``: the current sliders, or the planner's
        placement when the margin at the goal is below ``margin_threshold`` and the plan improves it."""
        st, r = self.settings, self.robot
        active = [r.slider_names[j] for j in r.active_sliders]
        if margin_now < st.margin_threshold and active:
            plan = plan_sliders(r, goal, sliders, st.formulation, st.required, objective='min_travel',
                                target_margin=st.margin_target, budget=int(st.planner_budget), movable=active,
                                min_gap=st.min_gap)
            if plan.margin > margin_now:
                return np.asarray(plan.sliders, dtype=float), float(plan.margin), True
        return sliders.copy(), margin_now, False

    def _best_path(self, goal: np.ndarray, pose: np.ndarray, sliders: np.ndarray, slider_goal: np.ndarray,
                   reconfigure: bool) -> tuple:
        """``(strategy, smallest margin along it, legs)`` of the path with the largest smallest margin.

        Legs are ``(q_start, q_end)`` pairs in ``(x, y, phi, s)``; the angle moves the short way round.
        """
        g_cont = goal.copy()
        g_cont[2] = pose[2] + float(wrap_angle(goal[2] - pose[2]))
        q0 = np.concatenate([pose, sliders])
        q_mid_s = np.concatenate([pose, slider_goal])
        q_mid_p = np.concatenate([g_cont, sliders])
        q1 = np.concatenate([g_cont, slider_goal])
        options = {'together': [(q0, q1)]}
        if reconfigure:
            options['sliders_first'] = [(q0, q_mid_s), (q_mid_s, q1)]
            options['pose_first'] = [(q0, q_mid_p), (q_mid_p, q1)]
        best = None
        for name, legs in options.items():
            lam = np.linspace(0.0, 1.0, self.PATH_SAMPLES)
            pts = np.concatenate([a + lam[:, None] * (b - a) for a, b in legs])
            worst = float(np.min(self._margins(pts[:, :3], pts[:, 3:])))
            if best is None or worst > best[1] + 1e-9:
                best = (name, worst, legs)
        return best

    def hold(self, pose: Any, sliders: Any, now: float) -> None:
        """Hold ``pose`` (no move) with the sliders where they are, e.g. at start-up."""
        p = as_vector(pose, 'pose', 3)
        s = as_vector(sliders, 'sliders', self.robot.n_sliders)
        q = np.concatenate([p, s])
        self._segments = [MinimumJerkMove(q, q.copy(), 0.0)]
        self._start_time = float(now)
        self.goal = p.copy()
        self.decision = GoalDecision(True, 'holding the start pose', p.copy(), slider_goal=s.copy(),
                                     strategy='hold')

    @property
    def active(self) -> bool:
        """A goal or hold pose is set."""
        return bool(self._segments)

    def reference(self, now: float) -> tuple:
        """Reference ``(pose sample, slider positions (k,), slider velocities (k,))`` at ``now``."""
        t = float(now) - self._start_time
        for seg in self._segments:
            if t < seg.duration:
                q, dq, ddq = seg.sample(t)
                break
            t -= seg.duration
        else:
            q, dq, ddq = self._segments[-1].sample(math.inf)
        done = float(now) - self._start_time >= sum(s.duration for s in self._segments)
        ref = ReferenceSample(pose=q[:3].copy(), twist=dq[:3].copy(), accel=ddq[:3].copy(), done=done)
        return ref, q[3:].copy(), dq[3:].copy()

    # ----- cycle ---------------------------------------------------------------------------------
    def skip(self, now: float) -> None:
        """A cycle without a command (no fresh estimate): the integrator's clock advances to ``now`` (s)."""
        self._cycle_dt(now)

    def _cycle_dt(self, now: float) -> float:
        """Time (s) since the previous cycle, at most :attr:`MAX_INTEGRATION_STEP_S` (0 for the first)."""
        dt = 0.0 if self._last_cycle is None else min(now - self._last_cycle, self.MAX_INTEGRATION_STEP_S)
        self._last_cycle = now
        return dt

    def _integrate(self, error: np.ndarray, scale: float, dt: float) -> None:
        """Anti-windup integrator: integrate ``ki * error`` only when the feedback was not scaled down."""
        gains = self.settings.gains
        if np.any(gains.ki > 0) and scale >= 1.0:
            self.integral = np.clip(self.integral + gains.ki * error * dt, -gains.integral_limit,
                                    gains.integral_limit)

    # the pieces of a cycle that depend on the pose space (a spatial loop overrides them)
    _scale_into = staticmethod(scale_into_halfspaces)

    def _configuration(self, pose: Any, sliders: Any) -> tuple:
        """Validated ``(pose (3,), sliders (k,))`` of a cycle."""
        return as_vector(pose, 'pose', 3), as_vector(sliders, 'sliders', self.robot.n_sliders)

    def _pd(self, pose: np.ndarray, twist: Any, reference: ReferenceSample) -> PdWrench:
        """PD wrench with feed-forward of a cycle (:func:`pd_wrench`)."""
        return pd_wrench(self.robot, pose, twist, reference, self.settings.gains, self.integral)

    def _goal_error(self, pose: np.ndarray) -> np.ndarray:
        """``goal - pose`` (angle wrapped), zero without a goal."""
        return pose_error(self.goal, pose) if self.goal is not None else np.zeros(3)

    def step(self, pose: Any, twist: Any, sliders: Any, now: float) -> ControlOutput:
        """Wrench command of this cycle (world frame); then the integrator advances.

        Parameters
        ----------
        pose, twist : array_like, (3,)
            Current estimate, world frame (m, m, rad; m/s, m/s, rad/s).
        sliders : array_like, (k,)
            Measured slider coordinates (m).
        now : float
            Time (s, the caller's monotonic clock) of the reference and the integrator.

        Raises
        ------
        InputError
            No goal or hold pose set, or malformed inputs.
        """
        dt = self._cycle_dt(now)
        if not self._segments:
            raise InputError('no goal: call set_goal or hold first')
        p, s = self._configuration(pose, sliders)
        ref, s_ref, v_ref = self.reference(now)
        pd = self._pd(p, twist, ref)
        A, b, shrunk = self._halfspaces(p, s, now)
        scale = 1.0
        if A.shape[0]:
            # Keep inside the scaled set; if the feed-forward alone is outside it, inside the whole set;
            # if it is outside that too, scaling cannot help: the allocator gives the least violation.
            for bound in (shrunk, b):
                if np.all(A @ pd.feedforward <= bound):
                    scale = self._scale_into(pd.feedforward, pd.feedback, A, bound)
                    break
        wrench = pd.feedforward + scale * pd.feedback
        err = self._goal_error(p)
        self._integrate(err, scale, dt)
        return ControlOutput(wrench=wrench, feedforward=pd.feedforward, feedback=pd.feedback, scale=scale,
                             reference=ref, slider_targets=s_ref, slider_velocities=v_ref, error=err)
