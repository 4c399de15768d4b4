r"""Test harness for real-DDS tests: loopback-only network, unique domains, node processes, probe node.

Network design
--------------
The bring-up itself is :func:`rcdpr_ros.launcher.isolate_dds` (shared with ``rcdpr demo`` and the node
benchmark); this module decides when and how the test session uses it.

* **One private network namespace per pytest session.** At start-up (``pytest_configure`` in
  ``conftest.py``, before collection), when running as root, :func:`prepare_session` moves the pytest
  main thread into a new network namespace with only ``lo`` up. Everything started from that thread
  afterwards -- node processes (children inherit the namespace), the in-process probe's DDS
  participant and its threads -- lives in that namespace: DDS traffic physically cannot leave
  127.0.0.1, and parallel test sessions (other engineers, CI) cannot see each other even with the same
  domain id. Processes that must talk to each other are all children of the pytest process, so they
  share the namespace by construction.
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
teardown. Node processes also carry a parent-death signal (:class:`rcdpr_ros.launcher.ManagedProcess`):
a pytest process killed by a timeout leaves no node behind.

The probe is a :class:`rcdpr_ros.ros.background_node.BackgroundNode` (the class the demo's conductor
and the node benchmark use): ``subscribe`` into an :class:`Inbox`, ``publisher``, ``wait_for``,
``get_parameters`` / ``set_parameters`` of a node, ``close``.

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

import itertools
import os
from typing import Any, Mapping, Sequence

from rcdpr_ros import launcher
from rcdpr_ros.ros.background_node import BackgroundNode, Inbox

__all__ = ['ISOLATION', 'prepare_session', 'next_domain_id', 'Probe', 'Inbox', 'RosTestEnv']

#: How the session isolates DDS traffic: 'netns' (private network namespace) or 'loopback'.
ISOLATION = {'mode': None, 'reason': ''}
_domain_counter = itertools.count()
#: The in-process test node.
Probe = BackgroundNode


def prepare_session() -> dict:
    """Isolate the network (if possible) and export the loopback DDS environment; idempotent.

    Must run before any DDS participant is created in this process.
    """
    if ISOLATION['mode'] is not None:
        return ISOLATION
    iso = launcher.isolate_dds(launcher.domain_id_for(), netns=os.environ.get('RCDPR_TEST_NETNS', '1') != '0',
                               no_netns_reason='disabled by RCDPR_TEST_NETNS=0')
    ISOLATION['mode'] = iso.mode
    ISOLATION['reason'] = iso.reason
    return ISOLATION


def next_domain_id() -> int:
    """A domain id for the next scenario of this session (cycles through 1..101 from a PID-based start)."""
    return launcher.domain_id_for(offset=next(_domain_counter))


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
        """A new probe node in this scenario's domain (closed by :meth:`close`)."""
        p = Probe(f'{name}_{len(self.probes)}', self.domain_id)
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
