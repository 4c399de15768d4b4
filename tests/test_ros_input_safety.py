"""Valid but wrong inputs against the running suite over loopback DDS: a glitching cable velocity in
closed loop, a second writer on actuator_commands, a best-effort wrench_command publisher."""
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from rcdpr_ros import launcher
from rcdpr_ros.core.kinematics import cable_geometry
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.ros import conversions, qos
from test_ros_faults_allocator import wait_status

pytestmark = [pytest.mark.ros, pytest.mark.timeout(150)]

ROBOT = load_robot('lab_4prpr')
START_TIMEOUT = 40.0
#: Largest deviation (m) of the platform from its hold pose while one cable's velocity glitches.
GLITCH_DEVIATION_M = 0.03


class GlitchRelay:
    """Republishes the rig's joint_states (remapped to ``joint_states_raw``) and, for the next ``count``
    samples after :meth:`start`, reports a velocity ramping from 5 to 50 m/s on one cable while its
    length (the position) stays as measured (counted in samples: the rate drops on a loaded host)."""

    def __init__(self, probe, joint='cable2'):
        self.pub = probe.publisher('joint_states', JointState, qos.sensor_data())
        self.joint = joint
        self.count = 0
        self.glitched = 0
        self.done = threading.Event()
        probe.node.create_subscription(JointState, 'joint_states_raw', self._on_state, qos.sensor_data())

    def start(self, count):
        self.count, self.glitched = count, 0
        self.done.clear()

    def _on_state(self, msg):
        if self.glitched < self.count:
            v = list(msg.velocity)
            v[list(msg.name).index(self.joint)] = 5.0 + 45.0 * self.glitched / max(self.count - 1, 1)
            msg.velocity = v
            self.glitched += 1
            if self.glitched == self.count:
                self.done.set()
        self.pub.publish(msg)


def test_a_cable_velocity_glitch_does_not_throw_the_platform(ros_env):
    """cable2 reports 5-50 m/s for 1 s while its length does not change. Before: the velocity went into the
    twist estimate, the damping term of the pose controller pushed against it, the platform was thrown up
    to 1.6 m, and no diagnostic named the joint. After: the differentiated length is used for that cable,
    the platform stays within a few cm and model_node names cable2."""
    files = launcher.default_params_files()
    params = {'robot': 'lab_4prpr'}
    procs = {'sim_hardware': ros_env.start_node('sim_hardware', params_files=files, parameters=params,
                                                remappings={'joint_states': 'joint_states_raw'})}
    for n in ('model_node', 'tension_allocator', 'pose_controller'):
        procs[n] = ros_env.start_node(n, params_files=files, parameters=params)
    probe = ros_env.probe()
    relay = GlitchRelay(probe)
    truth = probe.subscribe('platform_pose', PoseStamped, qos.sensor_data())
    diag = probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
    commands = probe.subscribe('actuator_commands', Float64MultiArray, qos.commands())

    def outputs():
        return '\n'.join(f'--- {n}\n{p.output()[-1500:]}' for n, p in procs.items())
    assert probe.wait_for(lambda: commands.count > 100 and truth.count > 0, START_TIMEOUT), outputs()
    time.sleep(2.0)                                     # the loop holds its start pose
    hold, _ = conversions.pose_from_msg(truth.latest)
    t0 = time.monotonic()
    relay.start(60)                          # 0.6 s at the rig's 100 Hz
    worst, end = 0.0, None
    while end is None or time.monotonic() < end:
        pose, _ = conversions.pose_from_msg(truth.latest)
        worst = max(worst, float(np.hypot(*(pose[:2] - hold[:2]))))
        if end is None and (relay.done.is_set() or time.monotonic() > t0 + 30.0):
            end = time.monotonic() + 2.0     # and 2 s after the glitch
        time.sleep(0.01)
    print(f'\nglitch figures: {relay.glitched} glitched samples in {end - 2.0 - t0:.2f} s, largest deviation '
          f'{1e3 * worst:.2f} mm')
    assert relay.glitched == 60, relay.glitched
    assert worst < GLITCH_DEVIATION_M, (worst, outputs())
    st = wait_status(probe, diag, 'model_node: joint_states', lambda s: 'cable2' in s.message, 3.0, since=t0)
    assert st is not None and st.level == st.WARN, outputs()
    assert all(p.running for p in procs.values()), outputs()


def good_command():
    g = cable_geometry(ROBOT, np.zeros(3), ROBOT.home_sliders())
    t = 5.0
    return conversions.actuator_command_to_msg(np.r_[np.full(4, t), t * g.rail_projection], ROBOT.actuator_names)


def test_a_second_actuator_commands_writer_holds_the_rig_and_is_named(ros_env):
    """Before: a second publisher on actuator_commands went unnoticed ('commands fresh'). After: the rig
    holds at once, /diagnostics says ERROR with both nodes, and commands resume once one writer remains."""
    sim = ros_env.start_node('sim_hardware', parameters={'robot': 'lab_4prpr', 'diagnostics_period_s': 0.1})
    probe = ros_env.probe('first_writer')
    diag = probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
    cmd = probe.publisher('actuator_commands', Float64MultiArray, qos.commands())
    stop = threading.Event()
    msg = good_command()

    def send():
        while not stop.is_set():
            cmd.publish(msg)
            time.sleep(0.02)
    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    try:
        ok = wait_status(probe, diag, 'sim_hardware: watchdog', lambda s: s.message == 'commands fresh', START_TIMEOUT)
        assert ok is not None, sim.output()
        second = ros_env.probe('second_writer')
        pub2 = second.publisher('actuator_commands', Float64MultiArray, qos.commands())
        t = time.monotonic()
        st = wait_status(probe, diag, 'sim_hardware: command source',
                         lambda s: s.level == s.ERROR and '/second_writer' in s.message, 10.0, since=t)
        assert st is not None and '/first_writer' in st.message, sim.output()
        held = wait_status(probe, diag, 'sim_hardware: watchdog', lambda s: 'safe hold' in s.message, 3.0, since=t)
        assert held is not None, sim.output()
        second.node.destroy_publisher(pub2)
        t = time.monotonic()
        back = wait_status(probe, diag, 'sim_hardware: watchdog', lambda s: s.message == 'commands fresh', 15.0,
                           since=t)
        assert back is not None, sim.output()
        src = wait_status(probe, diag, 'sim_hardware: command source', lambda s: s.level == s.OK, 3.0, since=t)
        assert src is not None and '/first_writer' in src.message
    finally:
        stop.set()
        sender.join(2.0)
    assert ros_env.stop(sim) == 0


def test_a_best_effort_wrench_command_publisher_is_reported(ros_env):
    """Before: a best-effort wrench_command publisher (QoS incompatible with the reliable subscription)
    was ignored without a word. After: tension_allocator reports it as ERROR, naming the node."""
    node = ros_env.start_node('tension_allocator', parameters={'robot': 'lab_4prpr', 'diagnostics_period_s': 0.1})
    probe = ros_env.probe('best_effort_writer')
    diag = probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
    best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    probe.publisher('wrench_command', WrenchStamped, best_effort)
    st = wait_status(probe, diag, 'tension_allocator: command source',
                     lambda s: s.level == s.ERROR and '/best_effort_writer' in s.message, START_TIMEOUT)
    assert st is not None and 'incompatible QoS' in st.message, node.output()
    assert ros_env.stop(node) == 0
