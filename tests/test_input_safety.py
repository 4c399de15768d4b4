"""Valid but wrong inputs (no DDS): implausible joint states, robot-derived gain limits, slider targets,
goals whose path leaves the feasible set, command writers."""
import math

import numpy as np
import pytest
import scipy.linalg

from rcdpr_ros.core.pose_control import PoseControlLoop, PoseControlSettings, PoseGains
from rcdpr_ros.core.errors import ConfigError
from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.core.limits import (LoopTiming, RateGate, check_slider_targets, command_writers_problem,
                                   largest_stable_kp, pd_gain_problem, pd_spectral_radius)
from rcdpr_ros.core.plausibility import ImplausibleSample, JointPlausibility, PlausibilityLimits
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.ros.parameters import ParameterTable

ROBOT = load_robot('lab_4prpr')
HOME = ROBOT.home_sliders()
DT = 0.01


def lengths_at(pose):
    return cable_geometry(ROBOT, np.asarray(pose, dtype=float), HOME).lengths


# ----- plausibility of joint states ---------------------------------------------------------------------

def test_a_velocity_glitch_on_a_still_cable_is_replaced_by_the_differentiated_length():
    """cable2 reports 5-50 m/s while its length does not change: the checker names it and uses ~0 m/s."""
    chk = JointPlausibility(ROBOT)
    l0 = lengths_at([0.1, 0.0, 0.0])
    zero_s, zero_c = np.zeros(4), np.zeros(4)
    chk.accept(chk.check(HOME, l0, zero_s, zero_c, time=1.0))
    for k, glitch in enumerate((5.0, 20.0, 50.0, -30.0)):
        v = zero_c.copy()
        v[1] = glitch
        out = chk.check(HOME, l0, zero_s, v, time=1.0 + DT * (k + 1))
        chk.accept(out)
        assert out.substituted == ('cable2',)
        assert 'cable2' in out.problems[0] and f'{glitch:.4g}' in out.problems[0]
        np.testing.assert_allclose(out.cable_velocities, 0.0, atol=1e-12)
    assert chk.substitutions == 4


def test_plausible_velocities_of_a_moving_platform_pass_unchanged():
    chk = JointPlausibility(ROBOT)
    twist = np.array([0.2, -0.1, 0.3])
    prev = None
    for k in range(20):
        t = k * DT
        pose = np.array([0.0, 0.0, 0.0]) + twist * t
        g = cable_geometry(ROBOT, pose, HOME)
        rates = -(g.directions[0] * twist[0] + g.directions[1] * twist[1] + g.moments * twist[2])
        out = chk.check(HOME, g.lengths, np.zeros(4), rates, time=t)
        chk.accept(out)
        assert out.substituted == () and out.problems == ()
        np.testing.assert_array_equal(out.cable_velocities, rates)
        prev = out
    assert prev.differentiated and chk.substitutions == 0


def test_a_sample_right_after_the_reference_is_not_differentiated():
    """Two samples 0.5 ms apart with the same positions (a publisher that fired twice in one physics
    step): the true 1 m/s is kept, not replaced by 0; a glitch beyond the speed limit in such a sample
    takes the reference's velocity; the close sample does not become the reference."""
    chk = JointPlausibility(ROBOT)
    l0 = lengths_at([0.0, 0.0, 0.0])
    v = np.array([1.0, -1.0, 0.5, -0.5])
    chk.accept(chk.check(HOME, l0 - v * DT, np.zeros(4), v, time=0.0))
    ref = chk.check(HOME, l0, np.zeros(4), v, time=DT)
    chk.accept(ref)
    same = chk.check(HOME, l0, np.zeros(4), v, time=DT + 5e-4)
    assert same.substituted == () and not same.reference
    np.testing.assert_array_equal(same.cable_velocities, v)
    glitch = v.copy()
    glitch[0] = 40.0
    out = chk.check(HOME, l0, np.zeros(4), glitch, time=DT + 6e-4)
    assert out.substituted == ('cable1',) and out.cable_velocities[0] == 1.0 and 'exceeds 10 m/s' in out.problems[0]
    chk.accept(out)
    nxt = chk.check(HOME, l0 + v * DT, np.zeros(4), v, time=2 * DT)          # differentiated over 10 ms again
    assert nxt.differentiated and nxt.substituted == ()
    np.testing.assert_allclose(nxt.cable_velocities, v)


