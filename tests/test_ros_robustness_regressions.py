"""Regression tests for robustness bugs of the ROS nodes found by the fault tests.

Each docstring states the input and what used to happen; the assertion is the fixed behaviour.
"""
import time

import pytest

from ros_helpers import POSE, ROBOT, joint_state_msg, wait_status, wrench_msg

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


def test_an_absurd_wrench_is_answered_without_stalling_the_node(rig):
    """tension_allocator: the first wrench_command of magnitude >= 1e20 N takes the BVLS fallback of the
    least-violation stage, whose first call imports scipy.optimize inside the command callback: ~0.3 s
    during which no joint_states are processed (state_timeout_s is 0.2 s, so the node then reports a stale
    state). Expected: answered within a normal cycle (< 50 ms), e.g. by importing the fallback at start-up
    or rejecting magnitudes no actuator can approach."""
    rig.wrenches.pause()
    time.sleep(0.2)
    stamp = rig.probe.node.get_clock().now().to_msg()
    t0 = time.monotonic()
    rig.wrenches.pub.publish(wrench_msg(1e20, -1e20, 3e19, stamp=stamp))

    def answered():
        return any(m.header.stamp == stamp for m in rig.achieved.messages(t0))

    assert rig.probe.wait_for(answered, 3.0, interval=0.001)
    latency = time.monotonic() - t0
    rig.wrenches.resume()
    assert latency < 0.05, f'{latency * 1e3:.0f} ms'


def test_a_joint_states_flood_does_not_starve_the_commands(ros_env):
    """tension_allocator: with joint_states at 1 kHz (10x; the latest rig sample replayed) the gaps between
    actuator commands reach 125-250 ms (wrench latency p99 up to 370 ms, max 0.74 s once) while the
    controller asks at 100 Hz: every sample runs forward kinematics + the wrench Jacobian (~0.6 ms) in the
    single-threaded executor. Expected: gaps well below the 0.5 s watchdog, e.g. by keeping only the latest sample in
    the callback and solving the kinematics once per wrench command."""
    from test_ros_load import burst_scenario
    from sensor_msgs.msg import JointState
    from rcdpr_ros.ros import qos
    replay = {}

    def flood(loop, lat):
        msg = loop.joints.latest
        if msg is not None:
            if 'pub' not in replay:
                replay['pub'] = ros_env.probe('flood').publisher('joint_states', JointState, qos.sensor_data())
            replay['pub'].publish(msg)

    figures = burst_scenario(ros_env, flood, rate=1000.0)
    # The safety criterion is the rig's 0.5 s command watchdog: gaps must stay well below it even on a
    # loaded 2-core host (they were 125-500 ms before the fix, ~20-60 ms after on a quiet one).
    assert figures['max_command_gap_ms'] < 300.0, figures


def test_stale_joint_state_stamps_are_reported(rig):
    """tension_allocator (and model_node): joint_states stamped 100 s in the past, or going backwards,
    are used as fresh without a word: no log line, nothing on /diagnostics (the watchdog uses the arrival
    time only). A replayed or clock-skewed sensor stream is invisible. Expected: a throttled warning and
    a diagnostic value naming the stamp age / the backwards jump (the command may go on)."""
    from rcdpr_ros.ros import conversions
    old = rig.probe.node.get_clock().now().nanoseconds * 1e-9 - 100.0
    rig.joints.make = lambda s: joint_state_msg(ROBOT, POSE, stamp=conversions.stamp_from_seconds(old))
    t = time.monotonic()
    time.sleep(0.6)
    said = rig.node.wait_for_output('stamp', 1.0)
    st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                     lambda s: 'stamp' in s.message or any('stamp' in kv.key for kv in s.values), 1.0, since=t)
    assert said or st is not None, rig.node.output()[-1500:]


def test_cable_lengths_outside_their_range_are_reported(ros_env):
    """tension_allocator: joint_states of a consistent pose where cable1 is 0.028 m long, below its
    length range [0.05, 3.0] m (platform corner 3 cm from the exit point) give '5 optimal cycle(s)', OK
    on /diagnostics, no log line. Expected: a warning naming cable1 and its range (the rig is outside
    the admissible configurations, where the reconfiguration planner never goes)."""
    from ros_helpers import AllocatorRig
    rig = AllocatorRig(ros_env, pose=(0.73, 0.83, 0.0), wrench=(0.0, 0.0, 0.0))
    try:
        t = time.monotonic()
        st = wait_status(rig.probe, rig.diag, 'tension_allocator: allocation',
                         lambda s: 'cable1' in s.message and 'length' in s.message, 1.5, since=t)
        logged = any('cable1' in line and 'length' in line for line in rig.node.output().splitlines())
        assert st is not None or logged, rig.node.output()[-1500:]
    finally:
        rig.close()
