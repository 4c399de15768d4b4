"""Links by data: the shared slider_status sample and the goal state the demo reads (no DDS)."""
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


def test_the_demo_reads_the_goal_state_key_not_the_message_text():
    from rcdpr_ros.commands.demo import _goal_feedback

    class Conductor:
        def __init__(self, items):
            self.items = items

        def since(self, kind, t0):
            return [i for i in self.items if i[0] >= t0]

    # a message that mentions 'rejected' but a state that says accepted, and the other way round
    accepted = {'state': 'accepted', 'message': 'goal accepted: earlier goal was rejected'}
    rejected = {'state': 'rejected', 'message': 'goal could not be accepted: outside the frame'}
    assert _goal_feedback(Conductor([(1.0, accepted)]), 0.0) == (accepted['message'], '')
    assert _goal_feedback(Conductor([(1.0, accepted), (2.0, rejected)]), 0.0) == ('', rejected['message'])
    assert _goal_feedback(Conductor([(1.0, {'state': 'queued', 'message': 'goal accepted?'})]), 0.0) == ('', '')