def test_a_length_jump_faster_than_the_winch_is_rejected_until_it_is_reachable():
    chk = JointPlausibility(ROBOT, PlausibilityLimits(max_cable_speed=3.0))
    l0 = lengths_at([0.0, 0.0, 0.0])
    chk.accept(chk.check(HOME, l0, None, None, time=0.0))
    jumped = l0.copy()
    jumped[2] += 0.2                       # 0.2 m in 10 ms = 20 m/s
    with pytest.raises(ImplausibleSample, match='cable3: moved 0.2 m in 0.01 s'):
        chk.check(HOME, jumped, None, None, time=DT)
    # 0.2 m is reachable at 3 m/s after 67 ms since the last accepted sample: then it is taken
    out = chk.check(HOME, jumped, None, None, time=0.07)
    assert out.cable_positions[2] == jumped[2] and chk.rejections == 1


def test_a_cable_longer_than_its_drum_holds_is_rejected_by_name():
    chk = JointPlausibility(ROBOT)
    lengths = lengths_at([0.0, 0.0, 0.0])
    lengths[3] = ROBOT.length_max[3] + 0.2
    with pytest.raises(ImplausibleSample, match=r'cable4: length 3\.2 m is beyond its maximum 3 m'):
        chk.check(HOME, lengths, None, None, time=0.0)


def test_velocity_not_measured_uses_differentiated_positions():
    chk = JointPlausibility(ROBOT)
    l0, l1 = lengths_at([0.0, 0.0, 0.0]), lengths_at([0.002, 0.0, 0.0])
    first = chk.check(HOME, l0, None, None, time=5.0)
    assert not first.measured and not first.differentiated
    np.testing.assert_array_equal(first.cable_velocities, 0.0)
    chk.accept(first)
    out = chk.check(HOME, l1, None, None, time=5.0 + DT)
    assert not out.measured and out.differentiated
    np.testing.assert_allclose(out.cable_velocities, (l1 - l0) / DT)
    assert np.max(np.abs(out.cable_velocities)) > 0.05       # the platform moves 0.2 m/s: not zero damping


def test_plausibility_limits_name_the_field():
    with pytest.raises(ConfigError, match='max_cable_speed'):
        PlausibilityLimits(max_cable_speed=0.0)
    with pytest.raises(ConfigError, match='velocity_tolerance'):
        PlausibilityLimits(velocity_tolerance=math.nan)


# ----- PD stability bound ---------------------------------------------------------------------------------

def simulate_axis(mass, damping, kp, kd, timing, steps=3000):
    """Time-domain simulation of the sampled loop (fine Euler steps), independent of the eigenvalues."""
    sub = 50
    h = timing.period / sub
    x, v, f = 0.01, 0.0, 0.0
    queue = [0.0] * timing.delay_steps
    peak = 0.0
    for _ in range(steps):
        u = -kp * x - kd * v
        queue.append(u)
        applied = queue.pop(0)
        for _ in range(sub):
            if timing.actuator_lag > 0:
                f += h * (applied - f) / timing.actuator_lag
            else:
                f = applied
            v += h * (f - damping * v) / mass
            x += h * v
        peak = max(peak, abs(x))
        if peak > 1e3:
            break
    return abs(x), peak


@pytest.mark.parametrize('kp, kd, stable', [(50.0, 18.0, True), (500.0, 18.0, True), (1500.0, 18.0, False),
                                            (200.0, 300.0, False), (200.0, 90.0, True)])
def test_spectral_radius_agrees_with_a_time_domain_simulation(kp, kd, stable):
    timing = LoopTiming(0.01, delay=0.01, actuator_lag=0.02)
    rho = pd_spectral_radius(2.0, 2.0, kp, kd, timing)
    end, peak = simulate_axis(2.0, 2.0, kp, kd, timing)
    assert (rho < 1.0) == stable, rho
    if stable:
        assert end < 1e-4, (end, peak)
    else:
        assert peak > 0.1, (end, peak)


