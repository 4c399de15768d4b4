"""Configuration estimation (``core.estimation``) on the edges no other test binds: the twist against
finite differences of the cable lengths (slider motion included), the slider travel tolerance on each
side and in one slider only, partly bad lengths, the warm Gauss-Newton path against the damped
fallback, and a bad warm start. Poses are away from the origin."""
import numpy as np
import pytest

from rcdpr_ros.core import estimation as E
from rcdpr_ros.core.errors import ConfigError, InputError
from rcdpr_ros.core.kinematics import cable_lengths
from rcdpr_ros.core.robot import load_robot

ROBOT = load_robot('lab_4prpr')
HOME = ROBOT.home_sliders()


def _fd_length_rates(robot, pose, sliders, twist, slider_rates, h=1e-6):
    """Cable length rates by central differences of the inverse kinematics along the motion."""
    up = cable_lengths(robot, pose + h * twist, sliders + h * slider_rates)
    down = cable_lengths(robot, pose - h * twist, sliders - h * slider_rates)
    return (up - down) / (2 * h)


def test_twist_from_joint_rates_matches_finite_differences_with_sliders_moving():
    rng = np.random.default_rng(21)
    pose = np.array([0.21, -0.13, 0.12])
    sliders = HOME + np.array([-0.3, 0.25, 0.2, -0.15])
    for _ in range(3):
        twist = rng.normal(scale=[0.2, 0.2, 0.5])
        sdot = rng.normal(scale=0.1, size=4)
        ldot = _fd_length_rates(ROBOT, pose, sliders, twist, sdot)
        np.testing.assert_allclose(E.twist_from_joint_rates(ROBOT, pose, sliders, ldot, sdot), twist, atol=1e-7)


def test_the_estimator_twist_on_the_warm_path_equals_the_direct_one():
    est = E.ConfigurationEstimator(ROBOT)
    pose = np.array([0.21, -0.13, 0.12])
    sliders = HOME + np.array([-0.3, 0.25, 0.2, -0.15])
    est.update(sliders, cable_lengths(ROBOT, pose, sliders))
    pose2 = pose + [2e-4, -1e-4, 3e-4]
    twist, sdot = np.array([0.1, -0.05, 0.3]), np.array([0.02, -0.01, 0.03, 0.0])
    ldot = _fd_length_rates(ROBOT, pose2, sliders, twist, sdot)
    e = est.update(sliders, cable_lengths(ROBOT, pose2, sliders), slider_velocities=sdot, length_rates=ldot)
    assert e.iterations <= E.ConfigurationEstimator.FAST_ITERATIONS
    np.testing.assert_allclose(e.pose, pose2, atol=1e-9)
    np.testing.assert_allclose(e.twist, twist, atol=1e-7)
    np.testing.assert_array_equal(e.slider_velocities, sdot)
    np.testing.assert_allclose(e.twist, E.twist_from_joint_rates(ROBOT, e.pose, sliders, ldot, sdot), atol=1e-12)
    bare = est.update(sliders, cable_lengths(ROBOT, pose2, sliders))
    np.testing.assert_array_equal(bare.twist, np.zeros(3))
    np.testing.assert_array_equal(bare.slider_velocities, np.zeros(4))


@pytest.mark.parametrize('side', ['max', 'min'])
@pytest.mark.parametrize('j', [0, 2])
def test_the_slider_travel_tolerance_binds_on_each_side_in_one_slider(side, j):
    tol = E.ConfigurationEstimator.TRAVEL_TOLERANCE
    edge = ROBOT.slider_travel_max[j] if side == 'max' else ROBOT.slider_travel_min[j]
    out = 1.0 if side == 'max' else -1.0
    pose = np.array([0.1, 0.05, 0.05])
    s_in = HOME.copy()
    s_in[j] = edge + out * 0.9 * tol
    est = E.ConfigurationEstimator(ROBOT)
    e = est.update(s_in, cable_lengths(ROBOT, pose, s_in))
    np.testing.assert_allclose(e.pose, pose, atol=1e-9)
    s_out = HOME.copy()
    s_out[j] = edge + out * 1.1 * tol
    with pytest.raises(InputError, match=rf'^sliders\[{j}\] \({ROBOT.slider_names[j]}\): .* outside its travel'):
        est.update(s_out, cable_lengths(ROBOT, pose, s_in))
    np.testing.assert_array_equal(est.last.sliders, s_in)


