r"""SE(3) pose control of a spatial (6-DOF) robot: the spatial counterpart of :mod:`.pose_control`.

:class:`SpatialPoseControlLoop` has the interface of :class:`~rcdpr_ros.core.pose_control.PoseControlLoop`
(``set_goal``, ``hold``, ``step``, ``skip``, ``reference``, ``set_robot``, ``set_settings``, ``goal``,
``decision``, ``integral``) and returns the same :class:`~rcdpr_ros.core.pose_control.GoalDecision` and
:class:`~rcdpr_ros.core.pose_control.ControlOutput`, with 6-vectors: poses ``(x, y, z, rx, ry, rz)``
(m, rotation vector in rad), twists ``(v, w)`` and wrenches ``(f, m)`` (N, N m about the platform
origin), all in the world frame.

Why a subclass with SE(3) pieces and not one generic class: the planar loop's error wraps one angle, its
reference interpolates ``phi`` linearly and its saturation uses the planar zonotope's half-spaces; on
SE(3) the error is a rotation vector, the reference turns about one axis and the half-spaces come from
the 6D facet normals. The planar cycle (:meth:`~rcdpr_ros.core.pose_control.PoseControlLoop.step`) calls
those pieces through small hooks (``_configuration``, ``_pd``, ``_aws_halfspaces``, ``_scale_into``,
``_goal_error``, ``_integrate``) that this class overrides, together with goal planning and the
reference; the planar code paths and answers stay as they were (byte-identical), and the shared pieces
(:class:`~rcdpr_ros.core.pose_control.MinimumJerkMove`, the settings, the decision and output types, the
cycle and its integrator clock) are reused.

Control law
-----------
* **Error** in SE(3): ``e_p = p_ref - p`` and ``e_R = log(R_ref R^T)`` (rotation vector, world frame).
* **Reference**: a minimum-jerk move of the position and of the rotation vector ``sigma(t) delta``
  with ``delta = log(R_goal R_start^T)``, so ``R_ref = exp(sigma delta) R_start`` turns about one fixed
  axis and its angular velocity and acceleration are exactly ``sigma' delta`` and ``sigma'' delta``;
  the sliders' reference moves in the same minimum-jerk time (strategies ``together``,
  ``sliders_first``, ``pose_first`` as for planar robots, the one with the largest smallest margin).
* **Wrench** ``= feed-forward + feedback``: ``(m a_ref + c_lin v_ref - m g, I_w alpha_ref + c_ang w_ref
  - (R c) x m g)`` (gravity compensation of the force and of the moment of an offset centre of gravity;
  the inertial terms treat the origin as the centre of gravity) plus ``Kp e + Kd (V_ref - V) +
  integral``; the feedback is scaled down to stay inside ``aws_usage`` of the available wrench set
  (half-spaces of the 6D zonotope from its facet normals).
* **Gains**: the node's 3-vectors ``(x, y, phi)`` map to 6 axes by :func:`spatial_gains`: the planar
  ``x`` (horizontal) gain on world x and y, the planar ``y`` (vertical, against gravity) gain on z, the
  ``phi`` gain on the three rotation axes. ``max_speed`` maps the same way.
* **Goal checks**: the platform origin inside the frame box, then the 6D capacity margin
  (:func:`~rcdpr_ros.core.spatial_statics.spatial_capacity_margin`) of the required set
  ``-w_gravity +- wrench_box`` at the goal. Below ``margin_threshold`` the active sliders are
  re-planned (:func:`~rcdpr_ros.core.spatial_workspace.plan_spatial_sliders`, then pulled back towards
  the current sliders as long as the margin stays at ``margin_target``: least travel), with
  ``min_gap`` kept between sliders that share a rail; a goal no placement makes feasible, or whose every
  path leaves the feasible set, is rejected.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .argcheck import as_vector
from .errors import GeometryError, InputError
from .pose_control import (GoalDecision, MinimumJerkMove, PdWrench, PoseControlLoop, PoseControlSettings, PoseGains,
                           ReferenceSample)
from .se3 import as_pose, matrix_to_rotvec, pose_vector, rotvec_to_matrix, spatial_geometry
from .spatial import SpatialRobot
from .spatial_statics import (facet_normals, gravity_box, gravity_wrench, spatial_aws_generators,
                              spatial_capacity_margin, spatial_feasibility_threshold)
from .spatial_workspace import _shared_rail_pairs, plan_spatial_sliders, spatial_limit_problems

__all__ = ['spatial_gains', 'se3_error', 'spatial_pd_wrench', 'zonotope_halfspaces6', 'scale_into_halfspaces6',
           'SpatialPoseControlLoop', 'DEFAULT_WRENCH_BOX', 'SPATIAL_GAINS', 'SPATIAL_ALLOCATOR']

#: Half-widths (N, N, N, N m, N m, N m) of the required wrench box around the gravity hold wrench.
DEFAULT_WRENCH_BOX = (10.0, 10.0, 10.0, 1.0, 1.0, 1.0)
#: ``pose_controller`` gains (planar layout: horizontal, vertical, rotation) for the bundled spatial robots
#: (10 kg, 0.05 kg m^2): translation 4.5 rad/s with damping ratio 0.7, rotation two real poles (10 and
#: 20 rad/s); inside the sampled-loop bound with its gain margin 2 (100 Hz, 10 ms delay, 20 ms winch lag).
SPATIAL_GAINS = {'kp': (200.0, 200.0, 10.0), 'kd': (60.0, 60.0, 1.0)}
#: ``tension_allocator`` pretension for them (N): well above ``T_min`` (7.2 N), so that the 2-D null space
#: of 8 cables is not decided by cables switching on and off their lower bound while the platform moves.
SPATIAL_ALLOCATOR = {'tension_reference': 60.0}


def _six(v: Any) -> np.ndarray:
    """A planar ``(x, y, phi)`` 3-vector on the 6 spatial axes ``(x, y, z, rx, ry, rz)`` (see the module)."""
    v = np.asarray(v, dtype=float)
    return np.array([v[0], v[0], v[1], v[2], v[2], v[2]])


def spatial_gains(gains: PoseGains) -> tuple:
    """``(kp, kd, ki, integral_limit)``, each (6,), of planar :class:`PoseGains` (x, y, phi)."""
    return tuple(_six(getattr(gains, k)) for k in ('kp', 'kd', 'ki', 'integral_limit'))


def se3_error(goal: Any, pose: Any) -> np.ndarray:
    """``(p_goal - p, log(R_goal R^T))`` (6,), world frame (m, rad)."""
    pg, rg = as_pose(goal, 'goal')
    p, rot = as_pose(pose, 'pose')
    return np.concatenate([pg - p, matrix_to_rotvec(rg @ rot.T)])


def spatial_pd_wrench(robot: SpatialRobot, pose: Any, twist: Any, reference: ReferenceSample, gains: tuple,
                      integral: Any = None) -> PdWrench:
    """PD wrench with feed-forward and gravity compensation (world frame, (6,) parts; see the module)."""
    pf = robot.platform
    _, rot = as_pose(pose)
    inertia_w = rot @ pf.inertia @ rot.T
    acc, vel = reference.accel, reference.twist
    ff = -gravity_wrench(robot, pose)
    ff[:3] += pf.mass * acc[:3] + pf.linear_damping * vel[:3]
    ff[3:] += inertia_w @ acc[3:] + pf.angular_damping * vel[3:]
    kp, kd = gains[0], gains[1]
    fb = kp * se3_error(reference.pose, pose) + kd * (vel - as_vector(twist, 'twist', 6))
    if integral is not None:
        fb = fb + as_vector(integral, 'integral', 6)
    return PdWrench(feedforward=ff, feedback=fb)


def zonotope_halfspaces6(generators: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple:
    """Half-spaces ``A w <= b`` of the 6D zonotope ``{W x : lower <= x <= upper}`` (unit rows).

    One pair of facets per 5-subset of generators that spans a facet (see
    :func:`~rcdpr_ros.core.spatial_statics.facet_normals`); an empty ``A`` for a flat set.
    """
    w = np.asarray(generators, dtype=float)
    r = np.maximum(0.5 * (upper - lower), 0.0)
    centre = w @ (0.5 * (upper + lower))
    g = w * r
    normals, valid = facet_normals(g[None])
    c = normals[0][valid[0]]
    if c.shape[0] == 0:
        return np.zeros((0, 6)), np.zeros(0)
    c = c / np.linalg.norm(c, axis=1, keepdims=True)
    support = np.abs(c @ g).sum(1)
    proj = c @ centre
    return np.vstack([c, -c]), np.concatenate([proj + support, support - proj])


def scale_into_halfspaces6(base: np.ndarray, delta: np.ndarray, A: np.ndarray, b: np.ndarray) -> float:
    """Largest ``alpha`` in [0, 1] with ``A (base + alpha delta) <= b`` (0 when ``base`` is outside)."""
    slack = b - A @ base
    if A.shape[0] == 0 or np.any(slack < 0):
        return 0.0
    rate = A @ delta
    grow = rate > 1e-15
    return float(min(1.0, np.min(slack[grow] / rate[grow]))) if np.any(grow) else 1.0


class _Leg:
    """One minimum-jerk leg in ``(p, theta, s)`` with ``theta`` the rotation vector from ``base`` (3, 3)."""

    def __init__(self, move: MinimumJerkMove, base: np.ndarray):
        self.move, self.base, self.duration = move, base, move.duration


class SpatialPoseControlLoop(PoseControlLoop):
    r"""SE(3) pose controller with gravity compensation and slider reconfiguration (see the module docstring).

    Parameters
    ----------
    robot : SpatialRobot
    settings : PoseControlSettings
        The planar settings; 3-vectors map to 6 axes (:func:`spatial_gains`), ``required`` is not used
        (the required set is the gravity hold wrench plus ``wrench_box``), ``formulation`` must be
        ``statics``.
    wrench_box : array_like (6,)
        Half-widths (N, N m) of the required wrench box around the gravity hold wrench.
    """

    PULL_BACK_STEPS = 10

    def __init__(self, robot: SpatialRobot, settings: PoseControlSettings, wrench_box: Any = DEFAULT_WRENCH_BOX):
        self.wrench_box = as_vector(wrench_box, 'wrench_box', 6, nonnegative=True, broadcast=True)
        super().__init__(robot, settings)
        self.set_settings(settings)
        self.integral = np.zeros(6)

    def set_settings(self, settings: PoseControlSettings) -> None:
        """New settings from the next cycle on (the move and the integral go on); ``statics`` only."""
        if settings.formulation != 'statics':
            raise InputError(f"formulation: {settings.formulation!r} is not defined for a spatial robot "
                             f"(use 'statics')")
        super().set_settings(settings)
        self._gains = spatial_gains(settings.gains)
        self._max_speed = _six(settings.max_speed)

    # ----- margins -------------------------------------------------------------------------------
    def required(self, pose: Any) -> np.ndarray:
        """Required wrench box (2, 6) at ``pose``: the gravity hold wrench ``+- wrench_box``."""
        return gravity_box(self.robot, pose, self.wrench_box)

    def margin(self, pose: Any, sliders: Any) -> float:
        """6D capacity margin of :meth:`required` at one configuration; ``-inf`` outside the limits."""
        return float(self.margins(np.asarray(pose, dtype=float)[None], np.asarray(sliders, dtype=float)[None])[0])

    def margins(self, poses: np.ndarray, sliders: np.ndarray) -> np.ndarray:
        """:meth:`margin` of a batch ``poses`` (N, 6), ``sliders`` (N, k): one batched margin call when the
        centre of gravity is the platform origin (the required box is then the same at every pose)."""
        r = self.robot
        out = np.full(poses.shape[0], -math.inf)
        try:
            lengths = spatial_geometry(r, poses, sliders).lengths
        except GeometryError:
            return np.array([self._margin_one(p, s) for p, s in zip(poses, sliders)])
        lo, hi = r.frame_bounds
        tol = 1e-9
        ok = (np.all((poses[:, :3] >= lo - tol) & (poses[:, :3] <= hi + tol), axis=1)
              & np.all((sliders >= r.slider_travel_min - tol) & (sliders <= r.slider_travel_max + tol), axis=1)
              & np.all((lengths >= r.length_min - tol) & (lengths <= r.length_max + tol), axis=1))
        if not np.any(ok):
            return out
        if np.any(r.platform.center_of_gravity):
            out[ok] = [self._margin_one(p, s) for p, s in zip(poses[ok], sliders[ok])]
        else:
            out[ok] = spatial_capacity_margin(r, poses[ok], sliders[ok], self.required(poses[0]))
        return out

    def _margin_one(self, pose: np.ndarray, sliders: np.ndarray) -> float:
        if spatial_limit_problems(self.robot, pose, sliders):
            return -math.inf
        return float(spatial_capacity_margin(self.robot, pose, sliders, self.required(pose)))

    @property
    def threshold(self) -> float:
        """Smallest margin that counts as feasible."""
        return spatial_feasibility_threshold(self.robot, self.required(self.robot.home_pose()))

    # ----- goals ---------------------------------------------------------------------------------
    def check_goal(self, goal: Any) -> str | None:
        """Reason a goal is not acceptable regardless of the sliders (origin outside the frame box), or None."""
        p, _ = as_pose(goal, 'goal')
        lo, hi = self.robot.frame_bounds
        half = 0.5 * self.robot.platform.size
        if np.any(p - half < lo) or np.any(p + half > hi):
            return (f'goal ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}): the platform does not fit inside the frame box '
                    f'{lo.tolist()} .. {hi.tolist()} m')
        return None

    def _gap_ok(self, sliders: np.ndarray) -> bool:
        for a, b, dot, shift in _shared_rail_pairs(self.robot):
            if abs((sliders[b] * dot + shift) - sliders[a]) < self.settings.min_gap - 1e-12:
                return False
        return True

    def _slider_goal(self, goal: np.ndarray, sliders: np.ndarray, margin_now: float) -> tuple:
        """``(slider goal (k,), margin there, reconfigure)`` (least travel to ``margin_target``)."""
        st, r = self.settings, self.robot
        active = [r.slider_names[j] for j in r.active_sliders]
        if not (margin_now < st.margin_threshold and active):
            return sliders.copy(), margin_now, False
        plan = plan_spatial_sliders(r, goal, sliders, self.required(goal), budget=max(8, int(st.planner_budget)),
                                    movable=active, seed=0)
        best, best_margin = None, margin_now
        for lam in np.linspace(0.0, 1.0, self.PULL_BACK_STEPS + 1)[1:]:
            cand = sliders + lam * (plan.sliders - sliders)
            if not self._gap_ok(cand):
                continue
            m = self.margin(goal, cand)
            if m > best_margin:
                best, best_margin = cand, m
            if m >= st.margin_target:
                break
        if best is None:
            return sliders.copy(), margin_now, False
        return best, best_margin, True

    def _leg_pose(self, q: np.ndarray, base: np.ndarray) -> np.ndarray:
        return pose_vector(q[:3], rotvec_to_matrix(q[3:6]) @ base)

    def set_goal(self, goal: Any, pose: Any, sliders: Any, now: float) -> GoalDecision:
        """Plan the move from the current configuration to ``goal`` (6,) or (7,); returns the decision.

        A rejected goal leaves the running move (or hold) unchanged; an accepted one restarts the
        integral term from zero.
        """
        st, r = self.settings, self.robot
        pg, rg = as_pose(goal, 'goal')
        g = pose_vector(pg, rg)
        p0, r0 = as_pose(pose, 'pose')
        s0 = as_vector(sliders, 'sliders', r.n_sliders)
        where = f'goal ({g[0]:.3f}, {g[1]:.3f}, {g[2]:.3f}, {g[3]:.3f}, {g[4]:.3f}, {g[5]:.3f})'
        reason = self.check_goal(g)
        if reason is not None:
            return GoalDecision(False, reason, g)
        margin_now = self.margin(g, s0)
        s_goal, margin_goal, reconfigure = self._slider_goal(g, s0, margin_now)
        threshold = self.threshold
        if not margin_goal >= threshold:
            active = [r.slider_names[j] for j in r.active_sliders]
            what = ('with the current sliders' if not active
                    else f'for any placement of {", ".join(active)} the planner found')
            return GoalDecision(False, f'{where} is not wrench-feasible {what}: capacity margin {margin_goal:.3g} < '
                                f'{threshold:.3g} (current sliders {margin_now:.3g})', g,
                                margin_current=margin_now, margin_planned=margin_goal)
        delta = matrix_to_rotvec(rg @ r0.T)
        z3 = np.zeros(3)
        q0 = np.concatenate([p0, z3, s0])
        q1 = np.concatenate([pg, delta, s_goal])
        options = {'together': [(q0, q1, r0)]}
        if reconfigure:
            options['sliders_first'] = [(q0, np.concatenate([p0, z3, s_goal]), r0),
                                        (np.concatenate([p0, z3, s_goal]), q1, r0)]
            options['pose_first'] = [(q0, np.concatenate([pg, delta, s0]), r0),
                                     (np.concatenate([pg, delta, s0]), q1, r0)]
        best = None
        lam = np.linspace(0.0, 1.0, self.PATH_SAMPLES)
        for name, legs in options.items():
            qs = [(a + t * (b - a), base) for a, b, base in legs for t in lam]
            poses = np.array([self._leg_pose(q, base) for q, base in qs])
            worst = float(np.min(self.margins(poses, np.array([q[6:] for q, _ in qs]))))
            if best is None or worst > best[1] + 1e-9:
                best = (name, worst, legs)
        name, worst, legs = best
        if not worst >= threshold:
            return GoalDecision(False, f'{where}: every planned path leaves the wrench-feasible set (smallest '
                                f'capacity margin along the best path, {name}: {worst:.3g} < {threshold:.3g}); send '
                                f'an intermediate goal first', g, margin_current=margin_now, reconfigure=reconfigure,
                                slider_goal=s_goal, margin_planned=margin_goal, path_margin=worst, strategy=name)
        vmax = np.concatenate([self._max_speed, np.full(r.n_sliders, st.slider_speed)])
        segments = [_Leg(MinimumJerkMove.plan(a, b, vmax, st.min_duration), base) for a, b, base in legs]
        self._aws = None
        return self._start_move(g, segments, now, name, worst, margin_now, margin_goal, reconfigure, s_goal)

    def hold(self, pose: Any, sliders: Any, now: float) -> None:
        """Hold ``pose`` (no move) with the sliders where they are, e.g. at start-up."""
        p, rot = as_pose(pose, 'pose')
        s = as_vector(sliders, 'sliders', self.robot.n_sliders)
        q = np.concatenate([p, np.zeros(3), s])
        self._segments = [_Leg(MinimumJerkMove(q, q.copy(), 0.0), np.array(rot))]
        self._start_time = float(now)
        self.goal = pose_vector(p, rot)
        self.decision = GoalDecision(True, 'holding the start pose', self.goal.copy(), slider_goal=s.copy(),
                                     strategy='hold')

    def reference(self, now: float) -> tuple:
        """Reference ``(pose sample (6-vectors), slider positions (k,), slider velocities (k,))`` at ``now``."""
        t = float(now) - self._start_time
        for leg in self._segments:
            if t < leg.duration:
                q, dq, ddq = leg.move.sample(t)
                break
            t -= leg.duration
        else:
            leg = self._segments[-1]
            q, dq, ddq = leg.move.sample(math.inf)
        done = float(now) - self._start_time >= sum(seg.duration for seg in self._segments)
        ref = ReferenceSample(pose=self._leg_pose(q, leg.base), twist=dq[:6].copy(), accel=ddq[:6].copy(), done=done)
        return ref, q[6:].copy(), dq[6:].copy()

    # ----- cycle: the planar step with the SE(3) pieces ----------------------------------------------
    _scale_into = staticmethod(scale_into_halfspaces6)

    def _aws_halfspaces(self, pose: np.ndarray, sliders: np.ndarray) -> tuple:
        gens, lo, hi, _ = spatial_aws_generators(self.robot, pose, sliders)
        return (gens, lo, hi) + zonotope_halfspaces6(gens, lo, hi)

    def _configuration(self, pose: Any, sliders: Any) -> tuple:
        p, rot = as_pose(pose, 'pose')
        pose = pose_vector(p, rot)
        s = as_vector(sliders, 'sliders', self.robot.n_sliders)
        spatial_geometry(self.robot, pose, s)      # a degenerate configuration raises here
        return pose, s

    def _pd(self, pose: np.ndarray, twist: Any, reference: ReferenceSample) -> PdWrench:
        return spatial_pd_wrench(self.robot, pose, twist, reference, self._gains, self.integral)

    def _goal_error(self, pose: np.ndarray) -> np.ndarray:
        return se3_error(self.goal, pose) if self.goal is not None else np.zeros(6)

    def _integrate(self, error: np.ndarray, scale: float, dt: float) -> None:
        ki, limit = self._gains[2], self._gains[3]
        if np.any(ki > 0) and scale >= 1.0:
            self.integral = np.clip(self.integral + ki * error * dt, -limit, limit)