def test_zero_order_hold_discretisation_matches_expm():
    timing = LoopTiming(0.01)
    m, c, kp, kd = 2.0, 2.0, 100.0, 10.0
    a = np.array([[0.0, 1.0], [-kp / m, -(c + kd) / m]])
    # kd, kp act on samples, so the sampled radius differs from the continuous one, but only by O(T)
    continuous = np.max(np.abs(np.linalg.eigvals(scipy.linalg.expm(a * timing.period))))
    assert pd_spectral_radius(m, c, kp, kd, timing) == pytest.approx(continuous, abs=0.02)


def test_kp_1e3_on_the_lab_rig_is_refused_with_a_reason_and_the_defaults_pass():
    from rcdpr_ros.ros import pose_controller
    table = ParameterTable(pose_controller.parameter_specs(ROBOT), cross_check=pose_controller.cross_check_for(ROBOT))
    assert table.check({}) is None
    for kd in (18.0, 40.0, 100.0):
        reason = table.check({'kp': [1000.0, 50.0, 1.5], 'kd': [kd, 18.0, 0.45]})
        assert reason is not None and 'kp[0] = 1000' in reason and 'unstable' in reason, reason
    reason = table.check({'kp': [1000.0, 50.0, 1.5]})
    best = largest_stable_kp(2.0, 2.0, 18.0, LoopTiming(0.01, 0.01, 0.02))
    assert f'largest stable kp[0] with this kd is {best:.3g}' in reason and 100.0 < best < 1000.0
    # the rotation has its own bound (inertia 0.0417 kg m^2)
    reason = table.check({'kp': [50.0, 50.0, 100.0]})
    assert reason is not None and 'kp[2] = 100' in reason and 'inertia 0.0417' in reason


def test_the_bound_follows_the_robot_and_the_timing():
    slow, fast = LoopTiming(0.02, 0.02, 0.02), LoopTiming(0.002, 0.002, 0.005)
    assert largest_stable_kp(2.0, 2.0, 18.0, fast) > 3 * largest_stable_kp(2.0, 2.0, 18.0, slow)
    assert largest_stable_kp(20.0, 2.0, 18.0, slow) > largest_stable_kp(2.0, 2.0, 18.0, slow)
    assert pd_gain_problem(ROBOT, [50.0, 50.0, 1.5], [18.0, 18.0, 0.45], slow) is None
    assert pd_gain_problem(ROBOT, [400.0, 50.0, 1.5], [18.0, 18.0, 0.45], slow) is not None


def test_paper_formulation_is_refused_for_closed_loop_control():
    # both nodes that command the rig refuse it; model_node (analysis only) keeps it
    from rcdpr_ros.ros import model_node, pose_controller, tension_allocator
    table = ParameterTable(pose_controller.parameter_specs(ROBOT), cross_check=pose_controller.cross_check_for(ROBOT))
    reason = table.check({'formulation': 'paper'})
    assert reason is not None and "formulation 'paper' is refused for closed-loop control" in reason
    reason = ParameterTable(tension_allocator.parameter_specs(ROBOT)).check({'formulation': 'paper'})
    assert reason is not None and "formulation 'paper' is refused for closed-loop control" in reason
    assert ParameterTable(tension_allocator.parameter_specs(ROBOT)).check({'formulation': 'statics'}) is None
    assert ParameterTable(model_node.parameter_specs(ROBOT)).check({'formulation': 'paper'}) is None
    assert 'is not one of' in ParameterTable(tension_allocator.parameter_specs(ROBOT)).check({'formulation': 'x'})


# ----- slider targets -------------------------------------------------------------------------------------

def test_slider_target_velocity_beyond_the_speed_limit_is_refused():
    targets = HOME.copy()
    problems, refused = check_slider_targets(ROBOT, ['slider1', 'slider3'], [0.5, -0.5], [1e300, 0.1],
                                             targets, HOME, max_speed=0.2, min_separation=0.05)
    assert refused == {'slider1'} and 'slider1: target velocity 1e+300 m/s exceeds slider_max_speed 0.2' in problems[0]
    assert len(problems) == 1


