r"""Test harness for real-DDS tests: loopback-only network, unique domains, node processes, probe node.

Network design
--------------
* **One private network namespace per pytest session.** At start-up (``pytest_configure`` in
  ``conftest.py``, before collection), when running as root, :func:`prepare_session` calls ``unshare(CLONE_NEWNET)`` on the pytest main
  thread and brings its loopback interface up (an ``ioctl``, no ``ip`` binary needed). Everything
  started from that thread afterwards -- node processes (children inherit the namespace), the
  in-process probe's DDS participant and its threads -- lives in that namespace, which only has
  ``lo``: DDS traffic physically cannot leave 127.0.0.1, and parallel test sessions (other engineers,
  CI) cannot see each other even with the same domain id. Processes that must talk to each other are
  all children of the pytest process, so they share the namespace by construction.
* **Loopback-only DDS everywhere.** The session exports the Fast DDS profile
  ``config/dds/fastdds_localhost.xml`` (UDPv4 whitelisted to 127.0.0.1, builtin transports off, unicast
  initial peers on 127.0.0.1), ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp`` and
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` before any participant exists.
* **A fresh domain id per scenario** (:class:`RosTestEnv`), derived from the pytest PID plus a counter
  (1..101), so a node that is still shutting down from the previous test cannot answer the next one.
* Without root (or where ``unshare`` is refused) the harness falls back to the host's loopback with the
  same profile and domain scheme; ``RCDPR_TEST_NETNS=0`` forces that fallback.

Everything is bounded in time: node start-up waits, ``wait_for`` predicates and process stops all have
timeouts, and :class:`RosTestEnv` stops every process it started (SIGINT -> SIGTERM -> SIGKILL) in
teardown.

Typical test
------------
::

    def test_x(ros_env):                       # fixture from conftest.py
        sim = ros_env.start_node('sim_hardware', parameters={'robot': 'lab_4prpr'})
        probe = ros_env.probe()
        states = probe.subscribe('joint_states', JointState, qos.sensor_data())
        assert probe.wait_for(lambda: states.count > 0, timeout=10.0), sim.output()
        ...
        assert ros_env.stop(sim) == 0
"""
from __future__ import annotations

import ctypes
import fcntl
import itertools
import os
import socket
import struct
import threading
import time
from typing import Any, Callable, Mapping, Sequence

from rcdpr_ros import launcher

CLONE_NEWNET = 0x40000000
_SIOCGIFFLAGS, _SIOCSIFFLAGS, _IFF_UP = 0x8913, 0x8914, 0x1

#: How the session isolates DDS traffic: 'netns' (private network namespace) or 'loopback'.
ISOLATION = {'mode': None, 'reason': ''}
_domain_counter = itertools.count()


# ---------------------------------------------------------------------------------------------------
# session set-up
# ---------------------------------------------------------------------------------------------------

def _bring_loopback_up() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        ifr = struct.pack('16sh22x', b'lo', 0)
        flags = struct.unpack('16sh22x', fcntl.ioctl(s, _SIOCGIFFLAGS, ifr))[1]
        fcntl.ioctl(s, _SIOCSIFFLAGS, struct.pack('16sh22x', b'lo', flags | _IFF_UP))


def _loopback_works() -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        rx.bind(('127.0.0.1', 0))
        rx.settimeout(1.0)
        tx.sendto(b'ping', rx.getsockname())
        return rx.recv(16) == b'ping'


def enter_private_network_namespace() -> tuple:
    """Move the calling thread (call it from the main thread) into a new network namespace with lo up.

    Returns
    -------
    (bool, str)
        Whether it worked, and why not.
    """
    if os.environ.get('RCDPR_TEST_NETNS', '1') == '0':
        return False, 'disabled by RCDPR_TEST_NETNS=0'
    if threading.current_thread() is not threading.main_thread():
        return False, 'not called from the main thread'
    if os.geteuid() != 0:
        return False, 'not root'
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.unshare(CLONE_NEWNET) != 0:
        return False, f'unshare(CLONE_NEWNET) failed: {os.strerror(ctypes.get_errno())}'
    try:
        _bring_loopback_up()
        if not _loopback_works():
            return False, 'loopback does not answer in the new namespace'
    except OSError as exc:
        return False, f'cannot bring lo up in the new namespace: {exc}'
    return True, ''


def prepare_session() -> dict:
    """Isolate the network (if possible) and export the loopback DDS environment; idempotent.

    Must run before any DDS participant is created in this process.
    """
    if ISOLATION['mode'] is not None:
        return ISOLATION
    ok, reason = enter_private_network_namespace()
    ISOLATION['mode'] = 'netns' if ok else 'loopback'
    ISOLATION['reason'] = reason
    env = launcher.localhost_env(domain_id=launcher.domain_id_for())
    for key in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE', 'RMW_IMPLEMENTATION',
                'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID'):
        os.environ[key] = env[key]
    for key in ('ROS_LOCALHOST_ONLY', 'ROS_STATIC_PEERS', 'ROS_DISCOVERY_SERVER'):
        os.environ.pop(key, None)
    return ISOLATION


def next_domain_id() -> int:
    """A domain id for the next scenario of this session (cycles through 1..101 from a PID-based start)."""
    return launcher.domain_id_for(offset=next(_domain_counter))


# ---------------------------------------------------------------------------------------------------
# probe node
# ---------------------------------------------------------------------------------------------------

