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
