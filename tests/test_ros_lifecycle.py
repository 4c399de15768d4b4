"""Managed nodes, shared run-time state and parameter hardening, over real DDS (loopback only).

* ``tension_allocator`` and ``sim_hardware`` are lifecycle nodes: the ``ros2 lifecycle`` services exist,
  transitions work, an inactive allocator publishes no ``actuator_commands``, a deactivated rig holds;
* changes that weaken safety are refused while active; a 1e6-entry ``set_parameters`` request is
  refused at once with a short reason and the node keeps commanding;
* a run-time ``slider_status`` survives a ``kill -9`` and restart of the allocator, then of the rig.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from ros_helpers import (ROBOT, Feeder, find_status, joint_state_msg, sigkill, status_values,
                         stop_feeders, wrench_msg)

from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.ros import conversions, qos

pytestmark = [pytest.mark.ros, pytest.mark.timeout(90)]

LIFECYCLE_SERVICES = ('change_state', 'get_state', 'get_available_states', 'get_available_transitions',
                      'get_transition_graph')


class Commands:
    """Every ``actuator_commands`` message: arrival time and labelled actuator names."""

    def __init__(self, probe):
        self.arrivals: list = []
        self.names: tuple = ()
        probe.node.create_subscription(Float64MultiArray, 'actuator_commands', self._on,
                                       QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))

    def _on(self, msg) -> None:
        self.arrivals.append(time.monotonic())
        label = msg.layout.dim[0].label if msg.layout.dim else ''
        self.names = tuple(label[len('actuators:'):].split(',')) if label.startswith('actuators:') else ()

    def since(self, t: float) -> int:
        return sum(1 for a in list(self.arrivals) if a > t)


def change_state(probe, node: str, transition: int) -> bool:
    req = ChangeState.Request()
    req.transition.id = transition
    return bool(probe.call(ChangeState, f'{node}/change_state', req, 10.0).success)


def lifecycle_state(probe, node: str) -> int:
    return probe.call(GetState, f'{node}/get_state', GetState.Request(), 10.0).current_state.id


def test_allocator_lifecycle_commands_only_while_active_and_refuses_weakening_changes(ros_env):
    node = ros_env.start_node('tension_allocator', parameters={'robot': 'lab_4prpr', 'autostart': False,
                                                               'diagnostics_period_s': 0.1})
    probe = ros_env.probe()
    commands = Commands(probe)
    Feeder(probe, 'joint_states', JointState, qos.sensor_data(),
           lambda stamp: joint_state_msg(ROBOT, (0.05, -0.03, 0.05), stamp=stamp), 100.0)
    wrenches = Feeder(probe, 'wrench_command', WrenchStamped, qos.commands(),
                      lambda stamp: wrench_msg(2.0, -1.0, 0.1, stamp=stamp), 50.0)
    try:
        # the ros2 lifecycle services exist from the start; the node waits in unconfigured
        assert probe.wait_for(lambda: all(f'/tension_allocator/{s}' in dict(probe.node.get_service_names_and_types())
                                          for s in LIFECYCLE_SERVICES), 15.0), node.output()
        assert lifecycle_state(probe, '/tension_allocator') == State.PRIMARY_STATE_UNCONFIGURED
        assert change_state(probe, '/tension_allocator', Transition.TRANSITION_CONFIGURE)
        assert lifecycle_state(probe, '/tension_allocator') == State.PRIMARY_STATE_INACTIVE
        diag = probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
        assert probe.wait_for(lambda: wrenches.pub.get_subscription_count() > 0, 10.0)
        t_inactive = time.monotonic()
        time.sleep(1.5)
        assert commands.since(t_inactive) == 0          # inactive: wrench commands are not answered
        st = find_status(diag, 'tension_allocator: allocation')
        assert st is not None and st.message.startswith('inactive'), st
        assert int(status_values(st)['inactive']) > 0 and status_values(st)['lifecycle_state'] == 'inactive'
        # inactive, a longer timeout may be set; active, it is refused (a shorter one is fine)
        assert probe.set_parameters('/tension_allocator', {'state_timeout_s': 0.3})[0].successful
        assert change_state(probe, '/tension_allocator', Transition.TRANSITION_ACTIVATE)
        t_active = time.monotonic()
        assert probe.wait_for(lambda: commands.since(t_active) > 10, 10.0), node.output()
        weaker = probe.set_parameters('/tension_allocator', {'state_timeout_s': 1.0})[0]
        assert not weaker.successful and 'weakens safety' in weaker.reason, weaker.reason
        assert probe.set_parameters('/tension_allocator', {'state_timeout_s': 0.2})[0].successful
        off = probe.set_parameters('/tension_allocator', {'stale_stamps': 'report'})[0]
        assert not off.successful and 'stale_stamps' in off.reason
        # deactivated: the commands stop again
        assert change_state(probe, '/tension_allocator', Transition.TRANSITION_DEACTIVATE)
        t_off = time.monotonic()
        time.sleep(1.0)
        assert commands.since(t_off + 0.2) == 0
        assert change_state(probe, '/tension_allocator', Transition.TRANSITION_CLEANUP)
        assert lifecycle_state(probe, '/tension_allocator') == State.PRIMARY_STATE_UNCONFIGURED
    finally:
        stop_feeders(probe)
    assert ros_env.stop(node) == 0
    assert 'Traceback' not in node.output()


def test_a_deactivated_rig_holds_at_once_and_ignores_commands(ros_env):
    sim = ros_env.start_node('sim_hardware', parameters={'robot': 'lab_4prpr', 'command_timeout_s': 4.0,
                                                         'diagnostics_period_s': 0.2})
    probe = ros_env.probe()
    states = probe.subscribe('joint_states', JointState, qos.sensor_data())
    diag = probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
    g = cable_geometry(ROBOT, np.zeros(3), ROBOT.home_sliders())
    good = np.r_[np.full(4, 40.0), 40.0 * g.rail_projection]
    feeder = Feeder(probe, 'actuator_commands', Float64MultiArray, qos.commands(),
                    lambda stamp: conversions.actuator_command_to_msg(good, ROBOT.actuator_names), 50.0)
    other = np.r_[np.full(4, 60.0), 60.0 * g.rail_projection]

    def tensions():
        return conversions.joint_state_to_arrays(states.latest, ROBOT.joint_names).select(ROBOT.cable_names).efforts

    try:
        assert probe.wait_for(lambda: states.latest is not None and np.allclose(tensions(), 40.0, rtol=0.02),
                              15.0), sim.output()
        # above the ceiling, and longer while active: refused
        assert not probe.set_parameters('/sim_hardware', {'command_timeout_s': 30.0})[0].successful
        weaker = probe.set_parameters('/sim_hardware', {'command_timeout_s': 4.5})[0]
        assert not weaker.successful and 'weakens safety' in weaker.reason, weaker.reason
        assert change_state(probe, '/sim_hardware', Transition.TRANSITION_DEACTIVATE)
        t_off = time.monotonic()
        # the (position) hold comes at once, well before the 4 s watchdog, although commands keep arriving
        assert probe.wait_for(lambda: (lambda s: s is not None and 'inactive' in s.message
                                       and status_values(s)['in_hold'] == 'true')(
            find_status(diag, 'sim_hardware: watchdog', t_off)), 2.0)
        assert time.monotonic() - t_off < 2.5
        # new commands are ignored: the winches keep holding (tensions stay near 40 N, never 60 N)
        feeder.make = lambda stamp: conversions.actuator_command_to_msg(other, ROBOT.actuator_names)
        time.sleep(1.0)
        held = tensions()
        assert np.all(held > 0.0) and not np.allclose(held, 60.0, rtol=0.05), held
        values = status_values(find_status(diag, 'sim_hardware: watchdog', t_off))
        assert int(values['commands_ignored_inactive']) > 0 and values['in_hold'] == 'true'
        # active again: it follows the commands
        assert change_state(probe, '/sim_hardware', Transition.TRANSITION_ACTIVATE)
        assert probe.wait_for(lambda: np.allclose(tensions(), 60.0, rtol=0.02), 3.0), tensions()
    finally:
        stop_feeders(probe)
    assert ros_env.stop(sim) == 0
    assert 'Traceback' not in sim.output()


def test_run_time_slider_status_survives_a_restart_of_the_allocator_and_of_the_rig(ros_env):
    params = {'robot': 'lab_4prpr', 'diagnostics_period_s': 0.2}
    procs = {'sim_hardware': ros_env.start_node('sim_hardware', parameters=params),
             'tension_allocator': ros_env.start_node('tension_allocator', parameters=params)}
    probe = ros_env.probe()
    commands = Commands(probe)
    diag = probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
    Feeder(probe, 'wrench_command', WrenchStamped, qos.commands(), lambda stamp: wrench_msg(0.0, 0.0, 0.0), 50.0)
    locked = ['locked', 'active', 'locked', 'active']
    run_time = ('cable1', 'cable2', 'cable3', 'cable4', 'slider2', 'slider4')

    def rig_accepts(since: float) -> bool:
        st = find_status(diag, 'sim_hardware: watchdog', since)
        return st is not None and st.message == 'commands fresh'

    def outputs() -> str:
        return '\n'.join(f'--- {n}\n{p.output()[-2000:]}' for n, p in procs.items())

    try:
        assert probe.wait_for(lambda: rig_accepts(-1.0), 20.0), outputs()
        # set on the rig only: the allocator adopts it from the latched slider_status topic
        assert probe.set_parameters('/sim_hardware', {'slider_status': locked})[0].successful
        assert probe.wait_for(lambda: commands.names == run_time, 5.0), (commands.names, outputs())
        t_switch = time.monotonic()
        assert probe.wait_for(lambda: rig_accepts(t_switch), 5.0), outputs()
        recovery = {}
        for node in ('tension_allocator', 'sim_hardware'):
            sigkill(procs[node])
            t_kill = time.monotonic()
            procs[node] = ros_env.start_node(node, name=f'{node}_restarted', parameters=params)
            # the restarted node comes back with the run-time status, and the loop commands again
            assert probe.wait_for(lambda: commands.since(t_kill + 0.5) > 5 and commands.names == run_time
                                  and rig_accepts(t_kill + 0.5), 30.0), (node, commands.names, outputs())
            recovery[node] = time.monotonic() - t_kill
            assert probe.get_parameters(f'/{node}', ['slider_status'])['slider_status'] == locked
        model = find_status(diag, 'sim_hardware: model', time.monotonic() - 1.0)
        assert status_values(model)['slider_status'] == '[locked, active, locked, active]'
        print(f'recovery after kill -9 (s): {recovery}')
    finally:
        stop_feeders(probe)
    for p in procs.values():
        assert ros_env.stop(p) == 0
        assert 'Traceback' not in p.output()


def test_a_huge_parameter_request_is_refused_from_its_size_and_the_node_keeps_its_rate(ros_env):
    """1e6 doubles for marker_scale: a short reason naming the size, and model_node keeps estimating."""
    node = ros_env.start_node('model_node', parameters={'robot': 'lab_4prpr', 'max_rate_hz': 0.0})
    probe = ros_env.probe()
    estimates: list = []
    probe.node.create_subscription(PoseStamped, 'platform_pose_estimate', lambda m: estimates.append(time.monotonic()),
                                   qos.sensor_data())
    Feeder(probe, 'joint_states', JointState, qos.sensor_data(),
           lambda stamp: joint_state_msg(ROBOT, (0.05, -0.03, 0.05), stamp=stamp), 100.0)
    try:
        assert probe.wait_for(lambda: len(estimates) > 50, 20.0), node.output()
        huge = ParameterMsg(name='marker_scale', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                                                      double_array_value=[1.0] * 1_000_000))
        request = SetParameters.Request(parameters=[huge])
        t_req = time.monotonic()
        reply = probe.call(SetParameters, '/model_node/set_parameters', request, 20.0).results[0]
        took = time.monotonic() - t_req
        assert not reply.successful and '1000000 elements' in reply.reason and len(reply.reason) < 200, reply.reason
        # (the round trip carries 8 MB over loopback, and rclpy itself turns the request into a Parameter
        # before any node code runs, ~0.5-1 s on a loaded 2-core machine; the node's own check is a len())
        assert took < 8.0, took
        t_after = time.monotonic()
        assert probe.wait_for(lambda: sum(1 for t in list(estimates) if t > t_after) >= 20, 3.0)
        gaps = np.diff([t for t in list(estimates) if t > t_req - 1.0])
        print(f'1e6-entry request: reply in {took:.3f} s, largest gap between estimates {gaps.max():.3f} s')
        assert gaps.max() < 2.5, gaps.max()
        assert probe.get_parameters('/model_node', ['marker_scale'])['marker_scale'] == [0.005, 0.005, 0.1]
    finally:
        stop_feeders(probe)
    assert ros_env.stop(node) == 0
    assert 'Traceback' not in node.output()
