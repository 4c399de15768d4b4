"""Spatial estimation, SE(3) pose control and 6 x n allocation loops, and the offline closed loop on the 6-DOF rig."""
from __future__ import annotations

import numpy as np
import pytest

from problems import random_spatial_poses
from rcdpr_ros.core import spatial_sim as ssim
from rcdpr_ros.core.allocation_loop import STATUS_HOLD, STATUS_LAST_SAFE, hold_command
from rcdpr_ros.core.errors import InputError, KinematicsError
from rcdpr_ros.core.pose_control import MinimumJerkMove, PoseControlSettings, PoseGains
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.se3 import (cable_lengths, length_jacobian, matrix_to_rotvec, rotvec_to_matrix,
                                slider_length_jacobian)
from rcdpr_ros.core.spatial_allocation_loop import SpatialAllocationLoop
from rcdpr_ros.core.spatial_estimation import SpatialConfigurationEstimator, spatial_twist_from_joint_rates
from rcdpr_ros.core.spatial_pose_control import (SpatialPoseControlLoop, scale_into_halfspaces6, se3_error,
                                                 spatial_gains, zonotope_halfspaces6)
from rcdpr_ros.core.spatial_statics import (capacity_margin6, gravity_wrench, spatial_aws_generators,
                                            spatial_capacity_margin)
from spatial_loop import run_goals

ROBOT = load_robot('spatial_8prpr')
IPANEMA = load_robot('ipanema_8')
SLIDER_GOAL = [1.6, 1.1, 1.0, 0.0, 0.0, 0.0]


def _settings(**kw):
    return PoseControlSettings(gains=PoseGains(kp=[400.0, 400.0, 20.0], kd=[120.0, 120.0, 2.0]), **kw)


# ----- estimation ------------------------------------------------------------------------------------

@pytest.mark.parametrize('robot', [ROBOT, IPANEMA], ids=lambda r: r.name)
def test_estimator_recovers_random_poses_from_their_cable_lengths(robot):
    rng = np.random.default_rng(11)
    poses = random_spatial_poses(rng, 12, spread=(1.0, 0.7, 0.4), angle=0.3)
    sliders = np.clip(robot.home_sliders() + rng.uniform(-0.3, 0.3, robot.n_sliders), robot.slider_travel_min,
                      robot.slider_travel_max)
    cold = SpatialConfigurationEstimator(robot)
    warm = SpatialConfigurationEstimator(robot)
    for pose in poses:
        lengths = cable_lengths(robot, pose, sliders)
        est = cold.update(sliders, lengths)
        cold.last = None                                  # every solve from the cold starts
        np.testing.assert_allclose(se3_error(pose, est.pose), 0.0, atol=1e-7)
        assert est.residual < 1e-8
        near = pose + np.r_[rng.normal(0, 2e-3, 3), rng.normal(0, 2e-3, 3)]
        warm.update(sliders, cable_lengths(robot, near, sliders))       # warm start a few mm away
        est = warm.update(sliders, lengths)
        np.testing.assert_allclose(se3_error(pose, est.pose), 0.0, atol=1e-8)
        assert est.iterations <= SpatialConfigurationEstimator.FAST_ITERATIONS


def test_estimator_twist_inverts_the_length_jacobian():
    rng = np.random.default_rng(5)
    for pose in random_spatial_poses(rng, 6, angle=0.25):
        sliders = ROBOT.home_sliders() + np.array([-0.2, -0.1, 0.0, -0.3, 0.2, 0.1, 0.3, 0.0])
        twist = rng.normal(0, 0.3, 6)
        sdot = rng.normal(0, 0.1, ROBOT.n_sliders)
        ldot = length_jacobian(ROBOT, pose, sliders) @ twist + slider_length_jacobian(ROBOT, pose, sliders) @ sdot
        np.testing.assert_allclose(spatial_twist_from_joint_rates(ROBOT, pose, sliders, ldot, sdot), twist, atol=1e-10)
        est = SpatialConfigurationEstimator(ROBOT).update(sliders, cable_lengths(ROBOT, pose, sliders), sdot, ldot)
        np.testing.assert_allclose(est.twist, twist, atol=1e-7)


