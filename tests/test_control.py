"""Closed-loop laws of the node suite (rcdpr_ros.core.estimation, pose_control, allocation_loop), without DDS.

The last tests close the loop in-process (RigSimulator + the three loops at 100 Hz) to check what
the ROS end-to-end tests check over DDS, but deterministically: sliders do not drift while holding,
a slider lock keeps the pose, and a goal outside the home closure interval is reached by moving the
sliders.
"""
import dataclasses
import math

import numpy as np
import pytest

from rcdpr_ros.core import allocation_loop as AL
from rcdpr_ros.core import aws
from rcdpr_ros.core import estimation as E
from rcdpr_ros.core import pose_control as PC
from rcdpr_ros.core.allocation import STATUS_INFEASIBLE, STATUS_OPTIMAL, AllocationSettings
from rcdpr_ros.core.errors import ConfigError, InputError, KinematicsError
from rcdpr_ros.core.kinematics import cable_geometry, cable_lengths
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.sim import RigSimulator, SimParameters, SimState

ROBOT = load_robot('lab_4prpr')
HOME = ROBOT.home_sliders()


# ----- estimation --------------------------------------------------------------------------------------

def test_twist_from_joint_rates_recovers_the_simulated_twist():
    rng = np.random.default_rng(3)
    sim = RigSimulator(ROBOT)
    for _ in range(5):
        pose = np.r_[rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.1, 0.1)]
        twist = rng.normal(scale=[0.2, 0.2, 0.5])
        sliders = HOME + np.array([-0.2, 0.2, 0.1, -0.1]) * rng.uniform()
        sv = rng.normal(scale=0.1, size=4)
        sim.state = SimState(pose=pose, twist=twist, sliders=sliders, slider_velocities=sv,
                             tensions=np.full(4, 10.0))
        m = sim.measure()
        got = E.twist_from_joint_rates(ROBOT, pose, sliders, m.cable_length_rates, m.slider_velocities)
        np.testing.assert_allclose(got, twist, atol=1e-10)
        # ignoring the slider motion gives a different (wrong) twist: the J_s s_dot term matters
        assert np.linalg.norm(E.twist_from_joint_rates(ROBOT, pose, sliders, m.cable_length_rates) - twist) > 1e-3


def test_estimator_recovers_the_pose_warm_started_and_rejects_bad_samples():
    est = E.ConfigurationEstimator(ROBOT)
    pose = np.array([0.2, -0.1, 0.15])
    lengths = cable_lengths(ROBOT, pose, HOME)
    e = est.update(HOME, lengths, stamp=1.5)
    np.testing.assert_allclose(e.pose, pose, atol=1e-9)
    assert e.stamp == 1.5 and e.residual < 1e-9
    cold_iterations = e.iterations
    pose2 = pose + [0.001, 0.0, 0.001]
    e2 = est.update(HOME, cable_lengths(ROBOT, pose2, HOME))
    np.testing.assert_allclose(e2.pose, pose2, atol=1e-9)
    assert e2.iterations < cold_iterations          # warm start from the last estimate
    with pytest.raises(KinematicsError):
        est.update(HOME, 1.6 * lengths)              # inconsistent lengths
    with pytest.raises(InputError, match=r'slider1.*outside its travel'):
        est.update(np.r_[5.0, HOME[1:]], lengths)    # an encoder glitch, not a configuration
    np.testing.assert_allclose(est.last.pose, pose2)  # the last good estimate stays


# ----- pose control ------------------------------------------------------------------------------------

def test_pose_error_wraps_the_angle():
    e = PC.pose_error([0.0, 0.0, 3.1], [0.1, -0.2, -3.1])
    np.testing.assert_allclose(e, [-0.1, 0.2, 6.2 - 2 * math.pi], atol=1e-12)


