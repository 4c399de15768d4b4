"""The four nodes on a spatial robot (spatial_8prpr) over DDS: a short SE(3) closed loop reaches its goal,
every actuator command is finite and inside the robot's bounds, the model publishes full poses, six-field
wrenches flow and the robot is drawn in 3D, and every node stops cleanly."""
import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from visualization_msgs.msg import MarkerArray

from rcdpr_ros import launcher
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.spatial_pose_control import se3_error
from rcdpr_ros.ros import conversions, qos
from ros_helpers import CommandAudit, status_values, wait_status

pytestmark = [pytest.mark.ros, pytest.mark.timeout(180)]

ROBOT = load_robot('spatial_8prpr')
GOAL = np.array([0.3, -0.2, 1.1, 0.05, 0.0, 0.03])
START_TIMEOUT = 30.0


def _errors(pose_msg) -> tuple:
    e = se3_error(GOAL, conversions.pose6_from_msg(pose_msg)[0])
    return float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))


def test_spatial_closed_loop_reaches_its_goal_with_every_command_in_bounds(ros_env):
    params = {'robot': ROBOT.name, 'diagnostics_period_s': 0.2}
    procs = {n: ros_env.start_node(n, parameters=params) for n in launcher.NODES}

    def outputs() -> str:
        return '\n'.join(f'--- {n}\n' + p.output()[-1500:] for n, p in procs.items())

    probe = ros_env.probe()
    audit = CommandAudit(probe, ROBOT)
    truth = probe.subscribe('platform_pose', PoseStamped, qos.sensor_data())
    estimate = probe.subscribe('platform_pose_estimate', PoseStamped, qos.sensor_data())
    wrenches = probe.subscribe('wrench_command', WrenchStamped, qos.commands())
    markers = probe.subscribe('robot_markers', MarkerArray, qos.latched())
    diag = probe.subscribe('/diagnostics', DiagnosticArray, qos.diagnostics())
    goal_pub = probe.publisher('goal_pose', PoseStamped, qos.commands())
    assert probe.wait_for(lambda: audit.count > 20 and goal_pub.get_subscription_count() > 0, START_TIMEOUT), \
        outputs()
    # holding the start pose: the controller asks for the weight (all six fields), the model sees the full pose
    w, frame = conversions.wrench6_from_msg(wrenches.latest)
    assert frame == 'world' and w[2] == pytest.approx(ROBOT.platform.mass * 9.81, rel=0.05)
    est = conversions.pose6_from_msg(estimate.latest)[0]
    assert np.max(np.abs(se3_error(ROBOT.home_pose(), est))) < 2e-3
    assert probe.wait_for(lambda: markers.latest is not None, 5.0)
    assert {m.ns for m in markers.latest.markers} == {'frame', 'rails', 'cables', 'platform'}

    def took_goal(st) -> bool:
        v = status_values(st)
        goal = [float(x) for x in v.get('last_goal', '[]').strip('[]').split(',') if x.strip()]
        return v.get('state') == 'accepted' and len(goal) == 6 and np.allclose(goal, GOAL, atol=6e-4)

    for _ in range(10):
        t = time.monotonic()
        goal_pub.publish(conversions.pose6_to_msg(GOAL, 'world'))
        if wait_status(probe, diag, 'pose_controller: goal', took_goal, 1.0, since=t) is not None:
            break
    else:
        raise AssertionError('pose_controller never took the goal\n' + outputs())
    reached = probe.wait_for(lambda: truth.latest is not None and _errors(truth.latest)[0] < 2e-3
                             and _errors(truth.latest)[1] < 5e-3, 30.0)
    assert reached, f'errors {_errors(truth.latest)}\n' + outputs()
    # every command that went out was labelled, finite and inside the bounds of spatial_8prpr
    assert audit.count > 200 and audit.violations == [], audit.violations[:5]
    latest = np.asarray(audit.latest.data, dtype=float)
    assert latest.shape == (16,) and np.all(np.isfinite(latest))
    # the allocator answered optimally and the model's margin of the gravity box is positive
    st = wait_status(probe, diag, 'model_node: aws', lambda s: True, 5.0)
    assert st is not None and float(status_values(st)['capacity_margin']) > 0
    alloc = wait_status(probe, diag, 'tension_allocator: allocation', lambda s: True, 5.0)
    assert alloc is not None, outputs()
    values = status_values(alloc)
    assert int(float(values.get('total_fallback', 0))) == 0 and math.isfinite(float(values['solve_ms_p99']))
    for name in reversed(launcher.NODES):
        assert ros_env.stop(procs[name]) == 0, procs[name].output()[-2000:]