def test_estimator_refuses_bad_samples_and_keeps_its_warm_start():
    est = SpatialConfigurationEstimator(ROBOT)
    good = est.update(ROBOT.home_sliders(), cable_lengths(ROBOT, ROBOT.home_pose()))
    off = ROBOT.home_sliders()
    off[0] = 2.5
    with pytest.raises(InputError, match='slider1'):
        est.update(off, cable_lengths(ROBOT, ROBOT.home_pose()))
    with pytest.raises(InputError, match='lengths'):
        est.update(ROBOT.home_sliders(), np.r_[-1.0, np.ones(7)])
    with pytest.raises(KinematicsError):
        est.update(ROBOT.home_sliders(), np.full(8, 0.2))        # no pose has every cable 0.2 m long
    assert est.last is good


# ----- pose control ----------------------------------------------------------------------------------

def test_se3_error_and_gain_layout():
    goal = np.array([0.1, 0.2, 1.0, 0.0, 0.0, 0.3])
    pose = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.1])
    np.testing.assert_allclose(se3_error(goal, pose), [0.1, 0.2, 0.0, 0.0, 0.0, 0.2], atol=1e-12)
    kp, kd, ki, limit = spatial_gains(PoseGains(kp=[1.0, 2.0, 3.0], kd=[4.0, 5.0, 6.0]))
    np.testing.assert_array_equal(kp, [1, 1, 2, 3, 3, 3])     # horizontal on x, y; vertical on z
    np.testing.assert_array_equal(kd, [4, 4, 5, 6, 6, 6])


def test_reference_turns_about_one_axis_with_consistent_rates():
    loop = SpatialPoseControlLoop(ROBOT, _settings(min_duration=2.0))
    start = ROBOT.home_pose()
    goal = np.array([0.2, -0.1, 1.1, 0.15, -0.1, 0.05])
    d = loop.set_goal(goal, start, ROBOT.home_sliders(), 0.0)
    assert d.accepted and not d.reconfigure and d.duration >= 2.0
    h = 1e-5
    for t in (0.3, 1.0, 1.7):
        a, _, _ = loop.reference(t - h)
        b, _, _ = loop.reference(t + h)
        ref, _, _ = loop.reference(t)
        w = matrix_to_rotvec(rotvec_to_matrix(b.pose[3:]) @ rotvec_to_matrix(a.pose[3:]).T) / (2 * h)
        np.testing.assert_allclose(ref.twist[3:], w, atol=1e-6)
        np.testing.assert_allclose(ref.twist[:3], (b.pose[:3] - a.pose[:3]) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(ref.accel, (b.twist - a.twist) / (2 * h), atol=1e-4)
    end, _, _ = loop.reference(d.duration + 1.0)
    assert end.done
    np.testing.assert_allclose(se3_error(goal, end.pose), 0.0, atol=1e-12)


def test_holding_at_rest_commands_the_gravity_compensation():
    loop = SpatialPoseControlLoop(ROBOT, _settings())
    pose = np.array([0.1, 0.0, 1.2, 0.05, 0.0, 0.0])
    loop.hold(pose, ROBOT.home_sliders(), 0.0)
    out = loop.step(pose, np.zeros(6), ROBOT.home_sliders(), 0.0)
    np.testing.assert_allclose(out.wrench, -gravity_wrench(ROBOT, pose), atol=1e-9)
    assert out.scale == 1.0
    np.testing.assert_allclose(out.error, 0.0, atol=1e-12)


def test_feedback_is_scaled_into_the_available_wrench_set():
    pose = ROBOT.home_pose()
    gens, lo, hi, _ = spatial_aws_generators(ROBOT, pose)
    A, b = zonotope_halfspaces6(gens, lo, hi)
    assert A.shape[0] > 0
    hold = -gravity_wrench(ROBOT, pose)
    assert np.all(A @ hold <= b)
    # the half-spaces agree with the capacity margin: the hold wrench's distance to the nearest facet
    assert np.min(b - A @ hold) == pytest.approx(float(capacity_margin6(gens, lo, hi, hold)), rel=1e-9)
    huge = np.array([0.0, 5000.0, 0.0, 0.0, 0.0, 0.0])
    alpha = scale_into_halfspaces6(hold, huge, A, b)
    assert 0.0 < alpha < 1.0
    assert np.max(A @ (hold + alpha * huge) - b) == pytest.approx(0.0, abs=1e-9)
    stiff = PoseControlSettings(gains=PoseGains(kp=[5000.0, 5000.0, 20.0], kd=[100.0, 100.0, 2.0]))
    loop = SpatialPoseControlLoop(ROBOT, stiff)
    loop.hold(pose, ROBOT.home_sliders(), 0.0)
    far = pose + np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.0])     # 0.3 m error: 1500 N of feedback on y
    out = loop.step(far, np.zeros(6), ROBOT.home_sliders(), 0.0)
    assert out.scale < 1.0
    assert np.all(A @ out.wrench <= b + 1e-9)