def test_one_non_positive_length_is_refused():
    est = E.ConfigurationEstimator(ROBOT)
    lengths = cable_lengths(ROBOT, [0.1, 0.05, 0.05], HOME)
    for bad in (0.0, -0.2):
        one = lengths.copy()
        one[1] = bad
        with pytest.raises(InputError, match=r'^lengths: must be > 0'):
            est.update(HOME, one)
    assert est.last is None


def test_a_warm_start_far_off_is_recovered_by_the_damped_or_cold_solver():
    est = E.ConfigurationEstimator(ROBOT, initial_pose=[0.3, 0.2, 3.0])      # the platform turned by 170 degrees
    pose = np.array([-0.25, 0.15, -0.2])
    e = est.update(HOME, cable_lengths(ROBOT, pose, HOME))
    np.testing.assert_allclose(e.pose, pose, atol=1e-8)
    assert e.iterations > E.ConfigurationEstimator.FAST_ITERATIONS     # not the plain Gauss-Newton steps
    # a jump of the rig (e.g. after a fault): the last estimate is a bad start; the answer is still right
    jump = np.array([0.3, -0.3, 0.4])
    e2 = est.update(HOME, cable_lengths(ROBOT, jump, HOME))
    np.testing.assert_allclose(e2.pose, jump, atol=1e-8)


def test_a_residual_limit_refuses_the_warm_answer_of_inconsistent_lengths():
    from rcdpr_ros.core.errors import KinematicsError
    pose = np.array([0.1, -0.1, 0.05])
    lengths = cable_lengths(ROBOT, pose, HOME) + np.array([1e-4, -1e-4, 1e-4, -1e-4])
    loose = E.ConfigurationEstimator(ROBOT, residual_limit=1e-3, initial_pose=pose)
    e = loose.update(HOME, lengths)
    assert 1e-6 < e.residual < 1e-3
    assert e.iterations <= E.ConfigurationEstimator.FAST_ITERATIONS      # the warm Gauss-Newton answer
    strict = E.ConfigurationEstimator(ROBOT, residual_limit=1e-6, initial_pose=pose)
    with pytest.raises(KinematicsError):
        strict.update(HOME, lengths)


@pytest.fixture
def fk_calls(monkeypatch):
    """Count the estimator's calls of the damped solver (the fallback of its warm Gauss-Newton steps)."""
    calls = []
    real = E.forward_kinematics

    def counting(*args, **kwargs):
        calls.append(kwargs.get('initial_pose'))
        return real(*args, **kwargs)

    monkeypatch.setattr(E, 'forward_kinematics', counting)
    return calls


def _fd_length_jacobian(pose, sliders, h=1e-6):
    return np.column_stack([(cable_lengths(ROBOT, pose + h * e, sliders) - cable_lengths(ROBOT, pose - h * e, sliders))
                            / (2 * h) for e in np.eye(3)])


def _inconsistent_lengths(pose, residual):
    """Lengths of ``pose`` moved along the left null space of dl/dpose: the least-squares pose is still
    ``pose`` (to second order) and the largest length residual there is ``residual``."""
    null = np.linalg.svd(_fd_length_jacobian(pose, HOME))[0][:, -1]
    return cable_lengths(ROBOT, pose, HOME) + residual * null / np.abs(null).max()


def test_the_default_residual_limit_scales_with_the_longest_cable(fk_calls):
    # limit 1e-6 + 1e-3 * max(lengths) = 1.35e-3 m here (1e-3 * min(lengths) would be 0.94e-3 m): a
    # residual of 1.2e-3 m is the warm Gauss-Newton answer, 3e-3 m is refused by both solvers
    from rcdpr_ros.core.errors import KinematicsError
    pose = np.array([0.2, -0.1, 0.1])
    lengths = _inconsistent_lengths(pose, 1.2e-3)
    assert 1e-6 + 1e-3 * lengths.min() < 1.2e-3 < 1e-6 + 1e-3 * lengths.max()
    e = E.ConfigurationEstimator(ROBOT, initial_pose=pose).update(HOME, lengths)
    assert fk_calls == [] and e.iterations <= E.ConfigurationEstimator.FAST_ITERATIONS
    assert e.residual == pytest.approx(1.2e-3, rel=1e-6)
    np.testing.assert_allclose(e.pose, pose, atol=1e-8)
    est = E.ConfigurationEstimator(ROBOT, initial_pose=pose)
    with pytest.raises(KinematicsError, match='did not converge'):
        est.update(HOME, _inconsistent_lengths(pose, 3e-3))
    assert len(fk_calls) == 2 and est.last is None        # the damped solver warm, then cold


