"""model_node and tension_allocator each on their own over real DDS (loopback only): the probe plays
the rig, publishing joint_states of a known moving configuration, and checks what the node publishes
against the core."""
import math
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import Marker

from rcdpr_ros.core.aws import aws_summary
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.sim import RigSimulator, SimState
from rcdpr_ros.core.wrench import wrench_jacobian
from rcdpr_ros.ros import conversions, qos

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

ROBOT = load_robot('lab_4prpr')
POSE = np.array([0.15, -0.1, 0.08])
TWIST = np.array([0.05, -0.02, 0.1])
SLIDERS = np.array([0.9, -0.8, -0.9, 0.85])
SLIDER_RATES = np.array([0.01, 0.0, -0.02, 0.0])


def rig_measurement(robot=ROBOT):
    sim = RigSimulator(robot)
    sim.state = SimState(pose=POSE, twist=TWIST, sliders=SLIDERS, slider_velocities=SLIDER_RATES,
                         tensions=np.full(4, 12.0))
    return sim.measure()


class JointFeeder:
    """Publishes the same joint_states sample (fresh stamp) at ``rate`` Hz from a thread."""

    def __init__(self, probe, measurement, rate=100.0):
        self.pub = probe.publisher('joint_states', JointState, qos.sensor_data())
        self.m = measurement
        self.probe = probe
        self.period = 1.0 / rate
        self.paused = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            if not self.paused:
                m = self.m
                msg = conversions.joint_state_from_arrays(ROBOT.joint_names, m.joint_positions, m.joint_velocities,
                                                          m.joint_efforts,
                                                          stamp=self.probe.node.get_clock().now().to_msg())
                try:
                    self.pub.publish(msg)
                except Exception:  # noqa: BLE001 - the context is shutting down
                    return
            time.sleep(self.period)

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=2.0)


def test_model_node_estimates_the_configuration_and_publishes_the_jacobian_and_the_aws(ros_env):
    node = ros_env.start_node('model_node', parameters={'robot': 'lab_4prpr', 'diagnostics_period_s': 0.2})
    probe = ros_env.probe()
    poses = probe.subscribe('platform_pose_estimate', PoseStamped, qos.sensor_data())
    twists = probe.subscribe('platform_twist_estimate', TwistStamped, qos.sensor_data())
    jac = probe.subscribe('wrench_jacobian', Float64MultiArray, qos.commands())
    diag = probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
    feeder = JointFeeder(probe, rig_measurement())
    try:
        assert probe.wait_for(lambda: poses.count > 5 and twists.count > 5 and jac.count > 0, 15.0), node.output()
        pose, frame = conversions.pose_from_msg(poses.latest)
        assert frame == 'world'
        np.testing.assert_allclose(pose, POSE, atol=1e-8)
        twist, _ = conversions.twist_from_msg(twists.latest)
        np.testing.assert_allclose(twist, TWIST, atol=1e-8)       # least squares from the joint rates
        lm = conversions.matrix_from_msg(jac.latest)
        assert lm.row_names == ('fx', 'fy', 'mz', 'equilibrium_slider1', 'equilibrium_slider2',
                                'equilibrium_slider3', 'equilibrium_slider4')
        assert lm.col_names == ROBOT.actuator_names
        ref = wrench_jacobian(ROBOT, POSE, SLIDERS, 'statics', 'platform')
        np.testing.assert_allclose(lm.matrix, np.vstack([ref.matrix, ref.equality_matrix]), atol=1e-7)
        # transient local: a subscriber that joins late still gets the last summary and marker
        time.sleep(0.5)
        late = ros_env.probe('late')
        summary = late.subscribe('aws_summary', Float64MultiArray, qos.latched())
        marker = late.subscribe('aws_polytope', Marker, qos.latched())
        assert late.wait_for(lambda: summary.count > 0 and marker.count > 0, 5.0)
        got = conversions.aws_summary_from_msg(summary.latest)
        want = aws_summary(ROBOT, POSE, SLIDERS)
        assert got['capacity_margin'] == pytest.approx(want.capacity_margin, rel=1e-6)
        assert got['feasible'] is want.feasible and got['hull_vertices'] == want.hull_vertices
        m = marker.latest
        assert m.type == Marker.TRIANGLE_LIST and m.header.frame_id == 'world'
        assert len(m.points) > 0 and len(m.points) % 3 == 0
        assert probe.wait_for(lambda: any(st.name == 'model_node: aws' for msg in diag.messages() for st in msg.status),
                              3.0)
        # a slider lock changes the model on the next sample
        assert probe.set_parameters('/model_node', {'slider_status': ['locked', 'active', 'active', 'active']})[0] \
            .successful
        assert probe.wait_for(lambda: 'slider1' not in conversions.matrix_from_msg(jac.latest).col_names, 3.0)
        assert conversions.matrix_from_msg(jac.latest).row_names[3] == 'equilibrium_slider2'
        bad = probe.set_parameters('/model_node', {'aws_rate_hz': 50.0})[0]
        assert not bad.successful and 'read-only' in bad.reason.lower()
    finally:
        feeder.stop()
    assert ros_env.stop(node) == 0 and node.stop_signal == 'SIGINT'
    assert 'Traceback' not in node.output()


