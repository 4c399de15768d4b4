"""Message <-> array conversions (rcdpr_ros.ros.conversions); no DDS involved."""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from visualization_msgs.msg import Marker

from rcdpr_ros.core.errors import InputError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.ros import conversions as cv
from rcdpr_ros.ros.conversions import ConversionError

ROBOT = load_robot('lab_4prpr')
NAMES = ROBOT.joint_names  # slider1..4, cable1..4


def joint_state(names, pos, vel=None, eff=None):
    msg = JointState()
    msg.name = list(names)
    msg.position = [float(v) for v in pos]
    msg.velocity = [] if vel is None else [float(v) for v in vel]
    msg.effort = [] if eff is None else [float(v) for v in eff]
    return msg


# ----- JointState -------------------------------------------------------------------------------------

def test_joint_state_is_read_by_name_in_robot_order():
    rng = np.random.default_rng(1)
    pos, vel, eff = rng.normal(size=(3, 8))
    order = rng.permutation(8)
    msg = joint_state([NAMES[i] for i in order], pos[order], vel[order], eff[order])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 500_000_000
    out = cv.joint_state_to_arrays(msg, NAMES)
    np.testing.assert_array_equal(out.positions, pos)
    np.testing.assert_array_equal(out.velocities, vel)
    np.testing.assert_array_equal(out.efforts, eff)
    assert out.names == NAMES and out.stamp == 12.5
    cables = out.select(ROBOT.cable_names)
    np.testing.assert_array_equal(cables.efforts, eff[4:])


def test_joint_state_round_trip():
    pos = np.arange(8) * 0.1
    msg = cv.joint_state_from_arrays(NAMES, pos, -pos, 10 * pos, stamp=3.25)
    out = cv.joint_state_to_arrays(msg, NAMES, require_velocity=True, require_effort=True)
    np.testing.assert_allclose(out.positions, pos)
    np.testing.assert_allclose(out.efforts, 10 * pos)
    assert out.stamp == 3.25
    empty = cv.joint_state_to_arrays(cv.joint_state_from_arrays(NAMES, pos), NAMES)
    assert empty.velocities is None and empty.efforts is None


@pytest.mark.parametrize('mutate, match', [
    (lambda m: m.position.pop(), r'JointState.position: 7 values for 8 names'),
    (lambda m: m.velocity.append(0.0), r'JointState.velocity: 9 values for 8 names'),
    (lambda m: m.name.__setitem__(7, 'cable9'), r"missing joint\(s\) \['cable4'\]"),
    (lambda m: m.name.__setitem__(7, 'cable1'), r"duplicate joint names \['cable1'\]"),
    (lambda m: m.position.__setitem__(5, math.nan), r'JointState.position\[5\] \(cable2\): non-finite value nan'),
    (lambda m: m.effort.__setitem__(0, math.inf), r'JointState.effort\[0\] \(slider1\): non-finite value inf'),
])
def test_joint_state_rejects_malformed_messages(mutate, match):
    msg = joint_state(NAMES, np.zeros(8), np.zeros(8), np.zeros(8))
    mutate(msg)
    with pytest.raises(ConversionError, match=match) as info:
        cv.joint_state_to_arrays(msg, NAMES)
    assert isinstance(info.value, InputError)
    assert info.value.field.startswith('JointState.')


def test_joint_state_unknown_names_are_rejected_unless_allowed():
    msg = joint_state(NAMES + ('pivot1',), np.arange(9.0))
    with pytest.raises(ConversionError, match=r"unknown joint\(s\) \['pivot1'\]"):
        cv.joint_state_to_arrays(msg, NAMES)
    out = cv.joint_state_to_arrays(msg, NAMES, allow_extra=True)
    np.testing.assert_array_equal(out.positions, np.arange(8.0))


def test_joint_state_missing_velocity_is_an_error_only_when_required():
    msg = joint_state(NAMES, np.zeros(8))
    with pytest.raises(ConversionError, match='velocity: 0 values for 8 names'):
        cv.joint_state_to_arrays(msg, NAMES, require_velocity=True)