def test_a_residual_exactly_at_the_limit_is_accepted_on_the_warm_path(fk_calls):
    pose = np.array([0.2, -0.1, 0.1])
    lengths = _inconsistent_lengths(pose, 1.2e-3)
    first = E.ConfigurationEstimator(ROBOT, initial_pose=pose).update(HOME, lengths)
    again = E.ConfigurationEstimator(ROBOT, residual_limit=first.residual, initial_pose=pose).update(HOME, lengths)
    assert fk_calls == [] and again.residual == first.residual
    np.testing.assert_array_equal(again.pose, first.pose)


def test_the_warm_steps_stop_on_the_largest_pose_step_not_the_smallest(fk_calls):
    # on the symmetry axis of the rig (y = 0, phi = 0) every Gauss-Newton step is along x only: its y and
    # phi entries are zero, so only the x entry says whether the iteration has converged
    pose = np.array([0.2, 0.0, 0.0])
    e = E.ConfigurationEstimator(ROBOT, initial_pose=[0.25, 0.0, 0.0]).update(HOME, cable_lengths(ROBOT, pose, HOME))
    assert fk_calls == [] and 2 <= e.iterations <= E.ConfigurationEstimator.FAST_ITERATIONS
    np.testing.assert_allclose(e.pose, pose, atol=1e-12)


def test_a_warm_step_onto_a_cable_of_zero_length_is_left_to_the_damped_solver(fk_calls):
    # the measured lengths belong to a pose where cable1's attachment sits 0.5 um from its exit point:
    # the plain steps divide by that length, so the estimator hands the sample to forward_kinematics
    from rcdpr_ros.core.kinematics import cable_geometry
    g = cable_geometry(ROBOT, [0.1, -0.05, 0.1], HOME)
    pose = np.array([g.exit_points[0, 0] - g.arms[0, 0] + 5e-7, g.exit_points[1, 0] - g.arms[1, 0], 0.1])
    lengths = cable_geometry(ROBOT, pose, HOME, check=False).lengths
    assert 0.0 < lengths[0] < 1e-6
    e = E.ConfigurationEstimator(ROBOT, initial_pose=pose).update(HOME, lengths)
    assert len(fk_calls) == 1 and fk_calls[0] is not None        # warm-started damped solver
    np.testing.assert_allclose(e.pose, pose, atol=1e-12)


def test_a_cable_exactly_at_the_length_floor_is_still_a_cable_for_the_warm_steps(monkeypatch, fk_calls):
    # the plain steps give up below 1e-6 m (where a direction is no longer defined), not at it: the
    # geometry after the first step reports cable1 at exactly 1e-6 m; with a step tolerance and residual
    # limit loose enough to take that step, it is the warm answer and the damped solver does not run
    import dataclasses
    real = E.cable_geometry
    calls = []

    def geometry(*args, **kwargs):
        g = real(*args, **kwargs)
        calls.append(1)
        if len(calls) == 2:
            lengths = g.lengths.copy()
            lengths[0] = 1e-6
            return dataclasses.replace(g, lengths=lengths)
        return g

    monkeypatch.setattr(E, 'cable_geometry', geometry)
    pose = np.array([0.1, -0.05, 0.1])
    est = E.ConfigurationEstimator(ROBOT, tolerance=10.0, residual_limit=100.0, initial_pose=pose)
    e = est.update(HOME, cable_lengths(ROBOT, pose, HOME))
    assert fk_calls == [] and e.iterations == 1 and len(calls) == 2