def test_goals_are_checked_by_the_6d_capacity_margin():
    loop = SpatialPoseControlLoop(ROBOT, _settings(planner_budget=256))
    home, s0 = ROBOT.home_pose(), ROBOT.home_sliders()
    outside = loop.set_goal([2.1, 0.0, 1.0, 0, 0, 0], home, s0, 0.0)
    assert not outside.accepted and 'frame box' in outside.reason
    twisted = loop.set_goal([0.0, 0.0, 1.0, 0.0, 0.0, 1.0], home, s0, 0.0)     # 57 deg of yaw: no placement holds it
    assert not twisted.accepted and 'not wrench-feasible' in twisted.reason
    assert loop.goal is None
    d = loop.set_goal(SLIDER_GOAL, home, s0, 0.0)
    assert d.accepted and d.reconfigure
    assert d.margin_current < loop.threshold <= d.margin_planned       # infeasible with the home sliders
    assert float(spatial_capacity_margin(ROBOT, SLIDER_GOAL, d.slider_goal, loop.required(SLIDER_GOAL))) \
        == pytest.approx(d.margin_planned)
    # the upper and lower slider of each pillar keep min_gap between them
    assert np.all(d.slider_goal[:4] - d.slider_goal[4:] >= loop.settings.min_gap - 1e-12)
    with pytest.raises(InputError):
        SpatialPoseControlLoop(ROBOT, _settings(formulation='paper'))


def test_closed_loop_reaches_a_goal_that_needs_a_slider_move():
    rec = run_goals(ROBOT, [SLIDER_GOAL], settle_s=2.0, max_speed=(1.0, 1.0, 0.5))
    (d,) = rec.decisions
    assert d.accepted and d.reconfigure
    assert rec.position_errors[0] < 2e-3 and rec.rotation_errors[0] < 5e-3
    assert np.max(np.abs(d.slider_goal - ROBOT.home_sliders())) > 0.5
    np.testing.assert_allclose(rec.sliders[0], d.slider_goal, atol=2e-3)
    cmds = np.array(rec.commands)
    lo = np.r_[ROBOT.tension_min, ROBOT.slider_force_min]
    hi = np.r_[ROBOT.tension_max, ROBOT.slider_force_max]
    assert np.all(np.isfinite(cmds)) and np.all(cmds >= lo) and np.all(cmds <= hi)
    assert set(rec.statuses) == {'optimal'}


# ----- allocation loop -------------------------------------------------------------------------------

def _configured_loop(pose, sliders=None):
    loop = SpatialAllocationLoop(ROBOT)
    s = ROBOT.home_sliders() if sliders is None else sliders
    loop.update_state(s, cable_lengths(ROBOT, pose, s))
    return loop


def test_allocation_loop_output_is_inside_bounds_and_achieves_the_wrench():
    rng = np.random.default_rng(3)
    lo = np.r_[ROBOT.tension_min, ROBOT.slider_force_min]
    hi = np.r_[ROBOT.tension_max, ROBOT.slider_force_max]
    for pose in random_spatial_poses(rng, 8, spread=(0.6, 0.4, 0.2), angle=0.1):
        loop = _configured_loop(pose)
        w = -gravity_wrench(ROBOT, pose) + np.r_[rng.uniform(-2, 2, 3), rng.uniform(-0.1, 0.1, 3)]
        assert spatial_capacity_margin(ROBOT, pose, None, w) > 0       # an available wrench
        out = loop.command(w, 'world', 0.0)
        assert out.status == 'optimal'
        assert np.all(out.command >= lo) and np.all(out.command <= hi)
        np.testing.assert_allclose(out.achieved, w, atol=1e-6)
        # slider rows: every active slider balances its cable's rail pull and its carriage weight
        g = loop.jacobian.geometry
        for j, i in enumerate(ROBOT.slider_chains):
            expected = g.rail_projection[i] * out.command[i] - ROBOT.slider_mass[j] * ROBOT.gravity[2]
            assert out.command[8 + j] == pytest.approx(expected, abs=1e-6)
        rot = g.rotation
        plat = loop.command(np.r_[rot.T @ w[:3], rot.T @ w[3:]], 'platform', 0.0)
        np.testing.assert_allclose(plat.command, out.command, atol=1e-6)


