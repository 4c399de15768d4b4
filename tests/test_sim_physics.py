"""Physics of the simulated rig (rcdpr_ros.core.sim): conservation laws, equilibria, limits, winches."""
import dataclasses
import math

import numpy as np
import pytest

from rcdpr_ros.core.errors import ConfigError, InputError
from rcdpr_ros.core.kinematics import cable_geometry, cable_lengths
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.sim import (RigSimulator, SimCommand, SimParameters, SimState, mechanical_energy, measure,
                                saturation, step)

LAB = load_robot('lab_4prpr')
PAPER = load_robot('paper_4prpr')
DT = 1e-3
# Winches that follow the command exactly (no lag, no rate limit): constant-tension cables.
IDEAL_WINCH = SimParameters(winch_time_constant=0.0, winch_rate_limit=1e9)


def frictionless(robot, gravity=None):
    """The robot without platform or slider damping (and optionally another gravity)."""
    chains = tuple(dataclasses.replace(c, slider=dataclasses.replace(c.slider, damping=0.0)) if c.slider else c
                   for c in robot.chains)
    platform = dataclasses.replace(robot.platform, linear_damping=0.0, angular_damping=0.0)
    g = robot.gravity if gravity is None else np.asarray(gravity, dtype=float)
    return dataclasses.replace(robot, chains=chains, platform=platform, gravity=g)


def all_status(robot, status):
    return robot.with_slider_status([status] * robot.n_sliders)


def run(robot, state, command, seconds, params=IDEAL_WINCH):
    for _ in range(int(round(seconds / DT))):
        state = step(robot, state, command, DT, params)
    return state


def constant(robot, tensions, forces=None, hold=False):
    k = robot.n_sliders
    return SimCommand(tensions=np.asarray(tensions, float),
                      slider_forces=np.zeros(k) if forces is None else np.asarray(forces, float),
                      slider_hold=np.full(k, hold))


# ----- equilibrium -----------------------------------------------------------------------------------

def test_equal_tensions_balance_the_symmetric_lab_platform_with_locked_sliders():
    robot = all_status(LAB, 'locked')
    t = np.full(4, 100.0)
    state = SimState.at_rest(robot, tensions=t)
    end = run(robot, state, constant(robot, t), 2.0)
    np.testing.assert_allclose(end.pose, 0.0, atol=1e-9)
    np.testing.assert_allclose(end.twist, 0.0, atol=1e-9)
    np.testing.assert_array_equal(end.sliders, robot.home_sliders())


def test_active_sliders_commanded_with_the_cable_rail_pull_stay_put():
    robot = LAB  # all four sliders active
    t = np.full(4, 30.0)
    g = cable_geometry(robot, np.zeros(3), robot.home_sliders())
    balance = t * g.rail_projection  # F_j = T_i (u_i . d_i) cancels the cable pull on the carriage
    assert np.all(np.abs(balance) <= robot.slider_force_max)
    state = SimState.at_rest(robot, tensions=t)
    end = run(robot, state, constant(robot, t, balance), 1.0)
    np.testing.assert_allclose(end.sliders, robot.home_sliders(), atol=1e-9)
    np.testing.assert_allclose(end.pose, 0.0, atol=1e-9)


def test_unbalanced_tension_moves_the_platform_towards_the_stronger_cable():
    robot = all_status(LAB, 'locked')
    t = np.array([60.0, 20.0, 20.0, 60.0])  # cables 1 and 4 ride the +x side
    end = run(robot, SimState.at_rest(robot, tensions=t), constant(robot, t), 0.2)
    assert end.pose[0] > 0.01
    assert abs(end.pose[1]) < 1e-9  # symmetric about the x axis


# ----- conservation laws --------------------------------------------------------------------------------

def _energy_drift(robot, state, tensions, seconds, dt):
    e0 = mechanical_energy(robot, state)
    worst = 0.0
    for _ in range(int(round(seconds / dt))):
        state = step(robot, state, constant(robot, tensions), dt, IDEAL_WINCH)
        worst = max(worst, abs(mechanical_energy(robot, state) - e0))
    return worst, state