def test_two_carriages_of_one_rail_cannot_be_driven_through_each_other():
    # slider1 (home +0.95) and slider2 (home -0.95) share the top rail
    problems, refused = check_slider_targets(ROBOT, ['slider2'], [0.96 - 0.01], [], HOME, HOME,
                                             max_speed=0.2, min_separation=0.05)
    assert refused == {'slider2'} and 'slider1 and slider2' in problems[0] and 'shared rail' in problems[0]
    # both at once, swapping places: refused
    problems, refused = check_slider_targets(ROBOT, ['slider1', 'slider2'], [-0.9, 0.9], [], HOME, HOME, 0.2, 0.05)
    assert refused == {'slider1', 'slider2'}
    # close but with the gap kept: fine; sliders of the other rail are not constrained by these
    problems, refused = check_slider_targets(ROBOT, ['slider2', 'slider4'], [0.85, -0.9], [], HOME, HOME, 0.2, 0.05)
    assert problems == [] and refused == set()


def test_allocation_loop_gets_only_the_accepted_targets():
    from rcdpr_ros.core.allocation_loop import AllocationLoop
    loop = AllocationLoop(ROBOT)
    loop.update_state(HOME, lengths_at([0.0, 0.0, 0.0]))
    problems, refused = check_slider_targets(ROBOT, ['slider1', 'slider4'], [0.5, 0.5], [1e300, 0.0], loop.targets,
                                             loop.estimate.sliders, 0.2, 0.05)
    keep = [n for n in ('slider1', 'slider4') if n not in refused]
    assert keep == ['slider4'] and problems
    assert loop.set_slider_targets(keep, [0.5], [0.0]) == []
    assert loop.targets[0] == HOME[0] and loop.targets[3] == 0.5


# ----- goals -----------------------------------------------------------------------------------------------

def test_a_goal_whose_path_leaves_the_feasible_set_is_rejected_and_the_hold_kept():
    """Both ends are wrench-feasible (the goal after a slider plan), the best path between them is not
    (found by a seeded random search of start / goal pairs): the goal is rejected with its path margin,
    the hold stays in force. Before, it was accepted and the move ran through least-violation commands."""
    loop = PoseControlLoop(ROBOT, PoseControlSettings(gains=PoseGains(kp=50.0, kd=18.0)))
    start, goal = np.array([0.554, 0.27, 0.049]), np.array([-0.268, -0.407, 0.564])
    assert loop.set_goal(start, [0.0, 0.0, 0.0], HOME, 0.0).accepted          # the start is a feasible goal
    loop.hold(start, HOME, 0.0)
    d = loop.set_goal(goal, start, HOME, 1.0)
    assert not d.accepted and 'every planned path leaves the wrench-feasible set' in d.reason, d.reason
    assert d.reconfigure and d.margin_planned > 0                               # the goal itself is feasible
    assert d.path_margin == pytest.approx(-0.167, abs=0.01) and f'{d.path_margin:.3g}' in d.reason
    assert loop.decision.strategy == 'hold' and np.array_equal(loop.goal, start)


def test_rate_gate_lets_one_event_through_per_period():
    gate = RateGate(0.1)
    passed = sum(gate.take(k * 0.001) for k in range(1000))    # a 1 kHz flood for 1 s
    assert passed == 10
    with pytest.raises(ConfigError, match='RateGate.period'):
        RateGate(-1.0)


# ----- command writers -------------------------------------------------------------------------------------

def test_a_second_writer_is_a_problem_naming_both_nodes():
    assert command_writers_problem('/actuator_commands', ['/tension_allocator']) is None
    assert command_writers_problem('/actuator_commands', ['/tension_allocator', '/tension_allocator']) is None
    p = command_writers_problem('/actuator_commands', ['/tension_allocator', '/intruder'])
    assert p is not None and '/intruder' in p and '/tension_allocator' in p and 'only one' in p
    assert command_writers_problem('/actuator_commands', ['/tension_allocator', '/bench'],
                                   ['tension_allocator', '/bench']) is None
    p = command_writers_problem('/actuator_commands', ['/tension_allocator', '/intruder'], ['tension_allocator'])
    assert p is not None and 'not in command_sources' in p and p.endswith('/intruder')
