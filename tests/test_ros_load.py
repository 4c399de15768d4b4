"""Bursts at 10x the nominal rate on each input of the running loop, over real DDS (loopback only).

The four nodes run on ``lab_4prpr`` and hold a goal. For 3 s the probe floods one input:

* ``joint_states`` at 1 kHz (nominal 100 Hz): the latest rig sample replayed;
* ``wrench_command`` at 1 kHz (nominal 100 Hz): the controller's latest wrench replayed;
* ``goal_pose`` at 50 Hz (nominal 5 Hz, e.g. a joystick): two nearby goals alternating;
* ``actuator_commands`` into ``sim_hardware`` at 1 kHz (nominal 100 Hz): the allocator's latest
  command replayed (with its labels);
* ``slider_targets`` into ``tension_allocator`` at 1 kHz (nominal 100 Hz while a slider moves): the
  active sliders' current positions, i.e. "hold here".

Throughout, every ``actuator_commands`` message is audited against the actuator limits, and the latency
``wrench_command -> actuator_commands`` is measured on probe requests with unique stamps (the allocator
publishes ``achieved_wrench`` with the request's stamp right after the command). Asserted: no node dies,
no command out of bounds, p99 latency below 0.5 s and max below 1 s (bounded, not fast: see
LATENCY_P99_S), resident
memory of every node grows less than 20 MB, and the loop is back at its goal afterwards.
"""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from rcdpr_ros.ros import conversions, qos
from ros_helpers import (ROBOT, FullLoop, no_traceback, status_values, vm_rss_kib, wait_status,
                         wrench_msg)

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

BURST_S = 3.0
# Bounds that hold on a loaded 2-core host. Measured (see docs/robustness.md): every burst p99 8-30 ms,
# max below 50 ms since the allocator runs its kinematics once per command (before: joint_states burst
# p99 up to 370 ms, max 0.74 s). The bounds are generous on purpose: the host load varies.
LATENCY_P99_S = 0.5
LATENCY_MAX_S = 1.0
RSS_GROWTH_KIB = 20 * 1024
MARKER_SEC = 7          # header.stamp.sec of the probe's own wrench requests (the nodes stamp with the clock)


class LatencyProbe:
    """Sends wrench_command requests with unique stamps and times their achieved_wrench echo.

    It has a probe of its own (own DDS participant and executor thread) that subscribes to
    ``achieved_wrench`` only, so the receipt times are not delayed behind the other probe's traffic.
    The request is the zero wrench in the world frame: at rest at the goal (no gravity on the lab rig)
    that is what the controller asks for too, so the timing requests do not disturb the loop.
    The figures include the probe's own latency (Python, GIL shared with the flooding thread): they are
    an upper bound of the allocator's.
    """

    def __init__(self, ros_env):
        probe = ros_env.probe('latency')
        self.probe = probe
        self._lock = threading.Lock()
        self.sent: dict = {}
        self.latencies: list = []
        self.requests = 0
        self._counter = 0
        self.pub = probe.publisher('wrench_command', WrenchStamped, qos.commands())
        deep = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
        probe.node.create_subscription(WrenchStamped, 'achieved_wrench', self._on_achieved, deep)

    def _on_achieved(self, msg) -> None:
        now = time.monotonic()
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        with self._lock:
            t = self.sent.pop(key, None)
            if t is not None:
                self.latencies.append(now - t)

    def send(self) -> None:
        with self._lock:
            self._counter += 1
            stamp = Time(sec=MARKER_SEC, nanosec=self._counter)
            self.sent[(stamp.sec, stamp.nanosec)] = time.monotonic()
            self.requests += 1
        self.pub.publish(wrench_msg(0.0, 0.0, 0.0, frame='world', stamp=stamp))

    def reset(self) -> None:
        with self._lock:
            self.sent.clear()
            self.latencies.clear()
            self.requests = 0

    def figures(self) -> dict:
        with self._lock:
            lat = np.array(self.latencies)
            answered, requests = len(self.latencies), self.requests
        if not lat.size:
            return {'requests': requests, 'answered': 0}
        return {'requests': requests, 'answered': answered, 'p50_ms': 1e3 * float(np.percentile(lat, 50)),
                'p99_ms': 1e3 * float(np.percentile(lat, 99)), 'max_ms': 1e3 * float(lat.max())}


