"""The rig's safe hold is a position hold, and the rig has walls (rcdpr_ros.core.sim).

* Hold: winches braked at their cable lengths (finite stiffness, damped), sliders braked, a tension
  ceiling where the brake slips. From power-up at several poses, and after a command timeout while the
  platform moves, the platform stays within 5 mm and below 3 cm/s for 3 s.
* Walls: the platform stays inside the frame, off the exit points, and no cable gets shorter than l_min;
  carriages stop at the drives' soft limits (travel) or at the mechanical end stops beyond them; a cable
  is never pushed (tension >= 0) and a slack one reports its straight-line length.
"""
import dataclasses

import numpy as np
import pytest

from rcdpr_ros.core.errors import ConfigError
from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.sim import (RigSimulator, SimCommand, SimParameters, SimState, measure, power_up_tensions,
                                saturation, step)

LAB = load_robot('lab_4prpr')
PAPER = load_robot('paper_4prpr')
DRIFT_LIMIT = 5e-3  # m over 3 s
SPEED_LIMIT = 0.03  # m/s


def hold_run(sim, seconds):
    """Step the simulator; return (largest distance from the start, largest speed) of the platform."""
    start = sim.state.pose[:2].copy()
    drift = speed = 0.0
    for _ in range(int(round(seconds / sim.params.dt))):
        sim.step()
        drift = max(drift, float(np.hypot(*(sim.state.pose[:2] - start))))
        speed = max(speed, float(np.hypot(*sim.state.twist[:2])))
    return drift, speed


def tension_command(robot, tensions, forces=None):
    k = robot.n_sliders
    return SimCommand(tensions=np.asarray(tensions, float),
                      slider_forces=np.zeros(k) if forces is None else np.asarray(forces, float),
                      slider_hold=np.zeros(k, bool))


# ----- the position hold ------------------------------------------------------------------------------

@pytest.mark.parametrize('robot, pose', [(LAB, (0.5, 0.3, 0.0)), (LAB, (0.3, 0.6, 0.05)),
                                         (LAB, (0.5, 0.3, 0.2)), (PAPER, (0.2, -0.15, 0.05))],
                         ids=['lab-off-centre', 'lab-near-top', 'lab-outside-closure', 'paper-off-centre'])
def test_power_up_hold_keeps_the_platform_where_it_is(robot, pose):
    sim = RigSimulator(robot, pose=pose)
    assert sim.in_hold
    s0 = sim.state.sliders.copy()
    drift, speed = hold_run(sim, 3.0)
    assert drift < DRIFT_LIMIT and speed < SPEED_LIMIT, (drift, speed)
    assert abs(sim.state.pose[2] - pose[2]) < 0.01  # rad
    np.testing.assert_array_equal(sim.state.sliders, s0)  # carriages braked
    assert np.all(sim.state.tensions >= 0.0) and np.all(sim.state.tensions <= robot.tension_max)


def test_power_up_pretension_balances_the_platform_close_to_the_hold_tension():
    t = power_up_tensions(LAB, (0.5, 0.3, 0.0))
    g = cable_geometry(LAB, (0.5, 0.3, 0.0))
    np.testing.assert_allclose(np.vstack([g.directions, g.moments]) @ t, 0.0, atol=1e-9)
    assert np.all(t >= LAB.tension_min) and abs(t.mean() - 10.45) < 3.0
    # a vertical rig: the pretension carries the weight
    vertical = dataclasses.replace(LAB, gravity=np.array([0.0, -9.81]))
    tv = power_up_tensions(vertical, (0.0, 0.1, 0.0))
    gv = cable_geometry(vertical, (0.0, 0.1, 0.0))
    np.testing.assert_allclose(gv.directions @ tv, [0.0, 2.0 * 9.81], atol=1e-6)
    sim = RigSimulator(vertical, pose=(0.0, 0.1, 0.0))
    drift, speed = hold_run(sim, 1.0)
    assert drift < 1e-3 and speed < SPEED_LIMIT, (drift, speed)