def test_minimum_jerk_move_respects_its_speed_limit_and_ends_at_rest():
    move = PC.MinimumJerkMove.plan([0.0, 0.0, 0.0], [0.5, -0.2, 0.4], max_speed=[0.25, 0.25, 0.5], min_duration=0.5)
    assert move.duration == pytest.approx(1.875 * 0.5 / 0.25)
    t = np.linspace(0.0, move.duration, 2001)
    samples = [move.sample(ti) for ti in t]
    q = np.array([s[0] for s in samples])
    v = np.array([s[1] for s in samples])
    a = np.array([s[2] for s in samples])
    np.testing.assert_allclose(q[0], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(q[-1], [0.5, -0.2, 0.4], atol=1e-12)
    assert np.all(np.abs(v) <= np.array([0.25, 0.25, 0.5]) + 1e-9)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-12)
    # velocity and acceleration are the derivatives of the position
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[5:-5], v[5:-5], atol=1e-4)
    np.testing.assert_allclose(np.gradient(v, t, axis=0)[5:-5], a[5:-5], atol=1e-3)
    assert move.sample(move.duration + 1.0)[0].tolist() == [0.5, -0.2, 0.4]


def test_pd_wrench_compensates_gravity_and_feeds_the_reference_forward():
    heavy = dataclasses.replace(ROBOT, gravity=np.array([0.0, -9.81]))
    gains = PC.PoseGains(kp=[100.0, 100.0, 2.0], kd=[20.0, 20.0, 0.4])
    ref = PC.ReferenceSample(pose=np.array([0.1, 0.0, 0.05]), twist=np.array([0.2, 0.0, 0.1]),
                             accel=np.array([1.0, 0.0, 0.5]), done=False)
    w = PC.pd_wrench(heavy, [0.0, 0.0, 0.0], [0.1, 0.0, 0.0], ref, gains)
    pf = heavy.platform
    np.testing.assert_allclose(w.feedforward, [pf.mass * 1.0 + pf.linear_damping * 0.2, pf.mass * 9.81,
                                               pf.inertia * 0.5 + pf.angular_damping * 0.1])
    np.testing.assert_allclose(w.feedback, [100 * 0.1 + 20 * 0.1, 0.0, 2.0 * 0.05 + 0.4 * 0.1])
    np.testing.assert_allclose(w.total, w.feedforward + w.feedback)
    with pytest.raises(ConfigError, match='kp'):
        PC.PoseGains(kp=[-1.0, 0.0, 0.0], kd=0.0)


# ----- available wrench set ----------------------------------------------------------------------------

@pytest.mark.parametrize('pose', [(0.0, 0.0, 0.0), (0.3, 0.2, 0.1), (-0.2, 0.1, -0.12)])
def test_zonotope_halfspaces_match_the_qhull_polytope_and_the_capacity_margin(pose):
    gens, lo, hi, names = aws.aws_generators(ROBOT, np.array(pose), HOME, 'statics', 'world')
    A, b = aws.zonotope_halfspaces(gens, lo, hi)
    poly = aws.polytope(gens, lo, hi, names)
    scale = np.abs(poly.vertices).max()
    # every vertex inside every half-space, and every half-space touches the polytope
    slack = b[:, None] - A @ poly.vertices.T
    assert slack.min() > -1e-9 * scale
    np.testing.assert_allclose(slack.min(axis=1), 0.0, atol=1e-9 * scale)
    # the zero-wrench capacity margin is the smallest offset
    assert float(np.min(b)) == pytest.approx(float(aws.capacity_margin(gens, lo, hi)), rel=1e-9, abs=1e-12)
    # an empty set has no half-space (nothing is available)
    A0, b0 = aws.zonotope_halfspaces(gens, hi, lo - 1.0)
    assert A0.shape == (0, 3) and b0.shape == (0,)


def test_scale_into_halfspaces_keeps_the_feedforward_and_stops_at_the_boundary():
    A = np.vstack([np.eye(3), -np.eye(3)])
    b = np.ones(6)
    assert aws.scale_into_halfspaces([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], A, b) == 1.0
    alpha = aws.scale_into_halfspaces([0.2, 0.0, 0.0], [2.0, 1.0, 0.0], A, b)
    assert alpha == pytest.approx(0.4)                       # x reaches 1 first: 0.2 + 0.4 * 2
    assert aws.scale_into_halfspaces([0.2, 0.0, 0.0], [2.0, 0.0, 0.0], A, b, margin=0.5) == pytest.approx(0.15)
    assert aws.scale_into_halfspaces([2.0, 0.0, 0.0], [-1.0, 0.0, 0.0], A, b) == 0.0   # base outside
    assert aws.scale_into_halfspaces([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], np.zeros((0, 3)), np.zeros(0)) == 0.0