def test_allocation_loop_refuses_bad_requests_and_guards_its_output():
    loop = SpatialAllocationLoop(ROBOT)
    with pytest.raises(InputError, match='no configuration'):
        loop.command(np.zeros(6))
    loop = _configured_loop(ROBOT.home_pose())
    for bad in (np.zeros(3), np.r_[np.nan, np.zeros(5)]):
        with pytest.raises(InputError):
            loop.command(bad)
    with pytest.raises(InputError, match='frame'):
        loop.command(np.zeros(6), 'tool')
    huge = loop.command(np.array([0.0, 0.0, 1e7, 0.0, 0.0, 0.0]))
    assert huge.status == 'infeasible_least_violation' and 'beyond the limit' in huge.message
    assert np.all(huge.command <= np.r_[ROBOT.tension_max, ROBOT.slider_force_max])
    # the one output guard: a bad answer gives the last safe command, then the safe hold
    safe = loop.command(-gravity_wrench(ROBOT, ROBOT.home_pose())).command
    x, status, msg = loop.guard(np.full(16, np.nan), 'optimal')
    assert status == STATUS_LAST_SAFE and 'not finite' in msg
    np.testing.assert_array_equal(x, safe)
    loop.last_safe = None
    x, status, _ = loop.guard(None, 'optimal')
    assert status == STATUS_HOLD
    np.testing.assert_allclose(x, hold_command(ROBOT, loop.jacobian.geometry))
    # the hold carries each carriage's weight (2 kg on a vertical rail)
    g = loop.jacobian.geometry
    np.testing.assert_allclose(x[8:], g.rail_projection * x[:8] + 2.0 * 9.81, atol=1e-9)


def test_slider_hold_law_moves_a_slider_to_its_target():
    loop = _configured_loop(ROBOT.home_pose())
    assert loop.set_slider_targets(['slider5'], [0.3]) == []
    assert loop.set_slider_targets(['slider5'], [1.5]) and loop.set_slider_targets(['nope'], [0.1])
    out = loop.command(-gravity_wrench(ROBOT, ROBOT.home_pose()), 'world', 0.0)
    out = loop.command(-gravity_wrench(ROBOT, ROBOT.home_pose()), 'world', 0.05)
    assert out.slider_accel[4] > 0 and np.all(out.slider_accel[[0, 1, 2, 3, 5, 6, 7]] == 0)


def test_minimum_jerk_layout_is_reused_for_the_6d_reference():
    move = MinimumJerkMove.plan(np.zeros(14), np.r_[np.ones(6), np.zeros(8)], 1.0)
    assert move.duration == pytest.approx(1.875)


def test_sim_measurement_matches_the_kinematics():
    state = ssim.initial_state(ROBOT, [0.1, 0.2, 1.1, 0.1, 0.0, 0.05])
    m = ssim.measure(ROBOT, state)
    np.testing.assert_allclose(m.cable_lengths, cable_lengths(ROBOT, state.pose(ROBOT), state.sliders))
    np.testing.assert_allclose(m.cable_length_rates, 0.0)


def test_slider_rows_carry_the_rail_friction_of_a_moving_carriage():
    pose = ROBOT.home_pose()
    s = ROBOT.home_sliders()
    w = -gravity_wrench(ROBOT, pose)
    rest = SpatialAllocationLoop(ROBOT)
    rest.update_state(s, cable_lengths(ROBOT, pose, s))
    moving = SpatialAllocationLoop(ROBOT)
    v = np.array([0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0])          # slider5 rising at 0.1 m/s
    moving.update_state(s, cable_lengths(ROBOT, pose, s), v)
    moving.targets[:] = moving.reference[:] = s
    moving.target_velocities[4] = moving.reference_velocity[4] = 0.1   # ... as its target does (no accel)
    a, b = rest.command(w, 'world', 0.0), moving.command(w, 'world', 0.0)
    f_a = a.command[8:] - moving.jacobian.geometry.rail_projection * a.command[:8]
    f_b = b.command[8:] - moving.jacobian.geometry.rail_projection * b.command[:8]
    assert b.slider_accel[4] == pytest.approx(0.0)
    np.testing.assert_allclose(f_b - f_a, 20.0 * v, atol=1e-6)          # damping 20 N s/m on the rail