def test_command_timeout_hold_leaves_the_platform_where_the_commands_stopped():
    sim = RigSimulator(LAB, SimParameters(command_timeout=0.2))
    balanced = np.r_[np.full(4, 30.0), np.zeros(4)]
    for _ in range(5):  # a controller commanding 30 N on every cable, then it stops
        sim.set_command(balanced)
        sim.step(100)
    assert not sim.in_hold
    start = sim.state.pose[:2].copy()
    sim.step(201)
    assert sim.in_hold
    drift, speed = hold_run(sim, 3.0)
    assert drift < DRIFT_LIMIT and speed < SPEED_LIMIT, (drift, speed)
    np.testing.assert_allclose(sim.state.tensions, 30.0, rtol=1e-3)  # held at the commanded pretension
    assert np.hypot(*(sim.state.pose[:2] - start)) < 1e-6
    # leaving the hold: each winch starts from the tension it holds (no jump)
    held = sim.state.tensions.copy()
    sim.set_command(np.r_[np.full(4, 60.0), np.zeros(4)])
    sim.step(1)
    assert np.all(np.abs(sim.state.tensions - held) <= 1000.0 * sim.params.dt + 1e-9)  # rate limit 1000 N/s


def test_hold_engaged_while_moving_stops_the_platform_within_millimetres():
    robot = LAB
    params = SimParameters()
    t = np.full(4, 30.0)
    state = dataclasses.replace(SimState.at_rest(robot, tensions=t), twist=np.array([0.1, -0.05, 0.1]))
    hold = SimCommand.hold(robot, params)
    start = state.pose[:2].copy()
    drift = late_speed = 0.0
    for k in range(3000):
        state = step(robot, state, hold, params.dt, params)
        drift = max(drift, float(np.hypot(*(state.pose[:2] - start))))
        if k >= 50:
            late_speed = max(late_speed, float(np.hypot(*state.twist[:2])))
    assert drift < 2e-3, drift  # 0.11 m/s absorbed by the held cables within 2 mm
    assert late_speed < SPEED_LIMIT, late_speed  # and still within 50 ms
    assert np.all(state.tensions > 0.0)  # no cable went slack: still a pretensioned hold


def test_a_held_winch_slips_at_its_tension_ceiling_and_never_pushes():
    params = SimParameters(hold_tension_ceiling=30.0)
    robot = LAB.with_slider_status(['locked'] * 4)
    state = dataclasses.replace(SimState.at_rest(robot, tensions=np.full(4, 20.0)),
                                twist=np.array([2.0, 0.0, 0.0]))  # a hard shove towards +x
    hold = SimCommand.hold(robot, params)
    peak = np.zeros(4)
    low = np.inf
    furthest = 0.0
    for _ in range(300):
        state = step(robot, state, hold, params.dt, params)
        peak = np.maximum(peak, state.tensions)
        low = min(low, float(state.tensions.min()))
        furthest = max(furthest, float(state.pose[0]))
    assert np.all(peak <= 30.0 + 1e-9) and peak.max() == pytest.approx(30.0)
    assert low == 0.0  # never negative; cables 1 and 4 went slack as the platform moved towards +x
    # 4 J of kinetic energy against two slipping brakes at 30 N: stopped within 4 J / 60 N = 67 mm
    # plus the cables' stretch
    assert 0.05 < furthest < 0.09, furthest
    l0 = cable_geometry(robot, np.zeros(3)).lengths
    assert np.all(state.hold_lengths[[1, 2]] > l0[[1, 2]] + 0.05)  # the slipping brakes paid out cable
    np.testing.assert_allclose(state.hold_lengths[[0, 3]], l0[[0, 3]] - 20.0 / 50e3)  # the others held
    m = measure(robot, state, hold)
    np.testing.assert_allclose(m.cable_lengths, cable_geometry(robot, state.pose).lengths)  # slack too
    assert np.all(m.tensions >= 0.0)


