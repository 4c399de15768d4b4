"""tension_allocator under bad input and faults, over real DDS (loopback only).

The probe plays the rig: it publishes ``joint_states`` computed by the core at a known pose (so each
scenario controls exactly what the allocator sees), sends ``wrench_command`` and audits **every**
``actuator_commands`` message on arrival (finite, one value per labelled actuator, inside that
actuator's limits). Each scenario asserts that the node is still alive, answers the next good message,
says what went wrong (log and ``/diagnostics``) and that no command was ever out of bounds.

The helpers (the audit, the feeders, the scenarios :class:`ros_helpers.AllocatorRig` and
:class:`ros_helpers.FullLoop`) live in ``ros_helpers.py``; the ``rig`` fixture in ``conftest.py``.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped

from platform_motion import drift_and_peak_speed
from rcdpr_ros.ros import conversions
from ros_helpers import (BAD_STATES, POSE, ROBOT, START_TIMEOUT, AllocatorRig, FullLoop, joint_state_msg,
                         no_traceback, status_values, wait_status, wrench_msg)

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


def test_bad_joint_states_are_rejected_and_the_allocator_keeps_going(rig):
    """Each malformed joint_states stream for 0.4 s: logged with the field, never a bad command, the node
    answers the next good sample; a stream longer than state_timeout_s stops the commands (stale)."""
    for label, (make, text) in BAD_STATES.items():
        t_bad = time.monotonic()
        rig.joints.make = make
        time.sleep(0.4)
        assert rig.node.running, (label, rig.node.output())
        assert rig.node.wait_for_output(text, 2.0), (label, rig.node.output()[-3000:])
        # 0.4 s of bad samples > state_timeout_s (0.2 s): the allocator stopped commanding
        st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                         lambda s: 'not commanding' in s.message, 2.0, since=t_bad)
        assert st is not None and st.level == DiagnosticStatus.WARN, (label, st)
        assert text in st.message or 'last error' in st.message, (label, st.message)
        rig.joints.make = rig.good_state
        assert rig.commanding_again(), (label, rig.node.output()[-3000:])
    assert rig.audit.violations == []
    assert rig.audit.count > 50
    no_traceback(rig.node)


def _stops_commanding(rig, quiet_s: float = 0.6, within: float = 3.0) -> bool:
    """True when no command arrives for ``quiet_s`` seconds, within ``within`` seconds."""
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        t = time.monotonic()
        time.sleep(quiet_s)
        if rig.audit.count_since(t) == 0:
            return True
    return False


def test_stale_and_out_of_order_stamps_stop_the_commands_until_fresh_data_returns(rig):
    """stale_stamps: reject (default). Samples stamped 100 s ago and going backwards, then unstamped ones:
    not used, so after state_timeout_s the allocator stops commanding and says why (the rig's watchdog
    holds); fresh samples resume the loop by themselves. No exception escapes."""
    old = rig.probe.node.get_clock().now().nanoseconds * 1e-9 - 100.0
    counter = {'k': 0}

    def backwards(stamp):
        counter['k'] += 1
        return joint_state_msg(ROBOT, POSE, stamp=conversions.stamp_from_seconds(old - counter['k'] * 0.5))

    for label, make in (('old, backwards', backwards),
                        ('unstamped',
                         lambda s: joint_state_msg(ROBOT, POSE, stamp=conversions.stamp_from_seconds(0.0)))):
        t = time.monotonic()
        rig.joints.make = make
        assert _stops_commanding(rig), label
        st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                         lambda s: 'not commanding' in s.message and 'stamp' in s.message, 2.0, since=t)
        assert st is not None, (label, rig.node.output()[-1500:])
        rig.joints.make = rig.good_state
        assert rig.commanding_again(), label
    assert rig.node.running and rig.audit.violations == []
    no_traceback(rig.node)


def test_stale_stamps_report_keeps_commanding(ros_env):
    """stale_stamps: report (drivers without a synchronised clock): old and backwards stamps are said
    on /diagnostics but the samples are used, and the commands go on within bounds."""
    rig = AllocatorRig(ros_env, stale_stamps='report')
    try:
        old = rig.probe.node.get_clock().now().nanoseconds * 1e-9 - 100.0
        counter = {'k': 0}

        def backwards(stamp):
            counter['k'] += 1
            return joint_state_msg(ROBOT, POSE, stamp=conversions.stamp_from_seconds(old - counter['k'] * 0.5))

        t = time.monotonic()
        rig.joints.make = backwards
        time.sleep(0.5)
        assert rig.commanding_again()
        st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                         lambda s: 'stamp' in s.message and 'not commanding' not in s.message, 2.0, since=t)
        assert st is not None, rig.node.output()[-1500:]
        assert rig.node.running and rig.audit.violations == []
        no_traceback(rig.node)
    finally:
        rig.close()


def test_bad_wrench_commands_are_rejected_or_answered_in_bounds(rig):
    bad = [
        ('nan', wrench_msg(math.nan, 0.0, 0.0), 'non-finite'),
        ('inf', wrench_msg(0.0, -math.inf, 0.0), 'non-finite'),
        ('frame', wrench_msg(1.0, 0.0, 0.0, frame='base_link'), "'base_link'"),
        ('out_of_plane', wrench_msg(1.0, 0.0, 0.0, fz=5.0), 'out-of-plane'),
    ]
    rig.wrenches.pause()
    time.sleep(0.1)
    pub = rig.wrenches.pub
    for label, msg, text in bad:
        t = time.monotonic()
        for _ in range(5):
            pub.publish(msg)
            time.sleep(0.02)
        assert rig.audit.count_since(t) == 0, label   # a rejected request sends nothing
        st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                         lambda s: 'rejected' in s.message, 2.0, since=t)
        assert st is not None and st.level == DiagnosticStatus.WARN and text in status_values(st)['last_rejection'], \
            (label, st)
    assert rig.node.wait_for_output('wrench_command rejected', 1.0)   # (the log is throttled to 1/s)
    # absurd magnitudes: least-violation commands, inside the bounds, flagged infeasible
    for magnitude in (1e4, 1e12, 1e100, 1e300):
        t = time.monotonic()
        n0 = rig.audit.count
        pub.publish(wrench_msg(magnitude, -magnitude, 0.3 * magnitude))
        assert rig.probe.wait_for(lambda: rig.audit.count > n0, 2.0), magnitude
        if magnitude <= 1e12:   # (the first 1e100 solve may stall long enough for the state to go stale)
            st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                             lambda s: 'infeasible' in s.message, 2.0, since=t)
            assert st is not None and st.level == DiagnosticStatus.WARN, (magnitude, st)
    rig.wrenches.resume()
    assert rig.commanding_again()
    st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                     lambda s: s.level == DiagnosticStatus.OK and 'optimal' in s.message, 3.0)
    assert st is not None
    assert rig.audit.violations == [] and rig.node.running
    no_traceback(rig.node)


def test_parameter_updates_out_of_range_or_of_the_wrong_type_are_rejected_with_a_reason(rig):
    node = '/tension_allocator'
    cases = [
        ({'tension_reference': -5.0}, 'tension_reference'),
        ({'tension_reference': 'fifteen'}, 'tension_reference'),
        ({'tension_weight': 0.0}, 'tension_weight'),
        ({'max_step': -1.0}, 'max_step'),
        ({'max_step': math.nan}, 'max_step'),
        ({'slider_kp': math.inf}, 'slider_kp'),
        ({'state_timeout_s': 0.0}, 'state_timeout_s'),
        ({'slider_status': ['active', 'flying', 'active', 'active']}, 'slider_status'),
        ({'slider_status': ['active']}, 'slider_status'),
        ({'formulation': 'dynamics'}, 'formulation'),
        ({'hold_tension': [1.0, 2.0]}, 'hold_tension'),
    ]
    for values, name in cases:
        result = rig.probe.set_parameters(node, values)[0]
        assert not result.successful, (values, result)
        # rclpy itself refuses a value of another type, before the node's validators ("Wrong parameter
        # type, expected 'Type.DOUBLE' got 'Type.STRING'"): the result is per parameter, in order.
        assert name in result.reason or 'Wrong parameter type' in result.reason, (values, result.reason)
    ro = rig.probe.set_parameters(node, {'solver': 'osqp'})[0]
    assert not ro.successful and ('read-only' in ro.reason.lower() or 'read only' in ro.reason.lower()), ro.reason
    # the values in force did not change, and the node still commands
    current = rig.probe.get_parameters(node, ['tension_reference', 'state_timeout_s', 'formulation'])
    assert current == {'tension_reference': 15.0, 'state_timeout_s': 0.2, 'formulation': 'statics'}
    assert rig.commanding_again()
    # a valid update is applied on the next cycle
    assert rig.probe.set_parameters(node, {'max_step': 5.0})[0].successful
    assert rig.commanding_again()
    assert rig.audit.violations == [] and rig.node.running
    no_traceback(rig.node)


def test_state_watchdog_stops_commanding_and_recovers_by_itself(rig):
    rig.joints.pause()
    t = time.monotonic()
    time.sleep(0.6)
    # nothing commanded after the state went stale (timeout 0.2 s; allow one in-flight command)
    assert rig.audit.count_since(t + 0.3) == 0
    st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                     lambda s: 'not commanding' in s.message, 2.0, since=t)
    assert st is not None and st.level == DiagnosticStatus.WARN and 'joint_states' in st.message
    assert rig.node.wait_for_output('not commanding', 1.0)
    rig.joints.resume()
    assert rig.commanding_again()
    assert rig.node.wait_for_output('joint_states fresh: commanding', 2.0)
    st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                     lambda s: s.level == DiagnosticStatus.OK, 2.0, since=time.monotonic())
    assert st is not None
    assert rig.audit.violations == []


@pytest.mark.parametrize('pose', [
    (0.78, 0.0, 0.0),      # against the right edge: the cables pull almost in one direction
    (0.0, 0.83, 0.0),      # against the top rail: cables 1-2 nearly collinear with it
    (0.1, -0.1, 1.3),      # rotated far: closure lost
])
def test_singular_poses_are_reported_not_crashed_on(ros_env, pose):
    rig = AllocatorRig(ros_env, pose=pose, wrench=(0.0, 0.0, 0.0))
    try:
        t = time.monotonic()
        st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                         lambda s: int(status_values(s).get('commands', 0)) > 0, 3.0, since=t)
        assert st is not None and rig.node.running
        values = status_values(st)
        if int(values['infeasible']) > 0:
            assert st.level == DiagnosticStatus.WARN and 'least-violation' in st.message
        rig.wrench[:] = (30.0, 30.0, 2.0)
        assert rig.commanding_again()
        assert rig.audit.violations == [] and rig.audit.count >= 5
        no_traceback(rig.node)
    finally:
        rig.close()


def _goal(x, y, phi=0.0, frame='world', q=None) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    if q is None:
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(phi / 2), math.cos(phi / 2)
    else:
        msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = q
    return msg


@pytest.mark.timeout(45)
def test_bad_goals_are_rejected_with_a_reason_and_the_platform_stays(ros_env):
    loop = FullLoop(ros_env)
    assert loop.converged(), loop.outputs()
    bad = [
        ('outside the frame', _goal(5.0, 0.0), 'goal rejected'),
        ('platform does not fit', _goal(0.95, 0.0), 'goal rejected'),
        ('nan', _goal(math.nan, 0.0), 'non-finite'),
        ('inf', _goal(0.0, math.inf), 'non-finite'),
        ('other frame', _goal(0.1, 0.1, frame='platform'), "'platform'"),
        ('not a unit quaternion', _goal(0.1, 0.1, q=(0.0, 0.0, 0.0, 2.0)), 'unit quaternion'),
        ('not planar', _goal(0.1, 0.1, q=(0.7071068, 0.0, 0.0, 0.7071068)), 'non-planar'),
    ]
    controller = loop.procs['pose_controller']
    for label, msg, text in bad:
        t = time.monotonic()
        loop.goal_pub.publish(msg)
        st = wait_status(loop.probe, loop.diag, 'pose_controller: goal',
                         lambda s: s.level == DiagnosticStatus.WARN and text in s.message, 3.0, since=t)
        assert st is not None, (label, controller.output()[-1500:])
        assert controller.running, label
    assert controller.wait_for_output('goal rejected', 1.0)
    values = status_values(wait_status(loop.probe, loop.diag, 'pose_controller: goal', lambda s: True, 2.0))
    assert int(values['rejected']) >= len(bad)
    # the platform stayed at the last good goal, and the next good goal is taken and reached
    assert loop.error() < 2e-3, loop.true_pose()
    loop.send_goal((-0.1, -0.1, 0.0))
    assert loop.converged(), loop.outputs()
    assert loop.audit.violations == []
    no_traceback(*loop.procs.values())


# ---------------------------------------------------------------------------------------------------
# kill and restart, the other nodes running
# ---------------------------------------------------------------------------------------------------

@pytest.mark.timeout(45)
def test_allocator_killed_rig_holds_then_the_restarted_allocator_resumes_the_loop(ros_env):
    loop = FullLoop(ros_env)
    assert loop.converged(), loop.outputs()
    at_kill = loop.true_pose()
    loop.kill('tension_allocator')
    t_kill = time.monotonic()
    # the rig's watchdog (0.5 s) goes to the safe hold and says so
    st = wait_status(loop.probe, loop.diag, 'sim_hardware: watchdog',
                     lambda s: s.level == DiagnosticStatus.WARN and 'safe hold' in s.message, 3.0, since=t_kill)
    assert st is not None
    # the position hold keeps the platform where the allocator left it (3 s after the kill)
    time.sleep(max(0.0, t_kill + 3.0 - time.monotonic()))
    drift, speed = drift_and_peak_speed(loop.pose.messages(since=t_kill), start=at_kill)
    assert drift < 5e-3 and speed < 0.03, (drift, speed)
    assert np.all(loop.tensions() > 0.0)  # still pretensioned: no cable went slack
    assert loop.audit.count_since(t_kill + 0.2) == 0
    loop.start('tension_allocator')
    assert loop.probe.wait_for(lambda: loop.audit.count_since(t_kill + 0.2) > 10, START_TIMEOUT), loop.outputs()
    assert loop.converged(), loop.outputs()
    assert loop.procs['sim_hardware'].wait_for_output('leaving the safe hold', 2.0)
    assert loop.audit.violations == []
    assert all(p.running for p in loop.procs.values())
    no_traceback(*loop.procs.values())


@pytest.mark.timeout(45)
def test_pose_controller_killed_and_restarted_takes_a_new_goal(ros_env):
    loop = FullLoop(ros_env)
    assert loop.converged(), loop.outputs()
    loop.kill('pose_controller')
    t_kill = time.monotonic()
    time.sleep(0.5)
    # without wrench commands the allocator sends nothing new (it only answers requests)
    assert loop.audit.count_since(t_kill + 0.2) == 0
    loop.start('pose_controller')
    assert loop.probe.wait_for(lambda: loop.audit.count_since(t_kill + 0.5) > 10, START_TIMEOUT), loop.outputs()
    loop.send_goal((-0.15, 0.1, -0.05))
    assert loop.converged(), loop.outputs()
    assert loop.audit.violations == []
    assert all(p.running for p in loop.procs.values())
    no_traceback(*loop.procs.values())