@pytest.mark.parametrize('side', ['min', 'max'])
def test_a_slider_exactly_at_the_travel_tolerance_is_accepted(side):
    tol = E.ConfigurationEstimator.TRAVEL_TOLERANCE
    s = HOME.copy()
    j = 1
    s[j] = ROBOT.slider_travel_min[j] - tol if side == 'min' else ROBOT.slider_travel_max[j] + tol
    pose = np.array([0.1, 0.05, 0.05])
    e = E.ConfigurationEstimator(ROBOT).update(s, cable_lengths(ROBOT, pose, s))
    np.testing.assert_allclose(e.pose, pose, atol=1e-9)
    np.testing.assert_array_equal(e.sliders, s)


@pytest.mark.parametrize('bad', [0.0, -0.5])
def test_a_non_positive_length_is_refused_even_where_any_warm_answer_would_pass(bad, fk_calls):
    # a step tolerance and a residual limit so loose that the first Gauss-Newton step is accepted: the
    # length check itself must refuse the sample, before any solver runs
    pose = np.array([0.1, -0.1, 0.05])
    lengths = cable_lengths(ROBOT, pose, HOME)
    lengths[2] = bad
    est = E.ConfigurationEstimator(ROBOT, tolerance=10.0, residual_limit=100.0, initial_pose=pose)
    with pytest.raises(InputError, match=r'^lengths: must be > 0'):
        est.update(HOME, lengths)
    assert fk_calls == [] and est.last is None


@pytest.mark.parametrize('tolerance', [0.0, -1e-9, float('nan'), float('inf')])
def test_the_estimator_tolerance_must_be_finite_and_positive(tolerance):
    with pytest.raises(ConfigError, match=r'^tolerance: must be finite and > 0'):
        E.ConfigurationEstimator(ROBOT, tolerance=tolerance)


# ------------------------------------------------------------------------------------------------
# allocation loop: moving slider targets, a slider activated again, the output guard
# ------------------------------------------------------------------------------------------------

def _loop(robot=ROBOT):
    from rcdpr_ros.core import allocation_loop as AL
    from rcdpr_ros.core.allocation import AllocationSettings
    loop = AL.AllocationLoop(robot, settings=AllocationSettings(tension_reference=15.0))
    loop.update_state(HOME, cable_lengths(robot, np.array([0.1, 0.05, 0.05]), HOME), np.zeros(robot.n_sliders))
    return loop


@pytest.mark.parametrize('age, expected_age', [(0.02, 0.02), (0.08, 0.05)])
def test_a_moving_slider_target_is_extrapolated_for_at_most_50_ms(age, expected_age):
    # target = the slider's position, moving at -0.1 m/s since t = 1 s: the hold reference follows the
    # extrapolated target t + v * min(age, 0.05 s) (within one reference step, so it lands on it)
    loop = _loop()
    assert loop.TARGET_EXTRAPOLATION_S == 0.05
    assert loop.set_slider_targets(['slider1'], [HOME[0]], [-0.1], now=1.0) == []
    loop.slider_accelerations(1.0)
    loop.slider_accelerations(1.0 + age)
    assert loop.reference[0] == pytest.approx(HOME[0] - 0.1 * expected_age, abs=1e-12)


def test_a_slider_activated_again_holds_still():
    loop = _loop()
    loop.set_slider_targets(['slider1'], [0.5], [0.2], now=0.0)
    loop.set_robot(ROBOT.with_slider_status(['locked', 'active', 'active', 'active']))
    loop.set_robot(ROBOT)
    assert loop.target_velocities[0] == 0.0 and loop.reference_velocity[0] == 0.0
    assert loop.targets[0] == pytest.approx(HOME[0])


def test_a_slider_locked_while_its_target_moves_keeps_no_target_and_no_velocity():
    loop = _loop()
    loop.set_slider_targets(['slider1'], [HOME[0] - 0.3], [-0.2], now=0.0)
    loop.slider_accelerations(0.0)
    loop.slider_accelerations(0.05)
    assert loop.reference_velocity[0] == pytest.approx(-0.2) and loop.target_velocities[0] == -0.2
    loop.set_robot(ROBOT.with_slider_status(['locked', 'active', 'active', 'active']))
    assert np.isnan(loop.targets[0]) and np.isnan(loop.reference[0])
    assert loop.target_velocities[0] == 0.0 and loop.reference_velocity[0] == 0.0


