"""Valid but wrong inputs at the nodes, built in-process (no other node): goal floods, slider targets,
implausible joint states, use_sim_time without a clock."""
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter

from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.ros import conversions

pytestmark = pytest.mark.ros

ROBOT = load_robot('lab_4prpr')
HOME = ROBOT.home_sliders()
OVERRIDES = [Parameter('robot', value='lab_4prpr'), Parameter('start_type_description_service', value=False)]


def joint_state(pose, velocities=None, stamp=1.0):
    g = cable_geometry(ROBOT, np.asarray(pose, dtype=float), HOME)
    positions = np.concatenate([HOME, g.lengths])
    vel = np.zeros(8) if velocities is None else np.asarray(velocities, dtype=float)
    return conversions.joint_state_from_arrays(ROBOT.joint_names, positions, vel, stamp=stamp)


def test_a_flood_of_goals_is_planned_at_most_goal_rate_hz(ros_context):
    """1000 goals in a burst (a 1 kHz flood): before, each was planned in the goal callback (the cost that
    dropped the command rate to 15-56 Hz); now one is planned, the newest waits for the next slot."""
    from rcdpr_ros.ros.pose_controller import PoseController
    node = PoseController(context=ros_context, parameter_overrides=OVERRIDES)
    try:
        node.pose, node.sliders = np.zeros(3), HOME.copy()
        calls = []
        real = node.loop.set_goal
        node.loop.set_goal = lambda goal, *a, **k: calls.append(np.array(goal)) or real(goal, *a, **k)
        t0 = time.monotonic()
        for k in range(1000):
            node._on_goal(conversions.pose_to_msg([0.001 * (k % 100), 0.0, 0.0], 'world'))
        elapsed = time.monotonic() - t0
        # goal_rate_hz 10: one plan at once, then one per 0.1 s of the burst (it is slow on a loaded host)
        assert 1 <= len(calls) <= 1 + elapsed * 10.0 + 1e-9 and node.goals_received == 1000, (len(calls), elapsed)
        assert len(calls) < 100
        np.testing.assert_allclose(node.pending_goal, [0.099, 0.0, 0.0])      # the newest one waits
        assert node.goals_coalesced == 999 - len(calls)
    finally:
        node.destroy_node()


def test_gains_beyond_the_stability_bound_are_refused_at_run_time(ros_context):
    from rcdpr_ros.ros.pose_controller import PoseController
    node = PoseController(context=ros_context, parameter_overrides=OVERRIDES)
    try:
        result = node.set_parameters([Parameter('kp', value=[1000.0, 50.0, 1.5])])[0]
        assert not result.successful and 'unstable' in result.reason and 'kp[0] = 1000' in result.reason
        assert tuple(node.params.snapshot.kp) == (50.0, 50.0, 1.5)
        result = node.set_parameters([Parameter('formulation', value='paper')])[0]
        assert not result.successful and 'closed-loop' in result.reason
        assert node.set_parameters([Parameter('kp', value=[200.0, 50.0, 1.5])])[0].successful
    finally:
        node.destroy_node()


def test_slider_target_velocity_1e300_is_refused_and_the_target_kept(ros_context):
    from rcdpr_ros.ros.tension_allocator import TensionAllocatorNode
    node = TensionAllocatorNode(context=ros_context, parameter_overrides=OVERRIDES)
    try:
        node._on_joint_state(joint_state([0.0, 0.0, 0.0], stamp=node.get_clock().now().nanoseconds * 1e-9))
        node._refresh_state()
        before = node.loop.targets.copy()
        node._on_targets(conversions.joint_state_from_arrays(['slider1', 'slider3'], [0.5, -0.5], [1e300, 0.0]))
        assert 'slider1: target velocity 1e+300 m/s exceeds slider_max_speed 0.2' in node.last_target_problem
        assert node.loop.targets[0] == before[0] and node.loop.target_velocities[0] == 0.0
        assert node.loop.targets[2] == -0.5                                   # the valid entry is applied
        # slider2 through slider1 on the top rail: refused
        node._on_targets(conversions.joint_state_from_arrays(['slider2'], [0.93]))
        assert 'minimum separation' in node.last_target_problem and node.loop.targets[1] == before[1]
    finally:
        node.destroy_node()


