"""sim_hardware over real DDS (loopback only): a node process and an in-process probe node."""
import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.ros import conversions, qos

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

ROBOT = load_robot('lab_4prpr')
HOLD = 0.5 + 0.1 * (100.0 - 0.5)  # default safe-hold tension of the lab rig (N)
START_TIMEOUT = 15.0


def start_sim(ros_env, **parameters):
    params = {'robot': 'lab_4prpr', 'diagnostics_period_s': 0.2, **parameters}
    sim = ros_env.start_node('sim_hardware', parameters=params)
    probe = ros_env.probe()
    topics = {
        'joints': probe.subscribe('joint_states', JointState, qos.sensor_data()),
        'pose': probe.subscribe('platform_pose', PoseStamped, qos.sensor_data()),
        'diag': probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics()),
    }
    cmd = probe.publisher('actuator_commands', Float64MultiArray, qos.commands())
    assert probe.wait_for(lambda: topics['joints'].count > 0 and cmd.get_subscription_count() > 0,
                          START_TIMEOUT), sim.output()
    return sim, probe, topics, cmd


def cable_tensions(inbox, robot=ROBOT):
    return conversions.joint_state_to_arrays(inbox.latest, robot.joint_names).select(robot.cable_names).efforts


def diag_status(inbox, what):
    msg = inbox.latest
    if msg is None:
        return None
    for st in msg.status:
        if st.name == f'sim_hardware: {what}':
            return st
    return None


def send_for(probe, pub, values, names, seconds, rate=50.0):
    msg = conversions.actuator_command_to_msg(values, names)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pub.publish(msg)
        time.sleep(1.0 / rate)


def assert_clean_stop(ros_env, sim):
    code = ros_env.stop(sim)
    assert code == 0 and sim.stop_signal == 'SIGINT', (code, sim.stop_signal, sim.output())
    assert 'Traceback' not in sim.output()


def test_joint_states_pose_and_diagnostics_at_start(ros_env):
    sim, probe, topics, _ = start_sim(ros_env)
    js = conversions.joint_state_to_arrays(topics['joints'].latest, ROBOT.joint_names, require_velocity=True,
                                           require_effort=True)
    assert tuple(topics['joints'].latest.name) == ROBOT.joint_names  # sliders then cables
    g = cable_geometry(ROBOT, np.zeros(3), ROBOT.home_sliders())
    np.testing.assert_allclose(js.positions, np.r_[ROBOT.home_sliders(), g.lengths], atol=1e-6)  # m
    np.testing.assert_allclose(js.efforts[4:], HOLD, rtol=1e-9)  # N: the safe hold from the start
    np.testing.assert_allclose(js.velocities, 0.0, atol=1e-6)
    assert probe.wait_for(lambda: topics['pose'].count > 0 and diag_status(topics['diag'], 'watchdog'), 5.0)
    pose, frame = conversions.pose_from_msg(topics['pose'].latest)
    assert frame == 'world'
    np.testing.assert_allclose(pose, 0.0, atol=1e-6)
    wd = diag_status(topics['diag'], 'watchdog')
    assert wd.level == DiagnosticStatus.WARN and 'waiting for the first command' in wd.message
    # ~100 Hz publishing
    n0, t0 = topics['joints'].count, time.monotonic()
    time.sleep(1.0)
    rate = (topics['joints'].count - n0) / (time.monotonic() - t0)
    assert 40.0 < rate < 130.0, rate  # 100 Hz nominal; slack for a loaded machine
    assert_clean_stop(ros_env, sim)


