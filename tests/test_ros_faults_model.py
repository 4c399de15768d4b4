"""model_node under bad joint states, singular poses, bad parameters and a crash, over real DDS.

The probe feeds joint_states of a known pose and audits every output: each ``platform_pose_estimate``,
``platform_twist_estimate`` and ``wrench_jacobian`` must be finite, and the estimate must be the true pose
whenever the input was good. A bad sample is counted and named on ``/diagnostics`` and nothing is
published for it; the next good sample is used.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rcdpr_ros.core.aws import robot_wrench_closure
from rcdpr_ros.ros import conversions, qos
from ros_helpers import (BAD_STATES, POSE, ROBOT, ROBOT_NAME, START_TIMEOUT, Feeder, FullLoop,
                         joint_state_msg, no_traceback, status_values, stop_feeders, wait_status)

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

ESTIMATE = 'model_node: estimate'


class OutputAudit:
    """Every estimate / twist / Jacobian message: finite; estimates compared with the pose being fed."""

    def __init__(self, probe, truth):
        self.truth = truth            # callable -> poses an estimate may show now (None: bad input)
        self.counts = {'pose': 0, 'twist': 0, 'jacobian': 0}
        self.violations: list = []
        self.latest_pose = None
        self._lock = threading.Lock()
        deep = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
        probe.node.create_subscription(PoseStamped, 'platform_pose_estimate', self._on_pose, deep)
        probe.node.create_subscription(TwistStamped, 'platform_twist_estimate', self._on_twist, deep)
        probe.node.create_subscription(Float64MultiArray, 'wrench_jacobian', self._on_jacobian,
                                       QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE))

    def _add(self, key, problem) -> None:
        with self._lock:
            self.counts[key] += 1
            if problem:
                self.violations.append(f'{key}: {problem}')

    def _on_pose(self, msg) -> None:
        problem = None
        try:
            pose, _ = conversions.pose_from_msg(msg)
            self.latest_pose = pose
            truth = self.truth()
            if truth is not None and min(np.max(np.abs(pose - t)) for t in truth) > 1e-6:
                problem = f'estimate {pose.tolist()} for true pose(s) {[list(t) for t in truth]}'
        except conversions.ConversionError as exc:
            problem = str(exc)
        self._add('pose', problem)

    def _on_twist(self, msg) -> None:
        try:
            conversions.twist_from_msg(msg)
            problem = None
        except conversions.ConversionError as exc:
            problem = str(exc)
        self._add('twist', problem)

    def _on_jacobian(self, msg) -> None:
        try:
            m = conversions.matrix_from_msg(msg)
            # cables, then the active sliders of the slider_status in force
            ok = m.col_names[:ROBOT.n_cables] == ROBOT.cable_names and set(m.col_names[ROBOT.n_cables:]) <= \
                set(ROBOT.slider_names) and m.row_names[:3] == conversions.WRENCH_ROWS
            problem = None if ok and np.all(np.isfinite(m.matrix)) else f'columns {m.col_names}, rows {m.row_names}'
        except conversions.ConversionError as exc:
            problem = str(exc)
        self._add('jacobian', problem)


class ModelRig:
    def __init__(self, ros_env, pose=POSE, **parameters):
        params = {'robot': ROBOT_NAME, 'diagnostics_period_s': 0.1, 'aws_rate_hz': 20.0, **parameters}
        self.node = ros_env.start_node('model_node', parameters=params)
        self.probe = ros_env.probe()
        self._pose = np.array(pose, dtype=float)
        self._previous = []           # (pose, until): samples of it may still be in flight
        self.feeding_good = True
        self.audit = OutputAudit(self.probe, self.acceptable_poses)
        self.diag = self.probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
        self.aws = self.probe.subscribe('aws_summary', Float64MultiArray, qos.latched())
        self.joints = Feeder(self.probe, 'joint_states', JointState, qos.sensor_data(), self.good_state, 100.0)
        assert self.probe.wait_for(lambda: self.audit.counts['pose'] > 5, START_TIMEOUT), self.node.output()

    @property
    def pose(self) -> np.ndarray:
        return self._pose

    @pose.setter
    def pose(self, value) -> None:
        self._previous.append((self._pose, time.monotonic() + 0.5))
        self._pose = np.array(value, dtype=float)

    def acceptable_poses(self):
        if not self.feeding_good:
            return None
        now = time.monotonic()
        return [self._pose] + [p for p, until in self._previous if until > now]

    def good_state(self, stamp):
        return joint_state_msg(ROBOT, self.pose, stamp=stamp)

    def feed(self, make) -> None:
        self.feeding_good = make is self.good_state
        self.joints.make = make

    def estimating_again(self, timeout: float = 3.0) -> bool:
        n = self.audit.counts['pose']
        return self.probe.wait_for(lambda: self.audit.counts['pose'] >= n + 3, timeout)

    def close(self) -> None:
        stop_feeders(self.probe)


@pytest.fixture
def rig(ros_env):
    r = ModelRig(ros_env)
    yield r
    r.close()


def test_bad_joint_states_are_counted_named_and_skipped(rig):
    for label, (make, text) in BAD_STATES.items():
        t = time.monotonic()
        rig.feed(make)
        time.sleep(0.15)
        n_during = rig.audit.counts['pose']
        time.sleep(0.15)
        # a bad sample publishes nothing (allow the samples already in flight at the switch)
        assert rig.audit.counts['pose'] - n_during <= 1, label
        st = wait_status(rig.probe, rig.diag, ESTIMATE, lambda s: text in status_values(s).get('last_error', ''),
                         2.0, since=t)
        assert st is not None, (label, rig.node.output()[-1500:])
        assert rig.node.running, label
        rig.feed(rig.good_state)
        assert rig.estimating_again(), label
    values = status_values(wait_status(rig.probe, rig.diag, ESTIMATE, lambda s: True, 1.0))
    assert int(values['rejected']) >= 20
    assert rig.node.wait_for_output('joint_states rejected', 1.0)
    assert rig.audit.violations == []
    # every output kept flowing between the bad samples (rates vary with the load of the 2-core host)
    assert min(rig.audit.counts.values()) >= 20
    no_traceback(rig.node)


def test_silence_marks_the_estimate_stale_and_it_recovers(rig):
    rig.joints.pause()
    t = time.monotonic()
    st = wait_status(rig.probe, rig.diag, ESTIMATE, lambda s: s.level == DiagnosticStatus.WARN and 'stale' in s.message,
                     2.0, since=t)
    assert st is not None
    rig.joints.resume()
    assert rig.estimating_again()
    st = wait_status(rig.probe, rig.diag, ESTIMATE, lambda s: s.level == DiagnosticStatus.OK, 2.0,
                     since=time.monotonic())
    assert st is not None and rig.audit.violations == []


def test_a_jump_of_the_platform_is_followed(rig):
    """The warm start is far off after a jump (e.g. a restarted rig): the estimate follows the new pose."""
    for pose in ((-0.3, 0.25, -0.2), (0.0, 0.0, 0.0), (0.35, -0.3, 0.3)):
        rig.pose = np.array(pose)
        assert rig.probe.wait_for(lambda: rig.audit.latest_pose is not None and
                                  np.max(np.abs(rig.audit.latest_pose - rig.pose)) < 1e-6, 3.0), \
            (pose, rig.audit.latest_pose)
    assert rig.audit.violations == []


def test_parameter_updates_out_of_range_or_of_the_wrong_type_are_rejected(rig):
    node = '/model_node'
    cases = [
        ({'aws_frame': 'base'}, 'aws_frame'), ({'formulation': 'dynamics'}, 'formulation'),
        ({'fk_tolerance': 0.0}, 'fk_tolerance'), ({'fk_tolerance': math.nan}, 'fk_tolerance'),
        ({'fk_tolerance': 'tight'}, 'fk_tolerance'), ({'marker_scale': [1.0, 2.0]}, 'marker_scale'),
        ({'marker_scale': [0.0, 0.0, 0.0]}, 'marker_scale'),
        ({'required_wrench_box': [1.0, 2.0]}, 'required_wrench_box'),
        ({'required_wrench_box': [5.0, 0.0, 0.0, 0.0, 0.0, 0.0]}, 'required_wrench_box'),
        ({'required_wrench_box': [math.inf, 0.0, 0.0]}, 'required_wrench_box'),
        ({'slider_status': ['locked'] * 3}, 'slider_status'),
        ({'state_timeout_s': -1.0}, 'state_timeout_s'),
    ]
    for values, name in cases:
        result = rig.probe.set_parameters(node, values)[0]
        assert not result.successful, values
        assert name in result.reason or 'Wrong parameter type' in result.reason, (values, result.reason)
    ro = rig.probe.set_parameters(node, {'aws_rate_hz': 1.0})[0]
    assert not ro.successful
    assert rig.probe.get_parameters(node, ['aws_frame', 'fk_tolerance']) == {'aws_frame': 'platform',
                                                                             'fk_tolerance': 1e-9}
    # valid updates apply on the next sample, the node keeps estimating
    assert rig.probe.set_parameters(node, {'slider_status': ['locked'] * 4})[0].successful
    assert rig.probe.set_parameters(node, {'required_wrench_box': [-1.0, -1.0, -0.1, 1.0, 1.0, 0.1]})[0].successful
    assert rig.estimating_again()
    assert rig.probe.wait_for(lambda: rig.aws.latest is not None, 3.0)
    assert rig.audit.violations == [] and rig.node.running
    no_traceback(rig.node)


@pytest.mark.parametrize('pose', [(0.78, 0.0, 0.0), (0.0, 0.83, 0.0), (0.1, -0.1, 1.3)])
def test_singular_poses_are_reported_in_the_aws_summary(ros_env, pose):
    rig = ModelRig(ros_env, pose=pose)
    try:
        t = time.monotonic()
        assert rig.probe.wait_for(lambda: rig.aws.messages(t), 3.0)
        summary = conversions.aws_summary_from_msg(rig.aws.latest)
        assert all(math.isfinite(v) or v == -math.inf for v in summary.values()), summary
        closure = bool(robot_wrench_closure(ROBOT, np.array(pose)))
        assert bool(summary['wrench_closure']) == closure
        st = wait_status(rig.probe, rig.diag, 'model_node: aws', lambda s: True, 2.0, since=t)
        assert st is not None
        if not summary['feasible']:
            assert st.level == DiagnosticStatus.WARN and 'not available' in st.message
        assert rig.audit.violations == [] and rig.node.running
        no_traceback(rig.node)
    finally:
        rig.close()


@pytest.mark.timeout(45)
def test_model_node_killed_the_loop_stops_commanding_then_resumes_after_restart(ros_env):
    loop = FullLoop(ros_env)
    assert loop.converged(), loop.outputs()
    loop.kill('model_node')
    t_kill = time.monotonic()
    # no estimate: the controller stops (estimate_timeout_s 0.2 s), so no wrench commands and no commands
    st = wait_status(loop.probe, loop.diag, 'pose_controller: control',
                     lambda s: s.level == DiagnosticStatus.WARN and 'not commanding' in s.message, 3.0, since=t_kill)
    assert st is not None, loop.outputs()
    time.sleep(0.2)
    t_quiet = time.monotonic()
    time.sleep(0.3)
    assert loop.audit.count_since(t_quiet) == 0
    loop.start('model_node')
    assert loop.probe.wait_for(lambda: loop.audit.count_since(t_quiet) > 10, START_TIMEOUT), loop.outputs()
    loop.send_goal((-0.1, 0.15, 0.05))
    assert loop.converged(timeout=12.0), loop.outputs()
    assert loop.audit.violations == []
    assert all(p.running for p in loop.procs.values())
    no_traceback(*loop.procs.values())