def test_energy_is_conserved_without_damping_under_constant_tensions():
    """KE + sum(T l) is invariant for constant tensions; semi-implicit Euler keeps it to O(dt)."""
    robot = all_status(frictionless(LAB), 'passive')  # cables do work on the platform and the carriages
    rng = np.random.default_rng(7)
    t = rng.uniform(5.0, 40.0, 4)
    s0 = np.array([0.6, -0.6, -0.6, 0.6])
    state = dataclasses.replace(SimState.at_rest(robot, (0.05, -0.02, 0.03), s0, t), twist=np.array([0.1, -0.05, 0.2]))
    drift, end = _energy_drift(robot, state, t, 0.4, DT)  # 0.4 s, before any slider reaches an end stop
    assert np.all(np.abs(end.sliders) < 0.95)  # no end-stop impact (it would dissipate energy)
    pf = robot.platform
    kinetic = 0.5 * pf.mass * float(end.twist[:2] @ end.twist[:2]) + 0.5 * pf.inertia * end.twist[2] ** 2
    assert kinetic > 5.0  # the cables did several joules of work ...
    assert drift < 5e-3 * kinetic, (drift, kinetic)  # ... and the energy balance holds to 0.5 %
    half, _ = _energy_drift(robot, state, t, 0.4, DT / 2)
    assert 1.8 < drift / half < 2.2  # first-order convergence: the error is the integrator's, not a bug


def test_energy_decreases_with_damping():
    robot = all_status(LAB, 'passive')
    t = np.full(4, 20.0)
    state = dataclasses.replace(SimState.at_rest(robot, (0.1, 0.05, 0.1), tensions=t), twist=np.array([0.2, 0.0, 0.5]))
    e0 = mechanical_energy(robot, state)
    end = run(robot, state, constant(robot, t), 0.5)
    assert mechanical_energy(robot, end) < e0 - 0.01


def test_free_platform_keeps_its_momentum():
    robot = all_status(frictionless(LAB), 'locked')
    slack = constant(robot, np.zeros(4))
    state = dataclasses.replace(SimState.at_rest(robot), twist=np.array([0.3, -0.2, 0.5]))
    end = run(robot, state, slack, 1.0)
    np.testing.assert_allclose(end.twist, [0.3, -0.2, 0.5], atol=1e-12)
    np.testing.assert_allclose(end.pose[:2], [0.3, -0.2], atol=1e-9)
    np.testing.assert_allclose(end.pose[2], 0.5, atol=1e-9)


def test_slack_platform_falls_under_gravity():
    robot = all_status(frictionless(LAB, gravity=(0.0, -9.81)), 'locked')
    end = run(robot, SimState.at_rest(robot), constant(robot, np.zeros(4)), 0.3)
    assert end.twist[1] == pytest.approx(-9.81 * 0.3, rel=1e-9)
    assert end.pose[1] == pytest.approx(-0.5 * 9.81 * 0.3 ** 2, rel=0.01)  # semi-implicit Euler: O(dt)
    assert end.pose[0] == 0.0


# ----- sliders --------------------------------------------------------------------------------------------

def test_locked_sliders_do_not_move_and_report_the_brake_reaction():
    robot = all_status(LAB, 'locked')
    t = np.full(4, 100.0)
    state = SimState.at_rest(robot, (0.1, 0.05, 0.0), tensions=t)
    end = run(robot, state, constant(robot, t), 0.5)
    np.testing.assert_array_equal(end.sliders, robot.home_sliders())
    np.testing.assert_array_equal(end.slider_velocities, 0.0)
    m = measure(robot, end, constant(robot, t))
    g = cable_geometry(robot, end.pose, end.sliders)
    np.testing.assert_allclose(m.slider_forces, t * g.rail_projection, rtol=1e-12)


