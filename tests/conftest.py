"""Shared fixtures. DDS in this test session is loopback-only: see ``ros_harness.py``."""
import pytest

import ros_harness


def pytest_configure(config):
    # Before collection, and so before any DDS participant can exist in this process: move the session
    # into a private network namespace (when root) and export the loopback-only DDS environment. Done
    # for every session, so a test that creates a participant without the fixtures is contained too.
    ros_harness.prepare_session()


def pytest_terminal_summary(terminalreporter):
    iso = ros_harness.ISOLATION
    if iso['mode'] is not None:
        why = f" ({iso['reason']})" if iso['reason'] else ''
        terminalreporter.write_line(f"DDS network isolation of this session: {iso['mode']}{why}")


@pytest.fixture
def ros_env():
    """A :class:`ros_harness.RosTestEnv`: fresh domain, node processes and probes, all stopped at teardown."""
    env = ros_harness.RosTestEnv()
    try:
        yield env
    finally:
        env.close()


@pytest.fixture
def rig(ros_env):
    """A :class:`ros_helpers.AllocatorRig`: tension_allocator fed by the probe, its feeders stopped at teardown."""
    from ros_helpers import AllocatorRig  # (imports rclpy: only when a test asks for it)
    r = AllocatorRig(ros_env)
    try:
        yield r
    finally:
        r.close()


@pytest.fixture
def ros_context():
    """An initialised rclpy Context in a fresh test domain (for nodes created inside the test process)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    ctx = Context()
    rclpy.init(args=[], context=ctx, domain_id=ros_harness.next_domain_id(),
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()