def test_joint_state_from_arrays_validates():
    with pytest.raises(ConversionError, match=r'JointState.effort\[2\]: non-finite'):
        cv.joint_state_from_arrays(NAMES, np.zeros(8), efforts=[0, 0, np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(ConversionError, match='expected 8 values, got 3'):
        cv.joint_state_from_arrays(NAMES, np.zeros(3))


# ----- PoseStamped / WrenchStamped -----------------------------------------------------------------------

@pytest.mark.parametrize('phi', [0.0, 0.3, -2.5, math.pi, 3.0])
def test_pose_round_trip(phi):
    msg = cv.pose_to_msg([0.1, -0.2, phi], 'world', stamp=1.5)
    assert msg.header.frame_id == 'world' and msg.pose.position.z == 0.0
    assert msg.pose.orientation.x == 0.0 and msg.pose.orientation.y == 0.0
    pose, frame = cv.pose_from_msg(msg, expected_frame='world')
    np.testing.assert_allclose(pose[:2], [0.1, -0.2])
    assert math.isclose(math.remainder(pose[2] - phi, 2 * math.pi), 0.0, abs_tol=1e-12)
    assert -math.pi < pose[2] <= math.pi and frame == 'world'


def test_pose_rejects_non_planar_orientation_and_bad_quaternions():
    msg = PoseStamped()
    msg.header.frame_id = 'world'
    msg.pose.orientation.x, msg.pose.orientation.w = math.sin(0.05), math.cos(0.05)  # roll of 0.1 rad
    with pytest.raises(ConversionError, match='not a rotation about z'):
        cv.pose_from_msg(msg)
    msg.pose.orientation.x, msg.pose.orientation.w = 0.0, 0.5
    with pytest.raises(ConversionError, match='not a unit quaternion'):
        cv.pose_from_msg(msg)
    msg.pose.orientation.w = 1.0
    msg.pose.position.y = math.nan
    with pytest.raises(ConversionError, match=r'position.y: non-finite value nan'):
        cv.pose_from_msg(msg)
    msg.pose.position.y = 0.0
    with pytest.raises(ConversionError, match="expected 'map', got 'world'"):
        cv.pose_from_msg(msg, expected_frame='map')


def test_wrench_round_trip_and_out_of_plane_rejection():
    msg = cv.wrench_to_msg([1.0, -2.0, 0.25], 'platform')
    w, frame = cv.wrench_from_msg(msg)
    np.testing.assert_array_equal(w, [1.0, -2.0, 0.25])
    assert frame == 'platform'
    bad = WrenchStamped()
    bad.wrench.torque.x = 0.5
    with pytest.raises(ConversionError, match=r'torque.x: out-of-plane component 0.5'):
        cv.wrench_from_msg(bad)
    with pytest.raises(ConversionError, match='wrench: expected 3 values'):
        cv.wrench_to_msg([1.0, 2.0], 'world')


# ----- Float64MultiArray -----------------------------------------------------------------------------------

def test_labelled_matrix_round_trip():
    rng = np.random.default_rng(3)
    m = rng.normal(size=(3, 8))
    msg = cv.matrix_to_msg(m, cv.WRENCH_ROWS, ROBOT.actuator_names)
    assert msg.layout.dim[0].label == 'rows:fx,fy,mz'
    assert msg.layout.dim[1].label == 'cols:cable1,cable2,cable3,cable4,slider1,slider2,slider3,slider4'
    assert (msg.layout.dim[0].stride, msg.layout.dim[1].stride) == (24, 8)
    out = cv.matrix_from_msg(msg, expected_rows=cv.WRENCH_ROWS, expected_cols=ROBOT.actuator_names)
    np.testing.assert_array_equal(out.matrix, m)
    assert out.col_names == ROBOT.actuator_names


def test_labelled_matrix_rejects_inconsistent_layouts():
    msg = cv.matrix_to_msg(np.ones((3, 2)), cv.WRENCH_ROWS, ['a', 'b'])
    msg.data = msg.data[:-1]
    with pytest.raises(ConversionError, match=r'data: 5 values'):
        cv.matrix_from_msg(msg)
    msg = cv.matrix_to_msg(np.ones((3, 2)), cv.WRENCH_ROWS, ['a', 'b'])
    msg.layout.dim[1].label = 'cols:a'
    with pytest.raises(ConversionError, match=r'size 2 but 1 column names'):
        cv.matrix_from_msg(msg)
    msg = cv.matrix_to_msg(np.ones((3, 2)), cv.WRENCH_ROWS, ['a', 'b'])
    with pytest.raises(ConversionError, match=r"columns \['a', 'b'\] differ"):
        cv.matrix_from_msg(msg, expected_cols=['b', 'a'])
    msg.layout.dim[0].label = 'fx,fy,mz'
    with pytest.raises(ConversionError, match="does not start with 'rows:'"):
        cv.matrix_from_msg(msg)
    with pytest.raises(ConversionError, match='name .* without'):
        cv.matrix_to_msg(np.ones((1, 1)), ['a,b'], ['c'])
    with pytest.raises(ConversionError, match=r'matrix\[1\]: non-finite'):
        cv.matrix_to_msg([[0.0, np.nan]], ['r'], ['a', 'b'])


def test_actuator_command_round_trip_and_checks():
    names = ROBOT.actuator_names
    values = np.r_[np.full(4, 30.0), [1.0, -2.0, 3.0, -4.0]]
    msg = cv.actuator_command_to_msg(values, names)
    np.testing.assert_array_equal(cv.actuator_command_from_msg(msg, names), values)
    plain = cv.actuator_command_to_msg(values, names, label=False)  # ros2_control style: no layout
    assert plain.layout.dim == []
    np.testing.assert_array_equal(cv.actuator_command_from_msg(plain, names), values)
    with pytest.raises(ConversionError, match=r'data: 7 values, expected 8'):
        cv.actuator_command_from_msg(Float64MultiArray(data=list(values[:7])), names)
    nan = Float64MultiArray(data=list(values))
    nan.data[5] = math.nan
    with pytest.raises(ConversionError, match=r'data\[5\] \(slider2\): non-finite value nan'):
        cv.actuator_command_from_msg(nan, names)
    # A command labelled for another slider status (slider4 locked) is refused even at the right length.
    other = ROBOT.with_slider_status({'slider4': 'locked'}).actuator_names + ('x',)
    msg = cv.actuator_command_to_msg(values, other)
    with pytest.raises(ConversionError, match='differ from expected'):
        cv.actuator_command_from_msg(msg, names)
    bad = Float64MultiArray(data=list(values))
    bad.layout.dim = [MultiArrayDimension(label='rows:a'), MultiArrayDimension(label='cols:b')]
    with pytest.raises(ConversionError, match='at most 1 dimension'):
        cv.actuator_command_from_msg(bad, names)


# ----- diagnostics and markers ---------------------------------------------------------------------------

def test_diagnostic_builders_format_values():
    st = cv.diagnostic_status('sim_hardware: watchdog', 'WARN', 'holding', {
        'timeout_s': 0.5, 'in_hold': True, 'count': np.int64(3), 'tensions': np.array([1.0, 2.5]),
        'name': 'lab'})
    assert st.level == DiagnosticStatus.WARN
    kv = {v.key: v.value for v in st.values}
    assert kv == {'timeout_s': '0.5', 'in_hold': 'true', 'count': '3', 'tensions': '[1, 2.5]', 'name': 'lab'}
    arr = cv.diagnostic_array([st, cv.diagnostic_status('x', 2, 'bad')], stamp=2.0)
    assert arr.header.stamp.sec == 2 and arr.status[1].level == DiagnosticStatus.ERROR
    with pytest.raises(ConversionError, match='level'):
        cv.diagnostic_status('x', 'FATAL', '')


def test_triangle_list_marker_scales_wrench_vertices():
    vertices = np.array([[10.0, 0, 0], [0, 10.0, 0], [0, 0, 1.0], [0, 0, 0]])
    triangles = np.array([[0, 1, 2], [0, 1, 3]])
    m = cv.triangle_list_marker(vertices, triangles, frame_id='world', scale=(0.01, 0.01, 0.1), ns='aws')
    assert m.type == Marker.TRIANGLE_LIST and m.header.frame_id == 'world'
    assert len(m.points) == 6
    assert (m.points[0].x, m.points[1].y, m.points[2].z) == (0.1, 0.1, pytest.approx(0.1))
    assert m.scale.x == 1.0 and m.pose.orientation.w == 1.0
    with pytest.raises(ConversionError, match='index out of range'):
        cv.triangle_list_marker(vertices, [[0, 1, 4]], frame_id='world')
    with pytest.raises(ConversionError, match=r'expected shape \(V, 3\)'):
        cv.triangle_list_marker(vertices[:, :2], triangles, frame_id='world')
    with pytest.raises(ConversionError, match='integer indices'):
        cv.triangle_list_marker(vertices, triangles.astype(float), frame_id='world')


def test_stamps():
    t = cv.stamp_from_seconds(1.9999999999)
    assert (t.sec, t.nanosec) == (2, 0)
    assert cv.stamp_to_seconds(cv.stamp_from_seconds(4.25)) == 4.25
    with pytest.raises(ConversionError):
        cv.stamp_from_seconds(-1.0)


def test_extra_joint_watch_says_extra_names_once_per_name_set():
    from sensor_msgs.msg import JointState
    watch = cv.ExtraJointWatch()
    msg = JointState(name=['slider1', 'cable1'])
    assert watch.check(msg, ['slider1', 'cable1']) is None and watch.extra == []
    merged = JointState(name=['slider1', 'gripper', 'cable1', 'pan'])
    assert watch.check(merged, ['slider1', 'cable1']) == ['gripper', 'pan']
    assert watch.check(merged, ['slider1', 'cable1']) is None      # same set: said already
    assert watch.extra == ['gripper', 'pan']
    assert watch.check(msg, ['slider1', 'cable1']) == [] and watch.extra == []   # gone again: nothing to say


def test_stamp_watch_reports_stale_and_backwards_stamps():
    watch = cv.StampWatch()
    assert watch.check(100.0, now=100.2, tolerance=1.0) == '' and watch.age == pytest.approx(0.2)
    assert 'went backwards (1 time(s))' in watch.check(99.5, now=100.3, tolerance=1.0)
    assert watch.check(100.4, now=100.5, tolerance=1.0) == ''          # monotonic again: fine
    assert 'went backwards (2 time(s))' in watch.check(0.5, now=100.5, tolerance=1.0)
    assert watch.check(1.0, now=101.0, tolerance=1.0).startswith('joint_states stamps 100 s old')
    assert watch.check(111.0, now=101.0, tolerance=1.0).startswith('joint_states stamps -10 s in the future')
    assert watch.recent() == watch.problem and watch.recent(within=0.0) == ''
