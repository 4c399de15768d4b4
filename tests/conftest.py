"""Shared fixtures. ROS tests (marker ``ros``) get a loopback-only DDS set-up: see ``ros_harness.py``."""
import pytest

import ros_harness


def pytest_collection_modifyitems(session, config, items):
    # Before any test runs (and so before any DDS participant exists in this process): isolate the
    # network of the whole session if it will run a ROS test.
    if any(item.get_closest_marker('ros') for item in items):
        ros_harness.prepare_session()


def pytest_report_header(config):
    return 'ros tests: network isolation decided at collection (netns when root, else loopback profile)'


def pytest_terminal_summary(terminalreporter):
    mode = ros_harness.ISOLATION['mode']
    if mode is not None:
        why = f" ({ros_harness.ISOLATION['reason']})" if ros_harness.ISOLATION['reason'] else ''
        terminalreporter.write_line(f'ros tests ran with network isolation: {mode}{why}')


@pytest.fixture
def ros_env():
    """A :class:`ros_harness.RosTestEnv`: fresh domain, node processes and probes, all stopped at teardown."""
    env = ros_harness.RosTestEnv()
    try:
        yield env
    finally:
        env.close()


@pytest.fixture
def ros_context():
    """An initialised rclpy Context in a fresh test domain (for nodes created inside the test process)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    ros_harness.prepare_session()
    ctx = Context()
    rclpy.init(args=[], context=ctx, domain_id=ros_harness.next_domain_id(),
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()