# ----- slider holding and the allocation loop ----------------------------------------------------------

def test_slider_hold_acceleration_is_the_clipped_pd_law():
    a = AL.slider_hold_acceleration([0.5, 0.5, 0.0], [0.49, 0.0, 0.0], [0.1, 0.0, -0.05], kp=100.0, kd=20.0,
                                    max_accel=4.0)
    np.testing.assert_allclose(a, [100 * 0.01 - 20 * 0.1, 4.0, 20 * 0.05])


def _loop(robot=ROBOT, pose=(0.1, 0.05, 0.05), sliders=HOME, **kwargs):
    loop = AL.AllocationLoop(robot, settings=AllocationSettings(tension_reference=15.0), **kwargs)
    loop.update_state(sliders, cable_lengths(robot, np.array(pose), sliders), np.zeros(robot.n_sliders))
    return loop


def test_allocation_loop_produces_the_wrench_in_either_frame_within_bounds():
    loop = _loop()
    jac = loop.jacobian
    w = np.array([5.0, -3.0, 0.2])
    out = loop.command(w, 'world', now=0.0)
    assert out.status == STATUS_OPTIMAL and out.names == ROBOT.actuator_names
    np.testing.assert_allclose(out.achieved, w, atol=1e-7)
    np.testing.assert_allclose(jac.matrix @ out.command, w, atol=1e-7)
    assert np.all(out.command >= jac.lower) and np.all(out.command <= jac.upper)
    # every active slider balances its cable's rail pull (targets = positions, at rest: a_des = 0)
    np.testing.assert_allclose(jac.equality_matrix @ out.command, 0.0, atol=1e-7)
    # the same wrench expressed in the platform frame gives the same command
    phi = loop.estimate.pose[2]
    c, s = math.cos(phi), math.sin(phi)
    w_platform = np.array([c * w[0] + s * w[1], -s * w[0] + c * w[1], w[2]])
    out_p = loop.command(w_platform, 'platform', now=0.01)
    np.testing.assert_allclose(out_p.command, out.command, atol=1e-6)
    np.testing.assert_allclose(out_p.achieved, w_platform, atol=1e-7)
    with pytest.raises(InputError, match='base_link'):
        loop.command(w, 'base_link')


def test_infeasible_wrench_gives_a_least_violation_command_inside_the_bounds():
    loop = _loop()
    out = loop.command([1e4, -1e4, 300.0], 'world', now=0.0)
    assert out.status == STATUS_INFEASIBLE
    assert np.all(np.isfinite(out.command))
    assert np.all(out.command >= loop.jacobian.lower) and np.all(out.command <= loop.jacobian.upper)
    assert out.wrench_error > 1.0


def test_a_broken_allocator_falls_back_to_the_last_safe_command_then_the_safe_hold(monkeypatch):
    loop = _loop()
    good = loop.command([2.0, 0.0, 0.0], now=0.0)
    assert good.status == STATUS_OPTIMAL
    monkeypatch.setattr(loop.allocator, 'solve_kernel', lambda *a, **k: (np.full(8, np.nan), STATUS_OPTIMAL))
    out = loop.command([2.0, 0.0, 0.0], now=0.01)
    assert out.status == AL.STATUS_LAST_SAFE
    np.testing.assert_array_equal(out.command, good.command)
    loop.last_safe = None
    monkeypatch.setattr(loop.allocator, 'solve_kernel', lambda *a, **k: (np.full(8, 1e6), STATUS_OPTIMAL))
    out = loop.command([2.0, 0.0, 0.0], now=0.02)
    assert out.status == AL.STATUS_HOLD and 'outside the bounds' in out.message
    np.testing.assert_allclose(out.command[:4], ROBOT.tension_min + 0.1 * (ROBOT.tension_max - ROBOT.tension_min))
    assert np.all(out.command >= loop.jacobian.lower) and np.all(out.command <= loop.jacobian.upper)

    def boom(*a, **k):
        raise InputError('sabotaged')
    monkeypatch.setattr(loop.allocator, 'solve_kernel', boom)
    out = loop.command([2.0, 0.0, 0.0], now=0.03)
    assert out.status == AL.STATUS_HOLD and 'sabotaged' in out.message