def test_passive_sliders_move_under_the_cable_pull():
    robot = all_status(LAB, 'passive')
    t = np.full(4, 20.0)
    g = cable_geometry(robot, np.zeros(3), robot.home_sliders())
    end = run(robot, SimState.at_rest(robot, tensions=t), constant(robot, t, forces=np.full(4, 40.0)), 0.05)
    moved = end.sliders - robot.home_sliders()
    # The carriage is pulled along -u.d (towards the platform); the ignored 40 N command does nothing.
    assert np.all(np.sign(moved) == -np.sign(g.rail_projection))
    assert np.all(np.abs(moved) > 1e-3)
    np.testing.assert_array_equal(measure(robot, end, constant(robot, t)).slider_forces, 0.0)


def test_end_stops_stop_the_carriage():
    robot = all_status(LAB, 'passive')
    # slider1 starts in the middle of its rail; an active outward push of 40 N drives it into the stop.
    robot = robot.with_slider_status({'slider1': 'active'})
    s0 = np.array([0.5, -0.95, -0.95, 0.95])
    cmd = constant(robot, np.full(4, 1.0), forces=[40.0, 0.0, 0.0, 0.0])
    state = SimState.at_rest(robot, sliders=s0, tensions=np.full(4, 1.0))
    highest = -np.inf
    for _ in range(1500):
        state = step(robot, state, cmd, DT, IDEAL_WINCH)
        highest = max(highest, state.sliders[0])
    assert highest <= robot.slider_travel_max[0]
    assert state.sliders[0] == robot.slider_travel_max[0]
    assert state.slider_velocities[0] == 0.0
    assert saturation(robot, state, cmd).at_end_stop[0]


def test_slider_force_is_clamped_to_its_limits():
    robot = all_status(frictionless(LAB), 'locked').with_slider_status({'slider1': 'active'})
    s0 = np.array([0.0, -0.95, -0.95, 0.95])
    slack = np.zeros(4)
    fast = run(robot, SimState.at_rest(robot, sliders=s0), constant(robot, slack, [1e4, 0, 0, 0]), 0.1)
    limit = run(robot, SimState.at_rest(robot, sliders=s0), constant(robot, slack, [40.0, 0, 0, 0]), 0.1)
    np.testing.assert_allclose(fast.slider_velocities[0], 40.0 / 1.5 * 0.1, rtol=1e-9)
    assert fast.sliders[0] == limit.sliders[0]
    assert saturation(robot, fast, constant(robot, slack, [1e4, 0, 0, 0])).slider_force_clamped[0]


# ----- winches --------------------------------------------------------------------------------------------

def test_winch_follows_a_first_order_lag():
    robot = all_status(LAB, 'locked')
    params = SimParameters(winch_time_constant=0.05, winch_rate_limit=1e9)
    state = SimState.at_rest(robot, tensions=np.full(4, 10.0))
    end = run(robot, state, constant(robot, np.full(4, 90.0)), 0.05, params)
    np.testing.assert_allclose(end.tensions, 10.0 + 80.0 * (1 - math.exp(-1.0)), rtol=1e-9)


def test_winch_rate_limit_caps_the_tension_slope():
    robot = all_status(LAB, 'locked')
    params = SimParameters(winch_time_constant=0.0, winch_rate_limit=100.0)
    state = SimState.at_rest(robot, tensions=np.full(4, 10.0))
    half = run(robot, state, constant(robot, np.full(4, 90.0)), 0.4, params)
    np.testing.assert_allclose(half.tensions, 50.0, rtol=1e-9)
    full = run(robot, half, constant(robot, np.full(4, 90.0)), 0.6, params)
    np.testing.assert_allclose(full.tensions, 90.0, rtol=1e-12)


def test_winch_clamps_positive_commands_and_zero_is_slack():
    robot = all_status(LAB, 'locked')
    state = SimState.at_rest(robot, tensions=np.full(4, 10.0))
    cmd = constant(robot, [500.0, 0.1, 0.0, -3.0])
    end = run(robot, state, cmd, 0.01)
    np.testing.assert_allclose(end.tensions, [100.0, 0.5, 0.0, 0.0])
    sat = saturation(robot, end, cmd)
    np.testing.assert_array_equal(sat.tension_clamped, [True, True, False, False])


