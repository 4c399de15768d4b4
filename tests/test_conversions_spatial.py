"""Message <-> array conversions of spatial robots (full pose, six-field wrench, twist, 3D markers); no DDS."""
import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from visualization_msgs.msg import Marker

from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.core.se3 import rotvec_to_matrix, spatial_geometry
from rcdpr_ros.ros import conversions as cv
from rcdpr_ros.ros.conversions import ConversionError

ROBOT = load_robot('spatial_8prpr')


@pytest.mark.parametrize('rv', [[0.0, 0.0, 0.0], [0.3, -0.2, 0.1], [0.0, math.pi - 1e-3, 0.0], [1e-9, 0.0, 0.0]])
def test_pose6_round_trip_keeps_the_full_orientation(rv):
    pose = np.r_[0.1, -0.2, 1.3, rv]
    msg = cv.pose6_to_msg(pose, 'world', stamp=2.0)
    q = msg.pose.orientation
    assert msg.pose.position.z == 1.3 and q.w >= 0.0
    assert math.isclose(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0, rel_tol=1e-12)
    back, frame = cv.pose6_from_msg(msg, expected_frame='world')
    assert frame == 'world'
    np.testing.assert_allclose(back[:3], pose[:3])
    np.testing.assert_allclose(rotvec_to_matrix(back[3:]), rotvec_to_matrix(pose[3:]), atol=1e-12)


def test_pose6_reads_either_quaternion_sign_and_refuses_bad_ones():
    msg = PoseStamped()
    msg.pose.orientation.x, msg.pose.orientation.w = -math.sin(0.1), -math.cos(0.1)   # -q: the same rotation
    pose, _ = cv.pose6_from_msg(msg)
    np.testing.assert_allclose(pose[3:], [0.2, 0.0, 0.0], atol=1e-12)
    msg.pose.orientation.w = 0.5
    with pytest.raises(ConversionError, match='not a unit quaternion'):
        cv.pose6_from_msg(msg)
    msg.pose.orientation.x, msg.pose.orientation.w = 0.0, 1.0
    msg.pose.position.z = math.inf
    with pytest.raises(ConversionError, match=r'position.z: non-finite'):
        cv.pose6_from_msg(msg)
    msg.pose.position.z = 0.0
    with pytest.raises(ConversionError, match="expected 'world'"):
        cv.pose6_from_msg(msg, expected_frame='world')
    with pytest.raises(ConversionError, match='pose: expected 6 values'):
        cv.pose6_to_msg([0.0, 0.0, 0.0], 'world')


def test_wrench6_uses_all_six_fields():
    w = [1.0, -2.0, 98.1, 0.1, -0.2, 0.3]
    msg = cv.wrench6_to_msg(w, 'world', stamp=1.0)
    f, t = msg.wrench.force, msg.wrench.torque
    assert (f.x, f.y, f.z, t.x, t.y, t.z) == tuple(w)
    back, frame = cv.wrench6_from_msg(msg)
    np.testing.assert_array_equal(back, w)
    assert frame == 'world'
    reused = cv.fill_wrench6_msg(msg, np.zeros(6), 'platform', msg.header.stamp)
    assert reused is msg and msg.wrench.force.z == 0.0 and msg.header.frame_id == 'platform'
    bad = WrenchStamped()
    bad.wrench.torque.y = math.nan
    with pytest.raises(ConversionError, match=r'torque.y: non-finite'):
        cv.wrench6_from_msg(bad)
    with pytest.raises(ConversionError, match='wrench: expected 6 values'):
        cv.wrench6_to_msg([1.0, 2.0, 3.0], 'world')
    # the planar reader still refuses what a planar robot cannot produce
    with pytest.raises(ConversionError, match='out-of-plane'):
        cv.wrench_from_msg(msg.__class__(wrench=cv.wrench6_to_msg(w, 'world').wrench))


def test_twist6_round_trip_and_checks():
    v = [0.1, 0.2, -0.3, 0.01, -0.02, 0.03]
    back, frame = cv.twist6_from_msg(cv.twist6_to_msg(v, 'world'), expected_frame='world')
    np.testing.assert_array_equal(back, v)
    bad = TwistStamped()
    bad.twist.angular.x = math.inf
    with pytest.raises(ConversionError, match='angular.x: non-finite'):
        cv.twist6_from_msg(bad)


def test_robot_markers_draw_frame_rails_cables_and_platform():
    pose = [0.2, -0.1, 1.1, 0.1, 0.0, 0.2]
    g = spatial_geometry(ROBOT, pose)
    tensions = np.r_[ROBOT.tension_min[:4], ROBOT.tension_max[4:6], 0.0, 100.0]
    arr = cv.robot_markers(ROBOT, g, tensions, frame_id='world', stamp=3.0)
    by_ns = {m.ns: m for m in arr.markers}
    assert set(by_ns) == {'frame', 'rails', 'cables', 'platform'}
    assert by_ns['frame'].type == Marker.LINE_LIST and len(by_ns['frame'].points) == 24     # 12 edges
    assert len(by_ns['rails'].points) == 2 * ROBOT.n_sliders
    cables = by_ns['cables']
    assert len(cables.points) == len(cables.colors) == 16
    first = cables.points[0]
    np.testing.assert_allclose([first.x, first.y, first.z], g.exit_points[:, 0])
    end = cables.points[1]
    np.testing.assert_allclose([end.x, end.y, end.z], g.attachment_points[:, 0])
    assert (cables.colors[0].b, cables.colors[0].r) == (1.0, 0.0)          # T_min: blue
    assert (cables.colors[8].r, cables.colors[8].b) == (1.0, 0.0)          # T_max: red
    assert cables.colors[12].r == cables.colors[12].g == 0.5               # slack: grey
    box = by_ns['platform']
    assert box.type == Marker.CUBE and box.pose.position.z == pytest.approx(1.1)
    assert box.pose.orientation.z > 0 and box.scale.x == pytest.approx(0.12)
    with pytest.raises(ConversionError, match='tensions'):
        cv.robot_markers(ROBOT, g, np.r_[np.nan, np.zeros(7)])