class Inbox:
    """Messages received on one subscription (thread-safe; filled by the probe's executor thread)."""

    def __init__(self, keep: int = 1000):
        self._lock = threading.Lock()
        self._messages: list = []
        self._keep = keep
        self.count = 0

    def _add(self, msg: Any) -> None:
        with self._lock:
            self._messages.append((time.monotonic(), msg))
            if len(self._messages) > self._keep:
                del self._messages[: len(self._messages) - self._keep]
            self.count += 1

    @property
    def latest(self) -> Any:
        with self._lock:
            return self._messages[-1][1] if self._messages else None

    def messages(self, since: float = -1.0) -> list:
        """Messages received after monotonic time ``since``."""
        with self._lock:
            return [m for t, m in self._messages if t > since]

    def clear(self) -> None:
        with self._lock:
            self._messages.clear()


class Probe:
    """An rclpy node in this process, in its own context, spun by a background SingleThreadedExecutor.

    Parameters
    ----------
    domain_id : int
    name : str
        Node name.
    """

    def __init__(self, domain_id: int, name: str = 'test_probe', namespace: str = ''):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions
        self.context = Context()
        rclpy.init(args=[], context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(name, namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=f'probe-{name}', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except (ExternalShutdownException, KeyboardInterrupt):
            pass
        except Exception:  # noqa: BLE001 - the context was shut down under us
            if self.context.ok():
                raise

    # ----- topics --------------------------------------------------------------------------------
    def subscribe(self, topic: str, msg_type: type, qos_profile: Any) -> Inbox:
        inbox = Inbox()
        self.node.create_subscription(msg_type, topic, inbox._add, qos_profile)
        return inbox

    def publisher(self, topic: str, msg_type: type, qos_profile: Any):
        return self.node.create_publisher(msg_type, topic, qos_profile)

    def wait_for_subscribers(self, publisher: Any, count: int = 1, timeout: float = 10.0) -> bool:
        return self.wait_for(lambda: publisher.get_subscription_count() >= count, timeout)

    @staticmethod
    def wait_for(predicate: Callable[[], bool], timeout: float, interval: float = 0.02) -> bool:
        """Poll ``predicate`` until it is true (returns True) or ``timeout`` s pass (returns False)."""
        deadline = time.monotonic() + timeout
        while True:
            if predicate():
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(interval)

    # ----- parameters of another node ------------------------------------------------------------
    def _call(self, srv_type: type, service: str, request: Any, timeout: float) -> Any:
        client = self.node.create_client(srv_type, service)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f'service {service} not available within {timeout} s')
            future = client.call_async(request)
            if not self.wait_for(future.done, timeout):
                raise TimeoutError(f'service {service} did not answer within {timeout} s')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_parameters(self, node_name: str, values: Mapping[str, Any], timeout: float = 5.0) -> list:
        """Set parameters of ``node_name`` (fully qualified, e.g. ``/sim_hardware``); returns the
        ``SetParametersResult`` list."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=list(v) if isinstance(v, tuple) else v).to_parameter_msg()
                          for k, v in values.items()]
        return list(self._call(SetParameters, f'{node_name}/set_parameters', req, timeout).results)

    def get_parameters(self, node_name: str, names: Sequence[str], timeout: float = 5.0) -> dict:
        """Values of parameters of ``node_name`` as Python objects."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        req = GetParameters.Request(names=list(names))
        res = self._call(GetParameters, f'{node_name}/get_parameters', req, timeout)
        return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:  # noqa: BLE001
            pass
        self.context.try_shutdown()
        self._thread.join(timeout=2.0)
        try:
            self.node.destroy_node()
        except Exception:  # noqa: BLE001 - the context is already gone
            pass


# ---------------------------------------------------------------------------------------------------
# one scenario
# ---------------------------------------------------------------------------------------------------

class RosTestEnv:
    """Processes and probes of one test scenario in a fresh domain; :meth:`close` stops them all."""

    def __init__(self, domain_id: int | None = None, *, forward_output: bool = False):
        prepare_session()
        self.domain_id = next_domain_id() if domain_id is None else domain_id
        self.env = launcher.localhost_env(self.domain_id)
        self.group = launcher.ProcessGroup(sink=print if forward_output else None)
        self.probes: list = []

    def start_node(self, node: str, *, name: str | None = None, parameters: Mapping[str, Any] | None = None,
                   params_files: Sequence[str] = (), namespace: str | None = None,
                   remappings: Mapping[str, str] | None = None, log_level: str | None = None):
        """Start ``rcdpr_ros.ros.<node>`` as a process in this scenario's domain; returns a ManagedProcess."""
        cmd = launcher.node_command(node, namespace=namespace, params_files=params_files, parameters=parameters,
                                    remappings=remappings, log_level=log_level)
        return self.group.start(name or node, cmd, self.env)

    def probe(self, name: str = 'test_probe') -> Probe:
        p = Probe(self.domain_id, name=f'{name}_{len(self.probes)}')
        self.probes.append(p)
        return p

    @staticmethod
    def stop(process, sigint_timeout: float = 5.0, sigterm_timeout: float = 3.0) -> int:
        return process.stop(sigint_timeout, sigterm_timeout)

    def close(self) -> dict:
        for p in self.probes:
            p.close()
        self.probes.clear()
        return self.group.stop_all()