def test_a_slack_cable_exerts_no_force():
    robot = all_status(frictionless(LAB), 'locked')
    t = np.array([0.0, 0.0, 0.0, 50.0])  # only cable4 (towards +x, -y) pulls
    end = run(robot, SimState.at_rest(robot, tensions=t), constant(robot, t), 0.05)
    g = cable_geometry(robot, np.zeros(3), robot.home_sliders())
    direction = end.pose[:2] / np.linalg.norm(end.pose[:2])
    np.testing.assert_allclose(direction, g.directions[:, 3], atol=0.02)


# ----- stability -----------------------------------------------------------------------------------------

@pytest.mark.parametrize('robot, tension', [(LAB, 100.0), (PAPER, 1.0)])
def test_ten_seconds_at_full_tension_stay_stable_and_settle_at_the_centre(robot, tension):
    robot = all_status(robot, 'locked')
    t = np.full(robot.n_cables, tension)
    state = SimState.at_rest(robot, (0.05, -0.03, 0.05), tensions=t)
    e0 = mechanical_energy(robot, state)
    end = run(robot, state, constant(robot, t), 10.0, SimParameters())
    assert np.all(np.isfinite(end.pose)) and np.all(np.isfinite(end.twist))
    # Equal tensions at corner exit points: the centre minimises sum(T l), a damped stable equilibrium.
    np.testing.assert_allclose(end.pose, 0.0, atol=2e-3)
    assert mechanical_energy(robot, end) < e0


def test_closed_loop_at_1khz_with_stiff_pd_control_stays_stable():
    """A tension allocation that holds a pose with a stiff PD law must not excite the integrator."""
    robot = all_status(LAB, 'locked')
    state = SimState.at_rest(robot, (0.1, 0.05, 0.1), tensions=np.full(4, 10.0))
    target = np.zeros(3)
    params = SimParameters()
    for _ in range(3000):
        g = cable_geometry(robot, state.pose, state.sliders)
        w_des = -400.0 * (state.pose - target) - 40.0 * state.twist
        w_des[2] *= 0.05
        wm = np.vstack([g.directions, g.moments[None, :]])
        t = np.linalg.lstsq(wm, w_des, rcond=None)[0]
        null = np.linalg.svd(wm)[2][-1]
        null = null * np.sign(null.sum())
        t = t + (30.0 - t.min()) / null.min() * null if null.min() > 0 else t
        state = step(robot, state, constant(robot, t), DT, params)
    np.testing.assert_allclose(state.pose, target, atol=1e-3)


# ----- measurements ---------------------------------------------------------------------------------------

def test_measured_length_rates_match_finite_differences():
    robot = all_status(LAB, 'passive')
    t = np.array([30.0, 10.0, 25.0, 5.0])
    state = dataclasses.replace(SimState.at_rest(robot, (0.05, 0.1, 0.2), tensions=t),
                                twist=np.array([0.1, -0.2, 0.3]))
    state = run(robot, state, constant(robot, t), 0.05)
    cmd = constant(robot, t)
    m = measure(robot, state, cmd)
    nxt = step(robot, state, cmd, 1e-6, IDEAL_WINCH)
    fd = (cable_lengths(robot, nxt.pose, nxt.sliders) - cable_lengths(robot, state.pose, state.sliders)) / 1e-6
    np.testing.assert_allclose(m.cable_length_rates, fd, rtol=1e-3, atol=1e-5)
    np.testing.assert_allclose(m.cable_lengths, cable_lengths(robot, state.pose, state.sliders))
    assert m.joint_positions.shape == (len(robot.joint_names),)
    np.testing.assert_allclose(m.joint_efforts[robot.n_sliders:], state.tensions)


