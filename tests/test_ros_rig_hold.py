"""The rig holds over loopback DDS: powered up off-centre with no controller, the platform stays put.

(The allocator-killed case is ``test_allocator_killed_rig_holds_then_the_restarted_allocator_resumes_the_loop``
in ``test_ros_faults_allocator.py``.)
"""
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState

from platform_motion import drift_and_peak_speed
from rcdpr_ros.ros import qos

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

OFF_CENTRE = [0.5, 0.3, 0.0]


def test_powered_up_off_centre_without_a_controller_the_platform_holds(ros_env):
    sim = ros_env.start_node('sim_hardware', parameters={'robot': 'lab_4prpr', 'initial_pose': OFF_CENTRE,
                                                         'diagnostics_period_s': 0.2})
    probe = ros_env.probe()
    pose = probe.subscribe('platform_pose', PoseStamped, qos.sensor_data())
    joints = probe.subscribe('joint_states', JointState, qos.sensor_data())
    diag = probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
    assert probe.wait_for(lambda: pose.count > 0 and joints.count > 0, 15.0), sim.output()
    t0 = time.monotonic()
    time.sleep(3.0)
    messages = pose.messages(since=t0)
    assert len(messages) >= 5, len(messages)  # 100 Hz nominal; a loaded machine publishes less often
    drift, speed = drift_and_peak_speed(messages, start=OFF_CENTRE)
    assert drift < 5e-3 and speed < 0.03, (drift, speed)
    efforts = np.asarray(joints.latest.effort)
    assert np.all(efforts[4:] > 0.0)  # cables braked with their pretension, none slack
    watchdog = [s for m in diag.messages() for s in m.status if s.name == 'sim_hardware: watchdog']
    assert watchdog and watchdog[-1].level == DiagnosticStatus.WARN
    assert 'waiting for the first command' in watchdog[-1].message
    assert {v.key: v.value for v in watchdog[-1].values}['hold'] == 'position'
    code = ros_env.stop(sim)
    assert code == 0, sim.output()
