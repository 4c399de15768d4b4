"""Pieces of the control nodes that need no DDS: message packing, parameter tables, demo checks."""
import io
import math

import numpy as np
import pytest
from geometry_msgs.msg import TwistStamped
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from rcdpr_ros.commands import demo
from rcdpr_ros.core.aws import aws_summary
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.ros import conversions as cv
from rcdpr_ros.ros.conductor import command_violations
from rcdpr_ros.ros.conversions import ConversionError
from rcdpr_ros.ros.parameters import ParameterTable
from rcdpr_ros.ros.robot_parameters import PendingRobot, required_wrench_set

ROBOT = load_robot('lab_4prpr')


# ----- messages ----------------------------------------------------------------------------------------

def test_aws_summary_round_trips_as_a_labelled_vector():
    s = aws_summary(ROBOT, np.array([0.1, 0.0, 0.05]), ROBOT.home_sliders())
    msg = cv.aws_summary_to_msg(s)
    assert msg.layout.dim[0].label == 'fields:' + ','.join(cv.AWS_SUMMARY_FIELDS)
    assert msg.layout.dim[0].size == msg.layout.dim[0].stride == len(cv.AWS_SUMMARY_FIELDS)
    back = cv.aws_summary_from_msg(msg)
    assert back['capacity_margin'] == pytest.approx(s.capacity_margin)
    assert back['feasible'] is s.feasible and back['wrench_closure'] is s.wrench_closure
    assert back['images'] == 16 and back['hull_vertices'] == s.hull_vertices and back['facets'] == s.facets


def test_labelled_vector_keeps_infinities_and_refuses_nan_and_bad_layouts():
    msg = cv.labelled_vector_to_msg({'capacity_margin': -math.inf, 'feasible': False})
    assert cv.labelled_vector_from_msg(msg) == {'capacity_margin': -math.inf, 'feasible': 0.0}
    with pytest.raises(ConversionError, match='NaN'):
        cv.labelled_vector_to_msg({'volume': math.nan})
    with pytest.raises(ConversionError, match='missing field'):
        cv.labelled_vector_from_msg(msg, expected=['capacity_margin', 'volume'])
    bad = Float64MultiArray(data=[1.0, 2.0])
    bad.layout.dim = [MultiArrayDimension(label='fields:a', size=1, stride=1)]
    with pytest.raises(ConversionError, match='2 values'):
        cv.labelled_vector_from_msg(bad)
    bad.layout.dim = [MultiArrayDimension(label='rows:a,b', size=2, stride=2)]
    with pytest.raises(ConversionError, match="does not start with 'fields:'"):
        cv.labelled_vector_from_msg(bad)


def test_twist_round_trip_and_out_of_plane_rejection():
    msg = cv.twist_to_msg([0.1, -0.2, 0.3], 'world', stamp=2.5)
    twist, frame = cv.twist_from_msg(msg)
    np.testing.assert_array_equal(twist, [0.1, -0.2, 0.3])
    assert frame == 'world' and msg.header.stamp.sec == 2 and msg.header.stamp.nanosec == 500_000_000
    tilted = TwistStamped()
    tilted.twist.angular.x = 0.5
    with pytest.raises(ConversionError, match='angular.x'):
        cv.twist_from_msg(tilted)
    with pytest.raises(ConversionError, match='expected'):
        cv.twist_from_msg(msg, expected_frame='platform')


# ----- parameters --------------------------------------------------------------------------------------

@pytest.mark.parametrize('module, updates, text', [
    ('model_node', {'aws_frame': 'moon'}, "'moon' is not one of"),
    ('model_node', {'marker_scale': [0.1, 0.1]}, 'expected 3 values'),
    ('model_node', {'required_wrench_box': [1.0, 2.0]}, 'expected [] (zero wrench)'),
    ('model_node', {'required_wrench_box': [1.0, 0.0, 0.0, 0.0, 1.0, 1.0]}, 'exceeds its maximum'),
    ('tension_allocator', {'solver': 'cplex'}, "'cplex' is not one of"),
    ('tension_allocator', {'slider_status': ['active', 'flying', 'active', 'active']}, "'flying'"),
    ('tension_allocator', {'command_layout': 'sorted'}, "'sorted' is not one of"),
    ('tension_allocator', {'stale_stamps': 'ignore'}, "'ignore' is not one of"),
    ('model_node', {'marker_frame': ''}, 'must not be empty'),
    ('model_node', {'marker_frame': 'my frame'}, 'not a valid frame id'),
    ('pose_controller', {'kp': [1.0, 2.0]}, 'expected 3 values'),
    ('pose_controller', {'kd': [1.0, -2.0, 0.0]}, 'must be in [0'),
    ('pose_controller', {'margin_target': 1.0}, 'margin_target 1 < margin_threshold 2'),
])
def test_node_parameter_tables_reject_bad_values_with_the_name(module, updates, text):
    mod = __import__(f'rcdpr_ros.ros.{module}', fromlist=['parameter_specs'])
    cross = getattr(mod, '_cross_check', None)
    table = ParameterTable(mod.parameter_specs(ROBOT), cross_check=cross)
    reason = table.check(updates)
    assert reason is not None and text in reason, reason
    assert table.check({}) is None                  # the defaults are valid


