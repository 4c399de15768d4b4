"""CallbackGuard: an unexpected exception in a node callback is logged, counted, reported, and swallowed."""
import re
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from rcdpr_ros.ros.callback_guard import CallbackGuard

NODES = Path(__file__).resolve().parents[1] / 'rcdpr_ros' / 'ros'


class Logger:
    def __init__(self):
        self.errors = []

    def error(self, text):
        self.errors.append(text)


def values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def test_an_exception_is_swallowed_counted_and_reported():
    log = Logger()
    guard = CallbackGuard(log, 'node: callbacks', 'rig', recent_s=60.0)
    calls = []

    def callback(msg):
        calls.append(msg)
        if msg == 'bad':
            raise ZeroDivisionError('boom')
        return msg.upper()

    wrapped = guard.wrap(callback, 'joint_states')
    assert wrapped.__name__ == 'callback'
    assert wrapped('ok') == 'OK'
    st = guard.status()
    assert st.level == DiagnosticStatus.OK and st.name == 'node: callbacks' and st.hardware_id == 'rig'
    assert wrapped('bad') is None and wrapped('bad') is None
    assert calls == ['ok', 'bad', 'bad'] and guard.total == 2
    # the traceback once, then throttled lines
    assert len(log.errors) == 1 and 'Traceback' in log.errors[0] and 'ZeroDivisionError: boom' in log.errors[0]
    st = guard.status()
    assert st.level == DiagnosticStatus.ERROR and '2 unexpected error(s)' in st.message
    assert values(st)['errors_in_joint_states'] == '2' and 'ZeroDivisionError' in values(st)['last_error']
    # no new error since the last report: WARN while recent
    st = guard.status()
    assert st.level == DiagnosticStatus.WARN and '2 unexpected error(s) so far' in st.message


def test_the_status_returns_to_ok_after_a_quiet_period():
    guard = CallbackGuard(Logger(), 'node: callbacks', recent_s=0.0)
    guard.wrap(lambda: 1 / 0, 'timer')()
    assert guard.status().level == DiagnosticStatus.ERROR
    st = guard.status()
    assert st.level == DiagnosticStatus.OK and '(1 before)' in st.message


def test_keyboard_interrupt_is_not_caught():
    def stop():
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        CallbackGuard(Logger(), 'x').wrap(stop, 'timer')()


@pytest.mark.parametrize('module', ['sim_hardware', 'model_node', 'tension_allocator', 'pose_controller'])
def test_every_node_callback_is_guarded_and_reported(module):
    source = (NODES / f'{module}.py').read_text()
    calls = re.findall(r'create_(subscription|timer)\((.*?)\)\n', source, flags=re.S)
    assert calls, module
    for kind, args in calls:
        assert 'self.guard.wrap(' in args or 'guarded(' in args, (module, kind, args)
    assert '[self.guard.status()]' in source, module