def test_commands_drive_tensions_and_the_watchdog_holds_then_recovers(ros_env):
    sim, probe, topics, cmd = start_sim(ros_env, command_timeout_s=0.3)
    names = ROBOT.actuator_names
    g = cable_geometry(ROBOT, np.zeros(3), ROBOT.home_sliders())
    command = np.r_[np.full(4, 40.0), 40.0 * g.rail_projection]  # slider forces balance the cable pull
    send_for(probe, cmd, command, names, 0.6)
    np.testing.assert_allclose(cable_tensions(topics['joints']), 40.0, rtol=0.02)
    assert probe.wait_for(lambda: diag_status(topics['diag'], 'watchdog').level == DiagnosticStatus.OK, 2.0)
    # Silence: after 0.3 s the rig holds (winches hold their lengths, sliders braked) and says so.
    assert probe.wait_for(lambda: 'safe hold: no command' in diag_status(topics['diag'], 'watchdog').message, 3.0)
    wd = diag_status(topics['diag'], 'watchdog')
    assert wd.level == DiagnosticStatus.WARN
    assert {v.key: v.value for v in wd.values}['in_hold'] == 'true'
    # a position hold: the cables keep the tension the last command left, nothing moves
    np.testing.assert_allclose(cable_tensions(topics['joints']), 40.0, rtol=0.02)
    # The next good command ends the hold.
    send_for(probe, cmd, command, names, 0.5)
    np.testing.assert_allclose(cable_tensions(topics['joints']), 40.0, rtol=0.02)
    assert sim.wait_for_output('leaving the safe hold', 2.0)
    assert_clean_stop(ros_env, sim)


def test_bad_commands_are_rejected_and_the_last_good_one_is_kept(ros_env):
    sim, probe, topics, cmd = start_sim(ros_env, command_timeout_s=5.0)
    names = ROBOT.actuator_names
    g = cable_geometry(ROBOT, np.zeros(3), ROBOT.home_sliders())
    good = np.r_[np.full(4, 30.0), 30.0 * g.rail_projection]
    send_for(probe, cmd, good, names, 0.4)
    short = Float64MultiArray(data=[30.0] * 5)
    nan = Float64MultiArray(data=list(good))
    nan.data[2] = math.nan
    for _ in range(5):
        cmd.publish(short)
        cmd.publish(nan)
        time.sleep(0.05)
    assert probe.wait_for(lambda: diag_status(topics['diag'], 'commands').level == DiagnosticStatus.WARN, 3.0)
    st = diag_status(topics['diag'], 'commands')
    values = {v.key: v.value for v in st.values}
    assert int(values['rejected']) >= 2
    assert 'non-finite value nan' in st.message or 'expected 8' in st.message
    assert sim.wait_for_output('actuator command rejected', 2.0)
    time.sleep(0.3)
    assert sim.running
    np.testing.assert_allclose(cable_tensions(topics['joints']), 30.0, rtol=0.02)  # still the good command
    assert_clean_stop(ros_env, sim)


def test_slider_status_update_is_validated_and_changes_the_command_order(ros_env):
    sim, probe, topics, cmd = start_sim(ros_env, command_timeout_s=5.0)
    node = '/sim_hardware'
    assert tuple(probe.get_parameters(node, ['actuator_names'])['actuator_names']) == ROBOT.actuator_names

    bad = probe.set_parameters(node, {'slider_status': ['active', 'flying', 'active', 'active']})[0]
    assert not bad.successful and "'flying'" in bad.reason and 'slider_status' in bad.reason
    short = probe.set_parameters(node, {'slider_status': ['locked']})[0]
    assert not short.successful and 'expected 4 entries' in short.reason
    ro = probe.set_parameters(node, {'actuator_names': ['cable1']})[0]
    assert not ro.successful and 'read-only' in ro.reason

    ok = probe.set_parameters(node, {'slider_status': ['locked', 'locked', 'passive', 'active']})[0]
    assert ok.successful, ok.reason
    expected = ('cable1', 'cable2', 'cable3', 'cable4', 'slider4')
    assert probe.wait_for(lambda: tuple(probe.get_parameters(node, ['actuator_names'])['actuator_names'])
                          == expected, 3.0)
    # The new 5-value layout is accepted and drives the rig; the old 8-value one is now refused.
    send_for(probe, cmd, [25.0, 25.0, 25.0, 25.0, 0.0], expected, 0.5)
    np.testing.assert_allclose(cable_tensions(topics['joints']), 25.0, rtol=0.02)
    cmd.publish(conversions.actuator_command_to_msg(np.full(8, 1.0), ROBOT.actuator_names))
    assert probe.wait_for(lambda: 'differ from expected' in diag_status(topics['diag'], 'commands').message, 3.0)
    assert_clean_stop(ros_env, sim)


def test_unknown_robot_exits_with_a_configuration_error(ros_env):
    sim = ros_env.start_node('sim_hardware', parameters={'robot': 'no_such_robot'})
    assert sim.wait(START_TIMEOUT) == 2, sim.output()
    assert "robot: 'no_such_robot' is neither a file nor a known robot" in sim.output()