def test_command_layouts():
    locked = ROBOT.with_slider_status(['locked', 'active', 'passive', 'active'])
    values = [10.0, 11.0, 12.0, 13.0, 2.0, -3.0]
    names, v = AL.command_in_layout(locked, values)
    assert names == ('cable1', 'cable2', 'cable3', 'cable4', 'slider2', 'slider4') and v.tolist() == values
    names, v = AL.command_in_layout(locked, values, 'all_sliders')
    assert names == ROBOT.cable_names + ROBOT.slider_names
    assert v.tolist() == [10.0, 11.0, 12.0, 13.0, 0.0, 2.0, 0.0, -3.0]
    with pytest.raises(InputError, match='expected 6 values'):
        AL.command_in_layout(locked, values[:5])


def test_hold_command_balances_every_active_slider():
    g = cable_geometry(ROBOT, np.zeros(3), HOME)
    x = AL.hold_command(ROBOT, g)
    t = x[:4]
    np.testing.assert_allclose(x[4:], g.rail_projection * t)      # F_j = c_i T_i
    assert np.all(x[4:] >= ROBOT.slider_force_min) and np.all(x[4:] <= ROBOT.slider_force_max)


def test_slider_targets_are_validated_and_drive_the_equilibrium_rows():
    loop = _loop()
    problems = loop.set_slider_targets(['slider1', 'slider9', 'slider2'], [0.9, 0.0, 2.0])
    assert len(problems) == 2 and 'slider9' in problems[0] and 'outside its travel' in problems[1]
    assert loop.targets[0] == 0.9
    out = loop.command([0.0, 0.0, 0.0], now=0.0)
    # slider1 must move towards 0.9 (negative direction): a_des < 0 goes into its row
    assert out.slider_accel[0] < 0 and np.all(out.slider_accel[1:] == 0.0)
    jac = loop.jacobian
    row = jac.equality_matrix @ out.command
    np.testing.assert_allclose(row, jac.equality_mass * out.slider_accel[jac.equality_sliders], atol=1e-7)
    # the reference moves at slider_max_speed, not in one step
    assert loop.reference[0] == pytest.approx(0.95)
    loop.command([0.0, 0.0, 0.0], now=0.1)
    assert loop.reference[0] == pytest.approx(0.95 - 0.1 * loop.hold.max_speed)


def test_locking_a_slider_drops_its_column_and_it_gets_a_target_when_active_again():
    loop = _loop()
    locked = ROBOT.with_slider_status(['locked', 'active', 'active', 'active'])
    loop.set_robot(locked)
    out = loop.command([1.0, 0.0, 0.0], now=0.0)
    assert out.names == ('cable1', 'cable2', 'cable3', 'cable4', 'slider2', 'slider3', 'slider4')
    assert out.command.shape == (7,) and math.isnan(loop.targets[0])
    assert 'slider1' in loop.set_slider_targets(['slider1'], [0.5])[0]   # locked: no target
    loop.set_robot(ROBOT)
    assert loop.targets[0] == pytest.approx(HOME[0])                     # held where it is
    assert loop.command([1.0, 0.0, 0.0], now=0.1).command.shape == (8,)


# ----- pose control loop -------------------------------------------------------------------------------

SETTINGS = PC.PoseControlSettings(gains=PC.PoseGains(kp=[50.0, 50.0, 1.5], kd=[18.0, 18.0, 0.45]))


