"""The four nodes built in-process on a spatial robot: bad input is refused with a reason exactly as for
planar robots (malformed or non-finite messages, wrong frames, goals outside the frame, stale joint
states), and the node keeps its last safe state."""
import contextlib
import importlib
import math
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from rcdpr_ros.core.limits import RateGate
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.se3 import cable_lengths
from rcdpr_ros.ros import conversions as cv

pytestmark = pytest.mark.ros

ROBOT = load_robot('spatial_8prpr')
OVERRIDES = [Parameter('robot', value=ROBOT.name), Parameter('start_type_description_service', value=False)]


@contextlib.contextmanager
def spatial_node(module: str, cls: str, context):
    """The node class ``cls`` of ``rcdpr_ros.ros.<module>`` built on the spatial robot, destroyed after use."""
    node_class = getattr(importlib.import_module(f'rcdpr_ros.ros.{module}'), cls)
    node = node_class(context=context, parameter_overrides=OVERRIDES)
    try:
        yield node
    finally:
        node.destroy_node()


def _joint_state(node, pose=None, nan=False):
    lengths = cable_lengths(ROBOT, ROBOT.home_pose() if pose is None else pose)
    positions = np.r_[ROBOT.home_sliders(), lengths]
    if nan:
        positions[-1] = math.nan
    efforts = np.r_[np.zeros(8), np.full(8, 50.0)]
    msg = cv.joint_state_from_arrays(ROBOT.joint_names, np.nan_to_num(positions), np.zeros(16), efforts,
                                     stamp=node.get_clock().now().to_msg())
    if nan:
        msg.position[-1] = math.nan
    return msg


def test_tension_allocator_refuses_bad_wrenches_and_goes_quiet_without_joint_states(ros_context):
    with spatial_node('tension_allocator', 'TensionAllocatorNode', ros_context) as node:
        assert node.spatial and type(node.loop).__name__ == 'SpatialAllocationLoop'
        node._on_joint_state(_joint_state(node))
        good = cv.wrench6_to_msg([0.0, 0.0, 98.1, 0.0, 0.0, 0.0], 'world', stamp=node.get_clock().now().to_msg())
        node._on_wrench(good)
        assert node.stats.total['commands'] == 1 and node._last_output.status == 'optimal'
        safe = node._last_output.command.copy()
        nan = WrenchStamped()
        nan.header.frame_id = 'world'
        nan.wrench.torque.x = math.nan
        node._on_wrench(nan)
        assert node.stats.total['rejected'] == 1 and 'torque.x' in node.last_rejection
        other = cv.wrench6_to_msg(np.zeros(6), 'tool')
        node._on_wrench(other)
        assert node.stats.total['rejected'] == 2 and "'tool'" in node.last_rejection
        np.testing.assert_array_equal(node._last_output.command, safe)
        # no joint state for state_timeout_s: the allocator stops commanding (the rig's watchdog holds)
        node.last_state_time = time.monotonic() - 10.0
        node._on_wrench(good)
        assert node.stats.total['stale'] == 1 and node.stats.total['commands'] == 1
        # the parameter check knows the robot: no 'paper' formulation for a spatial one
        result = node.set_parameters([Parameter('formulation', value='paper')])[0]
        assert not result.successful and "'statics'" in result.reason


def test_sim_hardware_refuses_malformed_commands_and_holds(ros_context):
    with spatial_node('sim_hardware', 'SimHardware', ros_context) as node:
        assert node.spatial and node.sim.in_hold
        bad = Float64MultiArray(data=[10.0] * 3)
        node._on_command(bad)
        assert node.rejected == 1 and 'expected 16' in node.last_rejection and node.sim.command is None
        good = cv.actuator_command_to_msg(np.r_[np.full(8, 50.0), np.zeros(8)], ROBOT.actuator_names)
        node._on_command(good)
        assert node.sim.command is not None and not node.sim.in_hold
        watchdog = {s.name: s for s in node.diagnostic_statuses()}['sim_hardware: watchdog']
        assert watchdog.message == 'commands fresh'
        result = node.set_parameters([Parameter('command_timeout_s', value=4.0)])[0]
        assert not result.successful                  # a weaker watchdog is refused while active


def test_pose_controller_refuses_bad_goals_with_a_reason(ros_context):
    with spatial_node('pose_controller', 'PoseController', ros_context) as node:
        node._on_joint_state(_joint_state(node))
        node._on_twist(cv.twist6_to_msg(np.zeros(6), 'world'))
        node._on_pose(cv.pose6_to_msg(ROBOT.home_pose(), 'world', stamp=node.get_clock().now().to_msg()))
        assert node.last_output is not None and node.last_output.wrench.shape == (6,)
        node._on_goal(cv.pose6_to_msg([2.5, 0.0, 1.0, 0.0, 0.0, 0.0], 'world'))
        assert node.last_goal_state == 'rejected' and 'frame box' in node.last_goal_message
        node._on_goal(cv.pose6_to_msg([0.1, 0.0, 1.0, 0.0, 0.0, 0.0], 'map'))
        assert 'goals must be in' in node.last_goal_message
        squashed = PoseStamped()
        squashed.header.frame_id = 'world'
        squashed.pose.orientation.w = 0.5
        node._on_goal(squashed)
        assert 'not a unit quaternion' in node.last_goal_message and node.goals_rejected == 3
        node.goal_gate = RateGate(0.0)          # (the goals above used the goal_rate_hz slots)
        node._on_goal(cv.pose6_to_msg([0.2, 0.1, 1.1, 0.05, 0.0, 0.0], 'world'))
        assert node.last_goal_state == 'accepted', node.last_goal_message
        # a kp beyond the sampled loop's stability bound (rotation: the smallest principal inertia) is refused
        result = node.set_parameters([Parameter('kp', value=[50.0, 50.0, 1e3])])[0]
        assert not result.successful and 'kp[2]' in result.reason


def test_model_node_refuses_bad_joint_states_and_publishes_the_full_pose(ros_context):
    with spatial_node('model_node', 'ModelNode', ros_context) as node:
        pose = np.array([0.2, -0.1, 1.1, 0.05, -0.03, 0.02])
        node._on_joint_state(_joint_state(node, pose))
        np.testing.assert_allclose(node.estimator.last.pose, pose, atol=1e-7)
        node._next_sample_time = -math.inf
        node._on_joint_state(_joint_state(node, pose, nan=True))
        assert node.rejected == 1 and 'joint_states rejected' in node.last_error
        np.testing.assert_allclose(node.estimator.last.pose, pose, atol=1e-7)
        node._on_aws_timer()
        aws = {s.name: s for s in node.diagnostic_statuses()}['model_node: aws']
        assert aws.level == b'\x00' and 'capacity margin' in aws.message