def test_the_guard_refuses_an_answer_below_one_lower_bound():
    from rcdpr_ros.core import allocation_loop as AL
    loop = _loop()
    good = loop.command([2.0, 0.0, 0.0], now=0.0)
    lo = loop.jacobian.lower
    bad = good.command.copy()
    bad[1] = lo[1] - 1.0
    out, status, message = loop.guard(bad, 'optimal')
    assert status == AL.STATUS_LAST_SAFE and 'outside the bounds' in message
    np.testing.assert_array_equal(out, good.command)


def test_the_hold_reference_advances_at_most_a_tenth_of_a_second_per_cycle():
    # target 0.3 m away, reference speed 0.2 m/s: 20 mm per cycle, whatever the gap between the cycles
    loop = _loop()
    assert loop.hold.max_speed == 0.2
    loop.set_slider_targets(['slider1'], [HOME[0] - 0.3], None, now=1.0)
    loop.slider_accelerations(1.0)                         # first cycle: dt = 0
    assert loop.reference[0] == pytest.approx(HOME[0])
    for now, k in ((1.05, 1), (1.55, 2), (4.0, 3)):          # 50 ms, then gaps of 0.5 s and 2.45 s
        loop.slider_accelerations(now)
        assert loop.reference[0] == pytest.approx(HOME[0] - 0.01 - 0.02 * (k - 1), abs=1e-12)


@pytest.mark.parametrize('wrench', [[0.5, np.inf, 0.0], [1.0, np.nan, 0.0], [5.0, 0.5, np.inf], [2.0, 1.0, np.nan],
                                    [-np.inf, 0.0, 0.0]])
def test_a_wrench_command_with_one_non_finite_entry_is_refused(wrench):
    loop = _loop()
    with pytest.raises(InputError, match='wrench'):
        loop.command(np.array(wrench), now=0.0)
    assert loop.last_safe is None


def test_the_command_keeps_its_own_copy_of_the_requested_wrench():
    loop = _loop()
    wrench = np.array([2.0, 1.0, 0.1])
    out = loop.command(wrench, now=0.0)
    wrench[:] = [50.0, -50.0, 5.0]                  # the caller reuses its buffer for the next command
    np.testing.assert_array_equal(out.requested, [2.0, 1.0, 0.1])


@pytest.mark.parametrize('wrench, excess', [([8000.0, 0.0, 0.0], 2.0), ([0.0, -12000.0, 0.0], 3.0),
                                            ([6000.0, 8000.0, 0.0], 2.5), ([0.0, 0.0, 2000.0], 2.0),
                                            ([0.0, 0.0, -1500.0], 1.5)])
def test_a_wrench_beyond_the_rig_is_scaled_by_its_larger_excess(wrench, excess):
    # limits: 10 x the summed tension maxima (4 x 100 N) for the force, times the largest attachment
    # radius (0.25 m) for the moment
    loop = _loop()
    assert loop.robot.tension_max.sum() == 400.0
    radius = np.max(np.hypot(ROBOT.attachments[0], ROBOT.attachments[1]))
    assert 10.0 * 400.0 * radius == pytest.approx(1000.0)
    out = loop.command(wrench, now=0.0)
    assert out.message.startswith(f'wrench {excess:.3g} times beyond the limit of the rig, direction kept')
    normal = loop.command(np.array(wrench) / (1.01 * excess), now=0.0)
    assert 'beyond the limit' not in normal.message


def test_slider_hold_gains_need_a_positive_acceleration_and_speed_limit():
    from rcdpr_ros.core.allocation_loop import SliderHoldGains
    assert SliderHoldGains(kp=0.0, kd=0.0).kp == 0.0
    for name in ('max_accel', 'max_speed'):
        with pytest.raises(ConfigError, match=name):
            SliderHoldGains(**{name: 0.0})