def test_model_node_names_a_glitching_joint_and_keeps_the_twist(ros_context):
    from rcdpr_ros.ros.model_node import ModelNode
    node = ModelNode(context=ros_context, parameter_overrides=OVERRIDES + [Parameter('max_rate_hz', value=0.0)])
    try:
        t0 = node.get_clock().now().nanoseconds * 1e-9
        node._on_joint_state(joint_state([0.1, 0.0, 0.0], stamp=t0))
        glitch = np.zeros(8)
        glitch[5] = 30.0                                # cable2 (joints: 4 sliders, then 4 cables)
        node._on_joint_state(joint_state([0.1, 0.0, 0.0], glitch, stamp=t0 + 0.01))
        np.testing.assert_allclose(node.estimator.last.twist, 0.0, atol=1e-9)
        st = node.plausibility_report.status()
        assert st.level == st.WARN and 'cable2' in st.message and '30 m/s' in st.message
        # velocity: [] is not "zero": differentiated positions, and /diagnostics says so
        msg = joint_state([0.102, 0.0, 0.0], stamp=t0 + 0.02)
        msg.velocity = []
        node._on_joint_state(msg)
        assert node.estimator.last.twist[0] == pytest.approx(0.2, rel=1e-3)
        assert 'velocity not measured' in node.plausibility_report.status().message
    finally:
        node.destroy_node()


def test_use_sim_time_without_a_clock_is_refused(ros_context):
    from rcdpr_ros.ros.tension_allocator import TensionAllocatorNode
    node = TensionAllocatorNode(context=ros_context, parameter_overrides=OVERRIDES)
    try:
        result = node.set_parameters([Parameter('use_sim_time', value=True)])[0]
        assert not result.successful and '/clock' in result.reason
        assert node.get_parameter('use_sim_time').value is False
    finally:
        node.destroy_node()


def test_use_sim_time_at_start_up_without_a_clock_is_reported_until_the_clock_runs(ros_context):
    """Started with use_sim_time: true (a launch argument) and no /clock, the allocator's time stood at 0:
    its timers never fired, so it went silent without a diagnostic. Now a steady-clock watch says so on
    /diagnostics (ERROR) until the clock runs, then OK once."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from rcdpr_ros.ros import qos
    from rcdpr_ros.ros.tension_allocator import TensionAllocatorNode
    node = TensionAllocatorNode(context=ros_context,
                                parameter_overrides=OVERRIDES + [Parameter('use_sim_time', value=True)])
    plain = TensionAllocatorNode(context=ros_context, parameter_overrides=OVERRIDES)
    listener = Node('listener', context=ros_context)
    seen = []
    listener.create_subscription(DiagnosticArray, '/diagnostics',
                                 lambda m: seen.extend(st for st in m.status if st.name.endswith(': clock')),
                                 qos.diagnostics())
    executor = SingleThreadedExecutor(context=ros_context)
    for n in (node, plain, listener):
        executor.add_node(n)

    def spin_until(pred, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not pred():
            executor.spin_once(timeout_sec=0.05)
        return pred()
    try:
        assert not plain.setup.clock_watch.waiting                  # use_sim_time false: no watch
        assert spin_until(lambda: any(st.level == b'\x02' for st in seen), 5.0), seen
        error = next(st for st in seen if st.level == b'\x02')
        assert error.name == 'tension_allocator: clock' and 'nothing publishes /clock' in error.message
        assert node.get_clock().now().nanoseconds == 0
        clock = listener.create_publisher(Clock, '/clock', 10)
        msg = Clock()
        msg.clock.sec = 5

        def clock_runs():
            clock.publish(msg)
            return any(st.level == b'\x00' for st in seen)
        assert spin_until(clock_runs, 5.0), seen
        assert not node.setup.clock_watch.waiting and node.get_clock().now().nanoseconds >= 5_000_000_000
        count = len(seen)
        spin_until(lambda: False, 1.5)
        assert len(seen) == count                                   # said OK once, then stopped
    finally:
        executor.shutdown()
        for n in (node, plain, listener):
            n.destroy_node()


def test_sim_hardware_holds_with_a_second_writer_unless_command_sources_names_both(ros_context):
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from rcdpr_ros.ros import qos
    from rcdpr_ros.ros.sim_hardware import SimHardware
    sim = SimHardware(context=ros_context, parameter_overrides=OVERRIDES)
    writers = [Node(name, context=ros_context) for name in ('tension_allocator', 'latency_1')]
    try:
        pubs = [w.create_publisher(Float64MultiArray, 'actuator_commands', qos.commands()) for w in writers]
        watch = sim.writers

        def polled():
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                watch.invalidate()
                watch.poll()
                if len(watch.writers) == 2:
                    return True
                time.sleep(0.05)
            return False
        assert polled(), watch.writers
        assert watch.blocked and '/latency_1' in watch.problem and '/tension_allocator' in watch.problem
        sim._on_cycle()
        assert sim.sim.in_hold and watch.status('sim_hardware: command source', 'lab_4prpr').level == b'\x02'
        sim._on_command(Float64MultiArray(data=[5.0] * 8))
        assert watch.refused == 1 and sim.sim.command is None          # not applied
        assert sim.set_parameters([Parameter('command_sources',
                                             value=['tension_allocator', '/latency_1'])])[0].successful
        assert polled() and not watch.blocked
        assert watch.status('sim_hardware: command source', 'lab_4prpr').level == b'\x00'
        assert len(pubs) == 2
    finally:
        for w in writers:
            w.destroy_node()
        sim.destroy_node()