def test_goals_outside_the_frame_or_infeasible_are_rejected_with_a_reason():
    ctl = PC.PoseControlLoop(ROBOT, SETTINGS)
    d = ctl.set_goal([0.95, 0.0, 0.0], np.zeros(3), HOME, 0.0)
    assert not d.accepted and 'does not fit inside' in d.reason
    locked = PC.PoseControlLoop(ROBOT.with_slider_status(['locked'] * 4), SETTINGS)
    d = locked.set_goal([0.0, 0.0, 0.4], np.zeros(3), HOME, 0.0)
    assert not d.accepted and 'not wrench-feasible' in d.reason and d.margin_current < 0
    assert not locked.active                                             # nothing started


def test_a_goal_without_wrench_closure_is_rejected_although_its_margin_is_zero():
    """paper_3rpr_1prpr (T_min = 0): at phi = 1.0 the zero wrench is available (slack cables), margin ~0,
    but there is no wrench closure: the platform cannot be held. The goal used to be accepted with a
    planned margin of ~3e-17 because the test was margin >= 0."""
    from rcdpr_ros.core.aws import robot_wrench_closure
    paper = load_robot('paper_3rpr_1prpr')
    goal = np.array([0.0, 0.0, 1.0])
    assert not robot_wrench_closure(paper, goal, paper.home_sliders())
    ctl = PC.PoseControlLoop(paper, SETTINGS)
    d = ctl.set_goal(goal, np.zeros(3), paper.home_sliders(), 0.0)
    assert not d.accepted and 'not wrench-feasible' in d.reason, d
    assert not ctl.active
    ok = ctl.set_goal([0.0, 0.0, 0.1], np.zeros(3), paper.home_sliders(), 0.0)
    assert ok.accepted and ok.margin_planned > 0, ok


def test_a_goal_outside_the_home_closure_interval_is_planned_with_a_slider_move():
    lo, hi = aws.closure_intervals(ROBOT, (0.0, 0.0), HOME)[0]
    phi = 0.4
    assert phi > hi + 0.1                      # not reachable with the home sliders
    ctl = PC.PoseControlLoop(ROBOT, SETTINGS)
    d = ctl.set_goal([0.0, 0.0, phi], np.zeros(3), HOME, 0.0)
    assert d.accepted and d.reconfigure and d.margin_current < 0 <= SETTINGS.margin_threshold <= d.margin_planned
    assert d.path_margin > 0                   # the chosen path stays wrench-feasible
    assert np.max(np.abs(d.slider_goal - HOME)) > 0.1
    # the reference starts at the current configuration and ends at the goal and the planned sliders
    ref0, s0, _ = ctl.reference(0.0)
    ref1, s1, v1 = ctl.reference(d.duration + 0.1)
    np.testing.assert_allclose(ref0.pose, 0.0, atol=1e-12)
    np.testing.assert_allclose(s0, HOME, atol=1e-12)
    np.testing.assert_allclose(ref1.pose, [0.0, 0.0, phi], atol=1e-12)
    np.testing.assert_allclose(s1, d.slider_goal, atol=1e-12)
    assert ref1.done and np.all(v1 == 0)
    # a plain goal keeps the sliders
    d2 = PC.PoseControlLoop(ROBOT, SETTINGS).set_goal([0.3, 0.2, 0.0], np.zeros(3), HOME, 0.0)
    assert d2.accepted and not d2.reconfigure and d2.strategy == 'together'


