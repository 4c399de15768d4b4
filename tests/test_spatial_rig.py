"""The spatial rig of sim_hardware (watchdog, position hold, measurement, saturation), the spatial demo's plan
and the spatial checks of the node pieces (slider targets, gain bounds, parameter specs); no DDS."""
from __future__ import annotations

import argparse

import numpy as np
import pytest

from rcdpr_ros.commands import demo
from rcdpr_ros.core.limits import LoopTiming, check_slider_targets, pd_gain_problem
from rcdpr_ros.core.pose_control import PoseControlSettings, PoseGains
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.se3 import cable_lengths
from rcdpr_ros.core.sim import SimParameters
from rcdpr_ros.core.spatial_pose_control import SpatialPoseControlLoop, se3_error
from rcdpr_ros.core.spatial_sim import SpatialRigSimulator, power_up_tensions6
from rcdpr_ros.core.spatial_statics import gravity_wrench, wrench_matrix6
from rcdpr_ros.ros.robot_parameters import formulation_spec

ROBOT = load_robot('spatial_8prpr')
POSE = np.array([0.2, 0.1, 1.1, 0.0, 0.0, 0.05])


def test_rig_powers_up_braked_in_a_balanced_hold_and_stays_still():
    sim = SpatialRigSimulator(ROBOT, pose=POSE)
    t = sim.state.tensions
    np.testing.assert_allclose(wrench_matrix6(ROBOT, POSE) @ t, -gravity_wrench(ROBOT, POSE), atol=1e-6)
    assert np.all(t >= ROBOT.tension_min - 1e-9) and np.all(t <= ROBOT.tension_max)
    assert sim.in_hold and sim.command is None
    sim.step(1000)
    assert np.max(np.abs(se3_error(POSE, sim.state.pose(ROBOT)))) < 1e-6
    np.testing.assert_array_equal(sim.state.sliders, ROBOT.home_sliders())
    m = sim.measure()
    np.testing.assert_allclose(m.cable_lengths, cable_lengths(ROBOT, sim.state.pose(ROBOT)))
    assert not sim.saturation().any


def test_rig_follows_commands_then_holds_when_they_stop():
    params = SimParameters(command_timeout=0.2)
    sim = SpatialRigSimulator(ROBOT, params, pose=POSE)
    hold = np.r_[sim.state.tensions, sim.measure().slider_forces]     # the balance the brakes held
    sim.set_command(hold)
    sim.step(150)
    assert not sim.in_hold and sim.commands_received == 1
    assert np.max(np.abs(se3_error(POSE, sim.state.pose(ROBOT)))) < 1e-6
    # a command that pulls the platform up: it moves while commands are fresh ...
    lift = hold.copy()
    lift[:4] += 20.0
    sim.set_command(lift)
    sim.step(100)
    moved = sim.state.pose(ROBOT)
    assert moved[2] > POSE[2] + 1e-3
    # ... and is held where it was when the watchdog trips (the winches brake, the sliders too)
    sim.step(150)
    assert sim.in_hold
    held, sliders = sim.state.pose(ROBOT), sim.state.sliders.copy()
    sim.step(1000)
    assert np.linalg.norm(sim.state.pose(ROBOT)[:3] - held[:3]) < 2e-3
    assert np.linalg.norm(sim.state.velocity) < 1e-3
    np.testing.assert_array_equal(sim.state.sliders, sliders)


def test_rig_reports_clamped_commands_and_refuses_bad_ones():
    sim = SpatialRigSimulator(ROBOT, pose=POSE)
    bad = np.r_[np.full(8, 1e4), np.full(8, 1e4)]
    sim.set_command(bad)
    sat = sim.saturation()
    assert sat.tension_clamped.all() and sat.slider_force_clamped.all() and sat.any
    with pytest.raises(Exception, match='actuator command'):
        sim.set_command(np.zeros(3))
    np.testing.assert_array_equal(sim.command.tensions, bad[:8])        # the last good one stays
    locked = ROBOT.with_slider_status(['locked'] + ['active'] * 7)
    sim.set_robot(locked)
    assert len(sim.robot.actuator_names) == 15


def test_power_up_tensions_stay_in_their_bounds_off_the_closure_set():
    pose = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 1.2])       # 69 deg of yaw: no tensions balance it
    t = power_up_tensions6(ROBOT, pose)
    assert np.all(t >= ROBOT.tension_min - 1e-9) and np.all(t <= ROBOT.tension_max + 1e-9)


def test_spatial_demo_goals_are_accepted_in_order_and_one_needs_a_slider_move():
    steps = demo.demo_steps(ROBOT)
    goals = [s for s in steps if s.is_goal]
    assert len(goals) >= 3 and all(len(s.pose) == 6 for s in goals)
    assert [s.fault for s in steps if s.fault] == ['tension_allocator']
    settings = PoseControlSettings(gains=PoseGains(kp=[50.0, 50.0, 1.5], kd=[18.0, 18.0, 0.45]))
    pose, sliders, robot, moves = ROBOT.home_pose(), ROBOT.home_sliders(), ROBOT, []
    for step in steps:
        if step.status:
            robot = ROBOT.with_slider_status(list(step.status))
            continue
        if not step.is_goal:
            continue
        d = SpatialPoseControlLoop(robot, settings).set_goal(step.pose, pose, sliders, 0.0)
        assert d.accepted, (step.label, d.reason)
        moves.append(d.reconfigure)
        pose, sliders = np.array(step.pose), d.slider_goal
    assert moves[1] and not moves[0]               # 'reconfigure' is infeasible with the home sliders
    # the demo's arguments accept a spatial robot now
    args = argparse.Namespace(robot='spatial_8prpr', out='out/demo.png', goal_timeout=20.0,
                              position_tolerance=0.005, angle_tolerance=0.01, hold=0.5, domain_id=None)
    assert demo._check_args(args).name == 'spatial_8prpr'
    assert demo._errors((0.0, 0.0, 1.0, 0.0, 0.0, 0.0), np.array([0.003, 0.004, 1.0, 0.0, 0.0, 0.002])) == \
        pytest.approx((0.005, 0.002))


def test_slider_targets_keep_carriages_of_one_pillar_apart():
    current = ROBOT.home_sliders()
    problems, refused = check_slider_targets(ROBOT, ['slider1', 'slider5'], [1.0, 0.98], [], current, current,
                                             0.2, 0.05)
    assert refused == {'slider1', 'slider5'} and 'slider1 and slider5' in problems[0]
    # targets on different pillars, or far enough apart, pass
    problems, refused = check_slider_targets(ROBOT, ['slider1', 'slider2', 'slider5'], [1.5, 1.2, 0.5], [],
                                             current, current, 0.2, 0.05)
    assert problems == [] and refused == set()


def test_gain_bounds_use_the_smallest_principal_inertia_and_formulation_is_statics_only():
    timing = LoopTiming(0.01, 0.01)
    assert pd_gain_problem(ROBOT, [50.0, 50.0, 1.5], [18.0, 18.0, 0.45], timing) is None
    problem = pd_gain_problem(ROBOT, [50.0, 50.0, 1e3], [18.0, 18.0, 0.45], timing)
    assert problem is not None and 'kp[2]' in problem and 'inertia 0.05' in problem
    spec = formulation_spec(robot=ROBOT)
    assert spec.validator(('paper')) and spec.validator('statics') is None
    assert formulation_spec(robot=load_robot('lab_4prpr')).validator('paper') is None