def run_at(rate: float, seconds: float, action) -> int:
    """Call ``action()`` at ``rate`` Hz for ``seconds`` (catching up, never sleeping past the end)."""
    period, n = 1.0 / rate, 0
    start = time.monotonic()
    end = start + seconds
    while True:
        now = time.monotonic()
        if now >= end:
            return n
        action()
        n += 1
        delay = start + n * period - time.monotonic()
        if delay > 0:
            time.sleep(min(delay, max(0.0, end - time.monotonic())))


def memory(loop) -> dict:
    return {name: vm_rss_kib(p.pid) for name, p in loop.procs.items()}


def burst_scenario(ros_env, flood, rate: float, latency_rate: float = 50.0) -> dict:
    """Start the loop, settle at the goal, flood one input for BURST_S s while timing probe requests."""
    # the timing probe writes wrench_command next to pose_controller, a flood may write actuator_commands next
    # to tension_allocator: the operator names every writer, else the rig holds (one command source). Probes
    # are named <name>_<index>: the loop's own is 0, the timing probe 1, a flood probe 2.
    loop = FullLoop(ros_env, goal=(0.15, -0.08, 0.05),
                    command_sources=['pose_controller', 'tension_allocator', 'latency_1', 'flood_2'])
    assert loop.converged(), loop.outputs()
    lat = LatencyProbe(ros_env)
    assert loop.probe.wait_for(lambda: lat.pub.get_subscription_count() > 0, 5.0)
    # warm-up: the first requests of a fresh publisher, then the memory baseline
    run_at(latency_rate, 0.5, lat.send)
    time.sleep(0.3)
    before = memory(loop)
    lat.reset()
    audit_before = loop.audit.count
    stop = threading.Event()

    def timing():
        while not stop.is_set():
            lat.send()
            time.sleep(1.0 / latency_rate)

    timer = threading.Thread(target=timing, daemon=True)
    timer.start()
    t_burst = time.monotonic()
    sent = run_at(rate, BURST_S, lambda: flood(loop, lat))
    stop.set()
    timer.join(2.0)
    time.sleep(0.5)
    figures = lat.figures()
    with loop.audit._lock:
        during = [a for a in loop.audit.arrivals if t_burst <= a <= t_burst + BURST_S]
    figures['max_command_gap_ms'] = 1e3 * float(np.max(np.diff(during))) if len(during) > 1 else float('inf')
    time.sleep(0.5)
    after = memory(loop)
    growth = {n: after[n] - before[n] for n in before}
    figures.update({'flood_sent': sent, 'flood_rate_hz': sent / BURST_S,
                    'commands_during': loop.audit.count - audit_before,
                    'rss_growth_kib': growth, 'rss_after_kib': after})
    print(f'\nburst figures: {figures}')
    assert all(p.running for p in loop.procs.values()), loop.outputs()
    assert loop.audit.violations == [], loop.audit.violations[:5]
    # (keep-last-1 on wrench_command: a request that meets a newer one, e.g. the controller's, is dropped
    # by design; enough must be answered for the figures to mean something)
    assert figures['answered'] >= 20, figures
    assert figures['p99_ms'] < 1e3 * LATENCY_P99_S, figures
    assert figures['max_ms'] < 1e3 * LATENCY_MAX_S, figures
    assert max(growth.values()) < RSS_GROWTH_KIB, growth
    st = wait_status(loop.probe, loop.diag, 'tension_allocator: allocation', lambda s: True, 2.0)
    assert st is not None and status_values(st)['total_fallback'] == '0', status_values(st)
    no_traceback(*loop.procs.values())
    figures['loop'] = loop
    return figures


