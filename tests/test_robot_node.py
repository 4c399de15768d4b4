"""The shared slider_status sample: built and read by data (no DDS)."""
import pytest

from rcdpr_ros.core.errors import ConfigError
from rcdpr_ros.core.robot import load_robot
from rcdpr_ros.ros.robot_node import slider_status_from_msg, slider_status_msg

ROBOT = load_robot('lab_4prpr')


def test_a_slider_status_sample_round_trips_with_its_stamp_and_source():
    status = ('locked', 'active', 'passive', 'active')
    msg = slider_status_msg(ROBOT, status, 1_700_000_000_123_456_789, '/sim_hardware')
    assert [kv.key for kv in msg.status[0].values] == list(ROBOT.slider_names)
    assert slider_status_from_msg(msg, ROBOT) == (status, 1_700_000_000_123_456_789, '/sim_hardware')


def test_samples_of_another_robot_or_with_bad_statuses_are_refused():
    msg = slider_status_msg(ROBOT, ROBOT.slider_status, 5, '/x')
    msg.status[0].hardware_id = 'paper_4prpr'
    with pytest.raises(ConfigError, match='hardware_id'):
        slider_status_from_msg(msg, ROBOT)
    bad = slider_status_msg(ROBOT, ('flying', 'active', 'active', 'active'), 5, '/x')
    with pytest.raises(ConfigError):
        slider_status_from_msg(bad, ROBOT)
    short = slider_status_msg(ROBOT, ROBOT.slider_status, 5, '/x')
    del short.status[0].values[0]
    with pytest.raises(ConfigError, match='sliders'):
        slider_status_from_msg(short, ROBOT)