def test_targets_faster_than_the_reference_speed_by_hand_values():
    # slider1 and slider2 targets at their positions, moving at -1 and +1 m/s (5 x the 0.2 m/s reference
    # speed): after 20 ms each reference has reached its extrapolated target (a step of speed * dt) with
    # the velocity clipped to +-0.2 m/s; the hold law gives kp * (ref - s) + kd * (v_ref - v)
    loop = _loop()
    h = loop.hold
    assert (h.kp, h.kd, h.max_accel, h.max_speed) == (25.0, 9.0, 4.0, 0.2)
    assert loop.set_slider_targets(['slider1', 'slider2'], [HOME[0], HOME[1]], [-1.0, 1.0], now=1.0) == []
    np.testing.assert_allclose(loop.slider_accelerations(1.0), [-1.8, 1.8, 0.0, 0.0], atol=1e-12)
    acc = loop.slider_accelerations(1.02)
    np.testing.assert_allclose(loop.reference, HOME + [-0.02, 0.02, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(loop.reference_velocity, [-0.2, 0.2, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(acc, [25.0 * -0.02 + 9.0 * -0.2, 25.0 * 0.02 + 9.0 * 0.2, 0.0, 0.0], atol=1e-12)


def test_the_hold_law_and_the_hold_command_by_hand_values():
    from rcdpr_ros.core import allocation_loop as AL
    # a target at rest by default: clip(25 * 0.1 + 9 * (0 - 0.1), +-4) = 1.6
    np.testing.assert_allclose(AL.slider_hold_acceleration([0.5], [0.4], [0.1], 25.0, 9.0, 4.0), [1.6], atol=1e-12)
    np.testing.assert_allclose(AL.slider_hold_acceleration([0.5], [0.4], [0.1], 25.0, 9.0, 4.0, 0.1), [2.5],
                               atol=1e-12)
    # T_min + 10 % of the range (0.5 + 0.1 * 99.5 N); no geometry: no rail pull to balance
    assert AL.HOLD_FRACTION == 0.1
    np.testing.assert_allclose(AL.hold_command(ROBOT), [10.45] * 4 + [0.0] * 4, atol=1e-12)


def test_the_guard_band_scales_with_the_larger_bound_magnitude():
    # cable bounds [0.5, 100] N: band 1e-9 * (1 + 100) = 1.01e-7 N (with the smaller magnitude it would
    # be 1.5e-9 N). 5e-8 N over the upper bound is clipped onto it and sent; 2e-7 N over is refused
    from rcdpr_ros.core import allocation_loop as AL
    loop = _loop()
    good = loop.command([2.0, 0.0, 0.0], now=0.0).command
    near = good.copy()
    near[0] = 100.0 + 5e-8
    out, status, message = loop.guard(near.copy(), 'optimal')
    assert (status, message) == ('optimal', '') and out[0] == 100.0
    far = good.copy()
    far[0] = 100.0 + 2e-7
    out, status, message = loop.guard(far, 'optimal')
    assert status == AL.STATUS_LAST_SAFE and 'outside the bounds' in message


def test_the_command_message_is_the_allocator_message_with_the_scaling_note_first():
    loop = _loop()
    out = loop.command([500.0, 0.0, 0.0], now=0.0)             # beyond reach, within the rig's limit
    assert out.status == 'infeasible_least_violation'
    assert out.message == loop.allocator.last_message and out.message.startswith('daqp: infeasible')
    huge = loop.command([8000.0, 0.0, 0.0], now=0.0)
    assert huge.message == ('wrench 2 times beyond the limit of the rig, direction kept; '
                            + loop.allocator.last_message)
    assert loop.command([2.0, 0.0, 0.0], now=0.0).message == ''


# ------------------------------------------------------------------------------------------------
# pose control: the minimum-jerk reference by hand values, the settings ranges at their edges
# ------------------------------------------------------------------------------------------------

def test_minimum_jerk_move_by_hand_values_before_during_and_after():
    import math as _m
    from rcdpr_ros.core.pose_control import MinimumJerkMove
    start, goal = np.array([0.2, -0.1, 0.3]), np.array([-0.1, 0.3, -0.2])
    move = MinimumJerkMove.plan(start, goal, max_speed=[0.25, 0.25, 0.5])
    # peak speed 1.875 |delta| / T on the slowest coordinate: T = 1.875 * 0.4 / 0.25 = 3 s
    assert move.duration == pytest.approx(3.0, rel=1e-12)
    for t in (-0.5, 0.0):                                          # before the start: at rest at the start
        p, v, a = move.sample(t)
        np.testing.assert_array_equal(p, start)
        np.testing.assert_array_equal(v, np.zeros(3))
        np.testing.assert_array_equal(a, np.zeros(3))
    p, v, a = move.sample(1.5)                                     # half way: s = 0.5
    np.testing.assert_allclose(p, 0.5 * (start + goal), atol=1e-15)
    np.testing.assert_allclose(v, 1.875 * (goal - start) / 3.0, atol=1e-15)
    np.testing.assert_allclose(a, np.zeros(3), atol=1e-15)
    s = 0.25                                                       # a quarter: 10 s^3 - 15 s^4 + 6 s^5
    p, _, a = move.sample(0.75)
    np.testing.assert_allclose(p, start + (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5) * (goal - start), atol=1e-15)
    np.testing.assert_allclose(a, 60 * s * (1 - s) * (1 - 2 * s) / 9.0 * (goal - start), atol=1e-15)
    for t in (3.0, 7.0):                                           # at and after the end: at rest at the goal
        p, v, a = move.sample(t)
        np.testing.assert_array_equal(p, goal)
        np.testing.assert_array_equal(v, np.zeros(3))
    assert _m.isfinite(move.duration)


def _gains():
    from rcdpr_ros.core.pose_control import PoseGains
    return PoseGains(kp=[50.0, 50.0, 1.5], kd=[18.0, 18.0, 0.45])


GAINS = _gains()


@pytest.mark.parametrize('name, lo, hi', [
    ('min_duration', 0.0, 3600.0), ('slider_speed', 1e-6, 100.0), ('aws_usage', 1e-6, 1.0),
    ('min_gap', 0.0, 100.0), ('aws_refresh_s', 0.0, 10.0)])
def test_pose_control_settings_ranges_are_closed_at_both_ends(name, lo, hi):
    from rcdpr_ros.core.pose_control import PoseControlSettings
    for ok in (lo, hi):
        assert getattr(PoseControlSettings(GAINS, **{name: ok}), name) == ok
    for bad in (np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)):
        with pytest.raises(ConfigError, match=rf'^PoseControlSettings\.{name}: must be in '):
            PoseControlSettings(GAINS, **{name: float(bad)})


def test_pose_control_margin_settings_ranges():
    from rcdpr_ros.core.pose_control import PoseControlSettings
    edge = PoseControlSettings(GAINS, margin_threshold=-1e9, margin_target=1e9)
    assert (edge.margin_threshold, edge.margin_target) == (-1e9, 1e9)
    for kwargs, field in (({'margin_threshold': -1.0000001e9}, 'margin_threshold'),
                          ({'margin_target': 1.0000001e9}, 'margin_target')):
        with pytest.raises(ConfigError, match=rf'^PoseControlSettings\.{field}: must be in '):
            PoseControlSettings(GAINS, **kwargs)


def test_a_slider_activated_before_any_estimate_takes_its_measured_position_as_target():
    from rcdpr_ros.core import allocation_loop as AL
    from rcdpr_ros.core.allocation import AllocationSettings
    loop = AL.AllocationLoop(ROBOT.with_slider_status(['locked', 'active', 'active', 'active']),
                             settings=AllocationSettings(tension_reference=15.0))
    loop.set_robot(ROBOT)                          # slider1 active, no estimate yet: no target
    assert np.isnan(loop.targets[0])
    sliders = HOME + np.array([-0.2, 0.0, 0.0, 0.0])
    loop.update_state(sliders, cable_lengths(ROBOT, [0.1, 0.05, 0.05], sliders), np.zeros(4))
    assert loop.targets[0] == pytest.approx(sliders[0])
    acc = loop.slider_accelerations(0.0)
    assert np.all(np.isfinite(acc)) and acc[0] == 0.0


def test_pose_control_settings_are_frozen_and_need_a_positive_max_speed():
    import dataclasses
    from rcdpr_ros.core.pose_control import PoseControlSettings
    st = PoseControlSettings(GAINS)
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.aws_usage = 0.5
    assert st.aws_usage == 0.8
    for speed in ((0.25, 0.0, 0.5), 0.0, (0.25, -0.1, 0.5)):
        with pytest.raises(ConfigError, match=r'^PoseControlSettings\.max_speed'):
            PoseControlSettings(GAINS, max_speed=speed)
    np.testing.assert_array_equal(PoseControlSettings(GAINS, max_speed=1e-6).max_speed, np.full(3, 1e-6))


def test_the_integrator_takes_at_most_one_tenth_of_a_second_per_cycle():
    from rcdpr_ros.core.pose_control import PoseControlLoop, PoseControlSettings, PoseGains
    gains = PoseGains(kp=[50.0, 50.0, 1.5], kd=[18.0, 18.0, 0.45], ki=[20.0, 20.0, 0.5],
                      integral_limit=[10.0, 10.0, 1.0])
    ctl = PoseControlLoop(ROBOT, PoseControlSettings(gains))
    assert ctl.MAX_INTEGRATION_STEP_S == 0.1
    hold = np.array([0.15, -0.1, 0.05])
    pose = hold - np.array([0.004, -0.002, 0.01])
    ctl.hold(hold, HOME, 10.0)
    ctl.step(pose, np.zeros(3), HOME, 10.0)                 # first cycle: nothing integrated
    for now, dt in ((10.05, 0.05), (10.75, 0.1), (12.0, 0.1)):
        before = ctl.integral.copy()
        assert ctl.step(pose, np.zeros(3), HOME, now).scale == 1.0
        np.testing.assert_allclose(ctl.integral - before, np.array([20.0, 20.0, 0.5]) * (hold - pose) * dt,
                                   rtol=1e-9, atol=1e-15)


def _flat_margins(ctl, value):
    """Replace the loop's capacity margins by ``value`` everywhere."""
    ctl._margins = lambda poses, sliders: np.full(np.shape(poses)[:-1], float(value))


def test_a_goal_whose_margin_equals_the_feasibility_threshold_is_accepted():
    from rcdpr_ros.core.aws import robot_feasibility_threshold
    from rcdpr_ros.core.pose_control import PoseControlLoop, PoseControlSettings
    ctl = PoseControlLoop(ROBOT, PoseControlSettings(GAINS, margin_threshold=-1e9, margin_target=-1e9))
    threshold = robot_feasibility_threshold(ROBOT, None)
    _flat_margins(ctl, threshold)
    decision = ctl.set_goal([0.2, -0.1, 0.1], [0.1, 0.05, 0.0], HOME, 0.0)
    assert decision.accepted, decision.reason
    assert decision.margin_planned == threshold and decision.path_margin == threshold
    _flat_margins(ctl, np.nextafter(threshold, -np.inf))
    refused = ctl.set_goal([0.2, -0.1, 0.1], [0.1, 0.05, 0.0], HOME, 1.0)
    assert not refused.accepted and 'not wrench-feasible' in refused.reason


def test_the_best_path_wins_by_any_margin_above_the_tie_band():
    # margin -0.5 * t_pose * (1 - t_slider) (t: progress of the pose and of slider1 along the move):
    # moving together has a smallest margin of -0.125 (half way), sliders first 0, pose first -0.5
    from rcdpr_ros.core.pose_control import PoseControlLoop, PoseControlSettings
    ctl = PoseControlLoop(ROBOT, PoseControlSettings(GAINS))
    p0, goal = np.array([0.1, 0.05, 0.0]), np.array([0.3, 0.05, 0.0])
    s_goal = HOME + np.array([0.2, 0.0, 0.0, 0.0])

    def margins(poses, sliders):
        t_pose = (np.asarray(poses)[..., 0] - p0[0]) / (goal[0] - p0[0])
        t_slider = (np.asarray(sliders)[..., 0] - HOME[0]) / 0.2
        return -0.5 * t_pose * (1.0 - t_slider)

    ctl._margins = margins
    name, worst, legs = ctl._best_path(goal, p0, HOME, s_goal, True)
    assert name == 'sliders_first' and worst == pytest.approx(0.0, abs=1e-12) and len(legs) == 2
    np.testing.assert_allclose(legs[0][1], np.concatenate([p0, s_goal]))
    name, worst, _ = ctl._best_path(goal, p0, HOME, s_goal, False)
    assert name == 'together' and worst == pytest.approx(-0.125, abs=1e-12)