def test_step_scales_the_feedback_into_the_available_wrench_set():
    stiff = PC.PoseGains(kp=[150.0, 150.0, 4.0], kd=[30.0, 30.0, 0.6])
    ctl = PC.PoseControlLoop(ROBOT, dataclasses.replace(SETTINGS, gains=stiff, aws_refresh_s=0.0))
    ctl.hold(np.zeros(3), HOME, 0.0)
    small = ctl.step([0.01, 0.0, 0.0], np.zeros(3), HOME, 0.0)
    assert small.scale == 1.0
    np.testing.assert_allclose(small.wrench, [-1.5, 0.0, 0.0], atol=1e-12)
    pose = np.array([0.5, 0.5, 0.1])
    big = ctl.step(pose, np.zeros(3), HOME, 0.0)   # large error: the raw PD wrench is not available
    assert 0.0 < big.scale < 1.0
    gens, lo, hi, _ = aws.aws_generators(ROBOT, pose, HOME, 'statics', 'world')
    A, b = aws.zonotope_halfspaces(gens, lo, hi)
    centre = A @ (gens @ (0.5 * (lo + hi)))
    slack = centre + SETTINGS.aws_usage * (b - centre) - A @ big.wrench
    assert slack.min() == pytest.approx(0.0, abs=1e-9)          # on the boundary of the used part
    np.testing.assert_allclose(big.wrench, big.scale * big.feedback)   # direction kept (no feed-forward)
    # near the closure boundary the zero wrench is outside the used part: the whole set is used then
    edge = ctl.step([0.3, 0.0, 0.1], np.zeros(3), HOME, 0.0)
    assert edge.scale > 0.0


def test_the_integrator_winds_up_only_unsaturated_is_limited_and_restarts_with_a_goal():
    gains = PC.PoseGains(kp=[50.0, 50.0, 1.5], kd=[18.0, 18.0, 0.45], ki=[100.0, 100.0, 1.0],
                         integral_limit=[0.5, 0.5, 0.02])
    ctl = PC.PoseControlLoop(ROBOT, dataclasses.replace(SETTINGS, gains=gains))
    ctl.hold(np.zeros(3), HOME, 0.0)
    pose = np.array([-0.01, 0.0, 0.0])                      # 1 cm short of the hold pose
    first = ctl.step(pose, np.zeros(3), HOME, 0.0)          # first cycle: dt = 0, nothing integrated
    assert first.scale == 1.0 and np.all(ctl.integral == 0.0)
    ctl.step(pose, np.zeros(3), HOME, 0.01)
    np.testing.assert_allclose(ctl.integral, [100.0 * 0.01 * 0.01, 0.0, 0.0], atol=1e-15)
    out = ctl.step(pose, np.zeros(3), HOME, 0.02)           # the integral term is in the feedback
    np.testing.assert_allclose(out.feedback[0], 50.0 * 0.01 + 1e-2, rtol=1e-12)
    ctl.skip(5.0)                                           # no command for 5 s: the clock moves on
    before = ctl.integral.copy()
    ctl.step(pose, np.zeros(3), HOME, 5.01)
    np.testing.assert_allclose(ctl.integral - before, [100.0 * 0.01 * 0.01, 0.0, 0.0], atol=1e-15)
    for k in range(8):                                      # limited to integral_limit
        ctl.step(pose, np.zeros(3), HOME, 5.02 + 0.1 * k)
    np.testing.assert_allclose(ctl.integral, [0.5, 0.0, 0.0])
    far = np.array([0.5, 0.5, 0.1])                         # feedback scaled down: no wind-up
    stiff = dataclasses.replace(gains, kp=[150.0, 150.0, 4.0], kd=[30.0, 30.0, 0.6])
    ctl.set_settings(dataclasses.replace(ctl.settings, gains=stiff, aws_refresh_s=0.0))
    held = ctl.integral.copy()
    assert ctl.step(far, np.zeros(3), HOME, 30.0).scale < 1.0
    np.testing.assert_array_equal(ctl.integral, held)
    assert ctl.set_goal([0.1, 0.0, 0.0], np.zeros(3), HOME, 31.0).accepted
    assert np.all(ctl.integral == 0.0)


def test_any_exception_of_the_allocator_ends_in_the_guard(monkeypatch):
    loop = _loop()
    good = loop.command([2.0, 0.0, 0.0], now=0.0)

    def crash(*a, **k):
        raise RuntimeError('driver library crashed')
    monkeypatch.setattr(loop.allocator, 'solve_kernel', crash)
    out = loop.command([2.0, 0.0, 0.0], now=0.01)
    assert out.status == AL.STATUS_LAST_SAFE and 'driver library crashed' in out.message
    np.testing.assert_array_equal(out.command, good.command)
    x, status, message = loop.guard(np.full(8, np.inf), 'optimal')
    assert status == AL.STATUS_LAST_SAFE and 'not finite' in message


