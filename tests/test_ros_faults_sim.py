"""sim_hardware (the rig driver) under bad commands, silence, bad parameters and a crash, over real DDS.

What the rig reports (``joint_states``) is audited on every sample: finite, cable tensions inside
``[0, T_max]``, sliders on their rails. The rig must reject malformed commands (diagnostic + throttled
log, last good command kept), clamp out-of-range ones, go to the safe hold on silence and leave it by
itself when commands return; killed with SIGKILL and restarted, the rest of the loop picks it up again.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.ros import conversions, qos
from ros_helpers import (ROBOT, ROBOT_NAME, START_TIMEOUT, FullLoop, no_traceback, status_values,
                         wait_status)

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

NAMES = ROBOT.actuator_names


class StateAudit:
    """Checks every joint_states sample of the rig: finite, tensions in [0, T_max], sliders on their rails."""

    def __init__(self, probe):
        self.count = 0
        self.violations: list = []
        self.latest = None
        self._lock = threading.Lock()
        probe.node.create_subscription(JointState, 'joint_states', self._on,
                                       QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))

    def _on(self, msg: JointState) -> None:
        problem = None
        try:
            js = conversions.joint_state_to_arrays(msg, ROBOT.joint_names, require_velocity=True, require_effort=True)
            t = js.select(ROBOT.cable_names).efforts
            s = js.select(ROBOT.slider_names).positions
            if np.any(t < 0) or np.any(t > ROBOT.tension_max + 1e-9):
                problem = f'tensions {t.tolist()} outside [0, T_max]'
            elif np.any(s < ROBOT.slider_travel_min - 1e-9) or np.any(s > ROBOT.slider_travel_max + 1e-9):
                problem = f'sliders {s.tolist()} off their rails'
        except conversions.ConversionError as exc:   # NaN, missing joints, ...
            problem = str(exc)
        with self._lock:
            self.count += 1
            self.latest = msg
            if problem:
                self.violations.append(problem)

    def tensions(self) -> np.ndarray:
        return conversions.joint_state_to_arrays(self.latest, ROBOT.joint_names).select(ROBOT.cable_names).efforts


class SimRig:
    def __init__(self, ros_env, **parameters):
        params = {'robot': ROBOT_NAME, 'diagnostics_period_s': 0.1, **parameters}
        self.node = ros_env.start_node('sim_hardware', parameters=params)
        self.probe = ros_env.probe()
        self.states = StateAudit(self.probe)
        self.diag = self.probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
        self.cmd = self.probe.publisher('actuator_commands', Float64MultiArray, qos.commands())
        assert self.probe.wait_for(lambda: self.states.count > 0 and self.cmd.get_subscription_count() > 0,
                                   START_TIMEOUT), self.node.output()

    def send_for(self, msg, seconds: float, rate: float = 50.0) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.cmd.publish(msg)
            time.sleep(1.0 / rate)

    def good(self, tension: float) -> Float64MultiArray:
        g = cable_geometry(ROBOT, np.zeros(3), ROBOT.home_sliders())
        return conversions.actuator_command_to_msg(np.r_[np.full(4, tension), tension * g.rail_projection], NAMES)


def raw_command(values, label=True, offset=0, dims=None) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.data = [float(v) for v in values]
    msg.layout.data_offset = offset
    if dims is not None:
        msg.layout.dim = dims
    elif label:
        msg.layout.dim = [MultiArrayDimension(label='actuators:' + ','.join(NAMES), size=len(values),
                                              stride=len(values))]
    return msg


MALFORMED = {
    'nan': (raw_command([30.0, math.nan, 30.0, 30.0, 0, 0, 0, 0]), 'non-finite value nan'),
    'inf': (raw_command([30.0, 30.0, 30.0, 30.0, 0, 0, 0, math.inf]), 'non-finite value inf'),
    '-inf': (raw_command([-math.inf, 30.0, 30.0, 30.0, 0, 0, 0, 0]), 'non-finite value -inf'),
    'short': (raw_command([30.0] * 5, label=False), 'expected 8'),
    'long': (raw_command([30.0] * 12, label=False), 'expected 8'),
    'empty': (raw_command([], label=False), 'expected 8'),
    'wrong_order': (raw_command([30.0] * 8, dims=[MultiArrayDimension(
        label='actuators:' + ','.join(reversed(NAMES)), size=8, stride=8)]), 'differ from expected'),
    'offset': (raw_command([30.0] * 8, offset=2), 'data_offset'),
    'two_dims': (raw_command([30.0] * 8, dims=[MultiArrayDimension(label='a', size=2, stride=8),
                                               MultiArrayDimension(label='b', size=4, stride=4)]), 'dimension'),
}


def test_malformed_commands_are_rejected_and_the_last_good_one_is_kept(ros_env):
    rig = SimRig(ros_env, command_timeout_s=5.0)
    rig.send_for(rig.good(30.0), 0.5)
    assert np.allclose(rig.states.tensions(), 30.0, rtol=0.02), rig.states.tensions()
    for label, (msg, text) in MALFORMED.items():
        t = time.monotonic()
        rig.send_for(msg, 0.1)
        st = wait_status(rig.probe, rig.diag, 'sim_hardware: commands',
                         lambda s: s.level == DiagnosticStatus.WARN and text in s.message, 2.0, since=t)
        assert st is not None, (label, rig.node.output()[-1500:])
        assert rig.node.running, label
        assert np.allclose(rig.states.tensions(), 30.0, rtol=0.02), (label, rig.states.tensions())
    values = status_values(wait_status(rig.probe, rig.diag, 'sim_hardware: commands', lambda s: True, 1.0))
    assert int(values['rejected']) >= len(MALFORMED)
    assert rig.node.wait_for_output('actuator command rejected', 1.0)
    # the next good command is applied
    rig.send_for(rig.good(50.0), 0.5)
    assert np.allclose(rig.states.tensions(), 50.0, rtol=0.02)
    assert rig.states.violations == [] and rig.states.count > 50
    no_traceback(rig.node)


@pytest.mark.parametrize('values', [
    [1e300] * 8, [-1e300] * 8, [1e6, 200.0, -5.0, 0.0, 1e6, -1e6, 41.0, -41.0],
    [100.0] * 4 + [40.0, -40.0, 40.0, -40.0],
], ids=['huge', '-huge', 'mixed', 'at_limits'])
def test_out_of_range_commands_are_clamped_to_the_actuator_limits(ros_env, values):
    rig = SimRig(ros_env, command_timeout_s=5.0)
    t = time.monotonic()
    rig.send_for(raw_command(values), 0.4)
    assert rig.node.running
    t_out = np.asarray(values[:4])
    expected = np.where(t_out > 0, np.clip(t_out, ROBOT.tension_min, ROBOT.tension_max), 0.0)
    assert rig.probe.wait_for(lambda: np.allclose(rig.states.tensions(), expected, atol=0.5), 2.0), \
        (rig.states.tensions(), expected)
    if np.any(np.abs(values) > 100.0):
        st = wait_status(rig.probe, rig.diag, 'sim_hardware: saturation',
                         lambda s: s.level == DiagnosticStatus.WARN and 'clamped' in s.message, 2.0, since=t)
        assert st is not None
    assert rig.states.violations == []
    no_traceback(rig.node)


def test_watchdog_holds_on_silence_says_so_and_recovers_by_itself(ros_env):
    rig = SimRig(ros_env, command_timeout_s=0.3)
    rig.send_for(rig.good(40.0), 0.5)
    assert np.allclose(rig.states.tensions(), 40.0, rtol=0.02)
    t_quiet = time.monotonic()
    st = wait_status(rig.probe, rig.diag, 'sim_hardware: watchdog',
                     lambda s: s.level == DiagnosticStatus.WARN and 'safe hold' in s.message, 2.0, since=t_quiet)
    took = time.monotonic() - t_quiet
    assert took > 0.25, took   # not before the timeout
    assert st is not None and status_values(st)['in_hold'] == 'true'
    # a position hold: the cables keep the tension the last command left
    assert np.allclose(rig.states.tensions(), 40.0, rtol=0.02), rig.states.tensions()
    assert rig.node.wait_for_output('safe hold', 1.0)
    # the sliders are braked: they stay where they are while holding
    s0 = conversions.joint_state_to_arrays(rig.states.latest, ROBOT.joint_names).select(ROBOT.slider_names).positions
    time.sleep(0.5)
    s1 = conversions.joint_state_to_arrays(rig.states.latest, ROBOT.joint_names).select(ROBOT.slider_names).positions
    np.testing.assert_allclose(s1, s0, atol=1e-9)
    # commands return: the hold ends by itself
    t_back = time.monotonic()
    rig.send_for(rig.good(40.0), 0.5)
    assert np.allclose(rig.states.tensions(), 40.0, rtol=0.02)
    st = wait_status(rig.probe, rig.diag, 'sim_hardware: watchdog', lambda s: s.level == DiagnosticStatus.OK, 2.0,
                     since=t_back)
    assert st is not None and 'commands fresh' in st.message
    # a shorter timeout set at run time applies
    assert rig.probe.set_parameters('/sim_hardware', {'command_timeout_s': 0.1})[0].successful
    rig.send_for(rig.good(40.0), 0.3)
    t_quiet = time.monotonic()
    st = wait_status(rig.probe, rig.diag, 'sim_hardware: watchdog',
                     lambda s: s.level == DiagnosticStatus.WARN and 'safe hold' in s.message, 2.0, since=t_quiet)
    assert st is not None
    assert time.monotonic() - t_quiet < 0.6
    assert rig.states.violations == []
    no_traceback(rig.node)


def test_parameter_updates_out_of_range_or_of_the_wrong_type_are_rejected(ros_env):
    rig = SimRig(ros_env, command_timeout_s=5.0)
    node = '/sim_hardware'
    cases = [
        ({'command_timeout_s': 0.0}, 'command_timeout_s'), ({'command_timeout_s': -1.0}, 'command_timeout_s'),
        ({'command_timeout_s': math.nan}, 'command_timeout_s'), ({'command_timeout_s': 'soon'}, 'command_timeout_s'),
        ({'hold_tension': -5.0}, 'hold_tension'), ({'hold_tension': math.inf}, 'hold_tension'),
        ({'winch_rate_limit': -1.0}, 'winch_rate_limit'), ({'winch_time_constant_s': 100.0}, 'winch_time_constant_s'),
        ({'slider_status': ['active', 'active']}, 'slider_status'),
        ({'slider_status': ['on', 'active', 'active', 'active']}, 'slider_status'),
        ({'diagnostics_period_s': 0.0}, 'diagnostics_period_s'),
    ]
    for values, name in cases:
        result = rig.probe.set_parameters(node, values)[0]
        assert not result.successful, values
        assert name in result.reason or 'Wrong parameter type' in result.reason, (values, result.reason)
    for read_only in ({'rate_hz': 500.0}, {'robot': 'paper_4prpr'}, {'actuator_names': ['cable1']}):
        result = rig.probe.set_parameters(node, read_only)[0]
        assert not result.successful and 'read-only' in result.reason.lower().replace(' ', '-'), result.reason
    current = rig.probe.get_parameters(node, ['command_timeout_s', 'hold_tension', 'slider_status'])
    assert current == {'command_timeout_s': 5.0, 'hold_tension': -1.0, 'slider_status': list(ROBOT.slider_status)}
    rig.send_for(rig.good(25.0), 0.4)
    assert np.allclose(rig.states.tensions(), 25.0, rtol=0.02)
    assert rig.node.running and rig.states.violations == []
    no_traceback(rig.node)


@pytest.mark.timeout(45)
def test_sim_killed_and_restarted_the_loop_picks_it_up_again(ros_env):
    loop = FullLoop(ros_env)
    assert loop.converged(), loop.outputs()
    loop.kill('sim_hardware')
    t_kill = time.monotonic()
    # no joint_states: the allocator stops commanding (after its 0.2 s state timeout) and says why
    st = wait_status(loop.probe, loop.diag, 'tension_allocator: allocation',
                     lambda s: 'not commanding' in s.message, 3.0, since=t_kill)
    assert st is not None, loop.outputs()
    time.sleep(0.3)
    t_quiet = time.monotonic()
    time.sleep(0.3)
    assert loop.audit.count_since(t_quiet) == 0
    loop.start('sim_hardware')
    # the restarted rig begins at the frame centre; the loop drives it back to the goal
    assert loop.probe.wait_for(lambda: loop.audit.count_since(t_quiet) > 10, START_TIMEOUT), loop.outputs()
    assert loop.converged(timeout=12.0), loop.outputs()
    assert loop.audit.violations == []
    assert all(p.running for p in loop.procs.values())
    no_traceback(*loop.procs.values())