def test_required_wrench_box_and_pending_robot():
    assert required_wrench_set(()) is None
    assert required_wrench_set((1.0, 2.0, 3.0)).shape == (3,)
    assert required_wrench_set((-1.0, -1.0, -0.1, 1.0, 1.0, 0.1)).shape == (2, 3)
    pending = PendingRobot(ROBOT, ROBOT.slider_status)
    assert pending.take() is None
    pending.request(['locked', 'active', 'active', 'active'])
    r = pending.take()
    assert r.actuator_names[4:] == ('slider2', 'slider3', 'slider4') and pending.robot is r
    assert pending.take() is None


# ----- demo --------------------------------------------------------------------------------------------

def test_command_violations_are_found_independently_of_the_allocator():
    names = ROBOT.actuator_names
    good = [10.0, 20.0, 30.0, 40.0, 5.0, -5.0, 0.0, 39.0]
    assert command_violations(ROBOT, names, good) == []
    bad = list(good)
    bad[1], bad[6], bad[7] = 0.2, math.nan, 40.5
    found = command_violations(ROBOT, names, bad)
    assert len(found) == 3 and 'cable2' in found[0] and 'slider3: non-finite' in found[1] and 'slider4' in found[2]
    assert 'unknown' in command_violations(ROBOT, ('winch9',), [1.0])[0]
    assert 'values for' in command_violations(ROBOT, names, good[:3])[0]


def test_demo_sequence_has_a_reconfiguration_a_lock_and_enough_goals():
    steps = demo.demo_steps(ROBOT)
    goals = [s for s in steps if s.is_goal]
    assert len(goals) >= 4
    assert any(s.label == 'reconfigure' for s in goals)
    locks = [s for s in steps if s.status]
    assert 'locked' in locks[0].status and locks[-1].status == ROBOT.slider_status


def test_demo_sequence_kills_the_allocator_after_the_unlock_and_goes_home_after_the_restart():
    steps = demo.demo_steps(ROBOT)
    faults = [k for k, s in enumerate(steps) if s.fault]
    assert [steps[k].fault for k in faults] == ['tension_allocator']
    k = faults[0]
    assert steps[k - 1].status == ROBOT.slider_status and not steps[k].is_goal
    assert steps[k + 1].is_goal and steps[k + 1].pose == (0.0, 0.0, 0.0)


def test_platform_motion_measures_drift_rotation_and_speed_from_the_fault_pose():
    origin = np.array([0.1, -0.2, 0.3])
    poses = [(0.00, np.array([0.1, -0.2, 0.3])), (0.01, np.array([0.1003, -0.2004, 0.3])),
             (0.01, np.array([0.1003, -0.2004, 0.3])),          # a repeat delivered in the same burst
             (0.03, np.array([0.1, -0.2, 0.3 - 0.002]))]
    drift, rotation, speed = demo._platform_motion(poses, origin)
    assert drift == pytest.approx(5e-4) and rotation == pytest.approx(2e-3)
    assert speed == pytest.approx(5e-4 / 0.01)                  # the first step; the last one is 5e-4 m in 0.02 s
    wrapped = [(0.0, np.array([0.0, 0.0, math.pi - 1e-3])), (0.1, np.array([0.0, 0.0, -math.pi + 1e-3]))]
    assert demo._platform_motion(wrapped, np.array([0.0, 0.0, math.pi - 1e-3]))[1] == pytest.approx(2e-3)
    assert all(math.isnan(v) for v in demo._platform_motion(poses[:1], origin))


def test_fault_result_holds_only_within_every_limit_and_without_commands():
    good = demo.FaultResult('fault', 'tension_allocator', exit_code=-9, hold_seconds=3.0, drift=1e-5,
                            rotation=1e-5, peak_speed=1e-4, recovery_seconds=2.5, outage_seconds=5.5)
    assert good.held and good.ok and good.as_dict()['held'] and 'held 3.0 s' in good.describe()
    for change in ({'drift': demo.FAULT_DRIFT_LIMIT * 1.01}, {'rotation': demo.FAULT_ROTATION_LIMIT * 1.01},
                   {'peak_speed': demo.FAULT_SPEED_LIMIT * 1.01}, {'commands_while_down': 1},
                   {'drift': math.nan}):
        bad = demo.FaultResult(**(good.__dict__ | change))
        assert not bad.held and not bad.ok, change
    late = demo.FaultResult(**(good.__dict__ | {'recovery_seconds': math.nan}))
    assert late.held and not late.ok and late.as_dict()['recovery_seconds'] is None


def test_status_line_rewrites_on_a_terminal_and_prints_lines_otherwise():
    class Tty(io.StringIO):
        def isatty(self):
            return True
    tty, plain = Tty(), io.StringIO()
    a, b = demo.StatusLine(tty), demo.StatusLine(plain)
    a.show('goal 1/5 long text')
    b.show('goal 1/5 long text')
    b.show('too soon: dropped')
    a.done('finished')
    assert tty.getvalue().startswith('\rgoal 1/5 long text') and tty.getvalue().endswith('finished\n')
    assert plain.getvalue() == 'goal 1/5 long text\n'