# ----- the loop closed in-process ----------------------------------------------------------------------

class InProcessLoop:
    """sim (1 kHz) -> estimator -> pose loop -> allocation loop -> sim, at 100 Hz with 20 ms delay."""

    def __init__(self, robot=ROBOT):
        self.robot = robot
        self.sim = RigSimulator(robot, SimParameters())
        self.est = E.ConfigurationEstimator(robot)
        self.alloc = AL.AllocationLoop(robot, settings=AllocationSettings(tension_reference=15.0))
        self.ctl = PC.PoseControlLoop(robot, SETTINGS)
        self.t = 0.0
        self.queue = []
        self.max_tension = 0.0
        self.statuses = []
        m = self.sim.measure()
        e = self.est.update(m.slider_positions, m.cable_lengths, m.slider_velocities, m.cable_length_rates)
        self.ctl.hold(e.pose, e.sliders, 0.0)

    def set_status(self, status):
        robot = self.robot.with_slider_status(status)
        for part in (self.sim, self.alloc, self.ctl, self.est):
            part.set_robot(robot)

    def run(self, seconds, dt=0.01, delay=0.02):
        for _ in range(int(round(seconds / dt))):
            self.sim.advance(dt)
            self.t += dt
            m = self.sim.measure()
            e = self.est.update(m.slider_positions, m.cable_lengths, m.slider_velocities, m.cable_length_rates)
            self.alloc.update_state(m.slider_positions, m.cable_lengths, m.slider_velocities)
            out = self.ctl.step(e.pose, e.twist, e.sliders, self.t)
            act = list(self.alloc.robot.active_sliders)
            names = [self.robot.slider_names[j] for j in act]
            assert self.alloc.set_slider_targets(names, out.slider_targets[act], out.slider_velocities[act],
                                                 now=self.t) == []
            a = self.alloc.command(out.wrench, 'world', self.t)
            self.statuses.append(a.status)
            self.max_tension = max(self.max_tension, float(a.tensions.max()))
            self.queue.append((self.t + delay, a))
            while self.queue and self.queue[0][0] <= self.t + 1e-9:
                cmd = self.queue.pop(0)[1]
                if cmd.names == self.sim.robot.actuator_names:
                    self.sim.set_command(cmd.command)

    def error(self):
        e = PC.pose_error(self.ctl.goal, self.sim.state.pose)
        return math.hypot(e[0], e[1]), abs(e[2])


def test_closed_loop_holds_without_slider_drift_then_keeps_the_pose_with_a_slider_locked():
    loop = InProcessLoop()
    loop.ctl.set_goal([0.2, 0.1, 0.05], np.zeros(3), HOME, 0.0)
    loop.run(3.0)
    pos, ang = loop.error()
    assert pos < 1e-3 and ang < 2e-3, (pos, ang)
    s0 = loop.sim.state.sliders.copy()
    loop.run(1.0)
    assert np.max(np.abs(loop.sim.state.sliders - s0)) < 2e-4      # no drift while holding
    loop.set_status(['locked', 'active', 'active', 'active'])
    s1 = loop.sim.state.sliders.copy()
    loop.run(1.0)
    pos, ang = loop.error()
    assert pos < 1e-3 and ang < 2e-3, (pos, ang)
    assert loop.sim.state.sliders[0] == s1[0]                       # braked
    assert all(s == STATUS_OPTIMAL for s in loop.statuses)


def test_closed_loop_reaches_an_orientation_only_a_slider_move_makes_feasible():
    loop = InProcessLoop()
    d = loop.ctl.set_goal([0.0, 0.0, 0.4], np.zeros(3), HOME, 0.0)
    assert d.reconfigure
    loop.run(d.duration + 2.5)
    pos, ang = loop.error()
    assert pos < 1e-3 and ang < 3e-3, (pos, ang)
    np.testing.assert_allclose(loop.sim.state.sliders, d.slider_goal, atol=2e-3)
    assert loop.statuses.count(STATUS_OPTIMAL) == len(loop.statuses)
    assert loop.max_tension < ROBOT.tension_max[0]