def test_joint_states_burst(ros_env):
    replay = {}

    def flood(loop, lat):
        msg = loop.joints.latest
        if msg is not None:
            if 'pub' not in replay:   # a probe of its own that only publishes
                replay['pub'] = ros_env.probe('flood').publisher('joint_states', JointState, qos.sensor_data())
            replay['pub'].publish(msg)

    figures = burst_scenario(ros_env, flood, rate=1000.0)
    loop = figures['loop']
    assert figures['flood_rate_hz'] > 500.0, figures   # the probe really flooded
    assert loop.converged(timeout=5.0), loop.outputs()


def test_wrench_command_burst(ros_env):
    figures = burst_scenario(ros_env, lambda loop, lat: lat.send(), rate=1000.0, latency_rate=1.0)
    loop = figures['loop']
    assert figures['flood_rate_hz'] > 500.0, figures
    # every request of the flood is a timing request; the allocator answers as many as it can take
    # (depth-1 reliable: superseded requests are dropped by design). How many depends on the host: on the
    # 2-core CI host, with the whole loop running beside the flood, 7.7-18 % of 3000 in repeated runs (the
    # previous code 9 %). A starving allocator answers none: the bound is that it keeps commanding.
    assert figures['commands_during'] > 0.01 * figures['flood_sent'], figures
    assert loop.converged(timeout=5.0), loop.outputs()


def test_goal_pose_burst(ros_env):
    goals = [(0.15, -0.08, 0.05), (0.16, -0.07, 0.06)]
    count = {'n': 0}
    pubs = {}

    def flood(loop, lat):
        if 'pub' not in pubs:
            pubs['pub'] = loop.goal_pub
        count['n'] += 1
        loop.goal = np.array(goals[count['n'] % 2])
        pubs['pub'].publish(conversions.pose_to_msg(loop.goal, 'world'))

    figures = burst_scenario(ros_env, flood, rate=50.0)
    loop = figures['loop']
    assert figures['flood_rate_hz'] > 40.0, figures
    assert loop.converged(timeout=8.0), loop.outputs()
    # the controller took the goals (accepted or rejected with a reason), it did not fall over
    assert loop.procs['pose_controller'].wait_for_output('accepted', 1.0)


def test_actuator_commands_burst(ros_env):
    from std_msgs.msg import Float64MultiArray
    replay = {}

    def flood(loop, lat):
        with loop.audit._lock:
            values = loop.audit.latest
        if values is None:
            return
        if 'pub' not in replay:
            replay['pub'] = ros_env.probe('flood').publisher('actuator_commands', Float64MultiArray, qos.commands())
        replay['pub'].publish(conversions.actuator_command_to_msg(values, ROBOT.actuator_names))

    figures = burst_scenario(ros_env, flood, rate=1000.0)
    loop = figures['loop']
    assert figures['flood_rate_hz'] > 500.0, figures
    assert loop.converged(timeout=5.0), loop.outputs()
    # the rig took the replayed commands as good ones: nothing rejected, no safe hold
    st = wait_status(loop.probe, loop.diag, 'sim_hardware: commands', lambda s: True, 2.0)
    assert st is not None and status_values(st)['rejected'] == '0', status_values(st)


def test_slider_targets_burst(ros_env):
    replay = {}

    def flood(loop, lat):
        js = loop.joints.latest
        if js is None:
            return
        if 'pub' not in replay:
            replay['pub'] = ros_env.probe('flood').publisher('slider_targets', JointState, qos.commands())
        arrays = conversions.joint_state_to_arrays(js, ROBOT.joint_names).select(ROBOT.slider_names)
        replay['pub'].publish(conversions.joint_state_from_arrays(ROBOT.slider_names, arrays.positions,
                                                                  np.zeros(ROBOT.n_sliders)))

    figures = burst_scenario(ros_env, flood, rate=1000.0)
    loop = figures['loop']
    assert figures['flood_rate_hz'] > 500.0, figures
    assert loop.converged(timeout=5.0), loop.outputs()
