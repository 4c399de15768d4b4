"""The whole suite in closed loop over real DDS (loopback only): sim_hardware, model_node,
tension_allocator and pose_controller as separate processes, a probe sending goals and parameters.

One suite is started for the module and the tests run in order on it (each leaves the rig at rest at
a known goal): convergence with every command inside its bounds and the wrench achieved, sliders
holding still, a goal only a slider move makes feasible, a run-time slider lock, invalid parameters
and goals refused with a reason, and a clean SIGINT shutdown.
"""
import math
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

import ros_harness
from rcdpr_ros import launcher
from rcdpr_ros.core.pose_control import pose_error
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.ros import conversions, qos
from rcdpr_ros.ros.conductor import command_violations

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

ROBOT = load_robot('lab_4prpr')
NODES = launcher.NODES
MODEL_NODES = tuple(f'/{n}' for n in launcher.SLIDER_STATUS_ORDER)
POS_TOL, ANG_TOL = 0.003, 0.005


class Suite:
    def __init__(self):
        self.env = ros_harness.RosTestEnv()
        files = launcher.default_params_files()
        self.procs = {n: self.env.start_node(n, params_files=files, parameters={'robot': 'lab_4prpr'})
                      for n in NODES}
        self.probe = self.env.probe()
        p = self.probe
        self.truth = p.subscribe('platform_pose', PoseStamped, qos.sensor_data())
        self.joints = p.subscribe('joint_states', JointState, qos.sensor_data())
        self.diag = p.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
        self.targets = p.subscribe('slider_targets', JointState, qos.commands())
        self.jacobian = p.subscribe('wrench_jacobian', Float64MultiArray, qos.commands())
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.lock = threading.Lock()
        self.commands = []           # (t, names, values)
        self.violations = []
        self.wrenches = {}           # stamp ns -> commanded wrench
        self.achieved = {}           # stamp ns -> achieved wrench
        p.node.create_subscription(Float64MultiArray, 'actuator_commands', self._on_command, deep)
        p.node.create_subscription(WrenchStamped, 'wrench_command', self._on_wrench, deep)
        p.node.create_subscription(WrenchStamped, 'achieved_wrench', self._on_achieved, deep)
        self.goal = p.publisher('goal_pose', PoseStamped, qos.commands())
        ok = p.wait_for(lambda: len(self.commands) > 50 and self.goal.get_subscription_count() > 0
                        and self.truth.count > 0, 40.0)
        assert ok, '\n'.join(f'--- {n}\n{pr.output()[-2000:]}' for n, pr in self.procs.items())

    def _on_command(self, msg):
        label = msg.layout.dim[0].label if len(msg.layout.dim) == 1 else ''
        names = tuple(label.split(':', 1)[1].split(',')) if label.startswith('actuators:') else ()
        values = np.asarray(msg.data, dtype=float)
        problems = command_violations(ROBOT, names, values) if names else ['unlabelled command']
        with self.lock:
            self.commands.append((time.monotonic(), names, values))
            self.violations += problems

    @staticmethod
    def _key(msg):
        return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

    def _on_wrench(self, msg):
        w, _ = conversions.wrench_from_msg(msg)
        with self.lock:
            self.wrenches[self._key(msg)] = w

    def _on_achieved(self, msg):
        w, _ = conversions.wrench_from_msg(msg)
        with self.lock:
            self.achieved[self._key(msg)] = w

    def pose(self):
        return conversions.pose_from_msg(self.truth.latest)[0]

    def sliders(self):
        return conversions.joint_state_to_arrays(self.joints.latest, ROBOT.joint_names).select(
            ROBOT.slider_names).positions

    def reach(self, goal, timeout, hold=0.3):
        """Send ``goal`` and wait until the true pose stays within tolerance for ``hold`` s."""
        self.goal.publish(conversions.pose_to_msg(goal, 'world'))
        t0 = time.monotonic()
        inside = None
        while time.monotonic() - t0 < timeout:
            e = pose_error(goal, self.pose())
            if math.hypot(e[0], e[1]) < POS_TOL and abs(e[2]) < ANG_TOL:
                inside = inside or time.monotonic()
                if time.monotonic() - inside >= hold:
                    return time.monotonic() - t0
            else:
                inside = None
            time.sleep(0.02)
        return None

    def latest_command_names(self):
        with self.lock:
            return self.commands[-1][1] if self.commands else ()

    def status(self, name, since):
        for msg in reversed(self.diag.messages(since)):
            for st in msg.status:
                if st.name == name:
                    return st
        return None

    def outputs(self):
        return '\n'.join(f'--- {n}\n{p.output()[-1500:]}' for n, p in self.procs.items())


@pytest.fixture(scope='module')
def suite():
    s = Suite()
    try:
        yield s
    finally:
        s.env.close()


def test_goal_is_reached_with_every_command_in_bounds_and_the_wrench_achieved(suite):
    t = suite.reach((0.2, 0.1, 0.05), timeout=12.0)
    assert t is not None, (suite.pose(), suite.outputs())
    assert suite.violations == []
    with suite.lock:
        pairs = [(suite.wrenches[k], a) for k, a in suite.achieved.items() if k in suite.wrenches]
    assert len(pairs) > 100
    err = np.array([np.linalg.norm(w - a) for w, a in pairs])
    assert err.max() < 1e-6, err.max()         # the controller stays inside the AWS: every cycle exact