def test_hold_is_stable_at_the_lowest_integration_rate():
    params = SimParameters(dt=0.1)  # rate_hz = 10, the lowest sim_hardware accepts: sub-stepped
    sim = RigSimulator(LAB, params, pose=(0.5, 0.3, 0.0))
    drift, speed = hold_run(sim, 3.0)
    assert drift < DRIFT_LIMIT and speed < SPEED_LIMIT, (drift, speed)


# ----- walls --------------------------------------------------------------------------------------------

def _corners(robot, pose):
    c, s = np.cos(pose[2]), np.sin(pose[2])
    hw, hh = robot.platform.width / 2, robot.platform.height / 2
    local = np.array([[hw, -hw, -hw, hw], [hh, hh, -hh, -hh]])
    return np.asarray(pose[:2])[:, None] + np.array([[c, -s], [s, c]]) @ local


def test_a_free_platform_stops_at_the_frame_wall():
    robot = LAB.with_slider_status(['locked'] * 4)
    slack = tension_command(robot, np.zeros(4))
    state = dataclasses.replace(SimState.at_rest(robot), twist=np.array([1.5, 0.4, 0.8]))
    worst = -np.inf
    touched = False
    for _ in range(2000):
        state = step(robot, state, slack, 1e-3)
        worst = max(worst, float(np.max(np.abs(_corners(robot, state.pose)) - 1.0)))
        touched |= saturation(robot, state, slack).in_contact
    assert worst <= 1e-9, worst  # never through the 2 m x 2 m frame
    assert touched
    assert np.abs(state.pose[:2]).max() < 1.0


def test_one_cable_reels_the_platform_to_its_exit_point_but_not_past_it():
    robot = LAB.with_slider_status(['locked'] * 4)
    pull = tension_command(robot, [50.0, 0.0, 0.0, 0.0])  # only cable1, towards (0.95, 1.0)
    state = SimState.at_rest(robot, tensions=np.array([50.0, 0.0, 0.0, 0.0]))
    for _ in range(3000):
        state = step(robot, state, pull, 1e-3)
        assert np.max(np.abs(_corners(robot, state.pose))) <= 1.0 + 1e-9
        lengths = cable_geometry(robot, state.pose).lengths
        # the fitting stops the cable near l_min (pressed into the frame corner, the wall wins by mm)
        assert lengths[0] >= 0.8 * robot.length_min[0]
    assert lengths[0] == pytest.approx(robot.length_min[0], abs=5e-3)
    assert np.hypot(*state.twist[:2]) < 0.05


def test_exit_point_cannot_enter_the_platform():
    # An anchor inside the frame, in the platform's path: the platform stops against it.
    raw = load_robot('paper_4rpr')
    robot = raw.with_slider_status(['locked'] * 4)
    exits = cable_geometry(robot, np.zeros(3)).exit_points
    target = exits[:, 0]  # (0.5, 0.5) corner
    state = dataclasses.replace(SimState.at_rest(robot), twist=np.array([0.4, 0.4, 0.0]))
    slack = tension_command(robot, np.zeros(4))
    for _ in range(3000):
        state = step(robot, state, slack, 1e-3)
        c, s = np.cos(state.pose[2]), np.sin(state.pose[2])
        local = np.array([[c, s], [-s, c]]) @ (exits - state.pose[:2, None])
        inside = ((np.abs(local[0]) < robot.platform.width / 2 - 1e-9)
                  & (np.abs(local[1]) < robot.platform.height / 2 - 1e-9))
        assert not inside.any()
    assert np.all(np.abs(_corners(robot, state.pose)) <= 0.5 + 1e-9)
    assert np.hypot(*(state.pose[:2] - target)) > 0.05