def test_step_does_not_modify_its_inputs():
    state = SimState.at_rest(LAB, (0.1, 0.0, 0.0), tensions=np.full(4, 10.0))
    before = [a.copy() for a in (state.pose, state.twist, state.sliders, state.slider_velocities, state.tensions)]
    cmd = constant(LAB, np.full(4, 50.0), np.full(4, 5.0))
    step(LAB, state, cmd, DT)
    for a, b in zip(before, (state.pose, state.twist, state.sliders, state.slider_velocities, state.tensions)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(cmd.tensions, 50.0)


# ----- RigSimulator: commands, watchdog, reconfiguration ---------------------------------------------------

def test_simulator_starts_in_hold_and_follows_commands_until_the_timeout():
    robot = LAB
    sim = RigSimulator(robot, SimParameters(command_timeout=0.2))
    hold = SimParameters().hold_tensions(robot)
    np.testing.assert_allclose(hold, 0.5 + 0.1 * 99.5)
    assert sim.in_hold
    np.testing.assert_allclose(sim.state.tensions, hold)
    sim.set_command(np.r_[np.full(4, 40.0), np.zeros(4)])
    sim.step(150)
    assert not sim.in_hold
    np.testing.assert_allclose(sim.state.tensions, 40.0, rtol=1e-3)
    sim.step(300)  # 0.45 s after the command: timed out for 0.25 s
    assert sim.in_hold
    # position hold: the winches keep the lengths (and so the tensions) they had, the platform stays put
    np.testing.assert_allclose(sim.state.tensions, 40.0, rtol=1e-3)
    np.testing.assert_allclose(sim.state.pose, 0.0, atol=1e-9)
    held = sim.state.sliders.copy()
    sim.step(100)
    np.testing.assert_array_equal(sim.state.sliders, held)  # sliders brake in the hold
    sim.set_command(np.r_[np.full(4, 40.0), np.zeros(4)])
    assert not sim.in_hold


def test_simulator_rejects_bad_commands_and_keeps_the_last_one():
    sim = RigSimulator(LAB)
    good = np.r_[np.full(4, 40.0), np.zeros(4)]
    sim.set_command(good)
    with pytest.raises(InputError, match='expected 8 values'):
        sim.set_command(np.full(5, 1.0))
    bad = good.copy()
    bad[5] = np.nan
    with pytest.raises(InputError, match=r'\[5\] \(slider2\).*nan'):
        sim.set_command(bad)
    np.testing.assert_array_equal(sim.command.actuator_values(LAB), good)


def test_reconfiguration_changes_the_command_layout_and_brakes_new_active_sliders():
    robot = all_status(LAB, 'locked')
    sim = RigSimulator(robot)
    sim.set_command(np.full(4, 20.0))
    assert robot.actuator_names == ('cable1', 'cable2', 'cable3', 'cable4')
    new = robot.with_slider_status({'slider1': 'active'})
    sim.set_robot(new)
    assert sim.command.slider_hold[0]  # no force commanded yet for slider1: braked
    s_before = sim.state.sliders.copy()
    sim.step(50)
    np.testing.assert_array_equal(sim.state.sliders, s_before)
    with pytest.raises(InputError):
        sim.set_command(np.full(4, 20.0))  # the old layout is now one value short
    sim.set_command(np.r_[np.full(4, 20.0), -10.0])  # first command with slider1's force: brake released
    sim.step(50)
    assert not sim.command.slider_hold[0]
    assert sim.state.sliders[0] < robot.slider_travel_max[0] - 1e-3  # cable pull and -10 N move it inwards
    with pytest.raises(ConfigError):
        sim.set_robot(PAPER)  # another rig


def test_advance_integrates_whole_steps_and_carries_the_remainder():
    sim = RigSimulator(LAB)
    assert sim.advance(0.0025) == 2
    assert sim.advance(0.0005) == 1
    assert sim.state.time == pytest.approx(0.003)
    assert sim.advance(10.0, max_steps=20) == 20


def test_parameters_are_validated():
    with pytest.raises(ConfigError, match='winch_time_constant'):
        SimParameters(winch_time_constant=-1.0)
    with pytest.raises(ConfigError, match='hold_tension'):
        SimParameters(hold_tension=float('nan'))
    np.testing.assert_allclose(SimParameters(hold_tension=500.0).hold_tensions(LAB), 100.0)
    np.testing.assert_allclose(SimParameters().rate_limits(LAB), 1000.0)