def test_allocator_answers_world_and_platform_wrenches_alike_and_holds_a_slider_target(ros_env):
    node = ros_env.start_node('tension_allocator', parameters={'robot': 'lab_4prpr', 'diagnostics_period_s': 0.2})
    probe = ros_env.probe()
    measurement = rig_measurement()
    commands = probe.subscribe('actuator_commands', Float64MultiArray, qos.commands())
    achieved = probe.subscribe('achieved_wrench', WrenchStamped, qos.commands())
    wrench = probe.publisher('wrench_command', WrenchStamped, qos.commands())
    targets = probe.publisher('slider_targets', JointState, qos.commands())
    feeder = JointFeeder(probe, measurement)
    # hold the sliders still: the allocator sees them at rest where they are
    feeder.m = type(measurement)(**{**measurement.__dict__, 'slider_velocities': np.zeros(4)})
    try:
        assert probe.wait_for(lambda: wrench.get_subscription_count() > 0 and targets.get_subscription_count() > 0,
                              15.0)
        time.sleep(0.3)

        def command_for(w, frame):
            n0 = commands.count
            msg = conversions.wrench_to_msg(w, frame, stamp=probe.node.get_clock().now().to_msg())
            for _ in range(3):
                wrench.publish(msg)
                time.sleep(0.05)
            assert probe.wait_for(lambda: commands.count >= n0 + 3, 3.0), node.output()
            time.sleep(0.05)
            return (conversions.actuator_command_from_msg(commands.latest, ROBOT.actuator_names),
                    conversions.wrench_from_msg(achieved.latest))

        w_world = np.array([4.0, -2.0, 0.15])
        x_world, (a_world, f_world) = command_for(w_world, 'world')
        c, s = math.cos(POSE[2]), math.sin(POSE[2])
        w_platform = np.array([c * w_world[0] + s * w_world[1], -s * w_world[0] + c * w_world[1], w_world[2]])
        x_platform, (a_platform, f_platform) = command_for(w_platform, 'platform')
        np.testing.assert_allclose(x_platform, x_world, atol=1e-6)
        np.testing.assert_allclose(a_world, w_world, atol=1e-7)
        np.testing.assert_allclose(a_platform, w_platform, atol=1e-7)
        assert (f_world, f_platform) == ('world', 'platform')
        x_default, (a_default, f_default) = command_for(w_world, '')          # '' means world
        np.testing.assert_allclose(x_default, x_world, atol=1e-6)
        # a slider target 5 cm away: its force is no longer just the balance of its cable's pull
        jac = wrench_jacobian(ROBOT, POSE, SLIDERS, 'statics', 'world')
        balance = jac.equality_matrix[0] @ x_world
        assert abs(balance) < 1e-7
        targets.publish(conversions.joint_state_from_arrays(['slider1'], [SLIDERS[0] - 0.05]))
        time.sleep(0.2)
        x_move, _ = command_for(w_world, 'world')
        row = jac.equality_matrix[0] @ x_move                 # F_1 - c_1 T_1 = m_1 a_1 < 0 (towards the target)
        assert row < -0.1, row
        assert x_move[4] >= ROBOT.slider_force_min[0] and x_move[4] <= ROBOT.slider_force_max[0]
    finally:
        feeder.stop()
    assert ros_env.stop(node) == 0 and 'Traceback' not in node.output()