def test_soft_limits_and_mechanical_end_stops():
    robot = LAB.with_slider_status(['passive', 'active', 'locked', 'locked'])
    params = SimParameters(end_stop_margin=0.01, winch_time_constant=0.0, winch_rate_limit=1e9)
    s0 = np.array([0.9, -0.9, -0.95, 0.95])
    state = SimState.at_rest(robot, sliders=s0, tensions=np.full(4, 1.0))
    # slider1 (passive) coasts outwards at 0.5 m/s; slider2 (active) is driven outwards with -40 N
    state = dataclasses.replace(state, slider_velocities=np.array([0.5, 0.0, 0.0, 0.0]))
    cmd = tension_command(robot, np.full(4, 1.0), forces=[0.0, -40.0, 0.0, 0.0])
    hi, lo = -np.inf, np.inf
    flagged = np.zeros(4, bool)
    for _ in range(300):
        state = step(robot, state, cmd, 1e-3, params)
        hi, lo = max(hi, state.sliders[0]), min(lo, state.sliders[1])
        flagged |= saturation(robot, state, cmd, params).at_end_stop
    assert hi == pytest.approx(0.96, abs=1e-12)  # the passive carriage ran into the mechanical stop
    assert lo == -0.95 and state.sliders[1] == -0.95  # the drive stopped the active one at its travel end
    np.testing.assert_array_equal(flagged, [True, True, False, False])  # the braked ones at home: not flagged
    assert state.slider_velocities[1] == 0.0


@pytest.mark.parametrize('name', ['lab_4prpr', 'paper_4prpr', 'paper_3rpr_1prpr', 'paper_4rpr'])
def test_no_bundled_robot_sits_at_an_end_stop_at_home(name):
    robot = load_robot(name)
    sim = RigSimulator(robot)
    sim.step(10)
    sat = sim.saturation()
    assert not sat.at_end_stop.any() and not sat.in_contact and not sat.any
    # commanded with the forces that balance the cable pull, still not at an end stop
    g = cable_geometry(robot, sim.state.pose, sim.state.sliders)
    t = sim.state.tensions.copy()  # what the winches hold: no lag to wait for
    balance = (t * g.rail_projection)[list(robot.slider_chains)][list(robot.active_sliders)]
    sim.set_command(np.r_[t, balance])
    sim.step(10)
    assert not sim.saturation().at_end_stop.any()


@pytest.mark.parametrize('kwargs, field', [
    ({'hold_stiffness': 0.0}, 'hold_stiffness'), ({'hold_stiffness': float('inf')}, 'hold_stiffness'),
    ({'hold_damping_ratio': -0.1}, 'hold_damping_ratio'),
    ({'hold_tension_ceiling': float('nan')}, 'hold_tension_ceiling'),
    ({'hold_tension_ceiling': 0.0}, 'hold_tension_ceiling'), ({'end_stop_margin': -1e-3}, 'end_stop_margin'),
])
def test_hold_and_end_stop_parameters_are_validated(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        SimParameters(**kwargs)


def test_hold_parameter_defaults_follow_the_cable_limits():
    p = SimParameters()
    np.testing.assert_allclose(p.hold_stiffnesses(LAB), 100.0 / 2e-3)
    np.testing.assert_allclose(p.hold_ceilings(LAB), 100.0)
    np.testing.assert_allclose(p.hold_stiffnesses(PAPER), 1.0 / 2e-3)
    q = SimParameters(hold_stiffness=1e4, hold_tension_ceiling=55.0)
    np.testing.assert_allclose(q.hold_stiffnesses(LAB), 1e4)
    np.testing.assert_allclose(q.hold_ceilings(LAB), 55.0)


def test_advance_with_a_wall_clock_budget_drops_what_it_cannot_compute():
    sim = RigSimulator(LAB)
    assert sim.advance(1.0, budget_s=0.0) == 1  # out of time after the first step: the rest dropped
    assert sim.advance(0.0015, budget_s=10.0) == 1  # nothing owed from the dropped second
    assert sim.state.time == pytest.approx(0.002)