def test_sliders_and_platform_hold_still_at_the_goal(suite):
    def settled():
        p0 = suite.pose()
        time.sleep(0.3)
        return np.max(np.abs(suite.pose() - p0)) < 1e-4
    assert suite.probe.wait_for(settled, 6.0)                   # the last millimetres of the approach
    p0, s0 = suite.pose(), suite.sliders()
    time.sleep(1.0)
    assert np.max(np.abs(suite.sliders() - s0)) < 5e-4          # no slider drift (m)
    assert np.max(np.abs(suite.pose() - p0)) < 5e-4
    v = conversions.joint_state_to_arrays(suite.joints.latest, ROBOT.joint_names).velocities
    assert np.max(np.abs(v)) < 1e-3


def test_a_goal_outside_the_home_closure_interval_is_reached_by_moving_the_sliders(suite):
    s0 = suite.sliders()
    n_targets = suite.targets.count
    t = suite.reach((0.0, 0.0, 0.4), timeout=15.0)
    assert t is not None, (suite.pose(), suite.outputs())
    moved = np.abs(suite.sliders() - s0)
    assert moved.max() > 0.1, moved
    assert suite.targets.count > n_targets
    goal = suite.status('pose_controller: goal', -1.0)
    assert 'sliders re-planned' in goal.message, goal.message
    assert suite.violations == []


def test_locking_a_slider_at_run_time_changes_the_model_and_the_loop_still_holds(suite):
    locked = ['locked', 'active', 'active', 'active']
    for node in MODEL_NODES:
        assert suite.probe.set_parameters(node, {'slider_status': locked})[0].successful
    expected = ('cable1', 'cable2', 'cable3', 'cable4', 'slider2', 'slider3', 'slider4')
    assert suite.probe.wait_for(lambda: suite.latest_command_names() == expected, 3.0), suite.latest_command_names()
    assert suite.probe.wait_for(lambda: conversions.matrix_from_msg(suite.jacobian.latest).col_names == expected,
                                3.0)
    s_locked = suite.sliders()[0]
    t = suite.reach((0.1, -0.05, 0.35), timeout=10.0)      # a move with slider1 braked
    assert t is not None, (suite.pose(), suite.outputs())
    assert abs(suite.sliders()[0] - s_locked) < 1e-9          # the brake held it
    time.sleep(0.5)
    e = pose_error((0.1, -0.05, 0.35), suite.pose())
    assert math.hypot(e[0], e[1]) < POS_TOL and abs(e[2]) < ANG_TOL
    for node in MODEL_NODES:
        assert suite.probe.set_parameters(node, {'slider_status': list(ROBOT.slider_status)})[0].successful
    assert suite.probe.wait_for(lambda: suite.latest_command_names() == ROBOT.actuator_names, 3.0)
    assert suite.reach((0.0, 0.0, 0.0), timeout=10.0) is not None
    assert suite.violations == []


def test_invalid_parameters_are_refused_with_a_reason_and_nothing_changes(suite):
    cases = [
        ('/model_node', {'aws_frame': 'moon'}, "'moon' is not one of"),
        ('/pose_controller', {'kp': [-1.0, 0.0, 0.0]}, 'must be in [0'),
        ('/pose_controller', {'margin_target': 0.5}, 'margin_target 0.5 < margin_threshold 2'),
        ('/tension_allocator', {'slider_status': ['active', 'flying', 'active', 'active']}, "'flying'"),
    ]
    for node, values, text in cases:
        result = suite.probe.set_parameters(node, values)[0]
        assert not result.successful and text in result.reason, (node, result.reason)
    assert suite.probe.get_parameters('/pose_controller', ['kp', 'margin_target']) == \
        {'kp': [50.0, 50.0, 1.5], 'margin_target': 4.0}


def test_a_goal_where_the_platform_does_not_fit_is_rejected_and_the_pose_is_held(suite):
    t0 = time.monotonic()
    suite.goal.publish(conversions.pose_to_msg((0.95, 0.0, 0.0), 'world'))
    time.sleep(0.2)                          # (keep-last-1: let the first goal be taken before the next)
    suite.goal.publish(conversions.pose_to_msg((0.0, 0.0, 0.0), 'base_link'))
    assert suite.probe.wait_for(lambda: (lambda st: st is not None and st.level == DiagnosticStatus.WARN)(
        suite.status('pose_controller: goal', t0)), 3.0)
    messages = [st.message for m in suite.diag.messages(t0) for st in m.status if st.name == 'pose_controller: goal']
    assert any('does not fit inside' in m for m in messages) or \
        suite.procs['pose_controller'].wait_for_output('does not fit inside', 1.0)
    assert suite.procs['pose_controller'].wait_for_output("goals must be in 'world'", 2.0)
    time.sleep(0.5)
    e = pose_error((0.0, 0.0, 0.0), suite.pose())      # still holding the previous goal, not moving away
    assert math.hypot(e[0], e[1]) < POS_TOL and abs(e[2]) < ANG_TOL, suite.pose()


def test_every_node_stops_cleanly_on_sigint(suite):
    codes = suite.env.group.stop_all()
    assert codes == dict.fromkeys(reversed(NODES), 0), (codes, suite.outputs())
    for name, proc in suite.procs.items():
        assert proc.stop_signal == 'SIGINT', (name, proc.stop_signal)
        assert 'Traceback' not in proc.output(), proc.output()
    assert suite.violations == []
